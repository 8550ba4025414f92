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
from wbc.robot import RobotModel

__all__ = ["ConstraintTask", "PriorTask", "Task"]


class Task(ABC):
    """Common to all tasks: a name (what the solver's diagnostics and the recordings call it)."""

    name: str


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
