"""``damped``: damped least squares, the paper's "Std. Approaches" (Sec. IV-A, V-E).

The Bayesian cascade with the covariances replaced by constants: the prior
keeps its mean but gets ``Σq = I`` (an unweighted pseudo-inverse), and every
task gets ``Σx = λI`` (the regularization ``λI`` of damped least squares,
which the paper reads as a task covariance).  Hard tasks stay hard.

Options
-------
lam : float, default 1e-2
    The damping λ (units of the task acceleration squared, (m/s²)² or (rad/s²)²).
covariance : "marginal" (default) or "posterior"
    As in ``bayes``.
cond_threshold : float
    As in ``bayes``.
kernel : "auto" (default), "compiled" or "numpy"
    As in ``bayes``.
backend, tolerance, max_iter, demand_threshold, residual_rtol
    The limited cascade's, as in ``bayes`` (under limits the command is the
    mode of the damped Gaussian ``N(μ, Σ)`` restricted to the feasible set).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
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
from .cascade import kernel_module
from .limited import LIMIT_OPTIONS, cascade_under_limits, check_limit_options


def damped_constraints(constraints: Sequence[SoftConstraint], lam: float) -> list[SoftConstraint]:
    """The same constraints with ``Σx = λI`` (hard ones kept hard)."""
    return [c if c.hard else SoftConstraint.from_validated(c.A, c.b, lam * np.eye(c.rows), c.name)
            for c in constraints]


class DampedSolver(Solver):
    """Σq = I, Σx = λI substituted into the Bayesian cascade."""

    name = "damped"
    accepts_limits = True
    options = {"lam": 1e-2, "covariance": "marginal", "cond_threshold": DEFAULT_COND_THRESHOLD, "rcond": 1e-12,
               "kernel": "auto",
               **LIMIT_OPTIONS}

    def _check_options(self) -> None:
        super()._check_options()
        option_positive(self.name, "lam", self.config["lam"])
        option_choice(self.name, "covariance", self.config["covariance"], COVARIANCE_MODES)
        option_positive(self.name, "rcond", self.config["rcond"])
        self._compiled = kernel_module(self.name, self.config["kernel"])
        self._backend = check_limit_options(self.name, self.config)

    def solve(self, prior: Gaussian, constraints: Sequence[SoftConstraint], lb: ArrayLike | None = None,
              ub: ArrayLike | None = None, G: ArrayLike | None = None, h: ArrayLike | None = None,
              limits: Limits | None = None, **per_step: Any) -> SolveResult:
        """The damped cascade, under the limits when given (as ``bayes``: :mod:`wbc.solvers.limited`)."""
        if per_step:
            self._reject(per_step, ("lb", "ub", "G", "h", "limits"))
        n = check_problem(prior, constraints)
        damped = damped_constraints(constraints, self.config["lam"])
        return cascade_under_limits(self, prior.mean, np.eye(n), damped, lb, ub, G, h, limits)
