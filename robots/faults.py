"""Faults as composable plant wrappers: pushes, kicks, sensor noise, delay, actuator noise, weak actuators.

::

    import robots
    from robots.faults import Push, SensorNoise, Delay, ActuatorNoise, TorqueLimit, Kick

    plant = robots.with_faults(robots.BulletPlant(robot),
                               Push("lbr_iiwa_link_7", force=(80, 0, 0), t0=0.5, duration=0.1),
                               SensorNoise(q_std=1e-3, qd_std=1e-2), Delay(steps=3), seed=7)
    rollout = wbc.loop.run(controller, plant, q0, None, 2.0)   # a wrapped plant is a plant
    plant.true_q, plant.true_qd        # what the robot did; plant.measured_q: what the controller saw

The wrapper (:class:`FaultyPlant`) has the plants' interface (``reset``,
``step_torque``, ``step_acceleration``, ``dt``, ``t``, ``q``, ``qd``,
``close``, a context manager, the geometry queries), so ``wbc.loop.run`` and
the experiments take it unchanged.  One control step ``k`` at time ``t_k``
(the plant's time before the step, s) goes through the faults in this order:

1. **actuator side**: the command ``u`` (N·m) passes through every fault's
   :meth:`Fault.command`, in the order the faults were given
   (:class:`ActuatorNoise`, :class:`TorqueLimit`);
2. **physical side**: every fault's :meth:`Fault.disturb` acts on the plant
   during the step (:class:`Push` applies an external wrench,
   :class:`Kick` changes the velocities);
3. the wrapped plant holds the resulting torque for ``dt``;
4. **sensor side**: the new true state passes through every fault's
   :meth:`Fault.measure`, in the order given (:class:`SensorNoise`,
   :class:`Delay`): what ``step_*`` returns, i.e. what the controller sees.

``step_acceleration(q̈)`` with an actuator or physical fault present turns
``q̈`` into the computed torque ``u = M q̈ + h`` of the *plant's* robot
(pinocchio's rnea) and goes through ``step_torque``, so the faults act on a
torque in both modes; without such faults it is the wrapped plant's own
``step_acceleration``.

The true state.  ``q``, ``qd``, ``qdd`` and ``u`` of the wrapper are the
wrapped plant's — what the robot really did and the torque it really received
after the actuator faults — as are ``true_q`` / ``true_qd``;
``measured_q`` / ``measured_qd`` are the last measurement, and
``commanded_u`` the last command before the actuator faults.  A health check
judges ``true_*`` and ``u``; the controller sees the return values of
``step_*``.  ``reset`` measures nothing: the loop starts from ``q0`` itself,
and :class:`Delay` fills its buffer with the reset state.

Randomness.  ``seed`` makes one ``numpy.random.SeedSequence``; fault ``i``
(in the order given) draws from a ``numpy.random.Generator`` on its ``i``-th
spawned child, recreated at every ``reset``: a run is reproducible to the bit
for a seed, and a fault's draws do not depend on the faults beside it.

Wrappers compose: ``with_faults(with_faults(plant, a), b)`` applies ``b``'s
actuator faults before ``a``'s and measures through ``a`` then ``b``.
docs/robots.md ("Faults") has the physics of each fault and the tests.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from wbc.errors import InputError, UnknownNameError
from wbc.validation import as_float_array, as_vector

__all__ = [
    "ActuatorNoise", "Delay", "Fault", "FaultyPlant", "Kick", "Push", "SensorNoise", "TorqueLimit", "with_faults",
]


def _per_joint(value: ArrayLike, n: int, name: str, *, positive: bool = False) -> np.ndarray:
    """A scalar or an (n,) array as a finite (n,) array (not negative if ``positive``)."""
    a = as_float_array(value, name)
    if a.ndim == 0:
        a = np.full(n, float(a))
    else:
        a = as_vector(a, name, n)
    if not np.isfinite(a).all():
        raise InputError(f"{name} must be finite, got {a.tolist()}")
    if positive and (a < 0).any():
        raise InputError(f"{name} must not be negative, got {a.tolist()}")
    return a


def _in_window(t: float, t0: float, duration: float, dt: float) -> bool:
    """Whether the step starting at ``t`` lies in ``[t0, t0 + duration)``, to within half a step
    (step times are sums of ``dt`` and carry rounding): ``round(duration / dt)`` steps."""
    return t0 - 0.5 * dt <= t < t0 + duration - 0.5 * dt


class Fault:
    """A fault: three hooks the wrapper calls each step (see the module docstring for the order).

    Subclass and override what the fault does; the defaults change nothing.
    ``needs_torque`` says whether the fault acts on or beside the torque (the
    wrapper then runs acceleration commands as computed torques).
    """

    needs_torque: bool = False

    def reset(self, plant: Any, rng: np.random.Generator) -> None:
        """At the wrapper's ``reset``: the wrapped ``plant`` (already reset) and this fault's generator."""

    def command(self, k: int, t: float, u: np.ndarray) -> np.ndarray:
        """The torque (nv,) N·m the actuators deliver for the commanded ``u`` in step ``k`` (at ``t`` s)."""
        return u

    def disturb(self, k: int, t: float, plant: Any) -> None:
        """Act on the wrapped ``plant`` during step ``k`` (before it steps)."""

    def measure(self, k: int, t: float, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """What the sensors report of the state ``(q, q̇)`` reached at time ``t`` (after step ``k − 1``)."""
        return q, qd


class Push(Fault):
    """An external force (N) and torque (N·m), world frame, on ``link`` over ``[t0, t0 + duration)`` s.

    The force acts at ``offset`` (m, in the link's frame; default the link
    origin).  Held over every step whose start time lies in the window
    (``round(duration / dt)`` steps), through the plant's
    :meth:`~robots.plant.Plant.apply_wrench`: pybullet's
    ``applyExternalForce``/``applyExternalTorque``, or the generalized force
    ``τ_ext = J_pᵀ f + J_ωᵀ τ`` in the kinematic plant's forward dynamics,
    ``q̈ = M⁻¹ (u + τ_ext − h)``.  The momentum it delivers is
    ``f · duration`` (N·s).
    """

    needs_torque = True

    def __init__(self, link: str, force: ArrayLike, t0: float, duration: float, torque: ArrayLike | None = None,
                 offset: ArrayLike | None = None):
        self.link = str(link)
        self.force = as_vector(force, "Push force", 3).copy()
        self.torque = np.zeros(3) if torque is None else as_vector(torque, "Push torque", 3).copy()
        self.offset = None if offset is None else as_vector(offset, "Push offset", 3).copy()
        if not (math.isfinite(float(t0)) and float(t0) >= 0):
            raise InputError(f"Push t0 must be a finite time >= 0 s, got {t0!r}")
        if not (math.isfinite(float(duration)) and float(duration) > 0):
            raise InputError(f"Push duration must be a finite time > 0 s, got {duration!r}")
        self.t0, self.duration = float(t0), float(duration)

    def reset(self, plant: Any, rng: np.random.Generator) -> None:
        if self.link not in plant.robot.frames:
            raise UnknownNameError(f"link of robot {plant.robot.name!r} to push", self.link, plant.robot.frames)

    def disturb(self, k: int, t: float, plant: Any) -> None:
        if _in_window(t, self.t0, self.duration, plant.dt):
            plant.apply_wrench(self.link, self.force, self.torque, self.offset)

    def __repr__(self) -> str:
        return f"Push({self.link!r}, force={self.force.tolist()}, t0={self.t0}, duration={self.duration})"


class Kick(Fault):
    """A velocity kick: ``q̇ ← q̇ + dqd`` (rad/s) at the first step starting at or after ``t`` s, once per run.

    Through the plant's :meth:`~robots.plant.Plant.kick` (no limit check: a
    kick past a velocity limit is a fault to detect, not an input to refuse).
    """

    needs_torque = True

    def __init__(self, dqd: ArrayLike, t: float):
        self.dqd = np.array(as_float_array(dqd, "Kick dqd"), dtype=float)
        if not (math.isfinite(float(t)) and float(t) >= 0):
            raise InputError(f"Kick t must be a finite time >= 0 s, got {t!r}")
        self.t = float(t)
        self._done = False

    def reset(self, plant: Any, rng: np.random.Generator) -> None:
        self.dqd = _per_joint(self.dqd, plant.robot.nv, "Kick dqd")
        self._done = False

    def disturb(self, k: int, t: float, plant: Any) -> None:
        if not self._done and t >= self.t - 0.5 * plant.dt:
            plant.kick(self.dqd)
            self._done = True


class SensorNoise(Fault):
    """White Gaussian noise with an optional bias on the measured ``q`` (rad) and ``q̇`` (rad/s).

    ``q_meas = q ⊕ (b_q + σ_q ε)``, ``q̇_meas = q̇ + b_q̇ + σ_q̇ ε'`` with
    ``ε, ε' ~ N(0, I)`` drawn independently at every step (``⊕`` is the
    robot's ``integrate``: plain addition on a fixed base, the free-flyer
    group otherwise).  Each of ``q_std``, ``qd_std``, ``q_bias``,
    ``qd_bias`` is a scalar or an (nv,) array.
    """

    def __init__(self, q_std: ArrayLike = 0.0, qd_std: ArrayLike = 0.0, q_bias: ArrayLike = 0.0,
                 qd_bias: ArrayLike = 0.0):
        self._spec = (q_std, qd_std, q_bias, qd_bias)
        for v, name in zip(self._spec, ("q_std", "qd_std", "q_bias", "qd_bias")):
            a = as_float_array(v, f"SensorNoise {name}")
            if not np.isfinite(a).all() or (name.endswith("std") and (a < 0).any()):
                raise InputError(f"SensorNoise {name} must be finite{' and >= 0' if name.endswith('std') else ''}, "
                                 f"got {v!r}")

    def reset(self, plant: Any, rng: np.random.Generator) -> None:
        n = plant.robot.nv
        self.q_std, self.qd_std = (_per_joint(v, n, f"SensorNoise {s}", positive=True)
                                   for v, s in zip(self._spec[:2], ("q_std", "qd_std")))
        self.q_bias, self.qd_bias = (_per_joint(v, n, f"SensorNoise {s}")
                                     for v, s in zip(self._spec[2:], ("q_bias", "qd_bias")))
        self._robot, self._rng, self._n = plant.robot, rng, n

    def measure(self, k: int, t: float, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        e = self._rng.standard_normal(2 * self._n)
        dq = self.q_bias + self.q_std * e[:self._n]
        return self._robot.integrate(q, dq), qd + self.qd_bias + self.qd_std * e[self._n:]


class Delay(Fault):
    """The controller sees the state of ``steps`` steps ago: ``(q, q̇)_meas(t_k) = (q, q̇)(t_{k − steps})``.

    Before ``steps`` steps have passed it sees the state at the reset.
    ``steps = 0`` is no delay.
    """

    def __init__(self, steps: int):
        if not (isinstance(steps, (int, np.integer)) and not isinstance(steps, bool) and steps >= 0):
            raise InputError(f"Delay steps must be an integer >= 0, got {steps!r}")
        self.steps = int(steps)
        self._buffer: deque = deque()

    def reset(self, plant: Any, rng: np.random.Generator) -> None:
        start = (plant.q.copy(), plant.qd.copy())
        self._buffer = deque([start] * self.steps, maxlen=self.steps + 1)

    def measure(self, k: int, t: float, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.steps == 0:
            return q, qd
        self._buffer.append((q, qd))
        return self._buffer.popleft()


class ActuatorNoise(Fault):
    """White Gaussian noise with an optional bias on the delivered torque: ``u' = u + b + σ ε`` (N·m).

    ``std`` and ``bias`` are scalars or (nv,) arrays; ``ε ~ N(0, I)`` drawn at every step.
    """

    needs_torque = True

    def __init__(self, std: ArrayLike, bias: ArrayLike = 0.0):
        self._spec = (std, bias)
        a = as_float_array(std, "ActuatorNoise std")
        if not np.isfinite(a).all() or (a < 0).any():
            raise InputError(f"ActuatorNoise std must be finite and >= 0 (N·m), got {std!r}")

    def reset(self, plant: Any, rng: np.random.Generator) -> None:
        n = plant.robot.nv
        self.std = _per_joint(self._spec[0], n, "ActuatorNoise std", positive=True)
        self.bias = _per_joint(self._spec[1], n, "ActuatorNoise bias")
        self._rng = rng

    def command(self, k: int, t: float, u: np.ndarray) -> np.ndarray:
        return u + self.bias + self.std * self._rng.standard_normal(u.shape[0])


class TorqueLimit(Fault):
    """Actuators weaker than the model says: ``u' = clip(u, −τ_max, τ_max)``.

    ``fraction`` of the robot's ``torque_limits`` (0 < fraction, e.g. 0.5), or
    explicit ``limits`` (nv,) N·m; exactly one of the two.  The robot model
    keeps its own limits: the controller does not know.
    """

    needs_torque = True

    def __init__(self, fraction: float | None = None, limits: ArrayLike | None = None):
        if (fraction is None) == (limits is None):
            raise InputError("TorqueLimit takes exactly one of fraction= or limits=")
        if fraction is not None and not (math.isfinite(float(fraction)) and float(fraction) > 0):
            raise InputError(f"TorqueLimit fraction must be a finite number > 0, got {fraction!r}")
        self.fraction = None if fraction is None else float(fraction)
        self._limits = limits

    def reset(self, plant: Any, rng: np.random.Generator) -> None:
        if self.fraction is not None:
            self.limits = self.fraction * np.asarray(plant.robot.torque_limits, dtype=float)
        else:
            self.limits = _per_joint(self._limits, plant.robot.nv, "TorqueLimit limits", positive=True)

    def command(self, k: int, t: float, u: np.ndarray) -> np.ndarray:
        return np.clip(u, -self.limits, self.limits)


class FaultyPlant:
    """A plant seen through faults (see the module docstring); build with :func:`with_faults`."""

    def __init__(self, plant: Any, faults: Sequence[Fault], seed: int | None = 0):
        for f in faults:
            if not isinstance(f, Fault):
                raise InputError(f"with_faults takes robots.faults.Fault objects, got {type(f).__name__}")
        self.plant = plant
        self.faults = tuple(faults)
        self.seed = seed
        self._torque = any(f.needs_torque for f in self.faults)
        self.commanded_u = np.zeros(plant.robot.nv)
        self.measured_q, self.measured_qd = plant.q.copy(), plant.qd.copy()
        self._reset_faults()

    # ------------------------------------------------------------------ the plant's interface
    @property
    def robot(self) -> Any:
        return self.plant.robot

    @property
    def dt(self) -> float:
        return self.plant.dt

    @property
    def t(self) -> float:
        return self.plant.t

    @property
    def steps(self) -> int:
        return self.plant.steps

    @property
    def q(self) -> np.ndarray:
        """The true joint positions (the wrapped plant's)."""
        return self.plant.q

    @property
    def qd(self) -> np.ndarray:
        """The true joint velocities (the wrapped plant's)."""
        return self.plant.qd

    true_q = q
    true_qd = qd

    @property
    def qdd(self) -> np.ndarray:
        return self.plant.qdd

    @property
    def u(self) -> np.ndarray:
        """The torque the wrapped plant applied in the last step (after the actuator faults)."""
        return self.plant.u

    @property
    def applied_torque(self) -> np.ndarray:
        """(nv,) N·m the wrapped plant really applied in the last step (after the actuator faults, a lowered
        effort limit included): what the loop's health checks judge."""
        return self.plant.applied_torque

    @property
    def velocity_cap(self) -> np.ndarray:
        """The wrapped plant's speed cap, (nv,) rad/s."""
        return self.plant.velocity_cap

    def _reset_faults(self) -> None:
        children = np.random.SeedSequence(self.seed).spawn(len(self.faults))
        for f, child in zip(self.faults, children):
            f.reset(self.plant, np.random.default_rng(child))

    def reset(self, q: Sequence[float], qd: Sequence[float] | None = None, t: float = 0.0) -> None:
        """Reset the wrapped plant, then every fault (its generator restarts from the seed)."""
        self.plant.reset(q, qd, t)
        self.commanded_u = np.zeros(self.robot.nv)
        self.measured_q, self.measured_qd = self.plant.q.copy(), self.plant.qd.copy()
        self._reset_faults()

    def _measure(self, k: int, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        t = self.plant.t
        for f in self.faults:
            q, qd = f.measure(k, t, q, qd)
        self.measured_q, self.measured_qd = q, qd
        return q.copy(), qd.copy()

    def step_torque(self, u: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
        """Command ``u`` (nv,) N·m for one step; returns the measured ``(q, q̇)``."""
        k, t = self.plant.steps, self.plant.t
        u = as_vector(u, "u", self.robot.nv).copy()
        self.commanded_u = u.copy()
        for f in self.faults:
            u = f.command(k, t, u)
        for f in self.faults:
            f.disturb(k, t, self.plant)
        q, qd = self.plant.step_torque(u)
        return self._measure(k + 1, q, qd)

    def step_acceleration(self, qdd: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
        """Command ``q̈`` (nv,) rad/s² for one step (as ``M q̈ + h`` when a fault acts on the torque)."""
        if self._torque:
            qdd = as_vector(qdd, "qdd", self.robot.nv)
            return self.step_torque(self.robot.inverse_dynamics(self.plant.q, self.plant.qd, qdd))
        k = self.plant.steps
        q, qd = self.plant.step_acceleration(qdd)
        return self._measure(k + 1, q, qd)

    # disturbances pass through, so that wrappers compose
    def apply_wrench(self, link: str, force: Sequence[float], torque: Sequence[float] | None = None,
                     offset: Sequence[float] | None = None) -> None:
        self.plant.apply_wrench(link, force, torque, offset)

    def kick(self, dqd: Sequence[float]) -> None:
        self.plant.kick(dqd)

    # ------------------------------------------------------------------ geometry (at the true state)
    def add_sphere(self, center: Sequence[float], radius: float, **kw) -> int:
        return self.plant.add_sphere(center, radius, **kw)

    def add_box(self, center: Sequence[float], half_extents: Sequence[float], **kw) -> int:
        return self.plant.add_box(center, half_extents, **kw)

    def remove_obstacle(self, obstacle_id: int) -> None:
        self.plant.remove_obstacle(obstacle_id)

    def min_distance(self, obstacle_id: int, max_distance: float = 1.0, link: str | None = None) -> float:
        return self.plant.min_distance(obstacle_id, max_distance, link)

    def link_distances(self, obstacle_id: int, max_distance: float = 1.0) -> dict[str, float]:
        return self.plant.link_distances(obstacle_id, max_distance)

    def obstacle_distances(self, max_distance: float = 1.0) -> dict[int, float]:
        return self.plant.obstacle_distances(max_distance)

    # ------------------------------------------------------------------ lifetime
    def close(self) -> None:
        self.plant.close()

    def __enter__(self) -> "FaultyPlant":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"FaultyPlant({type(self.plant).__name__}, faults={list(self.faults)}, seed={self.seed})"


def with_faults(plant: Any, *faults: Fault, seed: int | None = 0) -> FaultyPlant:
    """``plant`` seen through ``faults`` (applied in the order given: see :mod:`robots.faults`)."""
    return FaultyPlant(plant, faults, seed)
