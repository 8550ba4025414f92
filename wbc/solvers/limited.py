"""The Bayesian cascade under limits: the mode of ``N(μ, Σ)`` restricted to the feasible set.

``bayes`` and ``damped`` combine the prior and the tasks into one Gaussian
``N(μ, Σ)`` over ``q̈`` (Eq. 7–9).  Under limits ``lb ≤ q̈ ≤ ub``, ``G q̈ ≤ h``
the command is the most probable feasible ``q̈`` (docs/solvers.md, "Limits in
the Bayesian backends")::

    q̈* = argmin (q̈ − μ)ᵀ Σ⁺ (q̈ − μ)   s.t.  the limits,  q̈ − μ ∈ range(Σ)

The range condition keeps what hard tasks fixed (a hard task's rows span the
null space of ``Σ``).  With ``Σ = L Lᵀ`` on its range (Cholesky when ``Σ`` is
well conditioned, reciprocal condition above ``CHOLESKY_RCOND``; else
:func:`wbc.linalg.range_root`, ``L`` n × r of full column rank) and ``q̈ = μ + L u`` the problem is the
least-distance QP ``min ½|u|²`` subject to the limits on ``μ + L u``, solved by
the project's QP backends (daqp by default).  When ``μ`` meets every limit it is
the answer and no QP runs: the result is the unconstrained cascade's, object
for object.

With ``covariance="posterior"`` the density's exponent is Eq. 13's objective
(``Σ⁻¹ = Σq⁻¹ + Σ_i A_iᵀ Σx_i⁻¹ A_i``), so ``bayes`` under limits equals ``qp``
under the same limits.

When the limits win.  If no ``q̈`` in ``μ + range(Σ)`` meets the limits — a hard
task asks what the limits forbid — the limits are kept and the hard tasks give
way: stage 1 (:func:`closest_feasible`) finds the feasible ``q̈₁`` closest to
the hard tasks' rows, ``min Σ_h |A_h q̈ − b_h|²`` (pulled towards ``μ_q`` on what
they leave free); stage 2 moves each hard task's target to ``A_h q̈₁`` — where
the limits allow it — and takes the mode of the cascade so recomputed, which
now meets the limits.  This is what ``qp`` does (Eq. 13 with the hard rows held
at ``E q̈₁``), so ``bayes`` with ``covariance="posterior"`` equals ``qp`` here too.
The hard tasks left with a residual are flagged incompatible; no exception
leaves the step unless the limits alone are infeasible
(:class:`~wbc.errors.InfeasibleError`, as in ``qp`` and ``hqp``).

Covariance: ``Σ`` conditioned on the active limits as exact observations,
``Σ − Σ Cᵀ (C Σ Cᵀ)⁺ C Σ`` with ``C`` the outward normals of the active rows.

How much of each task's demand survived.  For a task ``A q̈ ≈ b`` and the prior
mean ``μ_q``, ``Δ = A(μ − μ_q)`` is the change the unlimited cascade made in
the task's space and ``Δ* = A(q̈* − μ_q)`` the change that survived the limits;
``demand_met = clip(⟨Δ*, Δ⟩ / |Δ|², 0, 1)`` (1 when ``|Δ|`` is below rounding).
A task with ``demand_met < demand_threshold`` (default 0.5: the limits, not the
task, decided its motion) is flagged ``limited``.  The condition number of
``Σx + J Σq Jᵀ`` cannot show this: it is bounded by ``Σx`` however far away
the target is.  ``info["limit_distance"]`` is the Mahalanobis distance
``|u|`` between the limited and unlimited commands.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from ..constraints import SoftConstraint
from ..errors import ConfigError
from ..linalg import eigh_floored, pinv_psd, range_root, sym, well_conditioned_root
from ..problem import Limits
from .base import (
    SolveResult,
    TaskDiagnostics,
    hard_residual_tol,
    limits_of,
    no_limits,
    option_positive,
)
from .cascade import cascade
from .infeasibility import diagnose_infeasible, eq_label_for
from .optimality import active_count, active_rows
from .qp_backends import (
    FEAS_RTOL,
    QPBackend,
    check_backend,
    limits_qp,
    qp_backend,
)

#: Options every limited cascade takes (``bayes``, ``damped``), with their defaults.
LIMIT_OPTIONS: dict[str, Any] = {
    "backend": "daqp",
    "tolerance": None,
    "max_iter": 20000,
    "demand_threshold": 0.5,
    "residual_rtol": 1e-6,
}
#: Stage 1's pull towards ``μ`` on the free directions (relative to the fixed ones' unit weight).
REGULARIZATION = 1e-8
#: Eigenvalues of ``Σ`` at or below this fraction of the largest are fixed directions (``null(Σ)``).
#: Chosen after a measurement: the project's ``RANGE_RTOL`` (1e-12) was tried first, and on graded
#: three-task problems (``Σx = α³, α², α`` at α = 1e-4) it took precise soft directions for fixed ones, so
#: that feasible problems went to "the limits win" (errors 5e-2–1e-1 against hqp, 1e-15 with 1e-14).
#: A hard task's direction keeps ~1e-16 λ_max (rounding), still below the cut.
RANGE_RCOND = 1e-14
#: ``Σ`` is factored by Cholesky (``q̈ = μ + L u`` with ``L`` triangular; the same objective ``|u|²``)
#: when its estimated reciprocal condition number is above this, by eigen-decomposition otherwise.
CHOLESKY_RCOND = 1e-10
#: The floor (relative to λ_max) on the covariance's eigenvalues when a sample is projected onto the limits.
SAMPLE_FLOOR = 1e-12
#: Relative eigenvalue cut-off of the pseudo-inverse of ``C Σ Cᵀ`` (the active rows' covariance).
ACTIVE_RCOND = 1e-12
#: daqp, for stage 1 of "the limits win" and for projecting a sample onto the limits (stateless).
DAQP = QPBackend("daqp")


def check_limit_options(solver: str, cfg: dict[str, Any]) -> QPBackend:
    """Validate the :data:`LIMIT_OPTIONS` in ``cfg``; returns the QP backend."""
    check_backend(solver, cfg["backend"])
    check_demand_threshold(solver, cfg["demand_threshold"])
    option_positive(solver, "residual_rtol", cfg["residual_rtol"])
    return qp_backend(solver, cfg)


def check_demand_threshold(solver: str, value: Any) -> float:
    """The option ``demand_threshold``: a number in [0, 1]."""
    option_positive(solver, "demand_threshold", value, allow_zero=True)
    if value > 1:
        raise ConfigError(f"solver {solver!r}: demand_threshold must be in [0, 1], got {value!r}")
    return float(value)


def demand_met(A: np.ndarray, free: np.ndarray, limited: np.ndarray, scale: float) -> float:
    """``clip(⟨Δ*, Δ⟩/|Δ|², 0, 1)`` with ``Δ = A free``, ``Δ* = A limited``; 1 when ``|Δ| ≤ 1e-12 scale``."""
    d = A @ free
    dd = float(d @ d)
    if dd <= (1e-12 * scale) ** 2:
        return 1.0
    return float(min(max(float(A @ limited @ d) / dd, 0.0), 1.0))


def with_demand(diagnostics: Sequence[TaskDiagnostics], constraints: Sequence[SoftConstraint], free: np.ndarray,
                limited: np.ndarray, prior_mean: np.ndarray, threshold: float) -> list[TaskDiagnostics]:
    """``diagnostics`` with ``demand_met`` and ``limited`` of each task (module docstring): ``free`` is the
    backend's unlimited command, ``limited`` its command under the limits, ``prior_mean`` ``μ_q``."""
    df, dl = free - prior_mean, limited - prior_mean
    out = []
    for c, d in zip(constraints, diagnostics):
        if c.rows == 0:
            out.append(d)
            continue
        scale = 1.0 + float(np.abs(c.b).max(initial=0.0)) + float(np.abs(c.A @ prior_mean).max(initial=0.0))
        met = demand_met(c.A, df, dl, scale)
        out.append(replace(d, demand_met=met, limited=met < threshold))
    return out


