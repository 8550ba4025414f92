"""Joint position, velocity, acceleration and torque limits as limits on q̈.

Every backend takes them (docs/solvers.md, "Limits in every backend"), and
:class:`wbc.controller.WholeBodyController` turns the robot's position,
velocity and effort limits on by default.  Over one control period ``dt`` and
a braking horizon ``h ≥ dt`` (s):

* velocity:     ``−v ≤ q̇ + dt q̈ ≤ v``  →  ``(−v − q̇)/dt ≤ q̈ ≤ (v − q̇)/dt``
* position, as a velocity damper: the velocity after the step may not exceed
  the distance left to the limit over the horizon,
  ``(lo − q)/h ≤ q̇ + dt q̈ ≤ (hi − q)/h``  →
  ``((lo − q)/h − q̇)/dt ≤ q̈ ≤ ((hi − q)/h − q̇)/dt``.  The distance then
  shrinks at most by the factor ``1 − dt/h`` per step and never changes sign:
  the limit is approached, not crossed (a bound on ``q + h q̇ + h²/2 q̈``
  instead behaves like an under-damped spring and overshoots by a few %).
* acceleration: ``−a ≤ q̈ ≤ a``
* torque:       ``−τ ≤ M q̈ + h(q, q̇) ≤ τ``  →  ``G = [M; −M]``, ``h = [τ − h; τ + h]``

Bounds go in ``lb``/``ub`` (never as duplicated ``G`` rows).  The
acceleration bound is never exceeded: where the velocity interval lies
outside it (the joint is faster than its velocity limit) the joint brakes at
the acceleration limit.  Where the position bound cannot be met without
breaking the velocity or acceleration bound (the state is moving fast towards
a limit), the position bound gives way in the same manner.  Joints without a
limit (``±inf`` in the model: continuous joints, a free-flyer base) get
infinite bounds and no torque row.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import ArrayLike

from .errors import ConfigError, InputError
from .kernels import LIMITS
from .problem import Limits
from .robot import RobotModel

_empty = np.empty


@dataclass
class JointLimits:
    """The robot's limits as bounds on q̈ (and torque rows when ``torque=True``).

    ``dt`` (s) is the control period; None leaves it to the controller, which
    binds its own (:meth:`with_period`; ``wbc.loop.run`` gives it the plant's).
    ``horizon`` (s) defaults to ``10 dt``; ``acceleration`` (rad/s²) is an
    optional symmetric bound, scalar or (nv,).
    """

    dt: float | None = None
    horizon: float | None = None
    position: bool = True
    velocity: bool = True
    torque: bool = True
    acceleration: ArrayLike | None = None
    name: str = "joint_limits"
    _cache: tuple | None = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for key in ("dt", "horizon"):
            v = getattr(self, key)
            if v is not None and not (isinstance(v, (int, float, np.integer, np.floating)) and np.isfinite(v)):
                raise InputError(f"limits: {key} must be a finite number of seconds, got {v!r}")
        if self.dt is not None and not self.dt > 0:
            raise InputError(f"limits: dt must be > 0, got {self.dt}")
        if self.horizon is not None and not self.horizon > 0:
            raise InputError(f"limits: horizon must be > 0, got {self.horizon}")
        if self.dt is not None:
            if self.horizon is None:
                self.horizon = 10.0 * self.dt
            if self.horizon < self.dt:
                raise InputError(f"limits: horizon {self.horizon} must be ≥ dt {self.dt}")
        if self.acceleration is not None:
            a = np.asarray(self.acceleration, dtype=float)
            if a.ndim > 1 or not np.isfinite(a).all() or (a <= 0).any():
                raise InputError(f"limits: acceleration must be a positive scalar or (nv,) vector (rad/s²), "
                                 f"got {self.acceleration!r}")

    @property
    def uses_dynamics(self) -> bool:
        """Whether :meth:`limits` computes ``M(q)`` and ``h(q, q̇)`` (the torque rows): the controller then
        takes Eq. 14's torque from them instead of a second dynamics pass."""
        return bool(self.torque)

    def with_period(self, dt: float) -> "JointLimits":
        """These limits with the control period ``dt`` (s) when they have none; themselves otherwise."""
        return self if self.dt is not None else replace(self, dt=dt)

    def _constants(self, robot: RobotModel) -> tuple:
        """What the model and the period fix, computed once per robot: ``(n, (−v)/dt, v/dt, lo c, hi c, c,
        finite τ rows, τ, acc)`` with ``c = 1/(h dt)`` (None where the limit is off) — the same operations
        :meth:`limits` would repeat at every step, so the same numbers."""
        c = self._cache
        if c is not None and c[0] is robot and c[2] == (self.dt, self.horizon, self.position):
            return c[1]
        n = robot.nv
        acc = None
        if self.acceleration is not None:
            a = np.asarray(self.acceleration, dtype=float)
            if a.ndim == 1 and a.shape[0] != n:
                raise InputError(f"limits: acceleration has {a.shape[0]} entries, the robot has {n} joints")
            acc = np.broadcast_to(a, (n,)).copy()
        lo, hi = robot.position_limits
        tau = np.asarray(robot.torque_limits, dtype=float)
        finite = np.isfinite(tau)
        v = np.asarray(robot.velocity_limits, dtype=float)
        dt = self.dt
        vlo, vhi = (-v) / dt, v / dt
        cp = loc = hic = None
        if self.position:
            cp = 1.0 / (self.horizon * dt)
            loc, hic = np.asarray(lo, dtype=float) * cp, np.asarray(hi, dtype=float) * cp
        const = (n, vlo, vhi, loc, hic, cp, None if finite.all() else finite, tau[finite], acc)
        self._cache = (robot, const, (self.dt, self.horizon, self.position))
        return const

    def limits(self, robot: RobotModel, q: np.ndarray, qd: np.ndarray) -> Limits:
        """The limits on q̈ at the state ``(q, q̇)`` over the next control period (module docstring).

        On the compiled kernel (``wbc._limits``, :mod:`wbc.kernels`) the same element-wise operations in C,
        the same numbers bit for bit (``tests/test_limits_kernel.py``); :meth:`limits_numpy` otherwise."""
        kernel = LIMITS
        if kernel is None or self.dt is None or q.__class__ is not np.ndarray:
            return self.limits_numpy(robot, q, qd)
        n, vlo, vhi, loc, hic, c, finite, tau, acc = self._constants(robot)
        lb, ub = _empty(n), _empty(n)
        velocity = self.velocity
        try:
            kernel.bounds(_joints(q, n), qd, self.dt, vlo if velocity else None, vhi if velocity else None, loc, hic,
                          0.0 if c is None else c, acc, lb, ub)
        except (TypeError, ValueError):  # not float64 arrays of the robot's shapes: numpy's way, as before
            return self.limits_numpy(robot, q, qd)
        G = hvec = None
        if self.torque and tau.shape[0]:
            M, nle = _torque_terms(robot, q, qd, finite)
            m = tau.shape[0]
            G, hvec = _empty((2 * m, n)), _empty(2 * m)
            try:
                kernel.torque_rows(M, nle, tau, G, hvec)
            except (TypeError, ValueError):  # a robot whose M or h is not float64 arrays: numpy's concatenation
                G, hvec = np.concatenate([M, -M]), np.concatenate([tau - nle, tau + nle])
        return Limits.from_validated(n, lb, ub, G, hvec)

    def limits_numpy(self, robot: RobotModel, q: np.ndarray, qd: np.ndarray) -> Limits:
        """:meth:`limits` in numpy (the reference of the compiled kernel; the path without a compiler)."""
        dt = self.dt
        if dt is None:
            raise ConfigError("JointLimits without a control period: give JointLimits(dt=...), or give the "
                              "controller its period (WholeBodyController(..., dt=...); wbc.loop.run sets it "
                              "from the plant)")
        n, vlo, vhi, loc, hic, c, finite, tau, acc = self._constants(robot)
        q_state, q = q, _joints(q, n)  # the dynamics (torque rows) at the configuration, the damper on the joints
        qdt = qd / dt
        if self.velocity:
            lb, ub = vlo - qdt, vhi - qdt
            if acc is not None:  # inside the acceleration interval: an over-speed joint brakes at the limit
                lb = np.minimum(np.maximum(lb, -acc), acc)
                ub = np.minimum(np.maximum(ub, -acc), acc)
        elif acc is not None:
            lb, ub = -acc, acc.copy()
        else:
            lb, ub = np.full(n, -np.inf), np.full(n, np.inf)
        if self.position:
            s = q * c + qdt  # ((lim − q)/h − q̇)/dt = lim/(h dt) − (q/(h dt) + q̇/dt)
            # the damper, then giving way to the velocity/acceleration interval [lb, ub]:
            # max(lb, plb) ≥ lb and min(ub, pub) ≤ ub, so clipping to [lb, ub] is one min and one max
            plb = np.minimum(np.maximum(lb, loc - s), ub)
            pub = np.maximum(np.minimum(ub, hic - s), lb)
            lb, ub = plb, np.maximum(pub, plb)
        G = hvec = None
        if self.torque and tau.shape[0]:
            M, nle = _torque_terms(robot, q_state, qd, finite)
            G = np.concatenate([M, -M])
            hvec = np.concatenate([tau - nle, tau + nle])
        return Limits.from_validated(n, lb, ub, G, hvec)


def _joints(q: np.ndarray, n: int) -> np.ndarray:
    """``q`` as ``n`` joint coordinates for the position damper: a free-flyer base's 7 coordinates (position,
    quaternion) become 6 unlimited zeros."""
    return np.concatenate([np.zeros(6), q[7:]]) if q.shape[0] == n + 1 else q


def _torque_terms(robot: RobotModel, q: np.ndarray, qd: np.ndarray, finite: np.ndarray | None
                  ) -> tuple[np.ndarray, np.ndarray]:
    """``M(q)`` and ``h(q, q̇)`` on the rows of the joints with a finite torque limit (``finite`` None: all)."""
    M, nle = robot.mass_matrix(q), robot.nonlinear_effects(q, qd)
    return (M, nle) if finite is None else (M[finite], nle[finite])
