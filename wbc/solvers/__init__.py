"""Solver backends and the factory that picks one by name.

``make_solver(name, **options)``; ``name`` is one of :data:`SOLVERS`:

* ``bayes``  — the recursive Bayesian cascade, Eq. 7–9 (:mod:`.bayes`)
* ``qp``     — Eq. 13 as one QP through qpsolvers (:mod:`.qp`)
* ``strict`` — null-space projection hierarchy, Σx → 0, Table I weightings (:mod:`.strict`)
* ``damped`` — Σq = I, Σx = λI, damped least squares (:mod:`.damped`)
* ``hqp``    — lexicographic hierarchy of QPs with inequalities (:mod:`.hqp`)
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

from ..errors import UnknownNameError
from .base import SolveResult, Solver, TaskDiagnostics

#: name → (module, class), imported on first use.
SOLVERS: dict[str, tuple[str, str]] = {
    "bayes": (".bayes", "BayesSolver"),
    "qp": (".qp", "QPSolver"),
    "strict": (".strict", "StrictSolver"),
    "damped": (".damped", "DampedSolver"),
    "hqp": (".hqp", "HQPSolver"),
}


def register(name: str, module: str, cls: str) -> None:
    """Add a backend from outside ``wbc`` (an absolute module path), e.g. an external peer."""
    SOLVERS[name] = (module, cls)


def solver_class(name: str) -> type[Solver]:
    """The backend class registered under ``name``."""
    if name not in SOLVERS:
        raise UnknownNameError("solver", name, SOLVERS)
    module, cls = SOLVERS[name]
    return getattr(import_module(module, __name__), cls)


def make_solver(name: str, **options: Any) -> Solver:
    """A solver backend by name, with its options as keywords.

    Unknown names and options raise :class:`wbc.errors.ConfigError` listing
    the valid ones.
    """
    return solver_class(name)(**options)


__all__ = ["SOLVERS", "SolveResult", "Solver", "TaskDiagnostics", "make_solver", "register", "solver_class"]
