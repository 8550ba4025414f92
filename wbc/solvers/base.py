"""What every solver backend shares: the result record, input checks, capabilities, options.

A backend combines a joint-space prior ``N(μ_q, Σ_q)`` with soft constraints
``A_i q̈ ≈ b_i`` (``b_i ~ N(b_i, Σ_x,i)``), highest priority first, into one
Gaussian over ``q̈`` plus per-task diagnostics.  What else a backend takes per
step it declares, and the controller asks the declaration, never the name:

* ``accepts_limits`` (class attribute): ``solve`` takes ``lb ≤ q̈ ≤ ub`` and
  ``G q̈ ≤ h`` as the keywords ``lb, ub, G, h`` or as ``limits=``
  :class:`wbc.problem.Limits` (:func:`limits_of` reads either);
* ``needs_mass_matrix`` (a property: it may depend on the options):
  ``solve`` needs ``mass_matrix=M`` at every step.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike

from ..constraints import SoftConstraint
from ..errors import ConfigError, InputError, ShapeError
from ..gaussian import Gaussian
from ..problem import Limits

#: Default threshold on cond(Σx + J Σq Jᵀ) past which a task is flagged incompatible (Sec. III-C).
DEFAULT_COND_THRESHOLD = 1e10


@dataclass(frozen=True, slots=True)
class TaskDiagnostics:
    """What a solve learned about one task.

    ``condition_number``: of the matrix the backend inverted for this task —
    ``Σx + J Σq Jᵀ`` with the prior as updated by the tasks above (``bayes``,
    ``damped``, ``qp``), or ``X Xᵀ`` with ``X`` the task projected into the
    null space of the tasks above (``strict``, ``hqp``).  ``incompatible``:
    the task cannot be met together with the ones above it (condition past the
    threshold, or a hard task left with a residual).  ``residual``: the norm of
    ``A q̈ − b`` at the returned mean.  ``demand_met``: the fraction of the
    task's unlimited change ``A(μ − μ_q)`` that survived the limits (1 when no
    limit cut it; :mod:`wbc.solvers.limited`); ``limited``: the limits cut it
    below the backend's ``demand_threshold``.
    """

    name: str
    condition_number: float
    incompatible: bool
    residual: float
    hard: bool
    demand_met: float = 1.0
    limited: bool = False

    def as_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "condition_number": self.condition_number,
            "incompatible": self.incompatible,
            "residual": self.residual,
            "hard": self.hard,
            "demand_met": self.demand_met,
            "limited": self.limited,
        }


class SolveResult:
    """The combined Gaussian over ``q̈`` and per-task diagnostics (highest priority first).

    ``cov`` and ``diagnostics`` may be handed over as callables; they are then
    evaluated on first access, so that a control loop that commands the mean
    and never reads them does not pay for the last covariance update or the
    residuals.
    """

    __slots__ = ("mean", "solver", "info", "_cov", "_diagnostics")

    def __init__(
        self,
        mean: np.ndarray,
        cov: "np.ndarray | Callable[[], np.ndarray]",
        diagnostics: "tuple[TaskDiagnostics, ...] | Callable[[], tuple[TaskDiagnostics, ...]]",
        solver: str,
        info: dict[str, Any] | None = None,
    ):
        self.mean = mean
        self._cov = cov
        self.solver = solver
        self.info = {} if info is None else info
        self._diagnostics = diagnostics

    @property
    def cov(self) -> np.ndarray:
        """The combined covariance over ``q̈``, (rad/s²)²."""
        c = self._cov
        if callable(c):
            c = self._cov = c()
        return c

    @cov.setter
    def cov(self, value: np.ndarray) -> None:
        self._cov = value

    @property
    def diagnostics(self) -> tuple[TaskDiagnostics, ...]:
        d = self._diagnostics
        if callable(d):
            d = self._diagnostics = tuple(d())
        return d

    @property
    def gaussian(self) -> Gaussian:
        return Gaussian.from_validated(self.mean, self.cov)

    @property
    def incompatible(self) -> tuple[str, ...]:
        """Names of the tasks flagged incompatible."""
        return tuple(d.name for d in self.diagnostics if d.incompatible)

    @property
    def limited(self) -> tuple[str, ...]:
        """Names of the tasks whose demand the limits cut (``TaskDiagnostics.limited``)."""
        return tuple(d.name for d in self.diagnostics if d.limited)

    def status(self) -> str:
        """A table of every task's residual, condition number and flag (cf. placo's ``dump_status``)."""
        lines = [f"solver {self.solver}: {len(self.diagnostics)} task(s)"]
        lines.append(f"  {'task':<20} {'kind':<5} {'residual':>11} {'cond':>11} {'met':>5}  flag")
        for d in self.diagnostics:
            flags = [f for f, on in (("INCOMPATIBLE", d.incompatible), ("LIMITED", d.limited)) if on]
            kind = "hard" if d.hard else "soft"
            lines.append(f"  {d.name:<20} {kind:<5} {d.residual:11.3e} {d.condition_number:11.3e} "
                         f"{d.demand_met:5.2f}  {' '.join(flags)}")
        return "\n".join(lines)

    def __repr__(self) -> str:
        return f"SolveResult(solver={self.solver!r}, n={self.mean.shape[0]})"


def check_problem(prior: Gaussian, constraints: Sequence[SoftConstraint]) -> int:
    """Check types and that every constraint acts on the prior's ``n``; returns ``n``."""
    if not isinstance(prior, Gaussian):
        raise InputError(f"prior must be a wbc.Gaussian, got {type(prior).__name__}")
    if constraints.__class__ is not list and (isinstance(constraints, SoftConstraint)
                                              or not isinstance(constraints, Sequence)):
        raise InputError(
            "constraints must be a list or tuple of wbc.SoftConstraint (highest priority first), "
            f"got {type(constraints).__name__}"
        )
    n = prior.dim
    for i, c in enumerate(constraints):
        if not isinstance(c, SoftConstraint):
            raise InputError(f"constraint {i} must be a wbc.SoftConstraint, got {type(c).__name__}")
        if c.dim != n:
            raise ShapeError(f"constraint {c.name!r} has A with {c.dim} columns but the prior is over {n} joints")
    return n


