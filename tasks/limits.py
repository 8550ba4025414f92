"""Joint position, velocity, acceleration and torque limits as limits on q̈.

For the QP backends (``qp``, ``hqp``).  Over one control period ``dt`` and a
braking horizon ``h ≥ dt`` (s):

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
a limit), the position bound gives way in the same manner.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from wbc.errors import InputError
from wbc.robot import RobotModel
from wbc.problem import Limits


@dataclass
class JointLimits:
    """The robot's limits as bounds on q̈ (and torque rows when ``torque=True``).

    ``horizon`` (s) defaults to ``10 dt``; ``acceleration`` (rad/s²) is an
    optional symmetric bound, scalar or (nv,).
    """

    dt: float
    horizon: float | None = None
    position: bool = True
    velocity: bool = True
    torque: bool = False
    acceleration: ArrayLike | None = None
    name: str = "joint_limits"

    def __post_init__(self) -> None:
        for key in ("dt", "horizon"):
            v = getattr(self, key)
            if v is not None and not (isinstance(v, (int, float, np.integer, np.floating)) and np.isfinite(v)):
                raise InputError(f"limits: {key} must be a finite number of seconds, got {v!r}")
        if not self.dt > 0:
            raise InputError(f"limits: dt must be > 0, got {self.dt}")
        if self.horizon is None:
            self.horizon = 10.0 * self.dt
        if self.horizon < self.dt:
            raise InputError(f"limits: horizon {self.horizon} must be ≥ dt {self.dt}")
        if self.acceleration is not None:
            a = np.asarray(self.acceleration, dtype=float)
            if a.ndim > 1 or not np.isfinite(a).all() or (a <= 0).any():
                raise InputError(f"limits: acceleration must be a positive scalar or (nv,) vector (rad/s²), "
                                 f"got {self.acceleration!r}")

    def limits(self, robot: RobotModel, q: np.ndarray, qd: np.ndarray) -> Limits:
        n = robot.nv
        lb = np.full(n, -np.inf)
        ub = np.full(n, np.inf)
        acc_lb, acc_ub = lb.copy(), ub.copy()
        if self.acceleration is not None:
            a = np.asarray(self.acceleration, dtype=float)
            if a.ndim == 1 and a.shape[0] != n:
                raise InputError(f"limits: acceleration has {a.shape[0]} entries, the robot has {n} joints")
            acc_lb, acc_ub = -np.broadcast_to(a, (n,)), np.broadcast_to(a, (n,)).copy()
            lb, ub = acc_lb.copy(), acc_ub.copy()
        if self.velocity:
            v = robot.velocity_limits
            vlb, vub = (-v - qd) / self.dt, (v - qd) / self.dt
            # Inside the acceleration interval: an over-speed joint brakes at the limit.
            lb = np.clip(vlb, acc_lb, acc_ub)
            ub = np.clip(vub, acc_lb, acc_ub)
        hard_lb, hard_ub = lb.copy(), ub.copy()
        if self.position:
            lo, hi = robot.position_limits
            h = self.horizon
            plb = ((lo - q) / h - qd) / self.dt
            pub = ((hi - q) / h - qd) / self.dt
            lb = np.maximum(lb, np.where(np.isfinite(plb), plb, -np.inf))
            ub = np.minimum(ub, np.where(np.isfinite(pub), pub, np.inf))
            # The position bound gives way to the velocity/acceleration interval.
            lb = np.clip(lb, hard_lb, hard_ub)
            ub = np.clip(ub, hard_lb, hard_ub)
            ub = np.maximum(ub, lb)
        G = hvec = None
        if self.torque:
            tau = robot.torque_limits
            finite = np.isfinite(tau)
            if finite.any():
                M = robot.mass_matrix(q)[finite]
                nle = robot.nonlinear_effects(q, qd)[finite]
                G = np.vstack([M, -M])
                hvec = np.concatenate([tau[finite] - nle, tau[finite] + nle])
        return Limits.checked(n, lb, ub, G, hvec)
