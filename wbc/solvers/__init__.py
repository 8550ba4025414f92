"""Solver backends and the factory that picks one by name.

``make_solver(name, **options)``; ``name`` is one of :data:`SOLVERS`:

* ``bayes``  — the recursive Bayesian cascade, Eq. 7–9 (:mod:`.bayes`)
* ``qp``     — Eq. 13 as one QP through qpsolvers (:mod:`.qp`)
* ``strict`` — null-space projection hierarchy, Σx → 0, Table I weightings (:mod:`.strict`)
* ``damped`` — Σq = I, Σx = λI, damped least squares (:mod:`.damped`)
* ``hqp``    — lexicographic hierarchy of QPs with inequalities (:mod:`.hqp`)

Shared by several backends: :mod:`.cascade` (Eq. 7–9 task after task, the
compiled kernel), :mod:`.hierarchy` (what the strict hierarchies keep),
:mod:`.qp_backends` (the QP solvers), :mod:`.optimality` and
:mod:`.infeasibility` (checks after a QP solve).  A backend declares what it
takes per step (``accepts_limits``, ``needs_mass_matrix``: :mod:`.base`).
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

from ..errors import ConfigError, UnknownNameError
from .base import Solver, SolveResult, TaskDiagnostics

#: The built-in backends: name → (module, class), imported on first use.
BUILTIN: dict[str, tuple[str, str]] = {
    "bayes": (".bayes", "BayesSolver"),
    "qp": (".qp", "QPSolver"),
    "strict": (".strict", "StrictSolver"),
    "damped": (".damped", "DampedSolver"),
    "hqp": (".hqp", "HQPSolver"),
}
#: Every registered backend: the built-ins and those added by :func:`register`.
SOLVERS: dict[str, tuple[str, str]] = dict(BUILTIN)


def register(name: str, module: str, cls: str) -> None:
    """Add a backend from outside ``wbc`` (``module`` an absolute module path), e.g. an external peer.

    The class is imported on first use.  A built-in name cannot be replaced, and
    a name already registered for another class cannot be taken over
    (:class:`~wbc.errors.ConfigError`); registering the same class again is a no-op.
    """
    if not all(isinstance(x, str) and x for x in (name, module, cls)):
        raise ConfigError(f"register(name, module, cls) takes three non-empty strings, got {name!r}, {module!r}, {cls!r}")
    if name in BUILTIN:
        raise ConfigError(f"solver {name!r} is a built-in backend and cannot be replaced; register yours under another name")
    if module.startswith("."):
        raise ConfigError(f"register: module must be an absolute module path, got {module!r}")
    if SOLVERS.get(name, (module, cls)) != (module, cls):
        raise ConfigError(f"solver {name!r} is already registered as {':'.join(SOLVERS[name])}; choose another name")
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


def limit_backends() -> list[str]:
    """The built-in backends whose ``solve`` accepts limits (``Solver.accepts_limits``)."""
    return [name for name in BUILTIN if solver_class(name).accepts_limits]


__all__ = ["BUILTIN", "SOLVERS", "SolveResult", "Solver", "TaskDiagnostics", "limit_backends", "make_solver",
           "register", "solver_class"]
