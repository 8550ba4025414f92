"""``bayes``: the recursive Bayesian cascade of Sec. III-B/C (Eq. 7–9).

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
kernel : "auto" (default), "compiled" or "numpy"
    Who computes the cascade.  "compiled" is ``wbc._cascade``, the same
    steps in C (built at install time where a C compiler is present; the
    iCub's solve takes 6.6 µs instead of 25, where numpy spends its time in
    call overheads); "numpy" is :func:`wbc.gaussian.condition_augmented`
    task after task; "auto" takes the compiled kernel when it was built.
    The two differ in the order of their sums: they agree to rounding
    amplified by ``task_scale / λmin(S)`` of the worst step, away from the
    singular floor (``tests/solvers/test_compiled_kernel.py``).  A singular
    task — the pseudo-inverse path — is always handled by numpy: the
    compiled kernel stops before it and numpy goes on from there.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from types import ModuleType
from typing import Any

import numpy as np

from ..constraints import SoftConstraint
from ..errors import ConfigError
from ..gaussian import COVARIANCE_MODES, ConditioningStep, Gaussian, augment, condition_augmented, split, task_scale
from .base import (
    DEFAULT_COND_THRESHOLD,
    SolveResult,
    Solver,
    TaskDiagnostics,
    check_problem,
    option_choice,
    option_positive,
)


def _load_compiled() -> ModuleType | None:
    if os.environ.get("WBC_KERNEL") == "numpy":  # to run a whole program on the numpy kernel
        return None
    try:
        from .. import _cascade
    except ImportError:
        return None
    return _cascade


#: ``wbc._cascade`` if it was built (and ``WBC_KERNEL=numpy`` is not set), else None.
COMPILED = _load_compiled()
#: The kernel ``kernel="auto"`` uses: "compiled" or "numpy".
KERNEL = "compiled" if COMPILED is not None else "numpy"
KERNELS = ("auto", "compiled", "numpy")


def cascade(
    mean: np.ndarray,
    cov: np.ndarray,
    constraints: Sequence[SoftConstraint],
    covariance: str,
    cond_threshold: float,
    rcond: float,
    solver_name: str,
    compiled: ModuleType | None = COMPILED,
) -> SolveResult:
    """Apply :func:`condition_augmented` task after task (highest priority first).

    ``compiled``: the compiled kernel (``wbc._cascade``) to apply the tasks
    with, up to the first singular one; None for numpy throughout.
    """
    marginal = covariance == "marginal"
    n = mean.shape[0]
    if compiled is not None:
        X = np.empty((n, n + 1))  # the kernel fills it with [Σ | μ]
        done, prior_scale, packed = compiled.run(X, mean, cov, constraints, marginal, rcond)
        steps = [ConditioningStep(1.0, False) if p is None else ConditioningStep.packed(p) for p in packed]
    else:
        X = augment(mean, cov)
        done, prior_scale, steps = 0, float(cov.diagonal().max(initial=0.0)), []
    if done < len(constraints):
        rest = constraints[done:]
        last = len(rest) - 1
        # Pivots below rcond × the task's own scale under the *original* prior count as singular;
        # the last task's covariance update waits until the covariance is read.
        steps += [condition_augmented(X, c.A, c.b, c.cov, marginal, rcond,
                                      rcond * task_scale(c.A, c.cov, prior_scale), i == last)
                  for i, c in enumerate(rest)]
    mean = X[:, n].copy()

    def covariance() -> np.ndarray:
        if steps:
            steps[-1].finish(X)
        return split(X)[1]

    def diagnostics() -> list[TaskDiagnostics]:
        return [
            TaskDiagnostics(
                name=c.name,
                condition_number=st.condition_number,
                incompatible=bool(st.singular or not (st.condition_number <= cond_threshold)),
                residual=float(np.linalg.norm(c.A @ mean - c.b)),
                hard=c.hard,
            )
            for c, st in zip(constraints, steps)
        ]

    return SolveResult(mean, covariance, diagnostics, solver_name)


class BayesSolver(Solver):
    """The paper's prioritization: recursive Bayesian conditioning, Eq. 7–9."""

    name = "bayes"
    options = {"covariance": "marginal", "cond_threshold": DEFAULT_COND_THRESHOLD, "rcond": 1e-12, "kernel": "auto"}

    def _check_options(self) -> None:
        super()._check_options()
        option_choice(self.name, "covariance", self.config["covariance"], COVARIANCE_MODES)
        option_positive(self.name, "rcond", self.config["rcond"])
        self._compiled = kernel_module(self.name, self.config["kernel"])

    def solve(self, prior: Gaussian, constraints: Sequence[SoftConstraint], **per_step: Any) -> SolveResult:
        """Combine ``prior`` with ``constraints`` (highest priority first).

        No per-step keywords: inequalities need the ``qp`` or ``hqp`` backend.
        """
        if per_step:
            raise ConfigError(
                f"solver 'bayes' takes no per-step keywords, got {', '.join(sorted(per_step))}; "
                "limits (lb, ub, G, h) need the 'qp' or 'hqp' backend"
            )
        check_problem(prior, constraints)
        cfg = self.config
        return cascade(prior.mean, prior.cov, constraints, cfg["covariance"], cfg["cond_threshold"], cfg["rcond"],
                       self.name, self._compiled)


def kernel_module(solver: str, kernel: Any) -> ModuleType | None:
    """The compiled kernel for the ``kernel`` option ("auto", "compiled", "numpy"), or None for numpy."""
    option_choice(solver, "kernel", kernel, KERNELS)
    if kernel == "compiled" and COMPILED is None:
        why = ("WBC_KERNEL=numpy is set" if os.environ.get("WBC_KERNEL") == "numpy"
               else "wbc._cascade was not built (no C compiler at install time?); reinstall with one, or use "
                    "kernel='numpy'")
        raise ConfigError(f"solver {solver!r}: kernel='compiled' is not available: {why}")
    return None if kernel == "numpy" else COMPILED
