"""The recursive Bayesian cascade (Eq. 7–9, Sec. III-C), shared by every backend that needs it.

``bayes`` runs it on the prior and the tasks as given, ``damped`` on substituted
covariances (``Σq = I``, ``Σx = λI``), ``qp`` for its closed-form optimum and
its diagnostics (the single-step posterior), the placo peer for its
covariance.  Each step is :func:`wbc.gaussian.condition_augmented` or, up to
the first singular task, the same step in the compiled kernel ``wbc._cascade``
(:data:`COMPILED`; built at install time where a C compiler is present).

Kernels.  ``kernel="auto"`` takes the compiled kernel when it was built,
``"compiled"`` insists on it, ``"numpy"`` applies
:func:`wbc.gaussian.condition_augmented` task after task.  The two differ in
the order of their sums: they agree to rounding amplified by ``task_scale /
λmin(S)`` of the worst step, away from the singular floor
(``tests/solvers/test_compiled_kernel.py``).  A singular task — the
pseudo-inverse path — is always handled by numpy: the compiled kernel stops
before it and numpy goes on from there.  ``WBC_KERNEL=numpy`` in the
environment runs a whole program on the numpy kernel.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from types import ModuleType
from typing import Any

import numpy as np

from ..constraints import SoftConstraint
from ..errors import ConfigError
from ..kernels import load
from ..gaussian import ConditioningStep, augment, condition_augmented, split, task_scale
from .base import SolveResult, TaskDiagnostics, demands_the_impossible, option_choice


#: ``wbc._cascade`` if it was built (and ``WBC_KERNEL=numpy`` is not set), else None (:mod:`wbc.kernels`).
COMPILED = load("_cascade")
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
    compiled: ModuleType | None,
) -> SolveResult:
    """Apply :func:`condition_augmented` task after task (highest priority first).

    ``compiled``: the compiled kernel (``wbc._cascade``) to apply the tasks
    with, up to the first singular one; None for numpy throughout (a backend
    gets it from :func:`kernel_module` at construction).
    """
    marginal = covariance == "marginal"
    n = mean.shape[0]
    if compiled is not None:
        X = np.empty((n, n + 1))  # the kernel fills it with [Σ | μ]
        done, prior_scale, packed = compiled.run(X, mean, cov, constraints, marginal, rcond)
        if done == len(constraints):
            return compiled_result(X, packed, constraints, cond_threshold, solver_name)
        steps = [ConditioningStep(1.0, False) if p is None else ConditioningStep.packed(p) for p in packed]
    else:
        X = augment(mean, cov)
        done, prior_scale, steps = 0, float(cov.diagonal().max(initial=0.0)), []
    rest = constraints[done:]
    last = len(rest) - 1
    # Pivots below rcond × the task's own scale under the *original* prior count as singular;
    # the last task's covariance update waits until the covariance is read.
    steps += [condition_augmented(X, c.A, c.b, c.cov, marginal, rcond,
                                  rcond * task_scale(c.A, c.cov, prior_scale), i == last)
              for i, c in enumerate(rest)]
    return _result(X, steps, constraints, cond_threshold, solver_name)


def compiled_result(X: np.ndarray, packed: Sequence[Any], constraints: Sequence[SoftConstraint],
                    cond_threshold: float, solver_name: str) -> SolveResult:
    """The result of a cascade the compiled kernel ran through every task: ``X = [Σ | μ]`` as it left it,
    ``packed`` its per-task records (``ConditioningStep.packed``, unpacked only when the diagnostics are
    read)."""
    return _result(X, packed, constraints, cond_threshold, solver_name, True)


def _result(X: np.ndarray, steps: Sequence[Any], constraints: Sequence[SoftConstraint], cond_threshold: float,
            solver_name: str, packed: bool = False) -> SolveResult:
    """The lazy :class:`SolveResult` of a cascade: the mean now, the covariance and diagnostics when read."""
    n = X.shape[0]
    mean = X[:, n].copy()

    def covariance() -> np.ndarray:
        if steps and not packed:
            steps[-1].finish(X)  # a packed step has nothing deferred
        return split(X)[1]

    def diagnostics() -> list[TaskDiagnostics]:
        sts = [ConditioningStep(1.0, False) if p is None else ConditioningStep.packed(p) for p in steps] \
            if packed else steps
        return [
            TaskDiagnostics(
                name=c.name,
                condition_number=st.condition_number,
                incompatible=bool(st.singular or not (st.condition_number <= cond_threshold)
                                  or demands_the_impossible(c)),
                residual=float(np.linalg.norm(c.A @ mean - c.b)),
                hard=c.hard,
            )
            for c, st in zip(constraints, sts)
        ]

    return SolveResult(mean, covariance, diagnostics, solver_name)


def kernel_module(solver: str, kernel: Any) -> ModuleType | None:
    """The compiled kernel for the ``kernel`` option ("auto", "compiled", "numpy"), or None for numpy."""
    option_choice(solver, "kernel", kernel, KERNELS)
    if kernel == "compiled" and COMPILED is None:
        why = ("WBC_KERNEL=numpy is set" if os.environ.get("WBC_KERNEL") == "numpy"
               else "wbc._cascade was not built (no C compiler at install time?); reinstall with one, or use "
                    "kernel='numpy'")
        raise ConfigError(f"solver {solver!r}: kernel='compiled' is not available: {why}")
    return None if kernel == "numpy" else COMPILED
