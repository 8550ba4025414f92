"""Collision avoidance on ``q̈``: a velocity damper on each pair's distance (a limit source), and a soft
repulsive task for a controller without limits.

Both read the distances from a *distance source* — :class:`robots.collision.CollisionScene`, or anything with
a ``robot`` and ``distances(q, qd, jacobians=True)`` that gives ``distance`` (P,) m, ``jacobian`` (P, nv) with
``ḋ = J_d q̇`` and ``pairs`` (:class:`DistanceSource`) — so that ``tasks`` stays beside ``robots``::

    from robots.collision import CollisionScene, Sphere
    from tasks.collision import CollisionLimits
    scene = CollisionScene(robot, [Sphere((0.5, 0.0, 0.6), 0.1)])      # every link against the sphere
    ctl = WholeBodyController(robot, prior, tasks, "qp", limits=["robot", CollisionLimits(scene, d_safe=0.02)])

The damper (:class:`CollisionLimits`).  A pair is *active* when ``d < d_act`` (the activation distance).  Over
one control period ``dt`` and a horizon ``h`` (s), the rate of the distance after the step may not shrink the
gap to ``d_safe`` faster than over the horizon — the form of the joint limits' position damper
(:mod:`wbc.joint_limits`) with ``d − d_safe`` in place of ``q − lo``::

    ḋ + dt d̈ ≥ −(d − d_safe)/h,   d̈ = J_d q̈ + J̇_d q̇
    →   −J_d q̈ ≤ (ḋ + (d − d_safe)/h)/dt                          (one row G q̈ ≤ h per active pair)

(``ḋ = J_d q̇``; the drift ``J̇_d q̇`` is left out, see below).  Why ``d`` stays above ``d_safe``: with
``e = d − d_safe`` and the position advanced with the new rate (semi-implicit Euler, pybullet's), ``e' = e +
dt ḋ' ≥ e (1 − dt/h)``: the gap shrinks at most by the factor ``1 − dt/h`` per step and never changes sign if
``h ≥ dt``.  Under the exact integration of a held ``q̈`` (``robots.KinematicPlant``), ``e' = e + dt (ḋ +
ḋ')/2``, and the same induction gives ``e' ≥ e (1 − c (2 − c)/(2 (1 − c)))``, ``c = dt/h``, positive for
``c < 2 − √2``: hence the rule **h ≥ 2 dt**.  Both to first order in the step: ``d`` is linearised over one
period (an error ``O(dt² |q̇|² κ)`` per step, ``κ`` the curvature of ``d``, corrected at the next step since
``d`` is measured afresh).  Leaving out the drift makes the rate after the step wrong by ``dt δ`` (``δ`` the
size of ``J̇_d q̇``, m/s²); the gap then settles no lower than ``e ≥ −h dt δ`` (0.1 mm for ``h`` = 0.1 s,
``dt`` = 1 ms, ``δ`` = 1 m/s²).

Braking capacity and the horizon.  The rows hold only if the robot can brake as fast as they ask.  Inside the
zone the damper keeps ``|ḋ| ≤ e/h`` and asks a deceleration of at most ``e/h² ≤ (d_act − d_safe)/h²``; a pair
that enters the zone at approach speed ``v`` is asked at once for ``(v − (d_act − d_safe)/h)/dt``, which is no
demand at all while ``v ≤ (d_act − d_safe)/h``.  So for a robot that can decelerate by ``braking`` (m/s²)
along a normal, the default horizon is ``h = max(2 dt, √((d_act − d_safe)/braking))``, and approach speeds up
to ``(d_act − d_safe)/h`` enter the zone without a jump (defaults: ``d_act − d_safe`` = 0.1 m, ``braking`` =
10 m/s², ``h`` = 0.1 s, 1 m/s).  The rows are inequalities beside the torque rows of the joint limits: where
they cannot hold together with the joints' state bounds (velocity, position dampers), the controller widens
those bounds (``wbc.controller``, ``widen_bounds``); where they cannot hold with the torque limits — a pair
approaching faster than the robot can brake — the step raises :class:`wbc.errors.InfeasibleError`, which the
horizon rule above is there to avoid.

The soft task (:class:`CollisionAvoidanceTask`): for backends that take no limits, or as a preference beside
the hard rows.  Each pair is one row of ``A q̈ ≈ b`` with ``A = J_d`` and a repulsive spring-damper on the
distance while it is inside the zone, zero rows outside (``0 q̈ ≈ 0``: no information)::

    d̈_des = kp (d_act − d) − kd ḋ    for d < d_act,      Σ = σ² I   ((m/s²)²)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Protocol

import numpy as np

from wbc import SoftConstraint
from wbc.errors import ConfigError, InputError
from wbc.problem import Limits
from wbc.robot import RobotModel

from .base import ConstraintTask

__all__ = ["CollisionAvoidanceTask", "CollisionLimits", "DistanceSource"]


class DistanceSource(Protocol):
    """What the collision constraints read (:class:`robots.collision.CollisionScene` is one)."""

    robot: Any

    def distances(self, q: np.ndarray, qd: np.ndarray | None = None, *, jacobians: bool = True) -> Any:
        """An object with ``pairs`` (P names), ``distance`` (P,) m, ``jacobian`` (P, nv), ``rate`` (P,) m/s."""
        ...


def _metres(x: object, name: str, *, positive: bool = False) -> float:
    try:
        v = float(x)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise InputError(f"collision: {name} must be a number, got {x!r}") from None
    if not math.isfinite(v) or v < 0 or (positive and v == 0):
        raise InputError(f"collision: {name} must be a finite number {'>' if positive else '≥'} 0, got {x!r}")
    return v


def _check_source(scene: object) -> None:
    if not (callable(getattr(scene, "distances", None)) and hasattr(scene, "robot")):
        raise ConfigError(f"collision: the scene must have a robot and distances(q, qd) (robots.collision."
                          f"CollisionScene), got {type(scene).__name__}")


def _check_robot(scene: DistanceSource, robot: RobotModel, what: str) -> None:
    if robot is not scene.robot:
        raise InputError(f"{what}: the collision scene was built for robot {getattr(scene.robot, 'name', '?')!r}, "
                         f"the controller gave {getattr(robot, 'name', type(robot).__name__)!r}; build the scene "
                         "from the controller's robot")


@dataclass
class CollisionLimits:
    """The velocity damper on every active pair's distance, as inequality rows on ``q̈`` (module docstring).

    A limit source like :class:`wbc.joint_limits.JointLimits`: ``limits(robot, q, qd) -> Limits``; give it to
    ``WholeBodyController(..., limits=["robot", CollisionLimits(scene)])`` beside the joints' limits (the
    list is their intersection, :class:`wbc.limit_set.LimitSet`).  Every backend that accepts limits takes it
    (``qp``, ``hqp`` as inequalities; ``bayes``, ``damped``, ``strict`` through their limit stage).

    ``d_safe`` (m, ≥ 0): the distance the pairs keep; ``activation`` (m, > ``d_safe``): pairs closer than it
    have a row (default ``d_safe + 0.1``); ``horizon`` (s, ≥ 2 ``dt``; default from ``braking``, m/s²);
    ``dt`` (s): the control period, None leaves it to the controller.
    """

    scene: Any
    d_safe: float = 0.02
    activation: float | None = None
    horizon: float | None = None
    braking: float = 10.0
    dt: float | None = None
    name: str = "collision"
    _h: float | None = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        _check_source(self.scene)
        self.d_safe = _metres(self.d_safe, "d_safe")
        self.activation = self.d_safe + 0.1 if self.activation is None else _metres(self.activation, "activation")
        if not self.activation > self.d_safe:
            raise InputError(f"collision: activation {self.activation} m must be > d_safe {self.d_safe} m")
        self.braking = _metres(self.braking, "braking (m/s²)", positive=True)
        if self.dt is not None:
            self.dt = _metres(self.dt, "dt (s)", positive=True)
        if self.horizon is not None:
            self.horizon = _metres(self.horizon, "horizon (s)", positive=True)
        if self.dt is not None:
            h = self.horizon if self.horizon is not None else max(
                2.0 * self.dt, math.sqrt((self.activation - self.d_safe) / self.braking))
            if h < 2.0 * self.dt:
                raise InputError(f"collision: horizon {h} s must be ≥ 2 dt = {2.0 * self.dt} s (module docstring)")
            self._h = h

    @property
    def uses_dynamics(self) -> bool:
        return False

    @property
    def effective_horizon(self) -> float | None:
        """The horizon ``h`` (s) in use, once the period is known."""
        return self._h

    def with_period(self, dt: float) -> "CollisionLimits":
        """These limits with the control period ``dt`` (s) when they have none; themselves otherwise."""
        return self if self.dt is not None else replace(self, dt=dt)

    def rows(self, robot: RobotModel, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(G, h, active)``: the rows ``G q̈ ≤ h`` of the active pairs and their indices into the scene's pairs."""
        if self.dt is None:
            raise ConfigError("CollisionLimits without a control period: give CollisionLimits(dt=...), or give "
                              "the controller its period (wbc.loop.run sets it from the plant)")
        _check_robot(self.scene, robot, "CollisionLimits")
        d = self.scene.distances(q, qd)
        active = np.flatnonzero(d.distance < self.activation)
        J = d.jacobian[active]
        G = -J
        hv = (d.rate[active] + (d.distance[active] - self.d_safe) / self._h) / self.dt
        return G, hv, active

    def limits(self, robot: RobotModel, q: np.ndarray, qd: np.ndarray) -> Limits:
        """The rows of the active pairs at ``(q, q̇)`` over the next control period (module docstring)."""
        G, hv, _ = self.rows(robot, q, qd)
        if G.shape[0] == 0:
            return Limits.from_validated(robot.nv, None, None, None, None)
        return Limits.from_validated(robot.nv, None, None, G, hv)


