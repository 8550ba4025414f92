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
dropped (:func:`wbc.linalg.range_root`, shared with ``hqp``): ``q̈ − μ_q`` then
stays in the numerical range of ``Σq`` even when a zero eigenvalue rounds to
``+2e-16`` and a Cholesky factorization would succeed.

Limits.  ``strict`` with limits (``lb, ub, G, h`` or ``limits=``) has the
semantics of ``hqp`` with the same weighting and the limits above every task:
when the null-space hierarchy's ``q̈`` meets the limits it is returned as it is
(``hqp`` would return the same point: its feasible set only shrinks), otherwise
the hierarchy is solved by :class:`~.hqp.HQPSolver` (``info["hqp"] = True``),
whose levels are QPs over the limits.  A task the limits keep from being met is
then flagged incompatible with its residual, as in ``hqp``.

Options: ``weighting`` ("identity"), ``rcond`` (1e-10), ``projection_rtol`` (1e-6), ``cond_threshold`` (1e10),
``residual_rtol`` (1e-6: a task left with a larger relative residual is flagged); under limits the ``hqp``
options ``backend`` ("daqp"), ``tolerance`` (None), ``max_iter`` (20000).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..constraints import SoftConstraint
from ..gaussian import Gaussian
from ..linalg import range_root, spd_inverse_root
from ..problem import Limits
from ..validation import as_covariance
from .base import (
    DEFAULT_COND_THRESHOLD,
    Solver,
    SolveResult,
    TaskDiagnostics,
    check_problem,
    limits_of,
    no_limits,
    option_choice,
    option_positive,
)
from .hierarchy import (
    PROJECTION_RTOL,
    WEIGHTINGS,
    check_weighting_inputs,
    hierarchy_diagnostics,
    kept_directions,
    singular_values,
)
from .hqp import HQPSolver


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
    accepts_limits = True
    options = {
        "weighting": "identity",
        "rcond": 1e-10,
        "projection_rtol": PROJECTION_RTOL,
        "cond_threshold": DEFAULT_COND_THRESHOLD,
        "residual_rtol": 1e-6,
        "backend": "daqp",
        "tolerance": None,
        "max_iter": 20000,
        "demand_threshold": 0.5,
    }

    def _check_options(self) -> None:
        super()._check_options()
        option_choice(self.name, "weighting", self.config["weighting"], WEIGHTINGS)
        option_positive(self.name, "rcond", self.config["rcond"])
        option_positive(self.name, "residual_rtol", self.config["residual_rtol"])
        option_positive(self.name, "projection_rtol", self.config["projection_rtol"])
        self._hqp = HQPSolver(**self.config)  # the same options; checks backend, tolerance, max_iter

    @property
    def needs_mass_matrix(self) -> bool:
        """``weighting="mass"`` needs ``solve(..., mass_matrix=M)``."""
        return self.config["weighting"] == "mass"

    def weighting_root(self, prior: Gaussian, mass_matrix: ArrayLike | None) -> np.ndarray:
        """``L`` with ``L Lᵀ = Σ_w`` for the configured weighting."""
        w = self.config["weighting"]
        n = prior.dim
        check_weighting_inputs(self.name, w, mass_matrix)
        if w == "mass":
            return spd_inverse_root(as_covariance(mass_matrix, "mass_matrix", n), "mass_matrix")
        if w == "prior":
            return range_root(prior.cov)[0]
        return np.eye(n)

    def solve(
        self,
        prior: Gaussian,
        constraints: Sequence[SoftConstraint],
        mass_matrix: ArrayLike | None = None,
        lb: ArrayLike | None = None,
        ub: ArrayLike | None = None,
        G: ArrayLike | None = None,
        h: ArrayLike | None = None,
        limits: Limits | None = None,
        **per_step: Any,
    ) -> SolveResult:
        """Hierarchy over ``constraints`` (highest first); ``mass_matrix`` for ``weighting="mass"``; under
        ``lb ≤ q̈ ≤ ub``, ``G q̈ ≤ h`` (or ``limits=``) when given, with the semantics of ``hqp``."""
        if per_step:
            self._reject(per_step, ("mass_matrix", "lb", "ub", "G", "h", "limits"))
        n = check_problem(prior, constraints)
        L = self.weighting_root(prior, mass_matrix)
        cfg = self.config
        qdd, cov, diags = null_space_hierarchy(
            prior.mean, L, constraints, cfg["rcond"], cfg["cond_threshold"], cfg["residual_rtol"], cfg["projection_rtol"]
        )
        if no_limits(lb, ub, G, h, limits):
            return SolveResult(qdd, cov, diags, self.name)
        lim = limits_of(n, lb, ub, G, h, limits)
        if lim.empty or lim.satisfied_by(qdd):
            return SolveResult(qdd, cov, diags, self.name)
        res = self._hqp.solve(prior, constraints, mass_matrix=mass_matrix, limits=lim)
        # hqp's covariance and diagnostics stay lazy: read when asked, as hqp's own
        return SolveResult(res.mean, lambda: res.cov, lambda: res.diagnostics, self.name, {**res.info, "hqp": True})
