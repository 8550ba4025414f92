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
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..constraints import SoftConstraint
from ..gaussian import COVARIANCE_MODES, Gaussian
from .base import (
    DEFAULT_COND_THRESHOLD,
    Solver,
    SolveResult,
    check_problem,
    option_choice,
    option_positive,
)
from .cascade import cascade, kernel_module


def damped_constraints(constraints: Sequence[SoftConstraint], lam: float) -> list[SoftConstraint]:
    """The same constraints with ``Σx = λI`` (hard ones kept hard)."""
    return [c if c.hard else SoftConstraint.from_validated(c.A, c.b, lam * np.eye(c.rows), c.name)
            for c in constraints]


class DampedSolver(Solver):
    """Σq = I, Σx = λI substituted into the Bayesian cascade."""

    name = "damped"
    options = {"lam": 1e-2, "covariance": "marginal", "cond_threshold": DEFAULT_COND_THRESHOLD, "rcond": 1e-12,
               "kernel": "auto"}

    def _check_options(self) -> None:
        super()._check_options()
        option_positive(self.name, "lam", self.config["lam"])
        option_choice(self.name, "covariance", self.config["covariance"], COVARIANCE_MODES)
        option_positive(self.name, "rcond", self.config["rcond"])
        self._compiled = kernel_module(self.name, self.config["kernel"])

    def solve(self, prior: Gaussian, constraints: Sequence[SoftConstraint], **per_step: Any) -> SolveResult:
        self._reject(per_step)
        n = check_problem(prior, constraints)
        cfg = self.config
        return cascade(
            prior.mean, np.eye(n), damped_constraints(constraints, cfg["lam"]),
            cfg["covariance"], cfg["cond_threshold"], cfg["rcond"], self.name, self._compiled,
        )
