"""The robot's collision geometry and obstacles in the world: signed distances and their Jacobians.

A :class:`CollisionScene` holds a robot's collision geometry (the URDF's ``<collision>`` elements, read by
``pinocchio.buildGeomFromUrdf(..., pinocchio.COLLISION)``), obstacles placed in the world (:class:`Sphere`,
:class:`Box`, :class:`Capsule`) and the pairs to check.  For each pair ``(a, b)`` at a configuration ``q``
it gives, through coal (GJK/EPA):

* the signed distance ``d`` (m; negative = penetration depth),
* the witness points ``p_a`` on ``a`` and ``p_b`` on ``b`` (world frame, m) and the unit normal ``n̂``
  from ``a`` to ``b``, with ``p_b − p_a = d n̂``,
* the distance Jacobian ``J_d = ∂d/∂q`` (m/rad for a revolute joint, one row per pair, ``(P, nv)``)::

      ḋ = n̂ᵀ (v(p_b) − v(p_a)) = n̂ᵀ (J_{p_b} − J_{p_a}) q̇ = J_d q̇

  with ``J_p`` the linear Jacobian of the body point at the witness position (an obstacle's is zero).  The
  witness points move on the surfaces and the normal turns as ``q`` changes, but to first order neither
  changes ``d`` (the closest points are stationary), so ``J_d`` is the gradient of ``d`` wherever the
  closest points are unique;
* the rate ``ḋ = J_d q̇`` (m/s) when a velocity is given.

No drift ``J̇_d q̇`` is computed: besides the witness points' own accelerations it holds the terms of the
normal's rotation and of the witness points' sliding, which depend on the closest features (vertex, edge,
face) and were measured as large as the rest (so a material-point approximation is no better than 0).  The
constraints built on the distances (:mod:`tasks.collision`) work at the velocity after one control period,
where the drift enters multiplied by ``dt``; their docstrings bound what leaving it out costs.

Robot geometry: meshes are replaced by their convex hulls (built by coal, qhull), as pybullet does with a
URDF's collision meshes, so the distances are those pybullet reports (to about 1 mm: pybullet keeps a
collision margin) and smooth enough for a gradient.  Spheres, boxes, cylinders and capsules of the URDF
stay primitives.  Links are named by their URDF link (pinocchio frame) name; a link with several
``<collision>`` elements gives one pair per element.

Pairs.  By default every robot link with geometry against every obstacle; ``self_collision=True`` adds the
link–link pairs, leaving out adjacent links (parent and child in the kinematic tree, and geometry on the same
joint, which cannot move relative to each other); ``exclude`` removes pairs, ``pairs`` lists them explicitly.
Hulls of neighbouring links often overlap at the home posture: :meth:`CollisionScene.in_contact` reports the
pairs closer than a margin at a configuration, :meth:`CollisionScene.without` removes them::

    scene = CollisionScene(robot, [Sphere((0.5, 0.0, 0.6), 0.1)])          # every link against the sphere
    scene = CollisionScene(robot, self_collision=True)
    scene = scene.without(scene.in_contact(robot.neutral(), margin=0.01))
"""

from __future__ import annotations

import copy
import math
import warnings
import weakref
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Union

import coal
import numpy as np
import pinocchio as pin

from wbc import so3
from wbc.errors import FileFormatError, InputError, NonFiniteError, UnknownNameError, WbcError
from wbc.validation import as_vector

from . import urdf as _urdf
from .model import PinocchioRobot

__all__ = ["Box", "Capsule", "CollisionScene", "Distances", "Obstacle", "Sphere"]

#: GJK settings of every pair: Nesterov-accelerated GJK (measured 5–10× faster than the default on the
#: iiwa's hulls against a sphere, same distances to 1e-12).
_GJK_VARIANT = coal.GJKVariant.NesterovAcceleration
#: GJK's tolerance (m): coal's default 1e-6 left distances that differ by ~1e-7 between nearby configurations,
#: enough to spoil a finite-difference check of the Jacobian (measured).
_GJK_TOLERANCE = 1e-9
#: robot → its collision GeometryModel with hulls (:meth:`CollisionScene._robot_geometry`)
_GEOMETRY: "weakref.WeakKeyDictionary[PinocchioRobot, pin.GeometryModel]" = weakref.WeakKeyDictionary()