def breaks_a_hard_task(constraints: Sequence[SoftConstraint], before: np.ndarray, after: np.ndarray,
                       rtol: float) -> bool:
    """Whether a hard task that ``before`` meets (residual within :func:`hard_residual_tol`) is left with a
    larger residual at ``after``."""
    for c in constraints:
        if c.hard and c.rows:
            if float(np.linalg.norm(c.A @ after - c.b)) > hard_residual_tol(c, after, rtol) and \
                    float(np.linalg.norm(c.A @ before - c.b)) <= hard_residual_tol(c, before, rtol):
                return True
    return False


def closest_feasible(E: np.ndarray | None, e: np.ndarray | None, pull: np.ndarray, limits: Limits
                     ) -> tuple[np.ndarray | None, str]:
    """``argmin |E q̈ − e|² + ε s² |q̈ − pull|²`` s.t. the limits (``s² = max_i |E_i|²``, ``ε = REGULARIZATION``).

    Stage 1 of "the limits win" (``bayes``, ``damped`` and ``qp``): the feasible
    point closest to the rows the limits forbid, pulled towards ``pull`` on the
    directions ``E`` leaves free.  ``E|q̈`` at the optimum is unique (the
    objective is strictly convex in it); the pull moves it by O(ε).  Solved by
    daqp whatever the backend: the Hessian has condition ``1/ε``, where osqp
    gives up (cond ≳ 1e8) and an active-set solver is exact.  Returns
    ``(q̈, status)``, ``q̈`` None when the limits themselves are infeasible.
    """
    n = pull.shape[0]
    if E is None or E.shape[0] == 0:
        H, f, s2 = np.eye(n), np.zeros(n), 1.0  # no rows: the feasible point nearest to the pull
    else:
        s2 = max(float(np.max(np.sum(E * E, axis=1))), 1e-300)
        H = E.T @ E + REGULARIZATION * s2 * np.eye(n)
        f = E.T @ (E @ pull - e)
    data = limits_qp(sym(H) / s2, f / s2, pull, None, limits, False, 0.0)
    y, status = DAQP.solve(data)
    if y is None or not np.isfinite(y).all() or data.violation(y) > FEAS_RTOL:
        return None, status
    return pull + y, status


