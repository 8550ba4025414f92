"""What the two strict hierarchies (``strict``, ``hqp``) and ``qp``'s equality rows share.

Each task of a strict hierarchy is met as far as the null space of the tasks
above allows (Sec. IV-A, the limit ``Σx → 0``).  Which directions of a
projected task ``X_k = A_k L N`` are kept — :func:`kept_directions` — is the
one rule all three apply: a direction is dropped when it is numerically
singular (``s ≤ rcond · σ_max``) or when the projection left less than
``projection_rtol`` of the task's own singular value (the task is nearly a
combination of the tasks above; the ``1e-12`` floor ``bayes`` puts on
``S ≈ σ²`` is ``1e-6`` on singular values).  A 1-row ``X_k`` always has
``(s_max/s_min)² = 1``, so a condition number alone could not show this.
The weighting of Table I (``identity``, ``mass``, ``prior``) is named here too.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import ArrayLike

from ..constraints import SoftConstraint
from ..errors import ConfigError
from .base import TaskDiagnostics, hard_residual_tol

#: The pseudo-inverse weightings of Table I: ``Σ_w = I``, ``M⁻¹`` or ``Σq``.
WEIGHTINGS = ("identity", "mass", "prior")
#: Default ``projection_rtol``: a singular direction of the projected task ``X_k = A_k L P`` that keeps
#: less than this fraction of the task's own singular value (of ``A_k L``) is dropped and the task
#: flagged — the ``1e-12`` floor ``bayes`` puts on ``S ≈ σ²``.
PROJECTION_RTOL = 1e-6


def singular_values(M: np.ndarray) -> np.ndarray:
    """Singular values of ``M``, descending, from the smaller Gram matrix (a 1-row ``M``: its norm).

    Cheaper than an SVD for the few-row task matrices; values below ``~1e-8 σ_max``
    are not resolved, which is below every cut-off they are compared with.
    """
    m, r = M.shape
    if m == 0 or r == 0:
        return np.zeros(0)
    if m == 1:
        return np.array([np.sqrt(M[0] @ M[0])])
    G = M @ M.T if m <= r else M.T @ M
    return np.sqrt(np.clip(np.linalg.eigvalsh(G)[::-1], 0.0, None))


def kept_directions(s: np.ndarray, s_task: np.ndarray, rcond: float, projection_rtol: float) -> np.ndarray:
    """Which singular values ``s`` of a projected task ``X_k`` are kept.

    ``s_task`` are the singular values of the task before the projection
    (``A_k L``, descending, at least as many).  Dropped: ``s_i ≤ rcond · σ_max``
    (a numerically singular task) or ``s_i ≤ projection_rtol · s_task_i`` (the
    projection onto what the tasks above left free removed all but a sliver of
    that direction: the task is nearly dependent on a higher one).  A genuine
    near-singularity of ``A_k L`` itself, above ``rcond``, is kept — inverted
    undamped, the classic behaviour of this baseline.  The mask is a prefix:
    once a direction is dropped every smaller one is dropped too.
    """
    tiny = np.finfo(float).tiny
    smax = float(s_task[0]) if s_task.size else 0.0
    keep = (s > rcond * max(smax, tiny)) & (s > projection_rtol * np.maximum(s_task[: s.size], tiny))
    # a prefix (s is descending): once a direction is dropped, every smaller one is too
    return np.logical_and.accumulate(keep)


def check_weighting_inputs(solver: str, weighting: str, mass_matrix: ArrayLike | None) -> None:
    """``weighting="mass"`` needs ``solve(..., mass_matrix=M)``; the others take none (:class:`ConfigError`)."""
    if weighting == "mass" and mass_matrix is None:
        raise ConfigError(f"{solver} weighting='mass' needs solve(..., mass_matrix=M)")
    if weighting != "mass" and mass_matrix is not None:
        raise ConfigError(f"{solver} weighting={weighting!r} takes no mass_matrix (use weighting='mass')")


def hierarchy_diagnostics(constraints: Sequence[SoftConstraint], conds: Sequence[float], qdd: np.ndarray,
                          cond_threshold: float, residual_rtol: float) -> Callable[[], list[TaskDiagnostics]]:
    """Lazy diagnostics of a strict hierarchy (``strict``, ``hqp``): every task counts as hard, so a
    task left with a residual, or whose projected matrix is past the threshold, is incompatible."""
    cons = tuple(constraints)

    def diagnostics() -> list[TaskDiagnostics]:
        out = []
        for c, cond in zip(cons, conds):
            res = float(np.linalg.norm(c.A @ qdd - c.b))
            bad = (not cond <= cond_threshold) or res > hard_residual_tol(c, qdd, residual_rtol)
            out.append(TaskDiagnostics(c.name, cond, bool(bad), res, c.hard))
        return out

    return diagnostics
