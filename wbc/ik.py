"""Velocity-level mode: differential inverse kinematics over the same solver backends.

The acceleration-level controller (:mod:`wbc.controller`) solves for ``q̈``.
Here the variable is the joint velocity ``v`` (nv,), rad/s (m/s for a free
base's translation, expressed as pinocchio's free-flyer velocity), held over
one step of ``dt`` seconds and integrated kinematically:

    q_{k+1} = q_k ⊕ dt v_k                         (pinocchio's ``integrate``; q + dt v on a fixed base)

This is the *first-order* formulation: a task says what its coordinates'
velocity should be, ``J v ≈ ẋ*``, with ``ẋ* = ẋ_ff(t) + α (x* − x)/dt`` (the
feed-forward velocity of a moving target and a fraction ``α`` of the error
removed per step, as pink's and mink's tasks do), and its covariance ``Σ`` in
(m/s)².  Why first order and not ``q̇ + dt q̈`` from the acceleration
controller: docs/ik.md.  The backends are unchanged: they combine a prior
``N(μ_v, Σ_v)`` with soft constraints ``A v ≈ b`` exactly as they combine
``N(μ_q̈, Σ_q̈)`` with ``A q̈ ≈ b`` — a backend never knows which derivative
its variable is.  So with one task ``(J, b, Σx = λI)`` and ``damped`` (which
sets ``Σv = I``) and a zero prior mean, one step is damped least squares,

    v = Jᵀ (J Jᵀ + λ I)⁻¹ b,    b = α (x* − x)/dt,

λ the ratio of the task's covariance to the prior's (the same number as a damping on ``Δq = dt v``: that
cost, ``|J Δq − α e|² + λ |Δq|²``, is this one times ``dt²``).

Limits are bounds on ``v`` (:class:`VelocityLimits`), given to every backend
(all built-in ones accept limits: the QP backends as QP bounds, the cascades
through their limited mode, docs/solvers.md):

* velocity:  ``−v_max ≤ v ≤ v_max``;
* position:  ``γ (lo − q)/dt ≤ v ≤ γ (hi − q)/dt``, so that the step lands
  at most a fraction ``γ ∈ (0, 1]`` of the way to the limit: the distance to
  it shrinks at most by ``1 − γ`` per step and never changes sign (within
  the limits the step never crosses one; outside them it is pulled back).
  Where the position interval lies outside the velocity one (a joint
  outside its range, farther back than one step at full speed), the
  velocity bound wins.

This module knows no robot: it sees one through :class:`wbc.robot.RobotModel`
and the optional ``integrate(q, dq)`` (``q ⊕ dq``; ``robots.PinocchioRobot``
has it, through ``pin.integrate``).  Tasks implement :class:`VelocityTaskSource`
(``tasks.ik``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from .constraints import SoftConstraint
from .errors import ConfigError, InputError, WbcError
from .gaussian import Gaussian
from .problem import Limits
from .robot import RobotModel
from .solvers import Solver, SolveResult, make_solver
from .validation import as_vector

__all__ = ["DifferentialIK", "IKRollout", "IKStep", "VelocityLimits", "VelocityPriorSource", "VelocityTaskSource",
           "check_period", "integrate", "run_ik", "solve_ik"]


class VelocityPriorSource(Protocol):
    """Gives the prior over the velocity ``N(μ_v, Σ_v)`` (rad/s, (rad/s)²)."""

    name: str

    def velocity_prior(self, robot: RobotModel, q: np.ndarray, t: float, dt: float) -> Gaussian: ...


class VelocityTaskSource(Protocol):
    """Gives a first-order soft constraint ``A v ≈ b`` (b in the coordinates' units per second), or None
    when not active at ``t``."""

    name: str

    def velocity_constraint(self, robot: RobotModel, q: np.ndarray, t: float,
                            dt: float) -> SoftConstraint | None: ...


class VelocityLimitSource(Protocol):
    def velocity_limits(self, robot: RobotModel, q: np.ndarray, dt: float) -> Limits: ...


def check_period(dt: Any) -> float:
    """``dt`` as a float, or an :class:`InputError`: the step must be a positive, finite number of seconds."""
    if isinstance(dt, bool) or not (isinstance(dt, (int, float, np.integer, np.floating)) and math.isfinite(dt)
                                    and dt > 0):
        raise InputError(f"dt must be a positive, finite number of seconds, got {dt!r}")
    return float(dt)


def _joint_coordinates(robot: RobotModel, q: np.ndarray) -> np.ndarray:
    """The ``nv`` coordinates the position limits refer to: ``q`` itself, or on a free-flyer base
    (``nq = nv + 1``) zeros for the base's six (unlimited) and ``q[7:]`` for the joints."""
    nq, nv = robot.nq, robot.nv
    if nq == nv:
        return q
    if nq == nv + 1:
        return np.concatenate([np.zeros(6), q[7:]])
    raise ConfigError(f"position limits on a robot with nq = {nq}, nv = {nv}: only a fixed base (nq = nv) or "
                      "one free-flyer base (nq = nv + 1) is supported; use VelocityLimits(position=False)")


@dataclass(frozen=True)
class VelocityLimits:
    """The robot's joint position and speed limits as bounds on ``v`` over one step (module docstring).

    ``gain`` γ ∈ (0, 1]: the fraction of the distance to a position limit one step may use
    (default 0.5: the distance at least halves per step when the tasks push into the limit).
    ``base_speed``: a bound on each of a free-flyer base's six velocity rows (m/s, rad/s), which the
    robot leaves unlimited; default None (unlimited).  Without it the base takes up whatever the
    joints' speed limits cut from a demand (docs/ik.md, "Floating bases").
    """

    position: bool = True
    velocity: bool = True
    gain: float = 0.5
    base_speed: float | None = None
    name: str = "velocity_limits"
    _cache: tuple | None = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        g = self.gain
        if isinstance(g, bool) or not (isinstance(g, (int, float, np.integer, np.floating)) and 0 < g <= 1):
            raise ConfigError(f"VelocityLimits: gain must be a number in (0, 1] (a fraction of the distance to "
                              f"a position limit per step), got {g!r}")
        b = self.base_speed
        if b is not None and (isinstance(b, bool) or not (isinstance(b, (int, float, np.integer, np.floating))
                                                          and b > 0 and math.isfinite(b))):
            raise ConfigError(f"VelocityLimits: base_speed must be a positive, finite number (m/s, rad/s) or None, "
                              f"got {b!r}")

    def _constants(self, robot: RobotModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(v_max, lo, hi)`` as float arrays, read once per robot."""
        c = self._cache
        if c is not None and c[0] is robot:
            return c[1]
        lo, hi = (np.asarray(a, dtype=float) for a in robot.position_limits)
        vmax = np.array(robot.velocity_limits, dtype=float)
        if self.base_speed is not None:
            if robot.nq != robot.nv + 1:
                raise ConfigError(f"VelocityLimits: base_speed bounds a free-flyer base; robot {robot.name!r} has "
                                  f"nq = {robot.nq}, nv = {robot.nv}")
            vmax[:6] = self.base_speed
        const = (vmax, lo, hi)
        object.__setattr__(self, "_cache", (robot, const))
        return const

    def velocity_limits(self, robot: RobotModel, q: np.ndarray, dt: float) -> Limits:
        """``lb ≤ v ≤ ub`` at ``q`` for a step of ``dt`` s (rad/s)."""
        n = robot.nv
        vmax, lo, hi = self._constants(robot)
        if self.velocity:
            lb, ub = -vmax, vmax
        else:
            lb, ub = np.full(n, -np.inf), np.full(n, np.inf)
        if self.position:
            qj = _joint_coordinates(robot, q)
            c = self.gain / dt
            # q is finite: an infinite limit gives an infinite bound, never NaN
            plb = np.minimum(np.maximum(c * (lo - qj), lb), ub)
            pub = np.maximum(np.minimum(c * (hi - qj), ub), lb)
            lb, ub = plb, np.maximum(pub, plb)
        elif self.velocity:
            ub = ub.copy()
        return Limits.from_validated(n, lb, ub, None, None)


def integrate(robot: RobotModel, q: np.ndarray, v: np.ndarray, dt: float) -> np.ndarray:
    """``q ⊕ dt v`` (nq,): the robot's ``integrate(q, dq)`` when it has one (a free base's quaternion stays
    unit), ``q + dt v`` when ``nq = nv``; an :class:`InputError` otherwise."""
    dt = check_period(dt)
    q = as_vector(q, "q", robot.nq)
    v = as_vector(v, "v", robot.nv)
    step = getattr(robot, "integrate", None)
    if step is not None:
        return np.asarray(step(q, dt * v), dtype=float)
    if robot.nq != robot.nv:
        raise InputError(f"robot {robot.name!r} has nq = {robot.nq} ≠ nv = {robot.nv} and no integrate(q, dq): "
                         "the velocity cannot be integrated on its configuration space")
    return q + dt * v


@dataclass(eq=False)
class IKStep:
    """One velocity-level step: ``v`` (nv,) rad/s, to hold for ``dt`` s from ``q``; the backend's
    ``result`` (its Gaussian over ``v`` and per-task diagnostics); what the tasks gave (``prior``,
    ``constraints``) and the ``limits`` on ``v`` (None when off)."""

    t: float
    dt: float
    q: np.ndarray
    v: np.ndarray
    result: SolveResult
    prior: Gaussian
    constraints: list[SoftConstraint]
    limits: Limits | None = field(default=None, repr=False)


class _ZeroVelocityPrior:
    """``N(0, σ² I)``: the least motion (the default prior)."""

    name = "rest"

    def __init__(self, std: float = 1.0):
        self.std = std

    def velocity_prior(self, robot: RobotModel, q: np.ndarray, t: float, dt: float) -> Gaussian:
        return Gaussian.from_validated(np.zeros(robot.nv), self.std ** 2 * np.eye(robot.nv))


class DifferentialIK:
    """Tasks, a prior and a backend at the velocity level: ``step(q, dt, t)`` gives the velocity to hold.

    Parameters
    ----------
    robot : RobotModel
    tasks : sequence of VelocityTaskSource
        Highest priority first (``tasks.ik``: frame, CoM, posture tasks; any ``PDTask`` through
        ``tasks.ik.velocity_task``).
    solver : backend name or Solver, default ``"qp"``
        Every built-in backend: ``bayes``, ``qp``, ``strict``, ``damped``, ``hqp``.  A backend that
        needs the mass matrix (``strict`` with ``weighting="mass"``) gets ``M(q)``: the kinetic-energy metric.
    prior : VelocityPriorSource, optional
        Default ``N(0, I)`` (rad/s)²: the least motion, against which the tasks' covariances weigh.
    limits : "robot" (default), a VelocityLimitSource (:class:`VelocityLimits`), or None
        "robot": the robot's position and speed limits, ``VelocityLimits()``; None turns them off.
    """

    def __init__(self, robot: RobotModel, tasks: Sequence[VelocityTaskSource], solver: Solver | str = "qp",
                 prior: VelocityPriorSource | None = None, limits: VelocityLimitSource | str | None = "robot"):
        self._robot = robot
        self._solver = make_solver(solver) if isinstance(solver, str) else solver
        if not isinstance(self._solver, Solver):
            raise ConfigError(f"solver must be a backend name or a wbc Solver, got {type(solver).__name__}")
        self._tasks = tuple(tasks)
        for i, task in enumerate(self._tasks):
            if not callable(getattr(task, "velocity_constraint", None)) or not hasattr(task, "name"):
                hint = (" (an acceleration-level task: wrap it with tasks.ik.velocity_task)"
                        if callable(getattr(task, "constraint", None)) else "")
                raise ConfigError(f"task {i} must have a name and a velocity_constraint(robot, q, t, dt) method "
                                  f"(tasks.ik), got {type(task).__name__}{hint}")
        names = [t.name for t in self._tasks]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ConfigError(f"task names must be unique; repeated: {', '.join(dup)}")
        self._prior = _ZeroVelocityPrior() if prior is None else prior
        if not callable(getattr(self._prior, "velocity_prior", None)):
            raise ConfigError(f"prior must have a velocity_prior(robot, q, t, dt) method "
                              f"(tasks.ik.PostureVelocityPrior), got {type(prior).__name__}")
        if isinstance(limits, str):
            if limits != "robot":
                raise ConfigError(f"limits must be 'robot', None or a VelocityLimits, got {limits!r}")
            limits = VelocityLimits()
        if limits is not None and not callable(getattr(limits, "velocity_limits", None)):
            raise ConfigError(f"limits must have a velocity_limits(robot, q, dt) method (wbc.ik.VelocityLimits), "
                              f"got {type(limits).__name__}")
        if limits is not None and not self._solver.accepts_limits:
            raise ConfigError(f"solver {self._solver.name!r} does not accept limits; pass limits=None")
        self._limits = limits
        self._needs_mass = bool(self._solver.needs_mass_matrix)

    @property
    def robot(self) -> RobotModel:
        return self._robot

    @property
    def tasks(self) -> tuple[VelocityTaskSource, ...]:
        return self._tasks

    @property
    def solver(self) -> Solver:
        return self._solver

    @property
    def prior(self) -> VelocityPriorSource:
        return self._prior

    @property
    def limits(self) -> VelocityLimitSource | None:
        return self._limits

    def step(self, q: np.ndarray, dt: float, t: float = 0.0) -> IKStep:
        """The velocity ``v`` (rad/s) to hold for ``dt`` s from configuration ``q`` at time ``t`` (s)."""
        dt = check_period(dt)
        if isinstance(t, bool) or not (isinstance(t, (int, float, np.integer, np.floating)) and math.isfinite(t)):
            raise InputError(f"t must be a finite time in seconds, got {t!r}")
        robot = self._robot
        q = as_vector(q, "q", robot.nq)
        prior = self._prior.velocity_prior(robot, q, t, dt)
        if prior.dim != robot.nv:
            raise InputError(f"prior {self._prior.name!r} is over {prior.dim} velocities, the robot has {robot.nv}")
        constraints = [c for c in (task.velocity_constraint(robot, q, t, dt) for task in self._tasks) if c is not None]
        kw: dict[str, Any] = {}
        if self._needs_mass:
            kw["mass_matrix"] = robot.mass_matrix(q)
        lim = None
        if self._limits is not None:
            lim = kw["limits"] = self._limits.velocity_limits(robot, q, dt)
        result = self._solver.solve(prior, constraints, **kw)
        return IKStep(float(t), dt, q.copy(), result.mean, result, prior, constraints, lim)

    def integrate(self, q: np.ndarray, v: np.ndarray, dt: float) -> np.ndarray:
        """``q ⊕ dt v`` (:func:`integrate`)."""
        return integrate(self._robot, q, v, dt)


def solve_ik(robot: RobotModel, q: np.ndarray, tasks: Sequence[VelocityTaskSource], dt: float,
             solver: Solver | str = "qp", prior: VelocityPriorSource | None = None,
             limits: VelocityLimitSource | str | None = "robot", t: float = 0.0) -> np.ndarray:
    """The velocity (nv,) rad/s of one step: ``DifferentialIK(robot, tasks, solver, prior, limits).step(q, dt, t).v``.

    As in pink and mink: ``q = integrate(robot, q, solve_ik(robot, q, tasks, dt), dt)``.  Build a
    :class:`DifferentialIK` once for a loop (the configuration is checked at construction).
    """
    return DifferentialIK(robot, tasks, solver, prior, limits).step(q, dt, t).v


@dataclass
class IKRollout:
    """A kinematic run: ``t`` (N+1,) s, ``q`` (N+1, nq), ``v`` (N, nv) rad/s, ``errors`` {task: (N+1, d)} for
    the tasks with ``error(robot, q, t)`` (NaN rows where a task was inactive); ``ok`` False when a step
    failed (``reason``: which and why) or when a commanded speed or a reached position broke the robot's
    limits (``reason``: the first; the run goes on); ``worst_position_excess`` (rad or m beyond a bound,
    0 within) and ``worst_speed_ratio`` (``max |v_i| / v_max,i``)."""

    steps: int
    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    errors: dict[str, np.ndarray]
    ok: bool = True
    reason: str = "completed"
    worst_position_excess: float = 0.0
    worst_speed_ratio: float = 0.0


#: How far past a position bound (rad or m) and a speed bound (relative, as wbc.health.Tolerances) still counts as
#: at it: a QP solver's rounding (the integration is exact, the plant's 1e-4 rad of wbc.health is not needed).
POSITION_TOL = 1e-9
SPEED_RTOL = 1e-6


def _task_errors(ik: DifferentialIK, q: np.ndarray, t: float) -> dict[str, np.ndarray | None]:
    """``{task name: error or None}`` for the tasks with ``error(robot, q, t)`` (None: inactive at ``t``)."""
    out: dict[str, np.ndarray | None] = {}
    for task in ik.tasks:
        err = getattr(task, "error", None)
        if err is not None:
            e = err(ik.robot, q, t)
            out[task.name] = None if e is None else np.asarray(e, dtype=float)
    return out


def _stack_errors(rows: list[np.ndarray | None]) -> np.ndarray | None:
    """One task's errors over a run, NaN rows where it was inactive (None if it never was active)."""
    first = next((r for r in rows if r is not None), None)
    if first is None:
        return None
    blank = np.full(first.shape, np.nan)
    return np.asarray([blank if r is None else r for r in rows])


def run_ik(ik: DifferentialIK, q0: np.ndarray, dt: float, duration: float, t0: float = 0.0,
           observer: Callable[[int, IKStep], None] | None = None) -> IKRollout:
    """Integrate the velocity steps for ``duration`` s: ``q_{k+1} = q_k ⊕ dt v_k``, ``t_k = t0 + k dt``,
    ``N = round(duration / dt)`` steps.  ``observer(k, step)`` sees every step before it is integrated.

    A kinematic loop (no plant, no torque; the state is ``q`` alone): the plant loop of
    :mod:`wbc.loop` integrates dynamics and checks torques, this one checks every commanded ``v``
    and every reached ``q`` against the robot's limits.  A project error (a task, the robot or the
    backend refusing) ends the run with ``ok`` False and the states reached so far.
    """
    dt = check_period(dt)
    if isinstance(duration, bool) or not (isinstance(duration, (int, float, np.integer, np.floating))
                                          and math.isfinite(duration) and duration >= 0):
        raise InputError(f"duration must be a finite number of seconds >= 0, got {duration!r}")
    if isinstance(t0, bool) or not (isinstance(t0, (int, float, np.integer, np.floating)) and math.isfinite(t0)):
        raise InputError(f"t0 must be a finite time in seconds, got {t0!r}")
    robot = ik.robot
    q = np.array(as_vector(q0, "q0", robot.nq))
    n = int(round(duration / dt))
    vmax = np.asarray(robot.velocity_limits, dtype=float)
    lo, hi = (np.asarray(a, dtype=float) for a in robot.position_limits)
    qs, vs, ts = [q], [], [t0]
    errors: dict[str, list[np.ndarray | None]] = {name: [e] for name, e in _task_errors(ik, q, t0).items()}
    ok, reason, worst_pos, worst_speed = True, "completed", 0.0, 0.0

    def breach(what: str, i: int, value: float, limit: float, t: float) -> None:
        nonlocal ok, reason
        if ok:
            ok, reason = False, (f"{what} of joint {robot.joint_names[i]!r} (index {i}) is {value:.6g}, "
                                 f"beyond its limit {limit:.6g}, at t = {t:.4f} s")

    def check_position(qk: np.ndarray, t: float) -> None:
        nonlocal worst_pos
        qj = _joint_coordinates(robot, qk)
        excess = np.maximum(lo - qj, qj - hi)
        i = int(np.argmax(excess))
        worst_pos = max(worst_pos, float(excess[i]))
        if excess[i] > POSITION_TOL:
            breach("the position", i, float(qj[i]), float(lo[i] if qj[i] < lo[i] else hi[i]), t)

    check_position(q, t0)
    for k in range(n):
        t = t0 + k * dt
        try:
            step = ik.step(q, dt, t)
            if not np.isfinite(step.v).all():
                raise WbcError("the backend produced a non-finite velocity")
        except WbcError as e:
            ok, reason = False, f"stopped at t = {t:.4f} s (step {k}): {type(e).__name__}: {e}"
            break
        if observer is not None:
            observer(k, step)
        v = step.v
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(np.isfinite(vmax), np.abs(v) / vmax, 0.0)
        i = int(np.argmax(ratio))
        worst_speed = max(worst_speed, float(ratio[i]))
        if ratio[i] > 1 + SPEED_RTOL:
            breach("the speed", i, float(v[i]), float(vmax[i]), t)
        q = ik.integrate(q, v, dt)
        vs.append(v)
        qs.append(q)
        ts.append(t0 + (k + 1) * dt)
        check_position(q, ts[-1])
        for name, e in _task_errors(ik, q, ts[-1]).items():
            errors[name].append(e)
    stacked = {name: _stack_errors(rows) for name, rows in errors.items()}
    return IKRollout(len(vs), np.asarray(ts), np.asarray(qs), np.asarray(vs).reshape(len(vs), robot.nv),
                     {name: e for name, e in stacked.items() if e is not None}, ok, reason, worst_pos, worst_speed)
