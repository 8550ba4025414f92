"""Where a task's coordinates come from: ``x``, its Jacobian ``J`` and the drift ``J̇ q̇``.

A task-space task (a PD attractor, a ProMP controller) needs of its
coordinates only

    x (d,),   J (d, nv) with ẋ = J q̇,   J̇ q̇ (d,) with ẍ = J q̈ + J̇ q̇,

the last two being what turns a commanded ``ẍ`` into the constraint
``J q̈ = ẍ − J̇ q̇`` of Eq. 5.  A :class:`Coordinates` object gives them; a
new kind of coordinate is one small subclass with :meth:`Coordinates.terms`.

* :class:`FrameCoordinates`: rows of a frame's position (world-aligned);
* :class:`CoMCoordinates`: rows of the centre of mass;
* :class:`FrameAxisCoordinates`: one axis of a frame, a unit vector in the world;
* :class:`StackedCoordinates`: several of these, one on top of the other.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import Any

import numpy as np

from wbc.errors import InputError, UnknownNameError
from wbc.robot import RobotModel

__all__ = ["AXES", "CoMCoordinates", "Coordinates", "FrameAxisCoordinates", "FrameCoordinates", "StackedCoordinates",
           "select_rows"]

#: Names of the six rows of a frame Jacobian (linear first, world-aligned).
AXES = ("x", "y", "z", "wx", "wy", "wz")


def select_rows(coords: str | Sequence[int] | Sequence[str]) -> np.ndarray:
    """Row indices of a frame Jacobian from ``"xy"``, ``("x", "wz")`` or ``(0, 1)``."""
    if isinstance(coords, str):
        items: list[Any] = [coords] if coords in AXES else list(coords)  # "xyz" → x, y, z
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


def _position_rows(coords: str | Sequence[int] | Sequence[str], what: str) -> np.ndarray | slice:
    """:func:`select_rows` restricted to x, y, z; consecutive rows as a slice (a view, not a copy)."""
    rows = select_rows(coords)
    if not (rows < 3).all():
        raise InputError(f"{what} has position coordinates x, y, z (0, 1, 2) only, got {coords!r}")
    r0, r1 = int(rows[0]), int(rows[-1]) + 1
    return slice(r0, r1) if np.array_equal(rows, np.arange(r0, r1)) else rows


class Coordinates(ABC):
    """``d`` coordinates of the robot: their value, Jacobian and drift at a state."""

    #: Number of coordinates ``d``.
    dim: int
    #: What they are, for names and messages (``"frame 'ee'"``, ``"the centre of mass"``).
    label: str

    @abstractmethod
    def terms(self, robot: RobotModel, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(x, J, J̇ q̇)`` at ``(q, q̇)``: ``(d,)`` in m, ``(d, nv)``, ``(d,)`` in m/s²."""

    @abstractmethod
    def position(self, robot: RobotModel, q: np.ndarray) -> np.ndarray:
        """``x`` at ``q``, ``(d,)`` in m."""


class FrameCoordinates(Coordinates):
    """Position coordinates (among x, y, z, world-aligned) of a frame's origin.

    ``coords`` picks rows of the frame's position and of its (6, nv) Jacobian:
    ``"xyz"``, ``"xy"``, ``("x", "z")`` or ``(0, 2)``.  Angular rows have
    velocities but no position coordinate and are refused here.
    """

    def __init__(self, robot: RobotModel, frame: str, coords: str | Sequence[int] | Sequence[str] = "xyz"):
        if frame not in robot.frames:
            raise UnknownNameError("frame", frame, robot.frames)
        self.frame = frame
        self.label = f"frame {frame!r}"
        self._sel = _position_rows(coords, self.label)
        self.rows = np.arange(3)[self._sel]
        self.dim = int(self.rows.shape[0])

    def terms(self, robot: RobotModel, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Uses the robot's ``frame_state`` when it has one (optional in the protocol: one cache
        lookup instead of three)."""
        fs = getattr(robot, "frame_state", None)
        if fs is None:
            p, J, a = robot.frame_position(q, self.frame), robot.frame_jacobian(q, self.frame), \
                robot.frame_jdot_qd(q, qd, self.frame)
        else:
            p, J, a = fs(q, qd, self.frame)
        r = self._sel
        return p[r], J[r], a[r]

    def position(self, robot: RobotModel, q: np.ndarray) -> np.ndarray:
        return robot.frame_position(q, self.frame)[self._sel]


class CoMCoordinates(Coordinates):
    """Coordinates (among x, y, z, world frame) of the centre of mass."""

    label = "the centre of mass"

    def __init__(self, coords: str | Sequence[int] | Sequence[str] = (0, 1, 2)):
        self._sel = _position_rows(coords, self.label)
        self.rows = np.arange(3)[self._sel]
        self.dim = int(self.rows.shape[0])

    def terms(self, robot: RobotModel, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        r = self._sel
        return robot.com_position(q)[r], robot.com_jacobian(q)[r], robot.com_jdot_qd(q, qd)[r]

    def position(self, robot: RobotModel, q: np.ndarray) -> np.ndarray:
        return robot.com_position(q)[self._sel]


def _skew(v: np.ndarray) -> np.ndarray:
    """``[v]×``: ``[v]× w = v × w``."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


