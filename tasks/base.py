"""What every task shares.

A task turns the robot state and the time into what a solver combines:

* a :class:`PriorTask` gives the joint-space prior ``N(μ_q̈, Σ_q̈)``;
* a :class:`ConstraintTask` gives a soft constraint ``A q̈ ≈ b`` with ``Σ``
  (Sec. IV): for a task-space controller ``ẍ ~ N(μ_ẍ, Σ_ẍ)`` on coordinates
  with Jacobian ``J``, ``A = J``, ``b = μ_ẍ − J̇ q̇``, ``Σ = Σ_ẍ`` (Eq. 5).

A subclass says only what is particular to it.  Tasks see the robot through
:class:`wbc.robot.RobotModel`, their coordinates through
:class:`tasks.coordinates.Coordinates` and a learned controller through
:class:`tasks.policy.Policy`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from wbc import Gaussian, SoftConstraint
from wbc.errors import UnknownNameError
from wbc.robot import RobotModel

__all__ = ["ConstraintTask", "PriorTask", "Task"]


def _frames(coordinates: object) -> list[str]:
    """The robot frames that coordinates read: their ``frame``, and their ``parts``' (stacked coordinates)."""
    frame = getattr(coordinates, "frame", None)
    out = [frame] if isinstance(frame, str) else []
    for part in getattr(coordinates, "parts", ()):
        out += _frames(part)
    return out


class Task(ABC):
    """Common to all tasks: a name (what the solver's diagnostics and the recordings call it)."""

    name: str

    def check_robot(self, robot: RobotModel) -> None:
        """Raise if the task cannot run on ``robot``; the controller calls it when the task joins
        (construction, ``add_task``, ``replace_task``, ``set_prior``), so a misfit is named there and
        not at a later step.  The default checks that the frames of the task's ``coordinates`` (if it has
        any) are the robot's (:class:`UnknownNameError`)."""
        for frame in _frames(getattr(self, "coordinates", None)):
            if frame not in robot.frames:
                raise UnknownNameError(f"frame of task {self.name!r}", frame, robot.frames)


class PriorTask(Task):
    """Gives the joint-space prior ``N(μ_q̈, Σ_q̈)`` (Sec. III-B, Eq. 4 left)."""

    @abstractmethod
    def prior(self, robot: RobotModel, q: np.ndarray, qd: np.ndarray, t: float) -> Gaussian: ...


class ConstraintTask(Task):
    """Gives a soft constraint ``A q̈ ≈ b`` with covariance ``Σ``."""

    @abstractmethod
    def constraint(self, robot: RobotModel, q: np.ndarray, qd: np.ndarray, t: float) -> SoftConstraint: ...

    def error(self, robot: RobotModel, q: np.ndarray, qd: np.ndarray, t: float) -> np.ndarray | None:
        """Task-space position error (m or rad) to report, if the task has a target."""
        return None
