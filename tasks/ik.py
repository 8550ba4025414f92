"""Tasks at the velocity level (differential IK, :mod:`wbc.ik`): first-order soft constraints ``J v ≈ ẋ*``.

On coordinates ``x`` with Jacobian ``J`` (``ẋ = J v``, :mod:`tasks.coordinates`),

    A = J,   b = ẋ*(t) + α (x*(t) − x)/dt,   Σ (in (m/s)²),

with ``α ∈ (0, 1]`` the fraction of the error one step removes (``α = 1``: the
linearised error is gone after one step, pink's and mink's ``gain``).  A
constant ``α`` makes the convergence per step independent of ``dt``: with an
exact, unlimited solve the error shrinks by ``1 − α`` per step to first order.

* :class:`VelocityTask` on any :class:`~tasks.coordinates.Coordinates`;
  :class:`FrameVelocityTask`, :class:`CoMVelocityTask`;
* :class:`ProMPVelocityTask`: a ProMP's mean ``μ_x(t)``, ``μ_ẋ(t)`` as the target and its velocity, and by
  default the ProMP's velocity covariance ``Σ_ẋẋ(t)`` as the task's (the demonstrations' spread sets the
  priority, as Sec. III does at the acceleration level);
* :func:`velocity_task`: the same from an acceleration-level task: a :class:`~tasks.expert.PDTask`
  (its coordinates, target and target velocity; ``ExpertPDTask``, ``CoMPDTask``) or a
  :class:`~tasks.promp_tasks.ProMPTask` whose policy has a ``promp`` (its coordinates, ProMP, start, end);
* :class:`PostureVelocityPrior`: ``N(β (q* ⊖ q)/dt, Σ)`` as the prior over ``v``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from wbc import Gaussian, SoftConstraint
from wbc.errors import ConfigError, InputError
from wbc.robot import RobotModel
from wbc.validation import as_covariance, as_vector

from .coordinates import CoMCoordinates, Coordinates, FrameCoordinates
from .expert import PDTask, _Timed
from .promp_tasks import ProMPTask

__all__ = ["CoMVelocityTask", "FrameVelocityTask", "PostureVelocityPrior", "ProMPVelocityTask", "VelocityTask",
           "velocity_task"]

TargetSpec = ArrayLike | Callable[[float], ArrayLike]


def _fraction(value: Any, name: str, allow_zero: bool = False) -> float:
    ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool) and (
        (0 <= value <= 1) if allow_zero else (0 < value <= 1))
    if not ok:
        raise ConfigError(f"{name} must be a number in {'[0, 1]' if allow_zero else '(0, 1]'} (a fraction of the "
                          f"error removed per step), got {value!r}")
    return float(value)


class VelocityTask:
    """``J v ≈ ẋ*(t) + α (x*(t) − x)/dt`` on ``coordinates`` with covariance ``cov`` ((m/s)²).

    ``target``: x* (d,) in the coordinates' units (m), or a function of time; ``target_velocity``:
    the feed-forward ẋ* (d,) per second (default 0); ``gain``: α ∈ (0, 1]; ``cov``: scalar, (d,) or
    (d, d) — against the prior's ``Σ_v`` it sets how precisely the task is met (``1e-6`` with the
    default ``N(0, I)`` prior: to 1e-6 relative).
    """

    def __init__(self, coordinates: Coordinates, target: TargetSpec, gain: float = 1.0, cov: ArrayLike = 1e-6,
                 name: str = "velocity_task", target_velocity: TargetSpec | None = None):
        self.coordinates = coordinates
        self.name = name
        d = coordinates.dim
        self.gain = _fraction(gain, f"task {name!r} gain")
        self.target = _Timed(target, lambda v: coordinates.check_target(v, f"task {name!r} target"))
        self.target_velocity = _Timed(np.zeros(d) if target_velocity is None else target_velocity,
                                      lambda v: as_vector(v, f"task {name!r} target velocity", d))
        self._cov = np.array(as_covariance(cov, f"task {name!r} cov", d))
        self._cov.flags.writeable = False

    @property
    def dim(self) -> int:
        return self.coordinates.dim

    def velocity_constraint(self, robot: RobotModel, q: np.ndarray, t: float, dt: float) -> SoftConstraint:
        x, J, _ = self.coordinates.terms(robot, q, np.zeros(robot.nv))
        b = self.target_velocity(t) + (self.gain / dt) * self.coordinates.difference(self.target(t), x)
        return SoftConstraint.from_validated(J, b, self._cov, self.name)

    def error(self, robot: RobotModel, q: np.ndarray, t: float) -> np.ndarray:
        """``x − x*`` (m)."""
        return -self.coordinates.difference(self.target(t), self.coordinates.position(robot, q))


class FrameVelocityTask(VelocityTask):
    """A :class:`VelocityTask` on position coordinates ``coords`` of ``frame`` (named ``<frame>_ik``)."""

    def __init__(self, robot: RobotModel, frame: str, target: TargetSpec, gain: float = 1.0, cov: ArrayLike = 1e-6,
                 coords: str | Sequence[int] = "xyz", name: str | None = None,
                 target_velocity: TargetSpec | None = None):
        super().__init__(FrameCoordinates(robot, frame, coords), target, gain, cov, name or f"{frame}_ik",
                         target_velocity)


class CoMVelocityTask(VelocityTask):
    """A :class:`VelocityTask` on the centre of mass."""

    def __init__(self, target: TargetSpec, gain: float = 1.0, cov: ArrayLike = 1e-6,
                 coords: str | Sequence[int] = (0, 1, 2), name: str = "com_ik",
                 target_velocity: TargetSpec | None = None):
        super().__init__(CoMCoordinates(coords), target, gain, cov, name, target_velocity)


class ProMPVelocityTask:
    """``J v ≈ μ_ẋ(τ) + α (μ_x(τ) − x)/dt``, ``τ = t − start``, ``μ_y = [μ_x, μ_ẋ]`` the ProMP's mean
    (Eq. 2).

    ``promp``: a :class:`wbc.promp.ProMP` (or anything with ``mean(t)``, ``cov(t)``, ``duration``) over the
    ``d`` coordinates; ``cov``: ``"promp"`` (default) for its velocity marginal ``Σ_ẋẋ(τ)`` ((m/s)², the
    lower-right block of ``Σ_y(τ)``), or a fixed covariance.  Inactive (None) before ``start`` and from
    ``end`` on; after the ProMP's duration it holds the last mean position (``μ_ẋ`` taken as 0).
    """

    def __init__(self, coordinates: Coordinates, promp: Any, gain: float = 1.0, cov: ArrayLike | str = "promp",
                 name: str = "promp_ik", start: float = 0.0, end: float | None = None):
        for attr in ("mean", "cov", "duration"):
            if not hasattr(promp, attr):
                raise ConfigError(f"task {name!r}: promp must have mean(t), cov(t) and duration (a wbc.promp.ProMP), "
                                  f"got {type(promp).__name__}")
        d = coordinates.dim
        if np.shape(promp.mean(0.0)) != (2 * d,):
            raise InputError(f"task {name!r}: the ProMP has {np.shape(promp.mean(0.0))[0] // 2} dimensions, "
                             f"{coordinates.label} has {d}")
        self.coordinates, self.promp, self.name = coordinates, promp, name
        self.gain = _fraction(gain, f"task {name!r} gain")
        self.start = float(start)
        self.end = None if end is None else float(end)
        self._cov = None
        if not (isinstance(cov, str) and cov == "promp"):
            self._cov = np.array(as_covariance(cov, f"task {name!r} cov", d))
            self._cov.flags.writeable = False

    @property
    def dim(self) -> int:
        return self.coordinates.dim

    def _active(self, t: float) -> bool:
        return t >= self.start and (self.end is None or t < self.end)

    def velocity_constraint(self, robot: RobotModel, q: np.ndarray, t: float, dt: float) -> SoftConstraint | None:
        if not self._active(t):
            return None
        d, tau = self.dim, t - self.start
        past = tau > self.promp.duration
        tau = min(tau, self.promp.duration)
        y = self.promp.mean(tau)
        x, J, _ = self.coordinates.terms(robot, q, np.zeros(robot.nv))
        b = (self.gain / dt) * (y[:d] - x)
        if not past:
            b = b + y[d:]
        cov = self._cov if self._cov is not None else self.promp.cov(tau)[d:, d:]
        return SoftConstraint(J, b, cov, self.name)

    def error(self, robot: RobotModel, q: np.ndarray, t: float) -> np.ndarray | None:
        """``x − μ_x(t − start)`` (m); None when inactive."""
        if not self._active(t):
            return None
        tau = min(t - self.start, self.promp.duration)
        return self.coordinates.position(robot, q) - self.promp.mean(tau)[:self.dim]


def velocity_task(task: PDTask | ProMPTask, gain: float = 1.0,
                  cov: ArrayLike | None = None) -> VelocityTask | ProMPVelocityTask:
    """The first-order form of an acceleration-level task.

    A :class:`~tasks.expert.PDTask`: the same coordinates, target ``x*(t)``, target velocity and name; the
    PD's gains (1/s², 1/s) and covariance ((m/s²)²) have no first-order meaning and are replaced by
    ``gain`` α and ``cov`` ((m/s)², default 1e-6).  A :class:`~tasks.promp_tasks.ProMPTask` whose policy
    has a ``promp``: a :class:`ProMPVelocityTask` with its coordinates, ProMP, start, end and name
    (``cov`` default: the ProMP's velocity covariance).
    """
    if isinstance(task, PDTask):
        return VelocityTask(task.coordinates, task.target, gain, 1e-6 if cov is None else cov, task.name,
                            task.target_velocity)
    if isinstance(task, ProMPTask):
        promp = getattr(task.policy, "promp", None)
        if promp is None:
            raise ConfigError(f"velocity_task: the policy of task {task.name!r} ({type(task.policy).__name__}) has "
                              "no promp: a first-order form needs the ProMP's mean and covariance")
        return ProMPVelocityTask(task.coordinates, promp, gain, "promp" if cov is None else cov, task.name,
                                 task.start, task.end)
    raise ConfigError(f"velocity_task takes a tasks.PDTask (ExpertPDTask, CoMPDTask) or a tasks.ProMPTask, "
                      f"got {type(task).__name__}")


class PostureVelocityPrior:
    """``N(β (q* ⊖ q)/dt, Σ)`` as the prior over ``v``: the joints no task asks for drift back to
    ``q*`` at a fraction ``β ∈ [0, 1]`` per step (0: ``N(0, Σ)``, the least motion).  ``q*`` has ``nq``
    entries; on a free base ``q* ⊖ q`` is the robot's ``difference``.  ``cov`` (rad/s)²: scalar, (nv,)
    or (nv, nv)."""

    def __init__(self, target: ArrayLike, gain: float = 0.1, cov: ArrayLike = 1.0, name: str = "posture_ik"):
        self.target = np.array(as_vector(target, "posture target"))
        self.target.flags.writeable = False
        self.gain = _fraction(gain, f"prior {name!r} gain", allow_zero=True)
        self.name = name
        self._cov_spec = cov
        self._cov: np.ndarray | None = None

    def velocity_prior(self, robot: RobotModel, q: np.ndarray, t: float, dt: float) -> Gaussian:
        if self.target.shape[0] != robot.nq:
            raise InputError(f"prior {self.name!r}: the target has {self.target.shape[0]} entries, the robot "
                             f"{robot.nq} coordinates")
        if self._cov is None or self._cov.shape[0] != robot.nv:
            self._cov = np.array(as_covariance(self._cov_spec, f"prior {self.name!r} cov", robot.nv))
            self._cov.flags.writeable = False
        if robot.nq == robot.nv:
            dq = self.target - q
        else:
            difference = getattr(robot, "difference", None)
            if difference is None:
                raise InputError(f"prior {self.name!r}: nq ≠ nv needs a robot with difference(q0, q1)")
            dq = difference(q, self.target)
        return Gaussian.from_validated((self.gain / dt) * dq, self._cov)
