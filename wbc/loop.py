"""The control loop: controller and plant, step after step — the only loop there is.

::

    rollout = run(controller, plant, q0, qd0, duration, sink=None, mode="torque", observers=())
    rollout.ok, rollout.reason, rollout.steps, rollout.q

With ``N = round(duration / dt)`` and ``t_k = t0 + k dt`` (``dt`` the
plant's period, s), step ``k = 0 … N−1`` does, in this order:

1. every observer's ``state(k, t_k, q_k, q̇_k)``;
2. ``controller.step(q_k, q̇_k, t_k)``: the tasks, the solve and the torque
   ``u = M q̈ + C q̇ + G`` of Eq. 14;
3. the sink's record of the step (:func:`record_step`) and every observer's
   ``step(k, step, q_k, q̇_k)``;
4. the plant holds the command for ``dt``: ``u`` (``mode="torque"``) or
   ``q̈`` (``mode="acceleration"``, the kinematic plant of fast sweeps),
   which gives ``(q_{k+1}, q̇_{k+1})``.

The last state ``(q_N, q̇_N)`` is observed as well (observers see ``N + 1``
states, the start and the end included), then every observer's ``end``.

Fault policy.  A project error (:class:`wbc.errors.WbcError`: a task, the
robot model or the solver refusing its input, an infeasible QP, a plant
refusing a command), a non-finite command or a non-finite plant state stops
the run cleanly: ``ok`` is False, ``reason`` says what happened and when,
and the sink and the observers keep everything up to the last finite state,
which is what ``q``, ``q̇``, ``t_end`` of the result hold.  Any other
exception (a ``TypeError``, a ``KeyError`` … a defect in the calling code,
not a fault of the rollout) propagates unchanged, with a note of the step
it was raised at; the sink keeps the steps before it.  So does any
exception an observer raises.  The loop has no
divergence guard of its own: a plant's state is judged finite or not
(limit-based health checks belong to the tasks and the plant).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from .controller import ControlStep, WholeBodyController
from .errors import ConfigError, InputError, WbcError


class Plant(Protocol):
    """What the loop needs from a simulated (or real) plant."""

    dt: float

    def reset(self, q: Any, qd: Any | None = None, t: float = 0.0) -> None: ...

    def step_torque(self, u: Any) -> tuple[np.ndarray, np.ndarray]: ...

    def step_acceleration(self, qdd: Any) -> tuple[np.ndarray, np.ndarray]: ...


class Sink(Protocol):
    def append(self, **values: Any) -> None: ...


@dataclass
class RolloutResult:
    """How a rollout ended.

    ``steps``: the commands the plant applied; ``t_end`` (s), ``q``, ``qd``: the
    last state the observers saw (the end of the run, or the last finite state
    before a fault); ``ok``: True when all ``N`` steps ran; ``reason``: why not.
    """

    steps: int
    t_end: float
    ok: bool
    reason: str = "completed"
    q: np.ndarray | None = None
    qd: np.ndarray | None = None
    extra: dict[str, Any] = field(default_factory=dict)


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


def record_step(sink: Sink, step: ControlStep, q: np.ndarray, qd: np.ndarray, controller: WholeBodyController) -> None:
    """Append one step: time, state, command, task errors and covariances, diagnostics."""
    robot = controller.robot
    errors = {}
    for task in controller.tasks:
        err = getattr(task, "error", None)
        e = err(robot, q, qd, step.t) if err is not None else None
        if e is not None:
            errors[task.name] = np.asarray(e, dtype=float)
    diag = step.result.diagnostics
    sink.append(
        t=step.t, q=q, qd=qd, qdd=step.qdd, u=step.u,
        task_error=errors,
        task_cov={c.name: c.cov for c in step.constraints},
        prior_cov=step.prior.cov,
        cond={d.name: d.condition_number for d in diag},
        incompatible={d.name: float(d.incompatible) for d in diag},
        residual={d.name: d.residual for d in diag},
    )


class _SinkRecorder(Observer):
    def __init__(self, sink: Sink, controller: WholeBodyController):
        self.sink, self.controller = sink, controller

    def step(self, k: int, step: ControlStep, q: np.ndarray, qd: np.ndarray) -> None:
        record_step(self.sink, step, q, qd, self.controller)


def _overridden(observers: Sequence[Observer], hook: str) -> list[Any]:
    """The observers' bound ``hook`` methods, leaving out the ones that do nothing."""
    return [getattr(o, hook) for o in observers if getattr(type(o), hook, None) is not getattr(Observer, hook)]


def _at(t: float, k: int) -> str:
    return f"at t = {t:.4f} s (step {k})"


def run(controller: WholeBodyController, plant: Plant, q0: Any, qd0: Any | None, duration: float,
        sink: Sink | None = None, mode: str = "torque", t0: float = 0.0,
        observers: Sequence[Observer] = ()) -> RolloutResult:
    """Run the loop for ``duration`` seconds at the plant's ``dt`` from ``(q0, qd0)`` (at rest if ``qd0`` is None).

    ``sink`` (a :class:`wbc.recorder.Recorder`, say) records every step; ``observers``
    see every state and step (see the module docstring for the order and the
    fault policy).
    """
    if mode not in ("torque", "acceleration"):
        raise ConfigError(f"mode must be 'torque' or 'acceleration', got {mode!r}")
    if not (isinstance(duration, (int, float, np.integer, np.floating)) and np.isfinite(duration) and duration >= 0):
        raise InputError(f"duration must be a finite number of seconds >= 0, got {duration!r}")
    watchers = list(observers) + ([_SinkRecorder(sink, controller)] if sink is not None else [])
    on_state, on_step, on_end = (_overridden(watchers, h) for h in ("state", "step", "end"))
    plant.reset(q0, qd0, t0)
    q = np.array(q0, dtype=float)
    qd = np.zeros(controller.robot.nv) if qd0 is None else np.array(qd0, dtype=float)
    dt = plant.dt
    controller.bind_period(dt)  # the limits need the control period: the plant's
    n = int(round(duration / dt))
    send = plant.step_torque if mode == "torque" else plant.step_acceleration
    torque = mode == "torque"
    k, ok, reason = 0, True, "completed"
    steps = 0  # commands the plant applied
    while True:
        t = t0 + k * dt
        for observe in on_state:
            observe(k, t, q, qd)
        if k == n:
            break
        try:
            step = controller.step(q, qd, t)
            command = step.u if torque else step.qdd
            if not np.isfinite(command).all():
                raise WbcError(f"the controller produced a non-finite {'torque' if torque else 'acceleration'}")
        except WbcError as e:  # a task, the robot model or the solver refused: stop, keep the recording
            ok, reason = False, f"stopped {_at(t, k)}: {type(e).__name__}: {e}"
            break
        except Exception as e:
            e.add_note(f"wbc.loop.run: raised {_at(t, k)}; the sink holds the {k} steps before")
            raise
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
        if not (np.isfinite(q_next).all() and np.isfinite(qd_next).all()):
            ok, reason = False, f"the plant state became non-finite at t = {t0 + (k + 1) * dt:.4f} s (after step {k})"
            break
        q, qd = q_next, qd_next
        k += 1
    result = RolloutResult(steps, t0 + k * dt, ok, reason, q, qd)  # state k: the last one observed
    for finish in on_end:
        finish(result)
    return result
