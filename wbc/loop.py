"""The control loop: controller and plant, step after step, everything recorded.

A fault in the middle of a rollout (a solver failure, an infeasible QP, a NaN
from the plant) stops the loop cleanly: the reason is returned and the partial
recording is kept.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from .controller import ControlStep, WholeBodyController
from .errors import ConfigError, WbcError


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
    """How a rollout ended."""

    steps: int
    t_end: float
    ok: bool
    reason: str = "completed"
    q: np.ndarray | None = None
    qd: np.ndarray | None = None
    extra: dict[str, Any] = field(default_factory=dict)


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


def run(controller: WholeBodyController, plant: Plant, q0: Any, qd0: Any | None, duration: float,
        sink: Sink | None = None, mode: str = "torque", t0: float = 0.0) -> RolloutResult:
    """Run the loop for ``duration`` seconds at the plant's ``dt``.

    ``mode="torque"`` sends ``u`` (Eq. 14) to the plant, ``"acceleration"``
    sends ``q̈`` (the kinematic plant of fast sweeps).
    """
    if mode not in ("torque", "acceleration"):
        raise ConfigError(f"mode must be 'torque' or 'acceleration', got {mode!r}")
    plant.reset(q0, qd0, t0)
    q = np.array(q0, dtype=float)
    qd = np.zeros(controller.robot.nv) if qd0 is None else np.array(qd0, dtype=float)
    n = int(round(duration / plant.dt))
    t = t0
    for i in range(n):
        t = t0 + i * plant.dt
        try:
            step = controller.step(q, qd, t)
            if not (np.isfinite(step.u).all() and np.isfinite(step.qdd).all()):
                raise WbcError("the controller produced a non-finite command")
        except Exception as e:  # a task, the robot model or the solver failed: stop cleanly, keep the recording
            return RolloutResult(i, t, False, f"stopped at t = {t:.4f} s: {type(e).__name__}: {e}", q, qd)
        if sink is not None:
            record_step(sink, step, q, qd, controller)
        try:
            q, qd = plant.step_torque(step.u) if mode == "torque" else plant.step_acceleration(step.qdd)
        except Exception as e:
            return RolloutResult(i + 1, t, False, f"the plant failed at t = {t:.4f} s: {type(e).__name__}: {e}", q, qd)
        if not (np.isfinite(q).all() and np.isfinite(qd).all()):
            return RolloutResult(i + 1, t + plant.dt, False, f"the plant state became non-finite at t = {t + plant.dt:.4f} s", q, qd)
    return RolloutResult(n, t0 + n * plant.dt, True, "completed", q, qd)
