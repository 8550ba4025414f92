"""Where a task's coordinates come from: ``x``, its Jacobian ``J`` and the drift ``J̇ q̇``.

A task-space task (a PD attractor, a ProMP controller) needs of its
coordinates only

    x (d,),   J (d, nv) with ẋ = J q̇,   J̇ q̇ (d,) with ẍ = J q̈ + J̇ q̇,

the last two being what turns a commanded ``ẍ`` into the constraint
``J q̈ = ẍ − J̇ q̇`` of Eq. 5.  A :class:`Coordinates` object gives them; a
new kind of coordinate is one small subclass with :meth:`Coordinates.terms`.

* :class:`FrameCoordinates`: rows of a frame's position (world-aligned, or in another frame);
* :class:`FrameOrientationCoordinates`: a frame's orientation, on SO(3) (3 rows);
* :class:`FramePoseCoordinates`: a frame's position and orientation (6 rows, position first);
* :class:`FrameRotationVectorCoordinates`: a frame's orientation as a vector, the rotation vector
  ``log(R R_refᵀ)`` in the tangent space at a reference (for a ProMP over orientations);
* :class:`CoMCoordinates`: rows of the centre of mass;
* :class:`FrameAxisCoordinates`: one axis of a frame, a unit vector in the world;
* :class:`FrameGazeCoordinates`: a frame's axis against the direction to a point (gaze, pointing);
* :class:`StackedCoordinates`: several of these, one on top of the other.

Most coordinates are vectors: ``x`` is (d,) and a task's error is ``x* − x``.  Orientation and pose
are not (``vector`` is False): ``x`` is a rotation matrix (3, 3) or a homogeneous pose (4, 4), the
velocity rows are the angular velocity ``ω`` (rad/s), and the error ``x* ⊖ x`` is
:meth:`Coordinates.difference`, the SO(3) logarithm ``log(R* Rᵀ)`` (rad); a target is read by
:meth:`Coordinates.check_target` (a rotation matrix, a quaternion ``(x, y, z, w)`` or a 4×4 pose).

Relative frames: with ``relative_to="b"`` the frame's position, orientation or pose is expressed in
frame ``b`` (both frames move): ``p = R_bᵀ (p_f − p_b)``, ``R = R_bᵀ R_f``, velocities in ``b``'s
axes (:func:`relative_frame_terms` gives the Jacobian and the drift).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import Any

import numpy as np

from wbc import so3
from wbc.errors import InputError, ShapeError, UnknownNameError
from wbc.robot import RobotModel
from wbc.validation import as_vector

__all__ = ["AXES", "CoMCoordinates", "Coordinates", "FrameAxisCoordinates", "FrameCoordinates",
           "FrameGazeCoordinates", "FrameOrientationCoordinates", "FramePoseCoordinates",
           "FrameRotationVectorCoordinates", "StackedCoordinates", "as_pose", "relative_frame_terms", "select_rows"]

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


def _position_rows(coords: str | Sequence[int] | Sequence[str], what: str, hint: str = "") -> np.ndarray | slice:
    """:func:`select_rows` restricted to x, y, z; consecutive rows as a slice (a view, not a copy)."""
    rows = select_rows(coords)
    if not (rows < 3).all():
        raise InputError(f"{what} has position coordinates x, y, z (0, 1, 2) only, got {coords!r}{hint}")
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
        """``(x, J, J̇ q̇)`` at ``(q, q̇)``: ``(d,)`` in m, ``(d, nv)``, ``(d,)`` in m/s² (``x`` a rotation
        (3, 3) or a pose (4, 4) when ``vector`` is False; its velocity rows in rad/s)."""

    @abstractmethod
    def position(self, robot: RobotModel, q: np.ndarray) -> np.ndarray:
        """``x`` at ``q``, ``(d,)`` in m (or the rotation, the pose, when ``vector`` is False)."""

    #: ``x`` is a (d,) vector and ``x* − x`` its error; False for a rotation or a pose (then only a PD
    #: task takes the coordinates: a Gaussian over them needs a vector, :class:`FrameRotationVectorCoordinates`).
    vector: bool = True

    def check_target(self, value: Any, what: str) -> np.ndarray:
        """A target ``x*`` as these coordinates hold it, validated (a (d,) vector here); errors name ``what``."""
        return as_vector(value, what, self.dim)

    def difference(self, target: np.ndarray, x: np.ndarray) -> np.ndarray:
        """``x* ⊖ x`` (d,): the error a PD law drives to zero, ``x* − x`` for vectors."""
        return target - x


def _frame_state(robot: RobotModel, q: np.ndarray, qd: np.ndarray, frame: str
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(p, J, J̇ q̇)`` of a frame in the world (the robot's ``frame_state`` when it has one: one cache lookup)."""
    fs = getattr(robot, "frame_state", None)
    if fs is None:
        return robot.frame_position(q, frame), robot.frame_jacobian(q, frame), robot.frame_jdot_qd(q, qd, frame)
    return fs(q, qd, frame)


