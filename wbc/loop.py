"""The control loop: controller and plant, step after step — the only loop there is.

::

    rollout = run(controller, plant, q0, qd0, duration, sink=None, mode="torque", observers=(),
                  on_violation="stop")
    rollout.ok, rollout.reason, rollout.steps, rollout.q, rollout.health

With ``N = round(duration / dt)`` and ``t_k = t0 + k dt`` (``dt`` the
plant's period, s), step ``k = 0 … N−1`` does, in this order:

1. every observer's ``state(k, t_k, q_k, q̇_k)``;
2. ``controller.step(q_k, q̇_k, t_k)``: the tasks, the solve and the torque
   ``u = M q̈ + C q̇ + G`` of Eq. 14; at every ``task_every``-th step (every
   step with a sink) the tasks' errors and diagnostics go to the health record;
3. every observer's ``step(k, step, q_k, q̇_k)``;
4. the plant holds the command for ``dt``: ``u`` (``mode="torque"``) or
   ``q̈`` (``mode="acceleration"``, the kinematic plant of fast sweeps),
   which gives ``(q_{k+1}, q̇_{k+1})`` and the torque it applied
   (``plant.applied_torque``, after any clipping);
5. the sink's record of the step (:func:`record_step`: the commanded ``u``
   and the applied ``u_applied``);
6. the health checks (:mod:`wbc.health`) of state ``k+1`` and of the
   torques of step ``k``: positions, speeds and applied torques against the
   robot's limits, the plant's own velocity cap, commanded against applied
   torque.

The last state ``(q_N, q̇_N)`` is observed as well (observers see ``N + 1``
states, the start and the end included), then every observer's ``end``.
The start state is checked too.

Safety policy (``on_violation``, docs/loop.md).  ``"stop"`` (the default, a
controller for real robots): the first state or step beyond a safety limit
ends the run — the state that broke it is observed, no control step is
computed from it — with ``ok`` False and a ``reason`` naming the check, the
joint, its value, the limit, the ratio and the time.  ``"record"``: the run
goes on, every violation is counted in ``rollout.health``, and the run ends
``ok`` False with the first violation's reason.

Fault policy.  A project error (:class:`wbc.errors.WbcError`: a task, the
robot model or the solver refusing its input, an infeasible QP, a plant
refusing a command), a non-finite command or a non-finite plant state stops
the run cleanly: ``ok`` is False, ``reason`` says what happened and when,
and the sink and the observers keep everything up to the last finite state,
which is what ``q``, ``q̇``, ``t_end`` of the result hold (the sink holds the
steps the plant applied).  Any other
exception (a ``TypeError``, a ``KeyError`` … a defect in the calling code,
not a fault of the rollout) propagates unchanged, with a note of the step
it was raised at; the sink keeps the steps before it.  So does any
exception an observer raises.

Watchers.  Inside ``with watching(factory):`` every run calls
``factory(controller, plant)`` once, before the plant is reset, and adds the
observer it returns (or nothing, for None) after the run's own: a way to
watch runs that other code starts (``robots.scene.capture`` records the
experiments' rollouts for the viewer this way) without changing that code.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from .controller import ControlStep, WholeBodyController
from .errors import ConfigError, InputError, WbcError
from .health import POLICIES, HealthMonitor, HealthRecord, Tolerances

_INF = float("inf")


def _finite(x: Any) -> bool:
    """Whether every entry of ``x`` is finite: ``x·x`` for a float64 vector (NaN or inf make it so; an entry
    beyond ~1e154 overflows it, and the full test decides), ``np.isfinite`` otherwise."""
    if x.__class__ is np.ndarray and x.dtype == np.float64 and x.ndim == 1:
        s = x @ x
        if s < _INF:
            return True
    return bool(np.isfinite(x).all())


class Plant(Protocol):
    """What the loop needs from a simulated (or real) plant.

    ``applied_torque``: (nv,) N·m, the torque the plant applied over its last
    step (after any clipping; for a plant that integrates q̈, the torque its
    own model needs for it).  ``velocity_cap``: (nv,) or one number, rad/s,
    the speed at which the plant silently caps a joint (inf where it never
    does).
    """

    dt: float
    applied_torque: np.ndarray
    velocity_cap: Any

    def reset(self, q: Any, qd: Any | None = None, t: float = 0.0) -> None: ...

    def step_torque(self, u: Any) -> tuple[np.ndarray, np.ndarray]: ...

    def step_acceleration(self, qdd: Any) -> tuple[np.ndarray, np.ndarray]: ...


class Sink(Protocol):
    def append(self, **values: Any) -> None: ...


@dataclass
class RolloutResult:
    """How a rollout ended.

    ``steps``: the commands the plant applied; ``t_end`` (s), ``q``, ``qd``: the
    last state the observers saw (the end of the run, the state that broke a
    safety limit, or the last finite state before a fault); ``ok``: True when
    all ``N`` steps ran and no safety limit was broken; ``reason``: why not;
    ``health``: every check and every task over the run (:mod:`wbc.health`).
    """

    steps: int
    t_end: float
    ok: bool
    reason: str = "completed"
    q: np.ndarray | None = None
    qd: np.ndarray | None = None
    extra: dict[str, Any] = field(default_factory=dict)
    health: HealthRecord | None = None


class Observer:
    """Watches a run: every state it reaches, every control step, its end.

    Subclass and override what you need; the defaults do nothing.  An
    observer must not change the arrays it is shown.
    """

    def state(self, k: int, t: float, q: np.ndarray, qd: np.ndarray) -> None:
        """State ``k`` at ``t`` s: ``k = 0`` is the start, ``k = N`` the end; called before the step from it."""

    def step(self, k: int, step: ControlStep, q: np.ndarray, qd: np.ndarray) -> None:
        """Control step ``k`` (computed from state ``k``), before the plant applies it."""

    def end(self, rollout: RolloutResult) -> None:
        """Once, when the run has ended, completed or stopped by a fault."""


#: The factories of the enclosing :func:`watching` blocks, outermost first.
_WATCHERS: ContextVar[tuple[Callable[[WholeBodyController, Plant], Observer | None], ...]] = ContextVar(
    "wbc_loop_watchers", default=())


@contextmanager
def watching(factory: Callable[[WholeBodyController, Plant], Observer | None]) -> Iterator[None]:
    """Within the block, every :func:`run` adds ``factory(controller, plant)`` to its observers (None: none);
    blocks nest.  See the module docstring, "Watchers"."""
    if not callable(factory):
        raise InputError(f"watching needs a callable factory(controller, plant), got {factory!r}")
    token = _WATCHERS.set((*_WATCHERS.get(), factory))
    try:
        yield
    finally:
        _WATCHERS.reset(token)


def task_errors(controller: WholeBodyController, q: np.ndarray, qd: np.ndarray, t: float) -> dict[str, np.ndarray]:
    """``{task name: error}`` of the controller's tasks that have ``error(robot, q, q̇, t)``, in the task's units."""
    robot = controller.robot
    errors = {}
    for task in controller.tasks:
        err = getattr(task, "error", None)
        e = err(robot, q, qd, t) if err is not None else None
        if e is not None:
            errors[task.name] = np.asarray(e, dtype=float)
    return errors


def record_step(sink: Sink, step: ControlStep, q: np.ndarray, qd: np.ndarray, controller: WholeBodyController,
                u_applied: np.ndarray | None = None, errors: dict[str, np.ndarray] | None = None) -> None:
    """Append one step: time, state, command (``u``, N·m), the torque the plant applied (``u_applied``, N·m;
    NaN if not given), task errors (:func:`task_errors` unless given) and covariances, diagnostics."""
    if errors is None:
        errors = task_errors(controller, q, qd, step.t)
    if u_applied is None:
        u_applied = np.full(np.shape(step.u), np.nan)
    diag = step.result.diagnostics
    cond = {d.name: d.condition_number for d in diag}
    incompatible = {d.name: float(d.incompatible) for d in diag}
    residual = {d.name: d.residual for d in diag}
    task_cov = {c.name: c.cov for c in step.constraints}
    # an inactive contact or task: its channels hold NaN (the same channels at every step, a contact switched
    # on or off mid-run, a task that starts later; a task without ``dim`` has no channel until it is active)
    for c in (*getattr(controller, "contacts", ()), *getattr(controller, "tasks", ())):
        dim = getattr(c, "dim", None)
        if c.name not in task_cov and isinstance(dim, (int, np.integer)):
            task_cov[c.name] = np.full((dim, dim), np.nan)
            cond[c.name] = incompatible[c.name] = residual[c.name] = np.nan
    sink.append(
        t=step.t, q=q, qd=qd, qdd=step.qdd, u=step.u, u_applied=u_applied,
        task_error=errors,
        task_cov=task_cov,
        prior_cov=step.prior.cov,
        cond=cond,
        incompatible=incompatible,
        residual=residual,
    )


def _overridden(observers: Sequence[Observer], hook: str) -> list[Any]:
    """The observers' bound ``hook`` methods, leaving out the ones that do nothing."""
    return [getattr(o, hook) for o in observers if getattr(type(o), hook, None) is not getattr(Observer, hook)]


