"""``strict``: the classic task hierarchy by null-space projection (Sec. IV-A, Table I).

The limit ``Σx = αI, α → 0`` of the Bayesian cascade: each task is met
exactly as far as the null space of the tasks above allows, and a lower task
never changes a higher one's ``A q̈``.  The generalized inverse is weighted
(Table I) by ``Σ_w``:

* ``weighting="identity"``: ``J† = Jᵀ (J Jᵀ)⁻¹``  (``Σ_w = I``)
* ``weighting="mass"``:     ``J† = M⁻¹ Jᵀ (J M⁻¹ Jᵀ)⁻¹``  (``Σ_w = M⁻¹``; pass ``mass_matrix=M`` to ``solve``)
* ``weighting="prior"``:    ``J† = Σq Jᵀ (J Σq Jᵀ)⁻¹``  (``Σ_w = Σq``, the prior's covariance)

With ``Σ_w = L Lᵀ`` and ``q̈ = μ_q + L z`` the hierarchy is the Euclidean one
on ``z`` (Siciliano–Slotine recursion, with ``X_k = A_k L P_{k−1}``):

    z_k = z_{k−1} + X_k⁺ (b_k − A_k q̈_{k−1}),    P_k = P_{k−1} − X_k⁺ X_k

The prior's mean is what remains in the null space of all tasks.  The returned
covariance is the limit ``L P_N Lᵀ``.  Near a singularity ``X_k`` loses rank:
singular values below ``rcond · σ_max(A_k L)`` are dropped (the task is then
flagged incompatible), everything else is the undamped inverse, so large
accelerations near singular configurations are the expected, classical
behaviour of this baseline.  What the projection removes is judged separately:
a singular direction of ``X_k`` that keeps less than ``projection_rtol`` (1e-6,
on singular values — the ``1e-12`` floor ``bayes`` puts on ``S ≈ σ²``) of the
task's own singular value (of ``A_k L``) is dropped and the task flagged, so a
hard task that is nearly a multiple of a higher one is flagged (as by
``bayes``) instead of being met with a 1e7-fold gain.  A 1-row ``X_k`` always
has ``(s_max/s_min)² = 1``, so the condition number alone cannot show this.  A task with no rows has condition
number 1 and is never incompatible (as in ``bayes``).

For ``weighting="prior"`` the root ``L`` of ``Σq`` (n × r) is built by
eigen-decomposition with eigenvalues below ``RANGE_RTOL · λ_max`` (1e-12)
dropped (:func:`covariance_range_root`, shared with ``hqp``): ``q̈ − μ_q`` then
stays in the numerical range of ``Σq`` even when a zero eigenvalue rounds to
``+2e-16`` and a Cholesky factorization would succeed.

Options: ``weighting`` ("identity"), ``rcond`` (1e-10), ``projection_rtol`` (1e-6), ``cond_threshold`` (1e10),
``residual_rtol`` (1e-6: a task left with a larger relative residual is flagged).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy.linalg import solve_triangular

from ..constraints import SoftConstraint
from ..errors import ConfigError, CovarianceError
from ..gaussian import Gaussian
from ..validation import as_covariance
from .base import (
    DEFAULT_COND_THRESHOLD,
    SolveResult,
    Solver,
    TaskDiagnostics,
    check_problem,
    hierarchy_diagnostics,
    option_choice,
    option_positive,
)

WEIGHTINGS = ("identity", "mass", "prior")


#: Eigenvalues of a PSD covariance below this fraction of the largest are outside its range.
RANGE_RTOL = 1e-12
#: Default ``projection_rtol``: a singular direction of the projected task ``X_k = A_k L P`` that keeps
#: less than this fraction of the task's own singular value (of ``A_k L``) is dropped and the task
#: flagged — the ``1e-12`` floor ``bayes`` puts on ``S ≈ σ²``.
PROJECTION_RTOL = 1e-6


def covariance_range_root(cov: np.ndarray, rcond: float = RANGE_RTOL) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(L, V, w)``: ``L = V diag(√w)`` with ``L Lᵀ = cov`` restricted to its numerical range.

    Always by eigen-decomposition: eigenvalues at or below ``rcond · λ_max`` are
    dropped, so ``V`` (n × r, orthonormal) spans the range of ``cov`` and ``w``
    holds the kept eigenvalues.  (A Cholesky factor of a PSD matrix whose zero
    eigenvalue rounds to ``+2e-16`` would succeed and hide the null space.)
    Shared by ``strict`` and ``hqp`` so that both use the same range.
    """
    w, V = np.linalg.eigh(0.5 * (cov + cov.T))
    wmax = float(w[-1]) if w.size else 0.0
    keep = w > rcond * max(wmax, np.finfo(float).tiny)
    Vr, wr = V[:, keep], w[keep]
    return Vr * np.sqrt(wr), Vr, wr


def covariance_root(cov: np.ndarray, rcond: float = RANGE_RTOL) -> np.ndarray:
    """``L`` (n × r) with ``L Lᵀ = cov`` on its numerical range (see :func:`covariance_range_root`)."""
    return covariance_range_root(cov, rcond)[0]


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


