"""``bayes``: the recursive Bayesian cascade of Sec. III-B/C (Eq. 7–9).

Under limits (``lb, ub, G, h`` or ``limits=``) the command is the mode of
the cascade's Gaussian restricted to the feasible set (:mod:`.limited`).

Start from the joint-space prior ``N(μ_q, Σ_q)``; condition it on the highest
priority task, use the result as the new prior for the next task, and so on
(Sec. III-C).  Each step is :func:`wbc.gaussian.condition_augmented` (or the
same step in the compiled kernel, option ``kernel``).  At every step the
condition number of ``Σx + J Σq Jᵀ`` is recorded; a task past
``cond_threshold`` (or whose matrix is singular, e.g. a hard task in conflict
with a hard task above it) is flagged incompatible with the tasks above it.

Options
-------
covariance : "marginal" (default) or "posterior"
    Eq. 8 (the marginal over the task's own uncertainty) or plain Gaussian
    conditioning ``(I − J†J) Σq``.  With "posterior" the cascade equals
    single-step conditioning on all tasks at once, in any order.
cond_threshold : float, default 1e10
    Condition number past which a task is flagged incompatible.
rcond : float, default 1e-12
    Relative eigenvalue cut-off of the pseudo-inverse used when
    ``Σx + J Σq Jᵀ`` is singular.
backend, tolerance, max_iter : the QP solver of the limited cascade
    ("daqp" by default; :mod:`.qp_backends`), used only when a limit is active.
demand_threshold : float in [0, 1], default 0.5
    A task keeping less than this fraction of its unlimited change under the
    limits is flagged ``limited`` (:mod:`wbc.solvers.limited`).
residual_rtol : float, default 1e-6
    A hard task left with a larger relative residual under the limits is
    flagged incompatible.
kernel : "auto" (default), "compiled" or "numpy"
    Who computes the cascade.  "compiled" is ``wbc._cascade``, the same
    steps in C (built at install time where a C compiler is present; the
    speed: docs/solvers.md); "numpy" is :func:`wbc.gaussian.condition_augmented`
    task after task; "auto" takes the compiled kernel when it was built.
    The two differ in the order of their sums: they agree to rounding
    amplified by ``task_scale / λmin(S)`` of the worst step (see
    :mod:`wbc.solvers.cascade`).  :data:`KERNEL` says which one "auto" takes.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from numpy.typing import ArrayLike

from ..constraints import SoftConstraint
from ..gaussian import COVARIANCE_MODES, Gaussian
from ..problem import Limits
from .base import (
    DEFAULT_COND_THRESHOLD,
    Solver,
    SolveResult,
    check_problem,
    option_choice,
    option_positive,
)
from .cascade import COMPILED, KERNEL, kernel_module
from .limited import LIMIT_OPTIONS, cascade_under_limits, check_limit_options

__all__ = ["COMPILED", "KERNEL", "BayesSolver"]


class BayesSolver(Solver):
    """The paper's prioritization: recursive Bayesian conditioning, Eq. 7–9."""

    name = "bayes"
    accepts_limits = True
    options = {"covariance": "marginal", "cond_threshold": DEFAULT_COND_THRESHOLD, "rcond": 1e-12, "kernel": "auto",
               **LIMIT_OPTIONS}

    def _check_options(self) -> None:
        super()._check_options()
        option_choice(self.name, "covariance", self.config["covariance"], COVARIANCE_MODES)
        option_positive(self.name, "rcond", self.config["rcond"])
        self._compiled = kernel_module(self.name, self.config["kernel"])
        self._backend = check_limit_options(self.name, self.config)

    def solve(self, prior: Gaussian, constraints: Sequence[SoftConstraint], lb: ArrayLike | None = None,
              ub: ArrayLike | None = None, G: ArrayLike | None = None, h: ArrayLike | None = None,
              limits: Limits | None = None, **per_step: Any) -> SolveResult:
        """Combine ``prior`` with ``constraints`` (highest priority first), under ``lb ≤ q̈ ≤ ub`` and
        ``G q̈ ≤ h`` (or ``limits=``) when given: :mod:`wbc.solvers.limited`."""
        if per_step:
            self._reject(per_step, ("lb", "ub", "G", "h", "limits"))
        check_problem(prior, constraints)
        return cascade_under_limits(self, prior.mean, prior.cov, constraints, lb, ub, G, h, limits)
