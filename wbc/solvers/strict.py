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
behaviour of this baseline.

Options: ``weighting`` ("identity"), ``rcond`` (1e-10), ``cond_threshold`` (1e10),
``residual_rtol`` (1e-6: a task left with a larger relative residual is flagged).
"""

from __future__ import annotations

from collections.abc import Sequence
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
    hard_residual_tol,
    option_choice,
    option_positive,
)

WEIGHTINGS = ("identity", "mass", "prior")


def covariance_root(cov: np.ndarray) -> np.ndarray:
    """``L`` with ``L Lᵀ = cov`` (Cholesky; eigenvalues for a singular PSD ``cov``)."""
    try:
        return np.linalg.cholesky(cov)
    except np.linalg.LinAlgError:
        w, v = np.linalg.eigh(cov)
        return v * np.sqrt(np.clip(w, 0.0, None))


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
) -> tuple[np.ndarray, np.ndarray, list[TaskDiagnostics]]:
    """The recursion of the module docstring; returns ``(q̈, L P Lᵀ, diagnostics)``."""
    r = L.shape[1]
    z = np.zeros(r)
    P = np.eye(r)
    qdd = mean.copy()
    conds: list[tuple[float, bool]] = []
    for c in constraints:
        Abar = c.A @ L
        X = Abar @ P
        U, s, Vt = np.linalg.svd(X, full_matrices=False)
        scale = float(np.linalg.norm(Abar, 2)) if Abar.size else 0.0
        keep = s > rcond * max(scale, np.finfo(float).tiny)
        Uk, sk, Vk = U[:, keep], s[keep], Vt[keep]
        rank_lost = int(keep.sum()) < c.rows
        residual = c.b - c.A @ qdd
        dz = Vk.T @ ((Uk.T @ residual) / sk)
        z += dz
        qdd = qdd + L @ dz
        P -= Vk.T @ Vk
        if sk.size == 0:
            cond = np.inf
        else:
            cond = np.inf if rank_lost else float((sk[0] / sk[-1]) ** 2)
        conds.append((cond, rank_lost))
    # P is an orthogonal projector: its eigenvalues are 0 or 1 up to rounding.
    w, v = np.linalg.eigh(0.5 * (P + P.T))
    Vn = v[:, w > 0.5]
    cov = (L @ Vn) @ (L @ Vn).T
    diags = []
    for c, (cond, _) in zip(constraints, conds):
        res = float(np.linalg.norm(c.A @ qdd - c.b))
        incompatible = (not cond <= cond_threshold) or res > hard_residual_tol(c, qdd, residual_rtol)
        diags.append(TaskDiagnostics(c.name, cond, bool(incompatible), res, c.hard))
    return qdd, cov, diags


class StrictSolver(Solver):
    """Strict prioritization by null-space projection, weighted as in Table I."""

    name = "strict"
    options = {"weighting": "identity", "rcond": 1e-10, "cond_threshold": DEFAULT_COND_THRESHOLD, "residual_rtol": 1e-6}

    def _check_options(self) -> None:
        super()._check_options()
        option_choice(self.name, "weighting", self.config["weighting"], WEIGHTINGS)
        option_positive(self.name, "rcond", self.config["rcond"])
        option_positive(self.name, "residual_rtol", self.config["residual_rtol"])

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
            prior.mean, L, constraints, cfg["rcond"], cfg["cond_threshold"], cfg["residual_rtol"]
        )
        return SolveResult(qdd, cov, tuple(diags), self.name)