class Solver(ABC):
    """A backend: ``solve(prior, constraints, **per_step) -> SolveResult``.

    Subclasses declare ``name`` and ``options`` (option name → default), and
    what they take per step (module docstring); the constructor rejects
    unknown options and lists the valid ones.
    """

    name: ClassVar[str]
    options: ClassVar[dict[str, Any]]
    #: Whether ``solve`` takes limits (``lb, ub, G, h`` or ``limits=``).
    accepts_limits: ClassVar[bool] = False

    def __init__(self, **options: Any):
        unknown = sorted(set(options) - set(self.options))
        if unknown:
            raise ConfigError(
                f"solver {self.name!r} has no option {', '.join(map(repr, unknown))}; "
                f"valid options: {', '.join(sorted(self.options)) or '(none)'}"
            )
        self.config: dict[str, Any] = {**self.options, **options}
        self._check_options()

    @property
    def needs_mass_matrix(self) -> bool:
        """Whether ``solve`` needs ``mass_matrix=M`` (kg·m²) at every step."""
        return False

    def _check_options(self) -> None:
        """Validate ``self.config``; subclasses extend."""
        thr = self.config.get("cond_threshold")
        if thr is not None and not (isinstance(thr, (int, float, np.integer, np.floating))
                                    and not isinstance(thr, (bool, np.bool_)) and thr > 1):
            raise ConfigError(f"solver {self.name!r}: cond_threshold must be a number > 1, got {thr!r}")

    def _reject(self, per_step: dict[str, Any], takes: Sequence[str] = ()) -> None:
        """:class:`ConfigError` naming the per-step keywords this backend does not take."""
        if not per_step:
            return
        what = f"only {', '.join(takes)}" if takes else "no keywords"
        hint = ""
        if not self.accepts_limits and set(per_step) & {"lb", "ub", "G", "h", "limits"}:
            hint = "; limits need a backend that accepts them (wbc.solvers.limit_backends() lists them)"
        raise ConfigError(f"solver {self.name!r} takes {what} per step, got {', '.join(sorted(per_step))}{hint}")

    @abstractmethod
    def solve(self, prior: Gaussian, constraints: Sequence[SoftConstraint], **per_step: Any) -> SolveResult:
        """Combine ``prior`` and ``constraints`` (highest priority first)."""

    def __repr__(self) -> str:
        opts = ", ".join(f"{k}={v!r}" for k, v in self.config.items())
        return f"{type(self).__name__}({opts})"