def _point(x: object, name: str) -> np.ndarray:
    v = as_vector(x, name, 3)  # NonFiniteError / ShapeError naming it
    return v


def _length(x: object, name: str) -> float:
    try:
        v = float(x)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number of metres, got {x!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise InputError(f"{name} must be a positive finite number of metres, got {x!r}")
    return v


def _rotation(R: object, name: str) -> np.ndarray:
    if R is None:
        return np.eye(3)
    a = np.asarray(R, dtype=float)
    if not np.isfinite(a).all():
        raise NonFiniteError(f"{name} holds NaN or inf")
    return so3.as_rotation(a, name)  # the one rotation check (wbc.so3): orthonormal to 1e-6, det +1


@dataclass(frozen=True)
class Sphere:
    """A sphere obstacle: ``center`` (3,) m in the world frame, ``radius`` m."""

    center: Sequence[float]
    radius: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _point(self.center, "Sphere center"))
        object.__setattr__(self, "radius", _length(self.radius, "Sphere radius"))

    def _shape(self) -> tuple[coal.CollisionGeometry, pin.SE3]:
        return coal.Sphere(self.radius), pin.SE3(np.eye(3), self.center)


@dataclass(frozen=True)
class Box:
    """A box obstacle: ``center`` (3,) m, ``half_extents`` (3,) m along its axes, ``rotation`` (3×3, the box's
    axes in the world frame; identity by default)."""

    center: Sequence[float]
    half_extents: Sequence[float]
    rotation: Sequence[Sequence[float]] | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _point(self.center, "Box center"))
        half = _point(self.half_extents, "Box half_extents")
        if (half <= 0).any():
            raise InputError(f"Box half_extents must be positive (m), got {half.tolist()}")
        object.__setattr__(self, "half_extents", half)
        object.__setattr__(self, "rotation", _rotation(self.rotation, "Box rotation"))

    def _shape(self) -> tuple[coal.CollisionGeometry, pin.SE3]:
        x, y, z = 2.0 * self.half_extents
        return coal.Box(x, y, z), pin.SE3(self.rotation, self.center)


@dataclass(frozen=True)
class Capsule:
    """A capsule obstacle: the points within ``radius`` (m) of the segment from ``a`` to ``b`` (3,) m."""

    a: Sequence[float]
    b: Sequence[float]
    radius: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "a", _point(self.a, "Capsule a"))
        object.__setattr__(self, "b", _point(self.b, "Capsule b"))
        object.__setattr__(self, "radius", _length(self.radius, "Capsule radius"))
        if np.linalg.norm(self.b - self.a) <= 1e-9:
            raise InputError("Capsule a and b coincide: give a Sphere instead")

    def _shape(self) -> tuple[coal.CollisionGeometry, pin.SE3]:
        axis = self.b - self.a
        length = float(np.linalg.norm(axis))
        z = axis / length
        R = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), z).matrix()
        return coal.Capsule(self.radius, length), pin.SE3(R, 0.5 * (self.a + self.b))


Obstacle = Union[Sphere, Box, Capsule]


@dataclass(frozen=True)
class Distances:
    """The pairs' signed distances at one state, with what a constraint on ``q̈`` needs (module docstring).

    ``pairs[k] = (a, b)`` names pair ``k`` (link or obstacle names); ``distance`` (P,) m; ``point_a``,
    ``point_b`` (P, 3) m, world frame; ``normal`` (P, 3) unit, from ``a`` to ``b``; ``jacobian`` (P, nv)
    with ``ḋ = jacobian @ q̇``; ``rate`` (P,) m/s, ``ḋ``.  ``jacobian`` is None when not asked for,
    ``rate`` without a velocity.
    """

    pairs: tuple[tuple[str, str], ...]
    distance: np.ndarray
    point_a: np.ndarray
    point_b: np.ndarray
    normal: np.ndarray
    jacobian: np.ndarray | None = None
    rate: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.pairs)

    def closest(self) -> tuple[tuple[str, str], float]:
        """The pair with the smallest distance and that distance (m); ``inf`` when there is no pair."""
        if not self.pairs:
            return ("", ""), math.inf
        k = int(np.argmin(self.distance))
        return self.pairs[k], float(self.distance[k])