def mode_under_limits(mean: np.ndarray, cov: np.ndarray, limits: Limits, backend: QPBackend,
                      floor: float | None = None) -> tuple[np.ndarray | None, float, int]:
    """``argmin (q̈ − mean)ᵀ cov⁺ (q̈ − mean)`` s.t. the limits and ``q̈ − mean ∈ range(cov)``.

    The least-distance QP ``min ½|u|²`` over ``q̈ = mean + L u`` (``L Lᵀ = cov`` on its range).
    Returns ``(q̈, |u|, QP calls)``; ``q̈`` None when ``mean + range(cov)`` misses the limits.
    ``mean`` itself when it meets them (no QP).  With ``floor``, ``cov``'s eigenvalues are raised to
    ``floor · λ_max`` instead (:func:`wbc.linalg.eigh_floored`): no direction is fixed, the zero-variance
    ones become very expensive, and the QP is feasible whenever the limits are (used to project a sample,
    which sits off ``mean + range(cov)`` by its rounding).
    """
    if limits.satisfied_by(mean):
        return mean, 0.0, 0
    if floor is None:
        # positive definite and well conditioned (no hard task fixed a direction): Cholesky, else the range
        L = well_conditioned_root(cov, CHOLESKY_RCOND)
        if L is None:
            L, _, _ = range_root(cov, RANGE_RCOND)
    else:
        w, V = eigh_floored(sym(cov), floor)
        L = V * np.sqrt(w)
    r = L.shape[1]
    if r == 0:
        return None, 0.0, 0
    data = limits_qp(np.eye(r), np.zeros(r), mean, L, limits, False, 0.0)
    u, _ = backend.solve(data)
    if u is None or not np.isfinite(u).all() or data.violation(u) > FEAS_RTOL:
        return None, 0.0, 1
    return mean + L @ u, float(np.linalg.norm(u)), 1