class CollisionAvoidanceTask(ConstraintTask):
    """A soft repulsive task on every pair of ``scene`` (module docstring): ``A = J_d``, ``b = kp (d_act − d) −
    kd ḋ`` inside the zone ``d < activation`` (m), zero rows outside; ``Σ = std² I`` with ``std`` in m/s².

    ``kp`` (1/s²) and ``kd`` (1/s, default ``2 √kp``) are the spring and damper on the distance.  One row per
    pair at every step, so the constraint keeps its shape."""

    def __init__(self, scene: Any, *, activation: float = 0.1, kp: float = 400.0, kd: float | None = None,
                 std: float = 0.01, name: str = "collision"):
        _check_source(scene)
        self.scene = scene
        self.name = str(name)
        self.activation = _metres(activation, "activation", positive=True)
        self.kp = _metres(kp, "kp (1/s²)")
        self.kd = 2.0 * math.sqrt(self.kp) if kd is None else _metres(kd, "kd (1/s)")
        std = _metres(std, "std (m/s²)", positive=True)
        self.std = std
        n = len(scene.distances(scene.robot.neutral(), jacobians=False).distance)
        if n == 0:
            raise InputError(f"CollisionAvoidanceTask {self.name!r}: the scene has no pairs")
        self._cov = std * std * np.eye(n)

    def constraint(self, robot: RobotModel, q: np.ndarray, qd: np.ndarray, t: float) -> SoftConstraint:
        _check_robot(self.scene, robot, f"CollisionAvoidanceTask {self.name!r}")
        d = self.scene.distances(q, qd)
        inside = d.distance < self.activation
        A = np.where(inside[:, None], d.jacobian, 0.0)
        b = np.where(inside, self.kp * (self.activation - d.distance) - self.kd * d.rate, 0.0)
        return SoftConstraint.from_validated(A, b, self._cov, self.name)

    def error(self, robot: RobotModel, q: np.ndarray, qd: np.ndarray, t: float) -> np.ndarray:
        """How deep each pair is inside the zone (m): ``max(0, activation − d)``."""
        d = self.scene.distances(q, jacobians=False)
        return np.maximum(0.0, self.activation - d.distance)
