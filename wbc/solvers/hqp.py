"""``hqp``: a lexicographic hierarchy of QPs with inequalities (the "strict" baseline with limits).

Level ``k`` (tasks highest priority first) solves::

    min_q̈ ||A_k q̈ − b_k||²   s.t.  lb ≤ q̈ ≤ ub,  G q̈ ≤ h,  A_j q̈ = A_j q̈*_j  (j < k)

and a last level picks, among the solutions of all levels, the one closest to
the prior mean in the weighting of Table I: ``min (q̈ − μ_q)ᵀ W (q̈ − μ_q)`` with
``W = I`` (``weighting="identity"``), ``M`` (``"mass"``, pass
``mass_matrix=M``) or ``Σq⁻¹`` (``"prior"``) — ``W = Σ_w⁻¹`` with the ``Σ_w``
of ``strict``.  Σx is ignored: every task is a level, as in ``strict``.

Null-space parametrization.  The equalities of the levels above are not
passed to the QP solver: the levels are posed in ``y`` with
``q̈ = q̈_prev + N y``, where the orthonormal columns of ``N`` span what the
levels above left free.  Level ``k`` takes the SVD of its projected task matrix
``X_k = A_k N``; the right singular vectors with singular values above
``rcond · ||A_k N₀||`` (the truncation of ``strict``) are fixed from then on,
the others become the next ``N``.  This is the SVD compression of the
accumulated equality rows to an independent set, and it leaves no equality
rows for solvers such as quadprog to choke on.  ``N₀ = I``, or for
``weighting="prior"`` with a singular ``Σq`` a basis of ``range(Σq)`` (by
eigen-decomposition, eigenvalues below ``RANGE_RTOL · λ_max`` dropped — the
helper :func:`wbc.linalg.range_root` that ``strict`` uses) (so that
``q̈ − μ_q ∈ range(Σq)``, as in ``strict``).  At level 1 the bounds are passed
to the solver as bounds; below, the bounds become rows of ``N`` (one
two-sided row per bounded joint, never duplicated rows), widened to contain
``q̈_prev`` by its rounding.

Regularization.  ``X_kᵀ X_k`` is singular; the level Hessian is completed by
``ε s_max² V₀ᵀ V₀`` on the null space ``V₀`` of ``X_k`` only (``ε =
regularization``, default 1e-8, ``s_max = ||X_k||``), pulling those directions
towards ``q̈_prev``, in joint-acceleration units.  When no inequality is active
the level's optimum is therefore exact, ``q̈_prev + N X_k⁺ (b_k − A_k q̈_prev)``,
and the last level is the ``W``-closest point to ``μ_q`` with the same task
values as ``strict``: ``hqp`` equals ``strict`` with the same weighting
(tested to 1e-6 relative; measured ~1e-13 with daqp/quadprog, ~1e-9 with
proxqp/osqp on well-conditioned problems).  A level QP is least squares in
normal-equation form, so its accuracy degrades like ``eps · (s_max/s_min)²``
over the kept singular values (``info["level_conditions"]``), where ``strict``
works with the SVD itself.  With active inequalities the regularization
perturbs a level's optimum by O(ε · ||Δq̈||²) (relative).

Degenerate vertices.  When a level sits at a vertex with more active limits
than free directions, active-set solvers may report infeasibility although
``q̈_prev`` is feasible: the level is retried with the limits relaxed by
``RELAX_RTOL`` (1e-9, relative), and failing that ``q̈_prev`` is kept (the level
is not improved; ``info["fallback_levels"]`` says so).  A solve never returns NaN.

Shortcut.  With ``shortcut=True`` (default) each level first computes its
equality-only optimum in closed form; when that point meets the limits it is
the level's optimum (the QP's feasible set only shrinks) and the QP is
skipped.  ``shortcut=False`` always calls the QP solver.

Covariance: ``N (Nᵀ W N)⁻¹ Nᵀ`` with the final ``N``, which equals the
``L P_N Lᵀ`` of ``strict`` (``Σ_w`` restricted to the null space of all
tasks); active inequalities are not reflected.  Diagnostics per task: the
condition number ``(s_max/s_min)²`` of ``X_k = A_k N`` (inf when a row was
lost — a singular value at or below ``rcond · σ_max(A_k N₀)``, or below
``projection_rtol`` times the task's own singular value, e.g. a hard task nearly
a multiple of a higher one, as in ``strict``; 1 for a task with no rows; for ``weighting="identity"`` the same number as ``strict``), the
residual ``||A_k q̈ − b_k||`` at the returned q̈, and ``incompatible`` when the
level's optimal residual is above ``residual_rtol`` (relative, see
:func:`~.base.hard_residual_tol`) — it cannot be met together with the levels
above and the limits — or the condition number is past ``cond_threshold``.

With a QP solved (a limit shaped the answer) each task also reports
``demand_met`` against the unlimited hierarchy (``strict``'s answer) and is
flagged ``limited`` below ``demand_threshold`` (0.5; :mod:`.limited`).

Options: ``backend`` ("daqp"), ``weighting`` ("identity"), ``regularization``
(1e-8), ``rcond`` (1e-10), ``projection_rtol`` (1e-6), ``cond_threshold`` (1e10), ``residual_rtol``
(1e-6), ``shortcut`` (True), ``tolerance`` (None: per backend, proxqp 1e-12,
osqp 1e-9), ``max_iter`` (20000); see :mod:`.qp` for the backend-related ones.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..constraints import SoftConstraint
from ..errors import ConfigError
from ..gaussian import Gaussian
from ..linalg import RANGE_RTOL, range_root, spd_inverse
from ..problem import Limits
from ..validation import as_covariance
from .base import (
    DEFAULT_COND_THRESHOLD,
    Solver,
    SolveResult,
    TaskDiagnostics,
    check_problem,
    limits_of,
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
from .infeasibility import diagnose_infeasible, eq_label_for
from .limited import check_demand_threshold, with_demand
from .qp_backends import FEAS_RTOL, RELAX_RTOL, check_backend, limits_qp, qp_backend

#: Relative slack with which a closed-form level optimum counts as meeting the limits.
SHORTCUT_RTOL = 1e-12


class HQPSolver(Solver):
    """Lexicographic hierarchy of QPs: each task optimal under the limits and the tasks above."""

    name = "hqp"
    accepts_limits = True
    options = {
        "backend": "daqp",
        "weighting": "identity",
        "regularization": 1e-8,
        "rcond": 1e-10,
        "projection_rtol": PROJECTION_RTOL,
        "cond_threshold": DEFAULT_COND_THRESHOLD,
        "residual_rtol": 1e-6,
        "shortcut": True,
        "tolerance": None,
        "max_iter": 20000,
        "demand_threshold": 0.5,
    }

    def _check_options(self) -> None:
        super()._check_options()
        cfg = self.config
        check_backend(self.name, cfg["backend"])
        option_choice(self.name, "weighting", cfg["weighting"], WEIGHTINGS)
        option_positive(self.name, "regularization", cfg["regularization"])
        option_positive(self.name, "rcond", cfg["rcond"])
        option_positive(self.name, "residual_rtol", cfg["residual_rtol"])
        option_positive(self.name, "projection_rtol", cfg["projection_rtol"])
        if not isinstance(cfg["shortcut"], bool):
            raise ConfigError(f"solver 'hqp': shortcut must be True or False, got {cfg['shortcut']!r}")
        self._backend = qp_backend(self.name, cfg)
        check_demand_threshold(self.name, cfg["demand_threshold"])

    @property
    def needs_mass_matrix(self) -> bool:
        """``weighting="mass"`` needs ``solve(..., mass_matrix=M)``."""
        return self.config["weighting"] == "mass"

    def weighting_metric(
        self, prior: Gaussian, mass_matrix: ArrayLike | None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """``(W, Σ_w, N₀)`` for the configured weighting: ``W = Σ_w⁻¹`` (on ``range(N₀)``).

        ``N₀`` is None (all of ``R^n``) except for ``weighting="prior"`` with a
        singular ``Σq``: then an orthonormal basis of ``range(Σq)`` and ``W`` its
        pseudo-inverse.
        """
        w = self.config["weighting"]
        n = prior.dim
        check_weighting_inputs(self.name, w, mass_matrix)
        if w == "mass":
            M = as_covariance(mass_matrix, "mass_matrix", n)
            Minv = spd_inverse(M, "mass_matrix", "a mass matrix must be positive definite")
            return M, Minv, None
        if w == "prior":
            # always by eigen-decomposition with a relative cut-off, the range strict uses
            # (a Cholesky factor of a PSD Σq with a zero eigenvalue at +2e-16 would succeed)
            S = prior.cov
            _, Vr, lr = range_root(S, RANGE_RTOL)
            W = (Vr / lr) @ Vr.T
            if Vr.shape[1] == n:
                return 0.5 * (W + W.T), S, None
            return 0.5 * (W + W.T), (Vr * lr) @ Vr.T, Vr
        return np.eye(n), np.eye(n), None

    def solve(
        self,
        prior: Gaussian,
        constraints: Sequence[SoftConstraint],
        lb: ArrayLike | None = None,
        ub: ArrayLike | None = None,
        G: ArrayLike | None = None,
        h: ArrayLike | None = None,
        mass_matrix: ArrayLike | None = None,
        limits: Limits | None = None,
        **per_step: Any,
    ) -> SolveResult:
        """The hierarchy over ``constraints`` (highest first) under ``lb ≤ q̈ ≤ ub`` and ``G q̈ ≤ h`` (or ``limits=``).

        Raises :class:`~wbc.errors.InfeasibleError` (naming "bounds",
        "inequalities" or "bounds + inequalities") when no q̈ meets the limits.
        """
        self._reject(per_step, ("lb", "ub", "G", "h", "limits", "mass_matrix"))
        n = check_problem(prior, constraints)
        limits = limits_of(n, lb, ub, G, h, limits)
        W, Sigma_w, N = self.weighting_metric(prior, mass_matrix)
        cfg = self.config
        mu = prior.mean
        eps = float(cfg["regularization"])
        rcond = float(cfg["rcond"])
        prtol = float(cfg["projection_rtol"])
        shortcut = bool(cfg["shortcut"])
        fallbacks: list[str] = []
        qp_calls = 0

        def feasible(x: np.ndarray) -> bool:
            return limits.satisfied_by(x, SHORTCUT_RTOL)

        def solve_level(H: np.ndarray, f: np.ndarray, x0: np.ndarray, N: np.ndarray | None, known: bool, level: str) -> np.ndarray:
            """``x0 + N y`` for ``min ½ yᵀHy + fᵀy`` s.t. the limits; ``known``: ``x0`` is feasible."""
            nonlocal qp_calls
            qp_calls += 1
            data = limits_qp(H, f, x0, N, limits, known, 0.0)
            y, status = self._backend.solve(data, feasible=known)
            ok = y is not None and np.isfinite(y).all() and data.violation(y) <= FEAS_RTOL
            if ok and known and 0.5 * y @ H @ y + f @ y > 1e-12 * (1.0 + float(np.abs(f).max(initial=0.0))):
                ok, status = False, f"{status}, but worse than the levels above"
            if ok:
                return x0 + (y if N is None else N @ y)
            if y is not None and np.isfinite(y).all() and data.violation(y) > FEAS_RTOL:
                status = f"{status}, but constraints violated by {data.violation(y):.3g}"
            if not known:  # the first QP: the limits are at fault, or the backend
                raise diagnose_infeasible(n, limits, None, None, eq_label_for([]), self.name, cfg["backend"], status)
            # a degenerate vertex: retry with the limits relaxed, else keep x0 (see the module docstring)
            data = limits_qp(H, f, x0, N, limits, known, RELAX_RTOL)
            y, status2 = self._backend.solve(data, feasible=True)
            if y is not None and np.isfinite(y).all() and data.violation(y) <= FEAS_RTOL \
                    and 0.5 * y @ H @ y + f @ y <= 1e-12 * (1.0 + float(np.abs(f).max(initial=0.0))):
                return x0 + (y if N is None else N @ y)
            fallbacks.append(f"{level}: {status}; relaxed: {status2}")
            return x0

        # q̈ = x + N y: N (n × d, orthonormal columns; None = I) spans what the levels above left free
        x = mu.copy()
        N0 = N
        known = False  # whether x is known to meet the limits (after the first QP or feasible shortcut)
        conds: list[float] = []
        level_conds: list[float] = []  # cond of each level's Hessian on its kept directions
        for c in constraints:
            if c.rows == 0:  # nothing asked: as bayes, condition 1, not incompatible
                conds.append(1.0)
                level_conds.append(1.0)
                continue
            X = c.A if N is None else c.A @ N  # the projected task matrix X_k = A_k N
            d = X.shape[1]
            U, s, Vt = np.linalg.svd(X, full_matrices=True) if d else (None, np.zeros(0), None)
            # the task's own singular values (of A_k N₀): for the first level X is A_k N₀ itself
            s_task = s if N is N0 else singular_values(c.A if N0 is None else c.A @ N0)
            k = int(kept_directions(s, s_task, rcond, prtol).sum())  # s descending: a prefix
            conds.append(np.inf if k < c.rows else float((s[0] / s[k - 1]) ** 2))
            if k == 0:  # no direction left: the level is constant on the feasible set
                level_conds.append(1.0)
                continue
            level_conds.append(float((s[0] / s[k - 1]) ** 2))
            Uk, sk, Vk = U[:, :k], s[:k], Vt[:k]
            r_k = c.b - c.A @ x
            # the equality-only optimum: x + N X⁺ (b − A x), the strict update
            y = Vk.T @ ((Uk.T @ r_k) / sk)
            x_new = x + (y if N is None else N @ y)
            if shortcut and feasible(x_new):
                known = True
            else:
                # min ||X y − r||² + ε s_max² ||V₀ y||², scaled by 1/s_max² (so that the backends'
                # absolute tolerances act as relative ones); V₀ = null(X)
                w2 = 1.0 / float(sk[0]) ** 2
                V0 = Vt[k:]
                H = w2 * (X.T @ X) + eps * (V0.T @ V0)
                x_new = solve_level(0.5 * (H + H.T), -w2 * (X.T @ r_k), x, N, known, repr(c.name))
                known = True
            x = x_new
            Vnull = Vt[k:].T
            N = Vnull if N is None else N @ Vnull
        # last level: min (q̈ − μ)ᵀ W (q̈ − μ) over q̈ = x + N y
        d = n if N is None else N.shape[1]
        cov: Any = None
        if d:
            Hw = W if N is None else N.T @ W @ N
            Hw = 0.5 * (Hw + Hw.T)
            if N is None:
                Hinv = Sigma_w  # W⁻¹
            else:
                Hinv = spd_inverse(Hw, "hqp: the weighting on the remaining null space", "check the mass matrix / prior")
            fw = (W @ (x - mu)) if N is None else N.T @ (W @ (x - mu))
            y = -(Hinv @ fw)
            x_new = x + (y if N is None else N @ y)
            if not (shortcut and feasible(x_new)):
                w2 = 1.0 / float(np.max(np.diagonal(Hw)))
                x_new = solve_level(w2 * Hw, w2 * fw, x, N, known, "'prior'")
            x = x_new
            Nc = N

            def cov() -> np.ndarray:  # read when asked (a loop commanding the mean does not)
                C = Hinv if Nc is None else Nc @ Hinv @ Nc.T
                return 0.5 * (C + C.T)
        else:
            cov = np.zeros((n, n))
        qdd = x
        thr = cfg["cond_threshold"]
        rtol = cfg["residual_rtol"]
        diagnostics = hierarchy_diagnostics(constraints, conds, qdd, thr, rtol)
        if qp_calls:  # a limit shaped the answer: how much of each task's demand it left (wbc.solvers.limited)
            levels = diagnostics

            def diagnostics() -> list[TaskDiagnostics]:
                free = self.solve(prior, constraints, mass_matrix=mass_matrix).mean  # no limits: no QP
                return with_demand(levels(), constraints, free, qdd, mu, cfg["demand_threshold"])

        info = {
            "backend": cfg["backend"],
            "qp_calls": qp_calls,
            "level_conditions": tuple(level_conds),
            "fallback_levels": tuple(fallbacks),
        }
        return SolveResult(qdd, cov, diagnostics, self.name, info)