class FrameAxisCoordinates(Coordinates):
    """One axis of a frame as a vector in the world: ``a = R e_k`` (3 coordinates, unit norm).

    With the frame's angular velocity ``ω = J_ω q̇`` (world-aligned rows 3–5 of its Jacobian),
    ``ȧ = ω × a = −[a]× J_ω q̇``, so ``J = −[a]× J_ω``, and ``ä = ω̇ × a + ω × (ω × a)``
    with ``ω̇ = J_ω q̈ + (J̇ q̇)_ω``: the drift ``J̇ q̇ = −[a]× (J̇ q̇)_ω + ω × (ω × a)``.
    A Gaussian over ``a`` (a ProMP of a palm's normal, say) ignores ``|a| = 1``: fine for
    the few-degree spreads of demonstrations, not for distributions over the whole sphere.
    ``axis``: ``"x"``, ``"y"`` or ``"z"``; units 1, 1/s, 1/s².
    """

    dim = 3

    def __init__(self, robot: RobotModel, frame: str, axis: str = "z"):
        if frame not in robot.frames:
            raise UnknownNameError("frame", frame, robot.frames)
        if axis not in ("x", "y", "z"):
            raise UnknownNameError("axis", axis, ["x", "y", "z"])
        self.frame, self.axis = frame, "xyz".index(axis)
        self.label = f"the {axis} axis of frame {frame!r}"

    def terms(self, robot: RobotModel, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        fs = getattr(robot, "frame_state", None)
        J, acc = (robot.frame_jacobian(q, self.frame), robot.frame_jdot_qd(q, qd, self.frame)) if fs is None \
            else fs(q, qd, self.frame)[1:]
        a = robot.frame_rotation(q, self.frame)[:, self.axis]
        Jw = J[3:]
        w = Jw @ qd
        return a, -_skew(a) @ Jw, np.cross(acc[3:], a) + np.cross(w, np.cross(w, a))

    def position(self, robot: RobotModel, q: np.ndarray) -> np.ndarray:
        return robot.frame_rotation(q, self.frame)[:, self.axis].copy()


class StackedCoordinates(Coordinates):
    """Several coordinates one on top of the other (a hand's position and its palm's normal, say):
    ``x``, ``J`` and ``J̇ q̇`` are the parts' stacked in the order given."""

    def __init__(self, parts: Sequence[Coordinates]):
        parts = list(parts)
        if not parts or not all(isinstance(c, Coordinates) for c in parts):
            raise InputError(f"StackedCoordinates takes a non-empty list of Coordinates, got {parts!r}")
        self.parts = parts
        self.dim = int(sum(c.dim for c in parts))
        self.label = " + ".join(c.label for c in parts)

    def terms(self, robot: RobotModel, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        xs, Js, ds = zip(*(c.terms(robot, q, qd) for c in self.parts))
        return np.concatenate(xs), np.vstack(Js), np.concatenate(ds)

    def position(self, robot: RobotModel, q: np.ndarray) -> np.ndarray:
        return np.concatenate([c.position(robot, q) for c in self.parts])
