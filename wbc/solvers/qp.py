"""``qp``: the optimization view of the task combination, Eq. 13, as one QP (Sec. IV).

With the prior ``N(μ_q, Σq)`` and the tasks ``A_i q̈ ≈ b_i`` (covariance ``Σx_i``)::

    min_q̈  Σ_i (A_i q̈ − b_i)ᵀ Σx_i⁻¹ (A_i q̈ − b_i) + (q̈ − μ_q)ᵀ Σq⁻¹ (q̈ − μ_q)      (Eq. 13)
    s.t.   lb ≤ q̈ ≤ ub,   G q̈ ≤ h,   A_j q̈ = b_j for the hard tasks (Σx_j = 0)

In QP form ``min ½ q̈ᵀ H q̈ + fᵀ q̈`` with ``H = Σq⁻¹ + Σ_i A_iᵀ Σx_i⁻¹ A_i`` and
``f = −Σq⁻¹ μ_q − Σ_i A_iᵀ Σx_i⁻¹ b_i`` (half of Eq. 13).  A task whose
``Σx`` is singular but nonzero is split by the eigen-decomposition
``Σx = V diag(w) Vᵀ``: the directions with ``w ≤ eq_rtol · max w`` become
equality rows ``Vₑᵀ A q̈ = Vₑᵀ b``, the others stay soft with weight ``1/w``.
Directions with ``w ≤ SPREAD_RTOL · |A|_F² max diag Σq`` (1e-15, below what
whitening can resolve) are equalities too.  The accumulated equality rows are
compressed to an independent set in priority order (quadprog fails on
dependent rows; :func:`compress_equalities`): a direction of a task that keeps
less than ``EQ_PROJECTION_RTOL`` (1e-6) of its singular value once the rows of
the tasks above are projected out is dropped — the task is flagged
incompatible and keeps its residual, as in ``bayes``, ``strict`` and ``hqp`` —
so contradicting or nearly dependent hard tasks no longer fail the solve.

Optimality check (:mod:`.optimality`).  After every solve the Newton step
``Σ (H q̈ + f)`` is measured; without active inequalities a step above
``OPTIMALITY_RTOL`` (1e-8, relative to ``1 + |q̈|∞``) makes ``qp`` return the
closed form (``bayes`` single-step conditioning) with ``info["fallback"] =
"closed_form"`` — also when the backend finds no solution and there are no
limits; with active inequalities the KKT conditions on the active set are
checked and :class:`~wbc.errors.SolverFailedError` raised when they fail.
``info["optimality_step"]`` holds the measured step.

Without active inequalities the minimizer is the single-step Gaussian
conditioning on all tasks at once (``make_solver("bayes", covariance="posterior")``).
The returned covariance is that conditioning's posterior — ``H⁻¹``, the
inverse of the Hessian of Eq. 13 (the posterior precision), or, with equality
rows, :func:`wbc.gaussian.condition` on the stacked tasks: **active
inequalities are not reflected in it**.  Diagnostics are those of the Bayesian cascade with
``covariance="posterior"``, in priority order: the condition number of
``Σx + A Σq Aᵀ`` with ``Σq`` updated by the tasks above, the residual at the
returned mean, and ``incompatible`` when that condition number is past
``cond_threshold`` (or the matrix singular) or a hard task keeps a residual.

``Σq`` must be positive definite (Eq. 13 uses ``Σq⁻¹``); a singular prior is
rejected with :class:`~wbc.errors.CovarianceError` (use ``bayes`` or ``strict``).

Limits (``lb, ub, G, h`` or ``limits=``) are passed to the QP solver as bounds
(``lb``/``ub``), never as duplicated inequality rows (:mod:`.qp_backends`).
When the limits themselves are infeasible, the smallest infeasible combination
of {bounds, inequalities} is named in the error's ``constraint_set``
(:mod:`.infeasibility`).  When the hard tasks cannot hold within the limits,
the limits win, as in ``hqp`` and the limited ``bayes``: stage 1 finds the feasible ``q̈₁`` closest to the
hard rows (``min |E q̈ − e|²``, :func:`wbc.solvers.limited.closest_feasible`,
the same stage as in ``bayes``), stage 2 solves Eq. 13 with
the hard rows held at ``E q̈₁``; the hard tasks that kept a residual are flagged
incompatible (``info["limits_win"] = True``), and the step returns.

Options
-------
backend : "daqp" (default), "proxqp", "quadprog", "osqp", or another installed qpsolvers name
    See :mod:`.qp_backends`.
cond_threshold : float, default 1e10
    Condition number past which a task is flagged incompatible.
eq_rtol : float, default 1e-12
    Eigenvalues of ``Σx`` below ``eq_rtol · max eig`` are treated as exact
    (equality) directions.
tolerance : float or None, default None
    Stopping tolerance of the iterative backends, on the objective scaled to a
    unit largest Hessian diagonal.  None picks per backend what was measured to
    agree with the closed form: proxqp ``eps_abs = 1e-12`` (its error grows like
    ``tolerance · cond(H)``), osqp ``eps_abs = eps_rel = 1e-9`` (needed to agree
    beyond 1e-5; osqp gives up on ``cond(H) ≳ 1e8``), others 1e-10.
max_iter : int, default 20000
    Iteration cap of the iterative backends.
demand_threshold : float in [0, 1], default 0.5
    With a limit active, each task's ``demand_met`` (the share of its change
    under the unlimited optimum that the limits left) is reported, and a task
    below this is flagged ``limited`` (:mod:`.limited`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy.linalg import block_diag, lapack

from ..constraints import SoftConstraint
from ..errors import CovarianceError
from ..gaussian import Gaussian, augment, condition, condition_augmented, task_scale
from ..linalg import inverse_from_cholesky, spd_inverse
from ..problem import Limits
from .base import (
    DEFAULT_COND_THRESHOLD,
    Solver,
    SolveResult,
    TaskDiagnostics,
    check_problem,
    demands_the_impossible,
    hard_residual_tol,
    limits_of,
    option_positive,
)
from .cascade import cascade, kernel_module
from .hierarchy import kept_directions, singular_values
from .infeasibility import diagnose_infeasible, eq_label_for
from .limited import check_demand_threshold, closest_feasible, with_demand
from .optimality import active_count, verified_optimum
from .qp_backends import (
    FEAS_RTOL,
    RELAX_RTOL,
    QPData,
    check_backend,
    qp_backend,
    relax_outwards,
)

_dpotrf, _dtrtrs, _dpocon, _dlange = lapack.dpotrf, lapack.dtrtrs, lapack.dpocon, lapack.dlange
_dpotrs = lapack.dpotrs

#: Factors of constant covariances, by the array's identity (issue 15): ``{id: (array, value)}``.
_CONSTANT: dict[int, tuple[np.ndarray, Any]] = {}
_CONSTANT_MAX = 256


def _constant(a: np.ndarray) -> bool:
    """Whether ``a`` is a constant covariance: a read-only float64 array that owns its data (a task's or a
    prior's validated ``Σ``, built once: the library marks them read-only; a per-step array is writeable)."""
    return a.__class__ is np.ndarray and a.base is None and not a.flags.writeable


def _cached(a: np.ndarray, compute: Any) -> Any:
    """``compute(a)``, once per constant ``a`` (:func:`_constant`; the same LAPACK calls on the same numbers give
    the same bits, so a cached factor is the one a new call would compute); every call for any other array."""
    if not _constant(a):
        return compute(a)
    hit = _CONSTANT.get(id(a))
    if hit is not None and hit[0] is a:
        return hit[1]
    value = compute(a)
    if len(_CONSTANT) >= _CONSTANT_MAX:
        _CONSTANT.clear()
    _CONSTANT[id(a)] = (a, value)
    return value


def _prior_precision(cov: np.ndarray) -> np.ndarray:
    """``Σq⁻¹`` (:func:`wbc.linalg.spd_inverse`), read-only: the caller adds to a copy."""
    H = spd_inverse(cov, "qp: the prior covariance Σq",
                    "Eq. 13 needs Σq⁻¹ — use the 'bayes' or 'strict' backend for a singular prior")
    H.flags.writeable = False
    return H


def _cov_factor(S: np.ndarray) -> tuple[np.ndarray, int, float, float, int]:
    """``(L, info, |S|₁, rc, info_c)``: the Cholesky factor of ``S`` and LAPACK's reciprocal condition estimate."""
    L, info = _dpotrf(S, lower=1, clean=1)
    if info != 0:
        return L, info, 0.0, 0.0, -1
    norm1 = _dlange("1", S)
    rc, info_c = _dpocon(L, norm1, uplo="L")
    return L, info, norm1, rc, info_c

#: Relative singular-value cut-off when compressing equality rows (of one task's own ``σ_max``).
EQ_RANK_RTOL = 1e-10
#: A direction of a task's equality rows that keeps less than this fraction of its singular value
#: once the rows of the tasks above are projected out is dropped (as ``strict``/``hqp`` drop it).
EQ_PROJECTION_RTOL = 1e-6
#: Eigenvalues of a task's ``Σx`` below this fraction of its predicted spread under the prior,
#: ``|A|_F² max diag Σq``, are exact (equality) directions: below rounding, whitening cannot resolve them.
SPREAD_RTOL = 1e-15


def compress_equalities(
    blocks: Sequence[tuple[np.ndarray, np.ndarray]],
) -> tuple[np.ndarray, np.ndarray, list[int]]:
    """An independent, well-conditioned set of rows for the equality blocks ``E_k x = e_k`` (priority order).

    Returns ``(E, e, dropped)``.  When the stacked rows are well conditioned
    (``σ_min/σ_max`` of the stack above ``EQ_PROJECTION_RTOL``, by LAPACK's
    estimate on the Gram matrix) they are kept as they are.  Otherwise the blocks
    are taken highest priority first, as ``strict`` takes its tasks: block ``k``
    is projected onto the null space of the rows kept so far, ``X_k = E_k (I − Q Qᵀ)``;
    the singular directions of ``X_k`` at or below ``EQ_RANK_RTOL · σ_max(E_k)``, or
    keeping less than ``EQ_PROJECTION_RTOL`` of the block's own singular value
    (nearly a combination of the rows above), are dropped, the others become
    orthonormal rows ``Q``.  ``dropped`` lists the blocks that lost a direction:
    their rows are met only as far as the blocks above allow (a contradiction is
    left as a residual, reported by the diagnostics, not an error).
    """
    E = np.concatenate([B for B, _ in blocks]) if len(blocks) > 1 else blocks[0][0]
    e = np.concatenate([v for _, v in blocks]) if len(blocks) > 1 else blocks[0][1]
    Gram = E @ E.T
    Lg, info = _dpotrf(Gram, lower=1, clean=1)
    if info == 0:
        rc, info_c = _dpocon(Lg, _dlange("1", Gram), uplo="L")
        if info_c == 0 and rc > EQ_PROJECTION_RTOL**2:
            return E, e, []
    n = E.shape[1]
    Q = np.zeros((0, n))  # orthonormal rows kept so far
    xp = np.zeros(n)  # the minimum-norm point meeting them
    dropped: list[int] = []
    for i, (B, v) in enumerate(blocks):
        X = B - (B @ Q.T) @ Q if Q.shape[0] else B
        U, sv, Vt = np.linalg.svd(X, full_matrices=False)
        s_task = sv if not Q.shape[0] else singular_values(B)
        keep = kept_directions(sv, s_task, EQ_RANK_RTOL, EQ_PROJECTION_RTOL)
        k = int(keep.sum())
        if k < B.shape[0]:
            dropped.append(i)
        if k:
            xp = xp + Vt[:k].T @ ((U[:, :k].T @ (v - B @ xp)) / sv[:k])
            Q = np.concatenate([Q, Vt[:k]])
    return np.ascontiguousarray(Q), Q @ xp, dropped


class QPSolver(Solver):
    """Eq. 13 as one QP: every task a quadratic cost weighted by ``Σx⁻¹``, hard tasks as equalities, plus limits."""

    name = "qp"
    accepts_limits = True
    options = {
        "backend": "daqp",
        "cond_threshold": DEFAULT_COND_THRESHOLD,
        "eq_rtol": 1e-12,
        "tolerance": None,
        "max_iter": 20000,
        "demand_threshold": 0.5,
    }

    def _check_options(self) -> None:
        super()._check_options()
        cfg = self.config
        check_backend(self.name, cfg["backend"])
        option_positive(self.name, "eq_rtol", cfg["eq_rtol"])
        check_demand_threshold(self.name, cfg["demand_threshold"])
        self._backend = qp_backend(self.name, cfg)
        self._compiled = kernel_module(self.name, "auto")  # for the closed form (the single-step posterior)

    def solve(
        self,
        prior: Gaussian,
        constraints: Sequence[SoftConstraint],
        lb: ArrayLike | None = None,
        ub: ArrayLike | None = None,
        G: ArrayLike | None = None,
        h: ArrayLike | None = None,
        limits: Limits | None = None,
        **per_step: Any,
    ) -> SolveResult:
        """Solve Eq. 13 subject to ``lb ≤ q̈ ≤ ub`` and ``G q̈ ≤ h`` (each optional; or ``limits=``).

        Raises :class:`InfeasibleError` (with ``constraint_set``) when no q̈
        meets the limits and the hard tasks, :class:`CovarianceError` for a
        singular prior covariance.
        """
        self._reject(per_step, ("lb", "ub", "G", "h", "limits"))
        n = check_problem(prior, constraints)
        limits = limits_of(n, lb, ub, G, h, limits)
        cfg = self.config
        eq_rtol = float(cfg["eq_rtol"])

        # Eq. 13: H = Σq⁻¹ + Σ_i A_iᵀ Σx_i⁻¹ A_i,  f = −Σq⁻¹ μ_q − Σ_i A_iᵀ Σx_i⁻¹ b_i
        H = _cached(prior.cov, _prior_precision).copy()  # a constant prior covariance is inverted once
        f = -(H @ prior.mean)
        eq_blocks: list[tuple[np.ndarray, np.ndarray]] = []
        eq_names: list[str] = []
        eq_task: list[int] = []  # index of the constraint each equality block comes from
        soft: list[np.ndarray] = []  # whitened [Ā | b̄] blocks
        prior_scale = float(prior.cov.diagonal().max(initial=0.0))
        for i, c in enumerate(constraints):
            if c.rows == 0:
                continue
            if c.hard:
                eq_blocks.append((c.A, c.b))
                eq_names.append(c.name)
                eq_task.append(i)
                continue
            T, Ae, be = _whiten(c, eq_rtol, prior_scale)
            if T is not None:
                soft.append(T)
            if Ae is not None:
                eq_blocks.append((Ae, be))
                eq_names.append(f"{c.name} (exact directions)")
                eq_task.append(i)
        if soft:
            # Σ_i [Ā_i | b̄_i]ᵀ [Ā_i | b̄_i] in one product: Σ ĀᵀĀ and Σ Āᵀb̄
            T = np.concatenate(soft) if len(soft) > 1 else soft[0]
            TT = T.T @ T
            H += TT[:n, :n]
            f -= TT[:n, n]
        E = e = None
        eq_label = eq_label_for(eq_names)
        reduced: set[int] = set()  # constraints whose equality rows were (partly) dropped
        if eq_blocks:
            E, e, dropped = compress_equalities(eq_blocks)
            reduced = {eq_task[j] for j in dropped}
            if E.shape[0] == 0:  # every equality row dropped (e.g. a hard task with A = 0)
                E = e = None
        H = 0.5 * (H + H.T)
        # scale the objective to a unit largest Hessian diagonal: the iterative backends'
        # absolute tolerances then act as relative ones (the minimizer is unchanged)
        w = 1.0 / float(H.diagonal().max())
        data = QPData(H * w, f * w, E, e, limits.G, None, limits.h, limits.lb, limits.ub)
        x, status = self._backend.solve(data)
        failed = x is None or not np.isfinite(x).all() or data.violation(x) > FEAS_RTOL
        limits_win = False
        if failed:
            if x is not None and np.isfinite(x).all():
                status = f"{status}, but constraints violated by {data.violation(x):.3g}"
            if not limits.empty:
                x = self._limits_win(data, limits, eq_blocks, E, prior.mean, eq_label, status)
                failed, limits_win = False, True
                status = f"{status}; the hard tasks cannot be met within the limits: the limits win"
            else:
                # no limits: the equalities are consistent by construction, so the closed form is the optimum
                x = cascade(prior.mean, prior.cov, constraints, "posterior", np.inf, 1e-12, self.name,
                            self._compiled).mean

        # The covariance of the unconstrained posterior: H⁻¹ (the Hessian of Eq. 13 is the
        # posterior precision), from H = L Lᵀ when it is read (the loop of a fixed base never reads it);
        # with equality rows, or H numerically singular, single-step conditioning on all tasks.
        cov: Any = None
        newton: Any = None  # g ↦ Σ g, the optimality check's Newton step
        if E is None:
            L, fail = _dpotrf(H, lower=1, clean=1)
            if fail == 0:
                cov = _LazyInverse(L, prior, constraints)
                newton = _cho_step(L)
        if cov is None:
            cov = _stacked_posterior_cov(prior, constraints)
            newton = cov.dot
        info: dict[str, Any] = {"backend": cfg["backend"], "status": status}
        if failed:
            info["fallback"] = "closed_form"
            info["status"] = f"{status}: no solution from the backend, closed form used (no limits)"
        elif limits_win:
            info["limits_win"] = True
        else:
            x = verified_optimum(x, H, f, E, newton, limits, info, cfg["backend"],
                                 lambda: cascade(prior.mean, prior.cov, constraints, "posterior", np.inf, 1e-12,
                                                 self.name, self._compiled).mean)
        thr = cfg["cond_threshold"]
        cons = tuple(constraints)
        mean_prior, cov_prior = prior.mean, prior.cov

        def diagnostics() -> list[TaskDiagnostics]:
            X = augment(mean_prior, cov_prior)
            out = []
            for i, c in enumerate(cons):
                # the floor of the bayes cascade: a pivot below 1e-12 × the task's prior scale is singular
                floor = 1e-12 * task_scale(c.A, c.cov, prior_scale)
                step = condition_augmented(X, c.A, c.b, c.cov, False, 1e-12, floor)
                res = float(np.linalg.norm(c.A @ x - c.b))
                bad = step.singular or not (step.condition_number <= thr) or i in reduced or demands_the_impossible(c)
                if c.hard and res > hard_residual_tol(c, x):
                    bad = True
                out.append(TaskDiagnostics(c.name, step.condition_number, bool(bad), res, c.hard))
            if active:  # how much of each task's demand the limits left (wbc.solvers.limited)
                free = cascade(mean_prior, cov_prior, cons, "posterior", np.inf, 1e-12, self.name, self._compiled).mean
                out = with_demand(out, cons, free, x, mean_prior, cfg["demand_threshold"])
            return out

        info["active_limits"] = active = active_count(limits, x)
        return SolveResult(x, cov, diagnostics, self.name, info)

    def _limits_win(self, data: QPData, limits: Limits, eq_blocks: list[tuple[np.ndarray, np.ndarray]],
                    E: np.ndarray | None, mu: np.ndarray, eq_label: str, status: str) -> np.ndarray:
        """When the hard tasks and the limits cannot hold together: the limits win (module docstring).

        Stage 1 is :func:`wbc.solvers.limited.closest_feasible` on the hard rows as given
        (``eq_blocks``, not compressed: the metric is the tasks' own residual), the same stage 1 as
        ``bayes``.  Raises what :func:`diagnose_infeasible` finds when the limits alone are infeasible.
        """
        n = mu.shape[0]
        backend = self.config["backend"]
        if E is None:
            raise diagnose_infeasible(n, limits, None, None, eq_label, self.name, backend, status)
        Eraw = np.concatenate([A for A, _ in eq_blocks])
        eraw = np.concatenate([b for _, b in eq_blocks])
        x1, st1 = closest_feasible(Eraw, eraw, mu, limits)
        if x1 is None:
            raise diagnose_infeasible(n, limits, None, None, eq_label, self.name, backend, f"{status}; {st1}")
        # stage 2: Eq. 13 with the hard rows held where stage 1 left them (x1 is feasible)
        for relax in (0.0, RELAX_RTOL):
            lb = data.lb if data.lb is None or relax == 0 else relax_outwards(data.lb, -1, relax)
            ub = data.ub if data.ub is None or relax == 0 else relax_outwards(data.ub, 1, relax)
            hi = data.hi if data.hi is None or relax == 0 else relax_outwards(data.hi, 1, relax)
            d2 = QPData(data.H, data.f, E, E @ x1, data.C, data.lo, hi, lb, ub)
            x2, _ = self._backend.solve(d2, feasible=True)
            if x2 is not None and np.isfinite(x2).all() and d2.violation(x2) <= FEAS_RTOL:
                return x2
        return x1

def _whiten(
    c: SoftConstraint, eq_rtol: float, prior_scale: float = 0.0
) -> tuple[np.ndarray | None, np.ndarray | None, np.ndarray | None]:
    """``([Ā | b̄], Aₑ, bₑ)``: ``ĀᵀĀ = Aᵀ Σx⁺ A`` on the soft directions of ``Σx``, ``Aₑ q̈ = bₑ`` on its exact ones.

    Cholesky ``Σx = L Lᵀ`` gives ``[Ā | b̄] = L⁻¹ [A | b]``; when ``Σx`` is
    singular, or LAPACK's estimate of its reciprocal condition number is below
    ``eq_rtol`` (the Cholesky factor of a nearly singular matrix need not show
    it on its diagonal), the eigen-decomposition splits it.  Exact directions
    are those with ``w ≤ eq_rtol · max w`` or ``w ≤ SPREAD_RTOL · s``, ``s = |A|_F² max diag Σq``
    the task's predicted spread under the prior (``prior_scale = max diag Σq``):
    a 1-row task with ``Σx = 1e-20`` is an equality, not a 1e20 weight.  (Larger
    ``Σx``, e.g. 1e-9 against a spread of 1e3, stays soft: making it exact would
    move the optimum by ~1e-6 relative.  The ill-conditioned ``H`` such a task
    gives is caught by the optimality check of :meth:`QPSolver._verified`.)
    """
    S = c.cov
    m, n = c.A.shape
    spread = float(np.vdot(c.A, c.A)) * prior_scale
    L, info, norm1, rc, info_c = _cached(S, _cov_factor)  # a constant Σx is factored once
    if info == 0:
        # rc · |S|₁ estimates λ_min(S) (within a factor m)
        if info_c == 0 and rc > eq_rtol and rc * norm1 > SPREAD_RTOL * spread:
            Ab = np.empty((m, n + 1))
            Ab[:, :n] = c.A
            Ab[:, n] = c.b
            Ab, _ = _dtrtrs(L, Ab, lower=1)
            return Ab, None, None
    w, V = np.linalg.eigh(S)
    wmax = float(w[-1])
    soft = (w > eq_rtol * wmax) & (w > SPREAD_RTOL * spread)
    Vs, Ve = V[:, soft], V[:, ~soft]
    Ab = None
    if Vs.shape[1]:
        Ab = np.empty((Vs.shape[1], n + 1))
        r = 1.0 / np.sqrt(w[soft])
        Ab[:, :n] = (Vs.T @ c.A) * r[:, None]
        Ab[:, n] = (Vs.T @ c.b) * r
    Ae = Ve.T @ c.A if Ve.shape[1] else None
    be = Ve.T @ c.b if Ve.shape[1] else None
    return Ab, Ae, be


def _cho_step(L: np.ndarray) -> Any:
    """``g ↦ H⁻¹ g`` from the Cholesky factor ``H = L Lᵀ``."""
    return lambda g: _dpotrs(L, g, lower=1)[0]


class _LazyInverse:
    """``H⁻¹ = L⁻ᵀ L⁻¹`` from the factor ``H = L Lᵀ``, computed when the result's covariance is read
    (:class:`~wbc.solvers.base.SolveResult` takes a callable); :func:`_stacked_posterior_cov` if the
    triangular inverse fails."""

    __slots__ = ("L", "prior", "constraints")

    def __init__(self, L: np.ndarray, prior: Gaussian, constraints: Sequence[SoftConstraint]):
        self.L, self.prior, self.constraints = L, prior, constraints

    def __call__(self) -> np.ndarray:
        try:
            return inverse_from_cholesky(self.L, "qp: the Hessian of Eq. 13")
        except CovarianceError:  # pragma: no cover - dpotrf succeeded
            return _stacked_posterior_cov(self.prior, self.constraints)


def _stacked_posterior_cov(prior: Gaussian, constraints: Sequence[SoftConstraint]) -> np.ndarray:
    """Posterior covariance of conditioning the prior on all tasks at once (:func:`wbc.gaussian.condition`)."""
    if not constraints:
        return prior.cov.copy()
    if len(constraints) == 1:
        c = constraints[0]
        return condition(prior.mean, prior.cov, c.A, c.b, c.cov, "posterior")[1]
    A = np.concatenate([c.A for c in constraints])
    b = np.concatenate([c.b for c in constraints])
    return condition(prior.mean, prior.cov, A, b, block_diag(*(c.cov for c in constraints)), "posterior")[1]