def _at(t: float, k: int) -> str:
    return f"at t = {t:.4f} s (step {k})"


def _plant_reports(plant: Plant) -> Any:
    missing = [a for a in ("applied_torque", "velocity_cap") if not hasattr(plant, a)]
    if missing:
        raise ConfigError(f"the plant {type(plant).__name__} does not report {', '.join(missing)}: wbc.loop.run "
                          f"checks what the plant applied (see wbc.loop.Plant)")
    return plant.velocity_cap


def run(controller: WholeBodyController, plant: Plant, q0: Any, qd0: Any | None, duration: float,
        sink: Sink | None = None, mode: str = "torque", t0: float = 0.0,
        observers: Sequence[Observer] = (), on_violation: str = "stop",
        tolerances: Tolerances | None = None, task_every: int = 10) -> RolloutResult:
    """Run the loop for ``duration`` seconds at the plant's ``dt`` from ``(q0, qd0)`` (at rest if ``qd0`` is None).

    ``sink`` (a :class:`wbc.recorder.Recorder`, say) records every step the plant applied; ``observers``
    see every state and step; ``on_violation`` is ``"stop"`` or ``"record"``, ``tolerances`` how far past
    a limit is still at it (:class:`wbc.health.Tolerances`), ``task_every`` how often the health
    record reads the tasks' errors and the solve's per-task diagnostics (every step when a sink records
    them; see :mod:`wbc.health`).  See the module docstring for the order, the safety and the fault policy.
    """
    if mode not in ("torque", "acceleration"):
        raise ConfigError(f"mode must be 'torque' or 'acceleration', got {mode!r}")
    if on_violation not in POLICIES:
        raise ConfigError(f"on_violation must be 'stop' or 'record', got {on_violation!r}")
    if not (isinstance(task_every, (int, np.integer)) and not isinstance(task_every, bool)
            and task_every >= 1):
        raise ConfigError(f"task_every must be an integer >= 1 (control steps), got {task_every!r}")
    if not (isinstance(duration, (int, float, np.integer, np.floating)) and not isinstance(duration, bool)
            and np.isfinite(duration) and duration >= 0):
        raise InputError(f"duration must be a finite number of seconds >= 0, got {duration!r}")
    torque = mode == "torque"
    watchers = [o for f in _WATCHERS.get() if (o := f(controller, plant)) is not None]
    if watchers:
        observers = (*observers, *watchers)
    on_state, on_step, on_end = (_overridden(observers, h) for h in ("state", "step", "end"))
    plant.reset(q0, qd0, t0)
    monitor = HealthMonitor(controller.robot, _plant_reports(plant), torque, on_violation, tolerances)
    stop_at_violation = on_violation == "stop"
    q = np.array(q0, dtype=float)
    qd = np.zeros(controller.robot.nv) if qd0 is None else np.array(qd0, dtype=float)
    dt = plant.dt
    controller.bind_period(dt)  # the limits need the control period: the plant's
    true_state = hasattr(plant, "true_q")
    n = int(round(duration / dt))
    send = plant.step_torque if torque else plant.step_acceleration
    k, ok, reason = 0, True, "completed"
    steps = 0  # commands the plant applied
    broken = monitor.check(0, t0, q, qd) is not None and stop_at_violation
    while True:
        t = t0 + k * dt
        for observe in on_state:
            observe(k, t, q, qd)
        if k == n or broken:
            break
        try:
            step = controller.step(q, qd, t)
            command = step.u if torque else step.qdd
            if not _finite(command):
                raise WbcError(f"the controller produced a non-finite {'torque' if torque else 'acceleration'}")
            read_tasks = sink is not None or k % task_every == 0
            errors = task_errors(controller, q, qd, t) if read_tasks else None
        except WbcError as e:  # a task, the robot model or the solver refused: stop, keep the recording
            ok, reason = False, f"stopped {_at(t, k)}: {type(e).__name__}: {e}"
            break
        except Exception as e:
            e.add_note(f"wbc.loop.run: raised {_at(t, k)}; the sink holds the {k} steps before")
            raise
        if read_tasks:
            monitor.tasks(t, step, errors)
        for observe in on_step:  # the observers' own errors are theirs: they propagate
            observe(k, step, q, qd)
        try:
            q_next, qd_next = send(command)
        except WbcError as e:
            ok, reason = False, f"the plant failed {_at(t, k)}: {type(e).__name__}: {e}"
            break
        except Exception as e:
            e.add_note(f"wbc.loop.run: raised by the plant {_at(t, k)}")
            raise
        steps += 1
        applied = plant.applied_torque
        if sink is not None:
            record_step(sink, step, q, qd, controller, applied, errors)
        if not (_finite(q_next) and _finite(qd_next)):
            ok, reason = False, f"the plant state became non-finite at t = {t0 + (k + 1) * dt:.4f} s (after step {k})"
            break
        q, qd = q_next, qd_next
        k += 1
        if true_state:  # judged on the plant's true state (a plant seen through sensor faults)
            true_q, true_qd = plant.true_q, plant.true_qd
        else:
            true_q, true_qd = q, qd
        if monitor.check(k, t0 + k * dt, true_q, true_qd, step.u, applied, t) is not None and stop_at_violation:
            broken = True
    health = monitor.record
    if health.reason is not None:  # a safety limit was broken: the run failed, whatever came after
        reason = health.reason if ok else f"{health.reason}; then {reason}"
        ok = False
    result = RolloutResult(steps, t0 + k * dt, ok, reason, q, qd, health=health)  # state k: the last one observed
    for finish in on_end:
        finish(result)
    return result