def no_limits(lb: Any, ub: Any, G: Any, h: Any, limits: Any) -> bool:
    """Whether none of the limit keywords was given (the unlimited fast path)."""
    return limits is None and lb is None and ub is None and G is None and h is None


def limits_of(n: int, lb: ArrayLike | None = None, ub: ArrayLike | None = None, G: ArrayLike | None = None,
              h: ArrayLike | None = None, limits: Limits | None = None) -> Limits:
    """The per-step limits of a backend that accepts them: ``limits=`` or the keywords ``lb, ub, G, h``
    (not both), validated for ``n`` joints (:meth:`Limits.checked`)."""
    if limits is None:
        if lb is None and ub is None and G is None and h is None:
            return Limits.from_validated(n, None, None, None, None)  # nothing to check
        return Limits.checked(n, lb, ub, G, h)
    if not isinstance(limits, Limits):
        raise InputError(f"limits must be a wbc.Limits, got {type(limits).__name__}")
    if not (lb is None and ub is None and G is None and h is None):
        raise InputError("give the limits either as limits=Limits(...) or as lb, ub, G, h, not both")
    if limits.n == n:  # validated (or promised) for these joints
        return limits
    if limits.n is not None:
        raise InputError(f"the limits are for {limits.n} joints, the problem has {n}")
    return Limits.checked(n, limits.lb, limits.ub, limits.G, limits.h)


def option_choice(solver: str, key: str, value: Any, valid: Sequence[str]) -> str:
    """Check that a string option is one of ``valid``."""
    if value not in valid:
        raise ConfigError(f"solver {solver!r}: {key} must be one of {', '.join(map(repr, valid))}, got {value!r}")
    return value


def option_positive(solver: str, key: str, value: Any, allow_zero: bool = False) -> float:
    """Check that a numeric option is positive (or non-negative)."""
    ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))
    ok = ok and bool(np.isfinite(value))
    ok = ok and (value >= 0 if allow_zero else value > 0)
    if not ok:
        raise ConfigError(f"solver {solver!r}: {key} must be a {'non-negative' if allow_zero else 'positive'} number, got {value!r}")
    return float(value)


def demands_the_impossible(c: SoftConstraint) -> bool:
    """Whether a row of the task's ``A`` is zero (below ``1e-12 max(1, |A|∞)``) while its ``b`` is not
    (above ``1e-12 (1 + |b|∞)``): no ``q̈`` can move that row, so its demand cannot be met — a soft task
    flagged incompatible although ``Σx + J Σq Jᵀ`` is well conditioned (``Σx`` bounds it)."""
    A, b = c.A, c.b
    if A.shape[0] == 0:
        return False
    scale = max(1.0, float(np.abs(A).max(initial=0.0)))
    dead = np.abs(A).max(axis=1, initial=0.0) <= 1e-12 * scale
    if not dead.any():
        return False
    return bool((np.abs(b[dead]) > 1e-12 * (1.0 + float(np.abs(b).max()))).any())


def hard_residual_tol(c: SoftConstraint, x: np.ndarray, rtol: float = 1e-6) -> float:
    """Tolerance under which a hard task counts as met: relative to ``|A| |x| + |b|``."""
    scale = float(np.abs(c.A).max(initial=0.0)) * float(np.abs(x).max(initial=0.0)) + float(np.abs(c.b).max(initial=0.0))
    return rtol * max(scale, 1.0)