def relative_frame_terms(robot: RobotModel, q: np.ndarray, qd: np.ndarray, frame: str, base: str
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Frame ``frame`` (f) in frame ``base`` (b), both moving: ``(p, R, J, J̇ q̇)``.

    ``p = R_bᵀ d`` with ``d = p_f − p_b`` (m), ``R = R_bᵀ R_f``; ``J`` (6, nv) and ``J̇ q̇`` (6,) give the
    velocity ``[ṗ; ω]`` and the acceleration in ``b``'s axes, ``ω = R_bᵀ (ω_f − ω_b)`` so that
    ``Ṙ = [ω]× R`` (the same relation as a world frame's: the SO(3) PD law holds unchanged in ``b``).
    With ``u = v_f − v_b − ω_b × d`` (so ``ṗ = R_bᵀ u``):

        J_v = R_bᵀ (J_f,v − J_b,v + [d]× J_b,ω),          J_ω = R_bᵀ (J_f,ω − J_b,ω),
        (J̇ q̇)_v = R_bᵀ (a_f − a_b − α_b × d − ω_b × ḋ − ω_b × u),   ḋ = v_f − v_b,
        (J̇ q̇)_ω = R_bᵀ (α_f − α_b − ω_b × (ω_f − ω_b)),

    ``a, α`` the frames' world drifts (linear, angular parts of their ``J̇ q̇``).
    """
    pf, Jf, af = _frame_state(robot, q, qd, frame)
    pb, Jb, ab = _frame_state(robot, q, qd, base)
    Rf, Rb = robot.frame_rotation(q, frame), robot.frame_rotation(q, base)
    d = pf - pb
    vf, wf, vb, wb = Jf[:3] @ qd, Jf[3:] @ qd, Jb[:3] @ qd, Jb[3:] @ qd
    dd = vf - vb
    u = dd - so3.cross(wb, d)
    J = np.empty_like(Jf)
    J[:3] = Rb.T @ (Jf[:3] - Jb[:3] + so3.skew(d) @ Jb[3:])
    J[3:] = Rb.T @ (Jf[3:] - Jb[3:])
    drift = np.concatenate([
        Rb.T @ (af[:3] - ab[:3] - so3.cross(ab[3:], d) - so3.cross(wb, dd) - so3.cross(wb, u)),
        Rb.T @ (af[3:] - ab[3:] - so3.cross(wb, wf - wb)),
    ])
    return Rb.T @ d, Rb.T @ Rf, J, drift


class _FrameBased(Coordinates):
    """A frame, in the world or (``relative_to``) in another frame of the robot."""

    def _init_frames(self, robot: RobotModel, frame: str, relative_to: str | None) -> None:
        for f in (frame,) if relative_to is None else (frame, relative_to):
            if f not in robot.frames:
                raise UnknownNameError("frame", f, robot.frames)
        if relative_to == frame:
            raise InputError(f"frame {frame!r} relative to itself is constant: pick another frame for relative_to")
        self.frame, self.relative_to = frame, relative_to
        self._where = "" if relative_to is None else f" in frame {relative_to!r}"

    def _state(self, robot: RobotModel, q: np.ndarray, qd: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(p, R, J, J̇ q̇)`` of the frame (6 rows, linear first), world-aligned or in ``relative_to``."""
        if self.relative_to is not None:
            return relative_frame_terms(robot, q, qd, self.frame, self.relative_to)
        p, J, a = _frame_state(robot, q, qd, self.frame)
        return p, robot.frame_rotation(q, self.frame), J, a

    def _placement(self, robot: RobotModel, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(p, R)`` of the frame, in the world or in ``relative_to``."""
        p, R = robot.frame_position(q, self.frame), robot.frame_rotation(q, self.frame)
        if self.relative_to is None:
            return p, R
        pb, Rb = robot.frame_position(q, self.relative_to), robot.frame_rotation(q, self.relative_to)
        return Rb.T @ (p - pb), Rb.T @ R


class FrameCoordinates(_FrameBased):
    """Position coordinates (among x, y, z, world-aligned) of a frame's origin.

    ``coords`` picks rows of the frame's position and of its (6, nv) Jacobian:
    ``"xyz"``, ``"xy"``, ``("x", "z")`` or ``(0, 2)``.  Angular rows have
    velocities but no position coordinate and are refused here (an orientation is
    :class:`FrameOrientationCoordinates`, a pose :class:`FramePoseCoordinates`).
    ``relative_to``: the position in that frame instead, ``R_bᵀ (p − p_b)``
    (:func:`relative_frame_terms`).
    """

    def __init__(self, robot: RobotModel, frame: str, coords: str | Sequence[int] | Sequence[str] = "xyz",
                 relative_to: str | None = None):
        self._init_frames(robot, frame, relative_to)
        self.label = f"frame {frame!r}{self._where}"
        self._sel = _position_rows(coords, self.label, "; for angular rows use coords=\"orientation\" or \"pose\" "
                                   "(FrameOrientationCoordinates, FramePoseCoordinates)")
        self.rows = np.arange(3)[self._sel]
        self.dim = int(self.rows.shape[0])

    def terms(self, robot: RobotModel, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Uses the robot's ``frame_state`` when it has one (optional in the protocol: one cache
        lookup instead of three)."""
        r = self._sel
        if self.relative_to is None:
            p, J, a = _frame_state(robot, q, qd, self.frame)
        else:
            p, _, J, a = relative_frame_terms(robot, q, qd, self.frame, self.relative_to)
        return p[r], J[r], a[r]

    def position(self, robot: RobotModel, q: np.ndarray) -> np.ndarray:
        if self.relative_to is None:
            return robot.frame_position(q, self.frame)[self._sel]
        return self._placement(robot, q)[0][self._sel]


class FrameOrientationCoordinates(_FrameBased):
    """A frame's orientation on SO(3): ``x = R`` (3, 3), velocity ``ω = J_ω q̇`` (rows 3–5 of the
    world-aligned Jacobian, rad/s), drift the angular part of the classical ``J̇ q̇``; error
    ``log(R* Rᵀ)`` (rad, world axes: the rotation that takes ``R`` to ``R*`` is ``exp`` of it).

    A target is a rotation matrix, a unit quaternion ``(x, y, z, w)`` or a 4×4 pose (its rotation)
    (:func:`wbc.so3.as_rotation`).  ``relative_to``: the orientation in that frame, ``R_bᵀ R``.
    ``vector`` is False: for a ProMP over orientations use :class:`FrameRotationVectorCoordinates`.
    """

    dim = 3
    vector = False

    def __init__(self, robot: RobotModel, frame: str, relative_to: str | None = None):
        self._init_frames(robot, frame, relative_to)
        self.label = f"the orientation of frame {frame!r}{self._where}"

    def terms(self, robot: RobotModel, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        _, R, J, a = self._state(robot, q, qd)
        return R, J[3:], a[3:]

    def position(self, robot: RobotModel, q: np.ndarray) -> np.ndarray:
        return self._placement(robot, q)[1]

    def check_target(self, value: Any, what: str) -> np.ndarray:
        return so3.as_rotation(value, what)

    def difference(self, target: np.ndarray, x: np.ndarray) -> np.ndarray:
        return so3.log(target @ x.T)


def as_pose(value: Any, what: str = "pose") -> np.ndarray:
    """A homogeneous pose (4, 4) from a 4×4 matrix, a pinocchio ``SE3``, a (7,) ``[x, y, z, qx, qy, qz, qw]``
    (pinocchio's XYZQUAT, quaternion scalar last) or a pair ``(position (3,), rotation)`` with the
    rotation as :func:`wbc.so3.as_rotation` takes it."""
    hom = getattr(value, "homogeneous", None)
    if hom is not None and not isinstance(value, np.ndarray):
        value = hom
    if isinstance(value, tuple | list) and len(value) == 2:
        p, R = as_vector(value[0], f"{what} position", 3), so3.as_rotation(value[1], f"{what} rotation")
    else:
        a = np.asarray(value, dtype=float)
        if a.shape == (7,):
            p, R = as_vector(a[:3], f"{what} position", 3), so3.quaternion_to_rotation(a[3:], f"{what} quaternion")
        elif a.shape == (4, 4):
            p, R = as_vector(a[:3, 3], f"{what} position", 3), so3.as_rotation(a, what)
        else:
            raise ShapeError(f"{what} must be a 4×4 pose, a (7,) [x, y, z, qx, qy, qz, qw] or (position, rotation), "
                             f"got shape {a.shape}")
    return _homogeneous(p, R)


def _homogeneous(p: np.ndarray, R: np.ndarray) -> np.ndarray:
    """The 4×4 pose of position ``p`` (3,) and rotation ``R`` (3, 3)."""
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, p
    return T


class FramePoseCoordinates(_FrameBased):
    """A frame's pose: ``x = T`` (4, 4), 6 rows ``[position; orientation]``: velocity ``[ṗ; ω] = J q̇`` (the
    world-aligned Jacobian, m/s and rad/s), drift the classical ``J̇ q̇``, error
    ``[p* − p; log(R* Rᵀ)]`` (m, rad; world axes, or ``relative_to``'s).  A target is what
    :func:`as_pose` takes (a 4×4 pose, an ``SE3``, ``[p, quaternion (x, y, z, w)]``, ``(p, R)``)."""

    dim = 6
    vector = False

    def __init__(self, robot: RobotModel, frame: str, relative_to: str | None = None):
        self._init_frames(robot, frame, relative_to)
        self.label = f"the pose of frame {frame!r}{self._where}"

    def terms(self, robot: RobotModel, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        p, R, J, a = self._state(robot, q, qd)
        return _homogeneous(p, R), J, a

    def position(self, robot: RobotModel, q: np.ndarray) -> np.ndarray:
        return _homogeneous(*self._placement(robot, q))

    def check_target(self, value: Any, what: str) -> np.ndarray:
        return as_pose(value, what)

    def difference(self, target: np.ndarray, x: np.ndarray) -> np.ndarray:
        return np.concatenate([target[:3, 3] - x[:3, 3], so3.log(target[:3, :3] @ x[:3, :3].T)])


class FrameRotationVectorCoordinates(_FrameBased):
    """A frame's orientation as a vector: the rotation vector ``φ = log(R R_refᵀ)`` (3,), rad, in the
    tangent space at a fixed reference ``R_ref`` (world axes; ``R = exp(φ) R_ref``).

    Where a Gaussian over orientations makes sense: take ``R_ref`` the demonstrations' mean
    orientation (:func:`wbc.so3.karcher_mean`), map each demonstrated ``R(t)`` to ``φ(t)``
    (:meth:`to_vector`), learn a ProMP over ``φ`` and run it with :class:`~tasks.ProMPTask`
    (docs/promp.md, "Orientations").  The chart is exact (no small-angle approximation) for
    ``|φ| < π``; keep the orientations within π/2 of ``R_ref``.

    From ``ω = J_l(φ) φ̇`` (:mod:`wbc.so3`): ``J = J_l(φ)⁻¹ J_ω`` and, with ``ω̇ = J_ω q̈ + α``
    (``α`` the angular drift), ``φ̈ = J_l⁻¹ ω̇ + (d/dt J_l⁻¹) ω``, so
    ``J̇ q̇ = J_l(φ)⁻¹ α + (d/dt J_l(φ)⁻¹)(φ̇) ω``.  ``relative_to``: the orientation in that frame.
    """

    dim = 3

    def __init__(self, robot: RobotModel, frame: str, reference: Any = None, relative_to: str | None = None):
        self._init_frames(robot, frame, relative_to)
        self.reference = np.eye(3) if reference is None else so3.as_rotation(reference, "reference orientation")
        self.reference.flags.writeable = False
        self.label = f"the rotation vector of frame {frame!r}{self._where}"

    def to_vector(self, R: Any) -> np.ndarray:
        """``log(R R_refᵀ)`` (3,) of one rotation (any form :func:`wbc.so3.as_rotation` takes)."""
        return so3.log(so3.as_rotation(R, "orientation") @ self.reference.T)

    def to_rotation(self, phi: Any) -> np.ndarray:
        """``exp(φ) R_ref`` (3, 3)."""
        return so3.exp(as_vector(phi, "rotation vector", 3)) @ self.reference

    def terms(self, robot: RobotModel, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        _, R, J, a = self._state(robot, q, qd)
        phi = so3.log(R @ self.reference.T)
        Jinv = so3.left_jacobian_inverse(phi)
        w = J[3:] @ qd
        phid = Jinv @ w
        return phi, Jinv @ J[3:], Jinv @ a[3:] + so3.left_jacobian_inverse_dot(phi, phid) @ w

    def position(self, robot: RobotModel, q: np.ndarray) -> np.ndarray:
        return so3.log(self._placement(robot, q)[1] @ self.reference.T)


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


_skew = so3.skew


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
        return a, -_skew(a) @ Jw, so3.cross(acc[3:], a) + so3.cross(w, so3.cross(w, a))

    def position(self, robot: RobotModel, q: np.ndarray) -> np.ndarray:
        return robot.frame_rotation(q, self.frame)[:, self.axis].copy()


class FrameGazeCoordinates(Coordinates):
    """A frame's axis against the direction to a world point (gaze, pointing): ``x = a − u`` (3,), unitless,
    with ``a = R e_k`` the axis and ``u = (p* − p)/r``, ``r = |p* − p|``, the unit vector from the frame's
    origin to the point ``p*`` (m).  ``x = 0`` exactly when the axis points at the point
    (``|x| = 2 sin(θ/2)``, θ the angle between them; pointing away is ``|x| = 2``, not a zero).  A PD
    task on them has the target ``0`` (``PDTask(FrameGazeCoordinates(...), np.zeros(3))``).

    ``ȧ = −[a]× J_ω q̇`` (:class:`FrameAxisCoordinates`); ``u̇ = −P J_v q̇ / r`` with ``P = I − u uᵀ``; so
    ``J = −[a]× J_ω + P J_v / r``.  With ``ḋ = −v`` (``d = p* − p``, the point fixed),
    ``ü = P d̈/r − (2 u̇ (uᵀḋ) + u (u̇ᵀḋ))/r`` and ``d̈ = −(J_v q̈ + (J̇ q̇)_v)``: the drift is ``a``'s minus
    ``u``'s, ``−P (J̇ q̇)_v / r − (2 u̇ (uᵀḋ) + u (u̇ᵀḋ))/r``.  The three rows have rank 2 (both vectors are unit):
    a soft constraint handles it; a strict hierarchy sees one redundant row.
    """

    dim = 3

    def __init__(self, robot: RobotModel, frame: str, point: Any, axis: str = "z"):
        if frame not in robot.frames:
            raise UnknownNameError("frame", frame, robot.frames)
        if axis not in ("x", "y", "z"):
            raise UnknownNameError("axis", axis, ["x", "y", "z"])
        self.frame, self.axis = frame, "xyz".index(axis)
        self.point = np.array(as_vector(point, "gaze point", 3))
        self.point.flags.writeable = False
        self.label = f"the {axis} axis of frame {frame!r} towards {self.point.tolist()}"

    def _direction(self, p: np.ndarray) -> tuple[np.ndarray, float]:
        d = self.point - p
        r = float(np.linalg.norm(d))
        if r < 1e-9:
            raise InputError(f"{self.label}: the frame is at the point (distance {r:.3g} m), "
                             "the direction is undefined")
        return d / r, r

    def terms(self, robot: RobotModel, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        p, J, acc = _frame_state(robot, q, qd, self.frame)
        a = robot.frame_rotation(q, self.frame)[:, self.axis]
        u, r = self._direction(p)
        P = np.eye(3) - np.outer(u, u)
        Jw, Jv = J[3:], J[:3]
        w = Jw @ qd
        dd = -(Jv @ qd)
        ud = P @ dd / r
        drift_a = so3.cross(acc[3:], a) + so3.cross(w, so3.cross(w, a))
        drift_u = -P @ acc[:3] / r - (2.0 * ud * (u @ dd) + u * (ud @ dd)) / r
        return a - u, -_skew(a) @ Jw + P @ Jv / r, drift_a - drift_u

    def position(self, robot: RobotModel, q: np.ndarray) -> np.ndarray:
        a = robot.frame_rotation(q, self.frame)[:, self.axis]
        return a - self._direction(robot.frame_position(q, self.frame))[0]


class StackedCoordinates(Coordinates):
    """Several coordinates one on top of the other (a hand's position and its palm's normal, say):
    ``x``, ``J`` and ``J̇ q̇`` are the parts' stacked in the order given."""

    def __init__(self, parts: Sequence[Coordinates]):
        parts = list(parts)
        if not parts or not all(isinstance(c, Coordinates) for c in parts):
            raise InputError(f"StackedCoordinates takes a non-empty list of Coordinates, got {parts!r}")
        if not all(c.vector for c in parts):
            raise InputError("StackedCoordinates stacks vector coordinates; for a position and an orientation "
                             "use FramePoseCoordinates (or FrameRotationVectorCoordinates for the orientation)")
        self.parts = parts
        self.dim = int(sum(c.dim for c in parts))
        self.label = " + ".join(c.label for c in parts)

    def terms(self, robot: RobotModel, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        xs, Js, ds = zip(*(c.terms(robot, q, qd) for c in self.parts))
        return np.concatenate(xs), np.vstack(Js), np.concatenate(ds)

    def position(self, robot: RobotModel, q: np.ndarray) -> np.ndarray:
        return np.concatenate([c.position(robot, q) for c in self.parts])