def cascade_under_limits(solver: Any, prior_mean: np.ndarray, prior_cov: np.ndarray,
                         constraints: Sequence[SoftConstraint], lb: Any, ub: Any, G: Any, h: Any,
                         limits: Limits | None) -> SolveResult:
    """The cascade of ``bayes`` or ``damped`` (``solver``: its ``config``, ``_compiled``, ``_backend``) on
    ``N(prior_mean, prior_cov)`` and ``constraints``, then its mode under the limits when any is given."""
    cfg = solver.config

    def run(cons: Sequence[SoftConstraint]) -> SolveResult:
        return cascade(prior_mean, prior_cov, cons, cfg["covariance"], cfg["cond_threshold"], cfg["rcond"],
                       solver.name, solver._compiled)

    res = run(constraints)
    if no_limits(lb, ub, G, h, limits):
        return res
    return limited_mode(res, prior_mean, constraints, limits_of(prior_mean.shape[0], lb, ub, G, h, limits),
                        solver._backend, cfg["demand_threshold"], cfg["residual_rtol"], run)


def limited_mode(
    result: SolveResult,
    prior_mean: np.ndarray,
    constraints: Sequence[SoftConstraint],
    limits: Limits,
    backend: QPBackend,
    demand_threshold: float,
    residual_rtol: float,
    rerun: Callable[[list[SoftConstraint]], SolveResult],
) -> SolveResult:
    """The mode of ``N(result.mean, result.cov)`` under ``limits`` (module docstring).

    ``rerun(constraints)`` is the backend's unlimited cascade on other
    constraints (the hard tasks' targets moved, when the limits win).
    Returns ``result`` itself when its mean meets the limits.
    """
    mu = result.mean
    if limits.empty or limits.satisfied_by(mu):
        return result
    n = mu.shape[0]
    qp_calls = 0

    def mode(res: SolveResult) -> tuple[np.ndarray | None, float]:
        nonlocal qp_calls
        x, d, calls = mode_under_limits(res.mean, res.cov, limits, backend)
        qp_calls += calls
        return x, d

    final = result
    x, dist = mode(result)
    if x is not None and breaks_a_hard_task(constraints, mu, x, residual_rtol):
        # a direction a hard task fixes kept a variance above RANGE_RCOND by rounding (1e-13 λ_max seen
        # with the compiled kernel), and the QP moved along it: no q̈ in μ + range(Σ) meets the limits
        x = None
    limits_win = x is None
    if x is None:  # μ + range(Σ) misses the feasible set: the limits win
        hard = [c for c in constraints if c.hard and c.rows]
        E = np.concatenate([c.A for c in hard]) if hard else None
        e = np.concatenate([c.b for c in hard]) if hard else None
        x1, status = closest_feasible(E, e, prior_mean, limits)
        qp_calls += 1
        if x1 is None:  # the limits themselves are infeasible, or the backend failed
            raise diagnose_infeasible(n, limits, None, None, eq_label_for([]), result.solver, "daqp", status)
        # the hard tasks' targets moved to where the limits allow, then the cascade and its mode again
        moved = [SoftConstraint.from_validated(c.A, c.A @ x1, c.cov, c.name) if c.hard and c.rows else c
                 for c in constraints]
        final = rerun(moved)
        x, _ = mode(final)
        if x is None:  # directions fixed by other than the hard tasks (a singular prior): keep stage 1
            x = x1
        _, V, w = range_root(result.cov, RANGE_RCOND)
        dist = float(np.linalg.norm(V.T @ (x - mu) / np.sqrt(w))) if w.size else 0.0
    n_active = active_count(limits, x)  # the rows themselves when the covariance is asked for
    Sigma = final.cov

    def covariance() -> np.ndarray:
        active = active_rows(limits, x) if n_active else None
        if active is None:
            return Sigma
        SC = Sigma @ active.T
        return sym(Sigma - SC @ pinv_psd(active @ SC, ACTIVE_RCOND) @ SC.T)

    cons = tuple(constraints)

    def diagnostics() -> list[TaskDiagnostics]:
        out = []
        for c, d in zip(cons, result.diagnostics):
            res = float(np.linalg.norm(c.A @ x - c.b))
            bad = d.incompatible or (c.hard and res > hard_residual_tol(c, x, residual_rtol))
            out.append(TaskDiagnostics(c.name, d.condition_number, bool(bad), res, c.hard))
        return with_demand(out, cons, mu, x, prior_mean, demand_threshold)

    info = dict(result.info)
    info.update({"limit_backend": backend.name, "limit_qp_calls": qp_calls, "limits_win": limits_win,
                 "limit_distance": dist, "active_limits": n_active})
    return SolveResult(x, covariance, diagnostics, result.solver, info)
