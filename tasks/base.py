"""What every task shares.

A task turns the robot state and the time into what a solver combines:

* a :class:`PriorTask` gives the joint-space prior ``N(μ_q̈, Σ_q̈)``;
* a :class:`ConstraintTask` gives a soft constraint ``A q̈ ≈ b`` with ``Σ``
  (Sec. IV): for a task-space controller ``ẍ ~ N(μ_ẍ, Σ_ẍ)`` on coordinates
  with Jacobian ``J``, ``A = J``, ``b = μ_ẍ − J̇ q̇``, ``Σ = Σ_ẍ`` (Eq. 5).

A subclass says only what is particular to it.  Tasks see the robot through
:class:`wbc.robot.RobotModel` and a policy through :func:`policy_distribution`.
"""

from __future__ import annotations

import inspect
from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import Any

import numpy as np

from wbc import Gaussian, SoftConstraint
from wbc.errors import InputError, ShapeError, UnknownNameError
from wbc.robot import RobotModel

#: Names of the six rows of a frame Jacobian (linear first, world-aligned).
AXES = ("x", "y", "z", "wx", "wy", "wz")


_STATE_DEPENDENT: dict[type, bool] = {}


def _state_dependent(policy: Any) -> bool:
    """Whether ``policy.gains`` takes the state too (``gains(t, y)``, e.g. robust tracking)."""
    cls = type(policy)
    if cls not in _STATE_DEPENDENT:
        params = [p for p in inspect.signature(policy.gains).parameters.values()
                  if p.default is inspect.Parameter.empty and p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
        _STATE_DEPENDENT[cls] = len(params) >= 2
    return _STATE_DEPENDENT[cls]


def policy_distribution(policy: Any, t: float, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(μ_ẍ, Σ_ẍ)`` of ``policy`` at time ``t`` (s) and state ``y`` (Eq. 3).

    ``policy.gains(t)`` (a linear controller) or ``policy.gains(t, y)`` (one
    whose gains depend on the state, like robust tracking, Eq. 10–12), or
    ``policy.distribution(t, y)``.
    """
    dist = getattr(policy, "distribution", None)
    if dist is not None:
        mean, cov = dist(t, y)
        return np.asarray(mean, dtype=float), np.asarray(cov, dtype=float)
    K, k, Sigma_u = policy.gains(t, y) if _state_dependent(policy) else policy.gains(t)
    return K @ y + k, Sigma_u


def policy_cov_validated(policy: Any) -> bool:
    """Whether the policy's covariances were validated when it was built (wbc.promp controllers)."""
    from wbc.promp import ProMPController
    from wbc.promp.robust import RobustController

    return isinstance(policy, (ProMPController, RobustController))


def policy_dims(policy: Any) -> int | None:
    """Output dimension of a policy, if it says (``n_dims`` attribute)."""
    d = getattr(policy, "n_dims", None)
    return int(d) if d is not None else None


def select_rows(coords: str | Sequence[int] | Sequence[str]) -> np.ndarray:
    """Row indices of a frame Jacobian from ``"xy"``, ``("x", "wz")`` or ``(0, 1)``."""
    if isinstance(coords, str):
        if coords in AXES:
            items: list[Any] = [coords]
        else:
            items = list(coords)  # "xyz" → x, y, z
    else:
        items = list(coords)
    rows = []
    for c in items:
        if isinstance(c, str):
            if c not in AXES:
                raise UnknownNameError("coordinate", c, AXES)
            rows.append(AXES.index(c))
        else:
            i = int(c)
            if not 0 <= i < 6:
                raise InputError(f"coordinate index {i} is outside 0..5 (x, y, z, wx, wy, wz)")
            rows.append(i)
    if not rows:
        raise InputError("a task needs at least one coordinate")
    if len(set(rows)) != len(rows):
        raise InputError(f"coordinates repeat: {coords!r}")
    return np.asarray(rows, dtype=int)


def check_frame(robot: RobotModel, frame: str) -> None:
    if frame not in robot.frames:
        raise UnknownNameError("frame", frame, robot.frames)


class Task(ABC):
    """Common to all tasks: a name, and the covariance it reports over time."""

    name: str

    def covariance(self, t: float) -> np.ndarray | None:
        """The task's covariance at time ``t`` if it depends on t only (for priority profiles)."""
        return None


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


class FrameCoordinates:
    """Selected coordinates of a frame: position, velocity, Jacobian rows and drift.

    ``coords`` picks rows of the (6, nv) world-aligned frame Jacobian; positions
    exist for the linear rows only (angular rows have velocities but no
    position coordinate), so a task that needs positions uses linear rows.
    """

    def __init__(self, robot: RobotModel, frame: str, coords: str | Sequence[int] | Sequence[str] = "xyz"):
        check_frame(robot, frame)
        self.frame = frame
        self.rows = select_rows(coords)
        self.linear = bool((self.rows < 3).all())
        r0, r1 = int(self.rows[0]), int(self.rows[-1]) + 1
        # consecutive rows ("xyz", "xy") are a slice: a view instead of a gathered copy
        self._sel: slice | np.ndarray = slice(r0, r1) if np.array_equal(self.rows, np.arange(r0, r1)) else self.rows

    @property
    def dim(self) -> int:
        return int(self.rows.shape[0])

    def position(self, robot: RobotModel, q: np.ndarray) -> np.ndarray:
        if not self.linear:
            raise InputError(f"frame {self.frame!r}: angular coordinates have no position; use x, y, z")
        return robot.frame_position(q, self.frame)[self._sel]

    def jacobian(self, robot: RobotModel, q: np.ndarray) -> np.ndarray:
        return robot.frame_jacobian(q, self.frame)[self._sel]

    def drift(self, robot: RobotModel, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        return robot.frame_jdot_qd(q, qd, self.frame)[self._sel]

    def state(self, robot: RobotModel, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(y = [x, ẋ], J)`` with ``ẋ = J q̇``."""
        x, J, _ = self.terms(robot, q, qd)
        return np.concatenate([x, J @ qd]), J

    def terms(self, robot: RobotModel, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(x, J, J̇ q̇)`` of the selected (linear) coordinates in one call.

        Uses the robot's ``frame_state`` when it has one (optional in the
        protocol: one cache lookup instead of three).
        """
        if not self.linear:
            raise InputError(f"frame {self.frame!r}: angular coordinates have no position; use x, y, z")
        fs = getattr(robot, "frame_state", None)
        if fs is None:
            p, J, a = robot.frame_position(q, self.frame), robot.frame_jacobian(q, self.frame), \
                robot.frame_jdot_qd(q, qd, self.frame)
        else:
            p, J, a = fs(q, qd, self.frame)
        r = self._sel
        return p[r], J[r], a[r]


def check_policy_dim(policy: Any, dim: int, what: str) -> None:
    d = policy_dims(policy)
    if d is not None and d != dim:
        raise ShapeError(f"{what}: the policy has {d} dimensions but the task has {dim} coordinates")