def inverse_mass_root(M: np.ndarray) -> np.ndarray:
    """``L`` with ``L Lᵀ = M⁻¹``: ``L = R⁻ᵀ`` for ``M = R Rᵀ``."""
    try:
        R = np.linalg.cholesky(M)
    except np.linalg.LinAlgError:
        raise CovarianceError("mass_matrix is not positive definite") from None
    return solve_triangular(R, np.eye(M.shape[0]), lower=True).T


def null_space_hierarchy(
    mean: np.ndarray,
    L: np.ndarray,
    constraints: Sequence[SoftConstraint],
    rcond: float,
    cond_threshold: float,
    residual_rtol: float,
    projection_rtol: float = PROJECTION_RTOL,
) -> tuple[np.ndarray, np.ndarray, Callable[[], list[TaskDiagnostics]]]:
    """The recursion of the module docstring; returns ``(q̈, L P Lᵀ, diagnostics)`` (diagnostics lazily).

    ``P_k`` is kept as an orthonormal basis ``N`` of its range (``P = N Nᵀ``), so
    ``X_k = A_k L N`` shrinks with every task and no projector is re-factored.
    """
    N: np.ndarray | None = None  # None: the identity (nothing fixed yet)
    qdd = mean.copy()
    conds: list[float] = []
    for c in constraints:
        if c.rows == 0:  # nothing asked: as bayes, condition 1, not incompatible
            conds.append(1.0)
            continue
        Abar = c.A @ L
        X = Abar if N is None else Abar @ N
        d = X.shape[1]
        if d == 0:
            conds.append(np.inf)
            continue
        U, s, Vt = np.linalg.svd(X, full_matrices=True)
        # the task's own singular values (of A_k L): for the first task X is A_k L itself
        s_task = s if N is None else singular_values(Abar)
        k = int(kept_directions(s, s_task, rcond, projection_rtol).sum())  # s descending: a prefix
        if k:
            Uk, sk, Vk = U[:, :k], s[:k], Vt[:k]
            dz = Vk.T @ ((Uk.T @ (c.b - c.A @ qdd)) / sk)
            qdd = qdd + L @ (dz if N is None else N @ dz)
        # rank lost (a direction dropped or no room left): flagged, as bayes flags a singular S
        conds.append(np.inf if k < c.rows else float((s[0] / s[k - 1]) ** 2))
        Vnull = Vt[k:].T
        N = Vnull if N is None else N @ Vnull
    LN = L if N is None else L @ N
    cov = LN @ LN.T
    diagnostics = hierarchy_diagnostics(constraints, conds, qdd, cond_threshold, residual_rtol)

    return qdd, cov, diagnostics


class StrictSolver(Solver):
    """Strict prioritization by null-space projection, weighted as in Table I."""

    name = "strict"
    options = {
        "weighting": "identity",
        "rcond": 1e-10,
        "projection_rtol": PROJECTION_RTOL,
        "cond_threshold": DEFAULT_COND_THRESHOLD,
        "residual_rtol": 1e-6,
    }

    def _check_options(self) -> None:
        super()._check_options()
        option_choice(self.name, "weighting", self.config["weighting"], WEIGHTINGS)
        option_positive(self.name, "rcond", self.config["rcond"])
        option_positive(self.name, "residual_rtol", self.config["residual_rtol"])
        option_positive(self.name, "projection_rtol", self.config["projection_rtol"])

    def weighting_root(self, prior: Gaussian, mass_matrix: ArrayLike | None) -> np.ndarray:
        """``L`` with ``L Lᵀ = Σ_w`` for the configured weighting."""
        w = self.config["weighting"]
        n = prior.dim
        if w == "mass":
            if mass_matrix is None:
                raise ConfigError("strict weighting='mass' needs solve(..., mass_matrix=M)")
            return inverse_mass_root(as_covariance(mass_matrix, "mass_matrix", n))
        if mass_matrix is not None:
            raise ConfigError(f"strict weighting={w!r} takes no mass_matrix (use weighting='mass')")
        if w == "prior":
            return covariance_root(prior.cov)
        return np.eye(n)

    def solve(
        self,
        prior: Gaussian,
        constraints: Sequence[SoftConstraint],
        mass_matrix: ArrayLike | None = None,
        **per_step: Any,
    ) -> SolveResult:
        """Hierarchy over ``constraints`` (highest first); ``mass_matrix`` for ``weighting="mass"``."""
        if per_step:
            raise ConfigError(
                f"solver 'strict' takes only mass_matrix per step, got {', '.join(sorted(per_step))}; "
                "limits need the 'hqp' backend"
            )
        check_problem(prior, constraints)
        L = self.weighting_root(prior, mass_matrix)
        cfg = self.config
        qdd, cov, diags = null_space_hierarchy(
            prior.mean, L, constraints, cfg["rcond"], cfg["cond_threshold"], cfg["residual_rtol"], cfg["projection_rtol"]
        )
        return SolveResult(qdd, cov, diags, self.name)