@dataclass
class _Geometry:
    """One geometry object of the scene: its pinocchio index, name (link or obstacle), joint, and the
    velocity indices that move it (its joint and the joint's ancestors)."""

    index: int
    name: str
    joint: int
    support: np.ndarray = field(repr=False)


class CollisionScene:
    """A robot's collision geometry, obstacles, and the pairs between them (see the module docstring).

    Parameters
    ----------
    robot : PinocchioRobot
        The robot (``robots.load`` or ``robots.from_urdf``); its collision meshes are read from its URDF with
        its ``package_dirs``.
    obstacles : sequence of Sphere / Box / Capsule, or ``{name: shape}``
        Placed in the world frame; a sequence names them ``obstacle_0``, ``obstacle_1``, ...
    pairs : sequence of (name, name), optional
        Exactly these pairs (link or obstacle names); every link with geometry is a name, obstacles by their
        names.  Default: every link (of ``links``) against every obstacle, and with ``self_collision`` the
        non-adjacent link pairs.
    links : sequence of str, optional
        The robot links that take part in the default pairs (default: every link with collision geometry).
    self_collision : bool
        Add the link–link pairs to the default pairs (default False).
    exclude_adjacent : bool
        Leave out link pairs whose geometry sits on the same joint or on a parent and a child joint
        (default True).
    exclude : sequence of (name, name)
        Pairs to leave out (either order).
    """

    def __init__(
        self,
        robot: PinocchioRobot,
        obstacles: Sequence[Obstacle] | Mapping[str, Obstacle] = (),
        *,
        pairs: Sequence[tuple[str, str]] | None = None,
        links: Sequence[str] | None = None,
        self_collision: bool = False,
        exclude_adjacent: bool = True,
        exclude: Iterable[tuple[str, str]] = (),
    ):
        if not isinstance(robot, PinocchioRobot):
            raise InputError(f"CollisionScene needs a robots.PinocchioRobot (robots.load / robots.from_urdf), "
                             f"got {type(robot).__name__}")
        self.robot = robot
        model = robot.model
        self._model = model
        self._data = model.createData()
        gm = self._robot_geometry(robot)
        self._geoms: list[_Geometry] = []
        nv = robot.nv
        supports = []
        for j in range(model.njoints):
            s = np.zeros(nv, dtype=bool)
            k = j
            while k > 0:
                jm = model.joints[k]
                s[jm.idx_v: jm.idx_v + jm.nv] = True
                k = model.parents[k]
            supports.append(s)
        self._links: dict[str, list[int]] = {}
        for i, g in enumerate(gm.geometryObjects):
            name = model.frames[g.parentFrame].name
            self._geoms.append(_Geometry(i, name, int(g.parentJoint), supports[g.parentJoint]))
            self._links.setdefault(name, []).append(i)
        self._obstacles: dict[str, Obstacle] = {}
        self._obstacle_index: dict[str, int] = {}
        items = obstacles.items() if isinstance(obstacles, Mapping) else (
            (f"obstacle_{k}", o) for k, o in enumerate(obstacles))
        for name, obs in items:
            if not isinstance(obs, (Sphere, Box, Capsule)):
                raise InputError(f"obstacle {name!r} must be a Sphere, Box or Capsule, got {type(obs).__name__}")
            if not isinstance(name, str) or name in self._links or name in self._obstacles:
                raise InputError(f"obstacle name {name!r} is not a new string (links and obstacles share names)")
            shape, placement = obs._shape()
            i = gm.addGeometryObject(pin.GeometryObject(name, 0, 0, placement, shape))
            self._geoms.append(_Geometry(i, name, 0, supports[0]))
            self._obstacles[name] = obs
            self._obstacle_index[name] = i
        self._gm = gm
        names = {**{n: "link" for n in self._links}, **{n: "obstacle" for n in self._obstacles}}
        self._names = names
        if links is not None:
            for n in links:
                if n not in self._links:
                    self._unknown("link with collision geometry", n, self._links)
        excluded = set()
        for p in exclude:
            a, b = self._pair_names(p, "exclude")
            excluded.add(frozenset((a, b)))
        self._explicit = pairs is not None
        if pairs is not None:
            chosen = [self._pair_names(p, "pairs") for p in pairs]
        else:
            use = list(self._links) if links is None else list(dict.fromkeys(links))
            chosen = [(a, o) for a in use for o in self._obstacles]
            if self_collision:
                chosen += [(a, b) for i, a in enumerate(use) for b in use[i + 1:]
                           if not (exclude_adjacent and self._adjacent(a, b))]
        seen = set()
        self._pairs: list[tuple[str, str]] = []
        for a, b in chosen:
            key = frozenset((a, b))
            if key in excluded or key in seen:
                continue
            seen.add(key)
            self._pairs.append((a, b))
        self._build_pairs()

    # ------------------------------------------------------------------ building
    @staticmethod
    def _robot_geometry(robot: PinocchioRobot) -> pin.GeometryModel:
        """pinocchio's collision GeometryModel of ``robot``, meshes as convex hulls (module docstring): a copy
        of one built once per robot (the hulls, about 0.3 s for the iiwa, are shared)."""
        template = _GEOMETRY.get(robot)
        if template is None:
            template = _GEOMETRY[robot] = CollisionScene._build_robot_geometry(robot)
        return copy.copy(template)

    @staticmethod
    def _build_robot_geometry(robot: PinocchioRobot) -> pin.GeometryModel:
        missing = _urdf.missing_collision_meshes(robot.urdf_path, robot.package_dirs)
        if missing:
            raise FileFormatError(robot.urdf_path, "collision meshes not found: " + "; ".join(
                f"{k!r} ({', '.join(v)})" for k, v in sorted(missing.items()))
                + "; pass the directory holding the mesh package in package_dirs")
        dirs = [str(d) for d in _urdf._mesh_dirs(robot.urdf_path, robot.package_dirs)]
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                gm = pin.buildGeomFromUrdf(robot.model, str(robot.urdf_path), pin.COLLISION, package_dirs=dirs)
        except (ValueError, RuntimeError, OSError) as e:
            raise FileFormatError(robot.urdf_path, f"pinocchio cannot read its collision geometry: {e}") from None
        for g in gm.geometryObjects:
            geom = g.geometry
            if isinstance(geom, coal.BVHModelBase):
                g.geometry = _convex_hull(geom, g.name)
        return gm

    def _build_pairs(self) -> None:
        gm = self._gm
        gm.removeAllCollisionPairs()
        rows: list[tuple[int, int]] = []  # (geometry a, geometry b) per row
        self._row_names: list[tuple[str, str]] = []
        for a, b in self._pairs:
            before = len(rows)
            for ia in self._members(a):
                for ib in self._members(b):
                    if self._geoms[ia].joint == self._geoms[ib].joint:
                        continue  # cannot move relative to each other (two obstacles, one link's parts)
                    rows.append((ia, ib))
                    self._row_names.append((a, b))
            if self._explicit and len(rows) == before:
                raise InputError(f"pair ({a!r}, {b!r}): both sit on the same joint (an obstacle and a link fixed "
                                 "to the world, or two parts of one body): their distance never changes")
        for ia, ib in rows:
            gm.addCollisionPair(pin.CollisionPair(ia, ib))
        self._gdata = pin.GeometryData(gm)
        for k, req in enumerate(self._gdata.distanceRequests):
            req.gjk_variant = _GJK_VARIANT
            req.gjk_tolerance = _GJK_TOLERANCE
        self._rows = rows
        if any(gm.collisionPairs[k].first != ia for k, (ia, _) in enumerate(rows)):  # pinocchio keeps the order
            raise WbcError("pinocchio reordered a collision pair: the witness points would be swapped")
        P = len(rows)
        self._sa = np.array([self._geoms[ia].support for ia, _ in rows]).reshape(P, self.robot.nv)
        self._sb = np.array([self._geoms[ib].support for _, ib in rows]).reshape(P, self.robot.nv)
        self._pair_tuple = tuple(self._row_names)

    def _members(self, name: str) -> list[int]:
        return self._links[name] if name in self._links else [self._obstacle_index[name]]

    def _unknown(self, kind: str, name: object, valid: Iterable[str]) -> None:
        raise UnknownNameError(kind, name, valid)

    def _pair_names(self, p: object, what: str) -> tuple[str, str]:
        if not (isinstance(p, (tuple, list)) and len(p) == 2):
            raise InputError(f"{what}: a pair is (name, name), got {p!r}")
        a, b = p
        for n in (a, b):
            if n not in self._names:
                self._unknown(f"link or obstacle of the collision scene of {self.robot.name!r}", n, self._names)
        if a == b:
            raise InputError(f"{what}: the pair ({a!r}, {b!r}) pairs a name with itself")
        return a, b

    def _adjacent(self, a: str, b: str) -> bool:
        """Whether some geometry of ``a`` and some of ``b`` sit on the same joint or on a parent and child."""
        parents = self._model.parents
        for ia in self._links[a]:
            for ib in self._links[b]:
                ja, jb = self._geoms[ia].joint, self._geoms[ib].joint
                if ja == jb or parents[ja] == jb or parents[jb] == ja:
                    return True
        return False

    # ------------------------------------------------------------------ what it holds
    @property
    def pairs(self) -> tuple[tuple[str, str], ...]:
        """The checked pairs, one entry per row (a link with several geometries appears once per geometry)."""
        return self._pair_tuple

    @property
    def links(self) -> tuple[str, ...]:
        """The robot links with collision geometry."""
        return tuple(self._links)

    @property
    def obstacles(self) -> dict[str, Obstacle]:
        return dict(self._obstacles)

    def __len__(self) -> int:
        return len(self._rows)

    def __repr__(self) -> str:
        return (f"CollisionScene({self.robot.name!r}, {len(self._links)} links, {len(self._obstacles)} obstacles, "
                f"{len(self)} pairs)")

    def without(self, pairs: Iterable[tuple[str, str]]) -> "CollisionScene":
        """This scene with ``pairs`` (either order) removed."""
        drop = {frozenset(self._pair_names(p, "without")) for p in pairs}
        keep = [p for p in dict.fromkeys(self._pairs) if frozenset(p) not in drop]
        return CollisionScene(self.robot, dict(self._obstacles), pairs=keep)

    def in_contact(self, q: np.ndarray | None = None, margin: float = 0.0) -> list[tuple[str, str]]:
        """The pairs closer than ``margin`` (m, ≥ 0) at ``q`` (default the robot's neutral configuration) —
        link hulls that overlap at the home posture, which a user leaves out with :meth:`without`."""
        margin = _nonnegative(margin, "margin")
        q = self.robot.neutral() if q is None else q
        d = self.distances(q, jacobians=False)
        return list(dict.fromkeys(p for p, dk in zip(d.pairs, d.distance) if dk < margin))

    # ------------------------------------------------------------------ the queries
    def distances(self, q: np.ndarray, qd: np.ndarray | None = None, *, jacobians: bool = True) -> Distances:
        """Every pair's signed distance at ``q``, with ``jacobians`` also ``J_d`` and, given ``qd``, ``ḋ``: a
        :class:`Distances`.  ``q`` and ``qd`` are validated (shape, finiteness)."""
        robot = self.robot
        q = robot._q(q)
        robot._finite(q, "q")
        model, data, gm, gd = self._model, self._data, self._gm, self._gdata
        if qd is not None:
            qd = robot._qd(qd)
            robot._finite(qd, "qd")
        pin.forwardKinematics(model, data, q)
        pin.updateGeometryPlacements(model, data, gm, gd)
        P = len(self._rows)
        pin.computeDistances(gm, gd)
        # read by index, into one array: iterating pinocchio's result vector, writing each item into numpy rows,
        # or one np.array per quantity cost more (measured)
        res = list(map(gd.distanceResults.__getitem__, range(P)))
        dist = np.array([r.min_distance for r in res]).reshape(P)
        vecs = []
        for r in res:
            vecs += (r.normal, r.getNearestPoint1(), r.getNearestPoint2())
        V = np.array(vecs).reshape(P, 3, 3)
        normal, p1, p2 = V[:, 0], V[:, 1], V[:, 2]
        pa, pb = p1, p2  # coal's first object is the pair's a, its normal points from a to b
        normal = _unit_normals(normal, pa, pb)
        if not jacobians:
            return Distances(self._pair_tuple, dist, pa, pb, normal)
        pin.computeJointJacobians(model, data)  # from the placements above
        J = data.J  # world frame: a body's spatial velocity (v_O, ω) at the world origin is J q̇ over its support
        Jl, Ja = J[:3], J[3:]
        # n·v(p) = nᵀ v_O + (p × n)ᵀ ω for a body point p
        nl = normal @ Jl
        r = _cross(np.concatenate((pb, pa)), np.concatenate((normal, normal))) @ Ja  # one call for both sides
        rows = self._sb * (nl + r[:P]) - self._sa * (nl + r[P:])
        return Distances(self._pair_tuple, dist, pa, pb, normal, rows, None if qd is None else rows @ qd)


