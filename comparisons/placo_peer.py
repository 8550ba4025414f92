"""``placo``: the peer whole-body library as an external backend of the same problem.

Eq. 13 — ``min Σ_i |A_i q̈ − b_i|²_{Σx_i⁻¹} + |q̈ − μ_q|²_{Σq⁻¹}`` — written in
placo's QP modelling layer (``placo.Problem``, solved by its eiquadprog
backend): each task whitened by the Cholesky factor of its covariance
(``L⁻¹ A q̈ = L⁻¹ b`` as a soft constraint of weight 1), hard tasks as hard
equalities, the prior whitened by ``Σq``'s factor, bounds with
``add_limit``.  It must agree with ``qp`` and with ``bayes`` in posterior
mode when no bound is active; it is here so that every experiment can run
with a solver the project did not write (``--solver placo``).

Registered by :func:`comparisons.peers.register_peers` (the command line and the runner call it).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from scipy.linalg import solve_triangular

from wbc import Gaussian, Limits, SoftConstraint
from wbc.errors import CovarianceError, InfeasibleError, SolverFailedError, SolverNotInstalledError
from wbc.solvers.base import (
    DEFAULT_COND_THRESHOLD,
    SolveResult,
    Solver,
    TaskDiagnostics,
    check_problem,
    hard_residual_tol,
    limits_of,
)
from wbc.solvers.cascade import cascade, kernel_module


def _whiten(cov: np.ndarray, what: str) -> np.ndarray:
    try:
        return np.linalg.cholesky(cov)
    except np.linalg.LinAlgError:
        raise CovarianceError(f"placo backend: {what} must be positive definite (or all zeros for a hard task)") from None


class PlacoSolver(Solver):
    """Eq. 13 through placo's QP layer."""

    name = "placo"
    accepts_limits = True
    options = {"cond_threshold": DEFAULT_COND_THRESHOLD}

    def __init__(self, **options: Any):
        super().__init__(**options)
        try:
            import placo  # noqa: F401
        except ImportError as e:  # pragma: no cover - placo is a dependency
            raise SolverNotInstalledError(f"the placo backend needs the placo package: {e}") from None

    def solve(self, prior: Gaussian, constraints: Sequence[SoftConstraint], lb=None, ub=None, G=None, h=None,
              limits: Limits | None = None, **per_step: Any) -> SolveResult:
        import placo

        self._reject(per_step, ("lb", "ub", "G", "h", "limits"))
        n = check_problem(prior, constraints)
        limits = limits_of(n, lb, ub, G, h, limits)
        prob = placo.Problem()
        x = prob.add_variable(n)
        Lq = _whiten(prior.cov, "the prior covariance")
        e = placo.Expression()
        e.A = solve_triangular(Lq, np.eye(n), lower=True)
        e.b = -(e.A @ prior.mean)
        prob.add_constraint(e == 0).configure("soft", 1.0)
        for c in constraints:
            t = placo.Expression()
            if c.hard:
                t.A, t.b = c.A, -c.b
                prob.add_constraint(t == 0).configure("hard")
            else:
                L = _whiten(c.cov, f"the covariance of task {c.name!r}")
                t.A = solve_triangular(L, c.A, lower=True)
                t.b = -solve_triangular(L, c.b, lower=True)
                prob.add_constraint(t == 0).configure("soft", 1.0)
        for bound, sign in ((limits.ub, 1.0), (limits.lb, -1.0)):
            if bound is None:
                continue
            rows = np.flatnonzero(np.isfinite(bound))
            if rows.size:
                g = placo.Expression()
                g.A = sign * np.eye(n)[rows]
                g.b = -sign * bound[rows]
                prob.add_constraint(g <= 0).configure("hard")  # placo's layer has no variable bounds
        if limits.G is not None:
            g = placo.Expression()
            g.A, g.b = limits.G, -limits.h
            prob.add_constraint(g <= 0).configure("hard")
        try:
            prob.solve()
        except Exception as err:  # placo raises a generic QPError
            raise InfeasibleError(f"placo could not solve the problem: {err}", "placo (all constraints)") from None
        qdd = np.array(x.value, dtype=float)
        if not np.isfinite(qdd).all():
            raise SolverFailedError("placo returned a non-finite solution")
        # The covariance of the unconstrained problem: single-step conditioning (Eq. 13's inverse Hessian).
        ref = cascade(prior.mean, prior.cov, constraints, "posterior", self.config["cond_threshold"], 1e-12, self.name,
                      kernel_module(self.name, "auto"))

        def diagnostics() -> list[TaskDiagnostics]:
            out = []
            for c, d in zip(constraints, ref.diagnostics):
                res = float(np.linalg.norm(c.A @ qdd - c.b))
                bad = (c.hard and res > hard_residual_tol(c, qdd)) or d.incompatible
                out.append(TaskDiagnostics(c.name, d.condition_number, bool(bad), res, c.hard))
            return out

        return SolveResult(qdd, ref.cov, diagnostics, self.name)