def _nonnegative(x: object, name: str) -> float:
    try:
        v = float(x)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number of metres, got {x!r}") from None
    if not (math.isfinite(v) and v >= 0):
        raise InputError(f"{name} must be a finite number ≥ 0 of metres, got {x!r}")
    return v


def _unit_normals(n: np.ndarray, pa: np.ndarray, pb: np.ndarray) -> np.ndarray:
    """coal's normals (unit, from ``a`` to ``b``); where coal gave none (the shapes touch exactly), the
    direction between the witness points."""
    norm2 = np.einsum("ij,ij->i", n, n)
    bad = norm2 < 0.25
    if bad.any():
        n = n.copy()
        n[bad] = pb[bad] - pa[bad]
        norm = np.sqrt(np.einsum("ij,ij->i", n[bad], n[bad]))
        norm[norm == 0.0] = 1.0
        n[bad] /= norm[:, None]
    return n


_YZX = np.array([1, 2, 0])
_ZXY = np.array([2, 0, 1])


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise ``a × b`` of (P, 3) arrays (``np.cross`` costs ~50× more at these sizes, measured)."""
    return a[:, _YZX] * b[:, _ZXY] - a[:, _ZXY] * b[:, _YZX]


def _convex_hull(mesh: coal.BVHModelBase, name: str) -> coal.ConvexBase:
    """The convex hull of a mesh's vertices (coal's qhull), with its triangles kept so that GJK's support
    search climbs the hull's neighbour graph (coal's ``buildConvexRepresentation`` keeps every vertex and
    gave distances 2 cm too large on the iiwa's link 6, measured against the brute-force hull distance)."""
    pts = coal.StdVec_Vec3s()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # coal's deprecation of the vertices accessor
        for k in range(mesh.num_vertices):
            pts.append(np.array(mesh.vertices(k), dtype=float))
    if len(pts) < 4:
        raise FileFormatError(name, f"collision mesh has {len(pts)} vertices, too few for a hull")
    return coal.Convex.convexHull(pts, True, "Qt")
