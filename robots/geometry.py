"""A pybullet world holding one robot and obstacles: the plant's physics and geometry.

:class:`BulletWorld` connects its own pybullet client (DIRECT by default,
GUI optional), loads the robot's pybullet-ready URDF copy
(:func:`robots.urdf.bullet_copy`) with its base fixed at the origin (or
free, for a free-base robot), maps
pinocchio's joint order onto pybullet's joint indices by name, and zeroes
every damping and friction pybullet adds (link damping 0.04 by default, the
URDF joint damping, e.g. 0.5 on the iiwa) so that it matches the pinocchio
model.  Obstacles are static spheres and boxes; by default they are *ghosts*
(no contact with the robot, distance queries only) so that an avoidance
metric never changes the dynamics it measures.

pybullet clamps every joint speed of a body at one ``maxJointVelocity``
(default 100 rad/s, whatever the URDF says): past it the simulated state
is no longer physics, yet stays finite.  The world sets that cap from the
robot's own velocity limits, ``velocity_cap = CAP_FACTOR × max finite
limit`` (the default 100 rad/s if the robot has none), so that a joint's
speed is simulated faithfully up to ten times its limit — a speed beyond
its limit is then seen as it is by the loop's velocity check, with its true
ratio — and a joint reaching the cap is reported by the loop's
``plant_velocity_cap`` check (docs/robots.md).  One value for the body:
pybullet has no per-joint cap (setting it on any link sets it for all,
measured).

Floor, solid objects, contacts.  :meth:`BulletWorld.add_floor` adds a
:class:`Floor`: the static plane ``z = height`` with Coulomb friction ``μ``,
in contact with the robot and loose objects (not an obstacle: distance
queries leave it out; :meth:`BulletWorld.floor_distance` measures it).
Obstacles with ``solid=True`` collide too, with their own ``friction``;
``add_box(..., mass=m)`` makes a loose box, :meth:`BulletWorld.add_table` a
static table (a top and four legs, one obstacle).  **Friction**: pybullet
combines the two bodies' ``lateralFriction`` as their product ``μ = μ_A μ_B``
(measured on a sliding block: 0.5 × 0.6, 0.8 × 0.25 and 0.5 × 1 gave
``Σ|f_t| / Σ f_n`` = 0.30, 0.20, 0.50 to 1e-3), and its friction is a cone
(pushed at 45°, ``|f_t| = μ f_n`` per point, not the pyramid's √2 μ f_n).
The robot's links keep friction 0 until the first floor or solid object is
added, then all carry :data:`ROBOT_FRICTION` = 1, so a contact's μ is the
floor's or the object's; a world with nothing solid steps exactly as before.
**Contact forces** (:meth:`BulletWorld.contact_points`,
:meth:`BulletWorld.contact_forces`) are those pybullet solved in its last
``stepSimulation`` (``appliedImpulse / dt``), each turned into the force ON
the robot, world frame: the normal points from the other body into the robot,
``f = f_n n + f_1 d_1 + f_2 d_2`` (:class:`ContactPoint`).  pybullet's A/B:
a filtered ``getContactPoints(A, B)`` flips the normal when it swaps the pair
but not the friction directions (measured), so the world reads the unfiltered
list, in pybullet's own order, and negates where the robot is body B.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from operator import itemgetter

import numpy as np
import pybullet as pb

from wbc import so3
from wbc.errors import FileFormatError, InputError, UnknownNameError, WbcError
from wbc.validation import as_vector

from . import urdf as _urdf
from .model import PinocchioRobot

_F64 = np.dtype(np.float64)
_FIRST, _SECOND = itemgetter(0), itemgetter(1)  # a joint state's position and velocity

#: pybullet's speed cap, in multiples of the robot's largest finite velocity limit (see the module docstring).
CAP_FACTOR = 10.0
#: pybullet's own cap, rad/s, kept for a robot without a finite velocity limit.
PYBULLET_DEFAULT_CAP = 100.0
#: lateral friction of every robot link once something solid is in the world: pybullet multiplies the two
#: bodies' coefficients at a contact (measured, see the module docstring), so the floor's or object's own μ
#: is the contact's μ.
ROBOT_FRICTION = 1.0


def _nonnegative(x: object, name: str, unit: str) -> float:
    """``x`` as a finite float >= 0, else :class:`InputError` naming ``name``."""
    try:
        v = float(x)
    except (TypeError, ValueError):
        v = math.nan
    if not (math.isfinite(v) and v >= 0.0):
        raise InputError(f"{name} must be a finite number >= 0 ({unit}), got {x!r}")
    return v


@dataclass(frozen=True)
class Floor:
    """A static horizontal floor: the plane ``z = height`` (m), solid, with Coulomb friction ``friction`` (μ).

    ``friction`` is the coefficient of a robot-floor contact: the robot's links carry
    :data:`ROBOT_FRICTION` = 1 and pybullet uses the product of the two.
    """

    height: float = 0.0
    friction: float = 1.0
    rgba: tuple[float, float, float, float] = (0.8, 0.8, 0.8, 1.0)

    def __post_init__(self) -> None:
        try:
            h = float(self.height)
        except (TypeError, ValueError):
            h = math.nan
        if not math.isfinite(h):
            raise InputError(f"Floor.height must be a finite number of metres, got {self.height!r}")
        object.__setattr__(self, "height", h)
        object.__setattr__(self, "friction", _nonnegative(self.friction, "Floor.friction", "μ"))


@dataclass(frozen=True, eq=False)  # arrays inside: compare fields, not objects
class ContactPoint:
    """One contact point pybullet solved in the last step, as the force ON the robot (world frame).

    ``position`` (3,) m: the point on the robot's surface; ``normal`` (3,): the unit contact normal
    pointing from the other body into the robot; ``normal_force`` N >= 0 along ``normal``;
    ``friction1``, ``friction2`` (3,) N: the two friction forces (pybullet's two lateral directions
    times their forces); ``distance`` m: the signed separation (negative: penetration);
    ``other``: the body touched (the floor's id or an obstacle id).
    """

    link: str
    other: int
    position: np.ndarray
    normal: np.ndarray
    normal_force: float
    friction1: np.ndarray
    friction2: np.ndarray
    distance: float

    @property
    def friction(self) -> np.ndarray:
        """(3,) N: the tangential force, ``friction1 + friction2``."""
        return self.friction1 + self.friction2

    @property
    def force(self) -> np.ndarray:
        """(3,) N: the whole force on the robot at this point, ``normal_force · normal + friction``."""
        return self.normal_force * self.normal + self.friction1 + self.friction2


@dataclass(frozen=True, eq=False)  # arrays inside: compare fields, not objects
class LinkContact:
    """All contact points of one robot link in the last step; ``force`` (3,) N their sum (on the robot)."""

    link: str
    force: np.ndarray
    points: tuple[ContactPoint, ...]

    def moment(self, about: Sequence[float]) -> np.ndarray:
        """(3,) N·m: ``Σ_i (p_i − about) × f_i`` over the points, world frame."""
        a = as_vector(about, "about", 3)
        m = np.zeros(3)
        for p in self.points:
            m += so3.cross(p.position - a, p.force)
        return m


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of quaternions (x, y, z, w)."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array([
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ])


def _quat_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of a unit quaternion (x, y, z, w)."""
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


class BulletWorld:
    """A pybullet client with ``robot`` loaded; see the module docstring.

    ``joint_indices[i]`` is the pybullet joint of pinocchio's DoF ``i``;
    ``dof_order[i]`` its position in pybullet's own DoF order (the order of
    ``calculateInverseDynamics`` / ``calculateMassMatrix``).
    """

    def __init__(self, robot: PinocchioRobot, *, gui: bool = False, dt: float = 1e-3):
        self.robot = robot
        self.fixed_base = robot.fixed_base
        self.dt = float(dt)
        self.client = pb.connect(pb.GUI if gui else pb.DIRECT)
        if self.client < 0:
            raise WbcError("pybullet could not connect" + (" a GUI (no display?)" if gui else ""))
        self._closed = False
        path = _urdf.bullet_copy(robot.urdf_path, package_dirs=robot.package_dirs, keep_visuals=gui,
                                 inertia_scale=getattr(robot, "inertia_scale", None))
        try:
            self.body = pb.loadURDF(
                str(path), useFixedBase=self.fixed_base, flags=pb.URDF_USE_INERTIA_FROM_FILE,
                physicsClientId=self.client,
            )
        except pb.error as e:
            self.close()
            raise FileFormatError(robot.urdf_path, f"pybullet cannot load it ({path}): {e}") from None
        self.bullet_urdf = path
        #: ``{link: [mesh files]}``: links whose collision mesh was not found (distance queries refuse them)
        self.links_without_collision = _urdf.missing_collision_meshes(robot.urdf_path, robot.package_dirs)
        c = self.client
        pb.setGravity(*robot.gravity, physicsClientId=c)
        pb.setTimeStep(self.dt, physicsClientId=c)
        by_name: dict[str, int] = {}
        movable: list[int] = []
        self.link_names: dict[int, str] = {-1: pb.getBodyInfo(self.body, physicsClientId=c)[0].decode()}
        for j in range(pb.getNumJoints(self.body, physicsClientId=c)):
            info = pb.getJointInfo(self.body, j, physicsClientId=c)
            self.link_names[j] = info[12].decode()
            if info[2] != pb.JOINT_FIXED:
                by_name[info[1].decode()] = j
                movable.append(j)
        names = robot.actuated_joint_names
        if sorted(names) != sorted(by_name):
            self.close()
            raise WbcError(
                f"pinocchio and pybullet disagree on the joints of {robot.urdf_path}: "
                f"only in pinocchio {sorted(set(names) - set(by_name))}, only in pybullet {sorted(set(by_name) - set(names))}"
            )
        self.joint_indices = [by_name[n] for n in names]
        self.dof_order = np.array([movable.index(j) for j in self.joint_indices])
        self._n = len(names)
        for j in [-1, *range(pb.getNumJoints(self.body, physicsClientId=c))]:
            pb.changeDynamics(
                self.body, j, linearDamping=0.0, angularDamping=0.0, jointDamping=0.0,
                lateralFriction=0.0, spinningFriction=0.0, rollingFriction=0.0, physicsClientId=c,
            )
        # the default velocity motors resist any motion: off, before torque control
        pb.setJointMotorControlArray(
            self.body, self.joint_indices, pb.VELOCITY_CONTROL, forces=[0.0] * self._n, physicsClientId=c
        )
        vmax = robot.velocity_limits
        finite = vmax[np.isfinite(vmax)]
        #: rad/s, the speed pybullet caps every joint at (see the module docstring)
        self.velocity_cap = float(CAP_FACTOR * finite.max()) if finite.size else PYBULLET_DEFAULT_CAP
        pb.changeDynamics(self.body, -1, maxJointVelocity=self.velocity_cap, physicsClientId=c)
        info = pb.getDynamicsInfo(self.body, -1, physicsClientId=c)
        # pybullet's base pose is its inertial frame (principal axes): root link frame ∘ this
        self._base_c = np.array(info[3], dtype=float)
        self._base_qin = np.array(info[4], dtype=float)
        self._base_qin_conj = self._base_qin * [-1.0, -1.0, -1.0, 1.0]
        self.obstacles: dict[int, str] = {}
        self._link_index = {name: j for j, name in self.link_names.items()}
        #: the floor's pybullet body id (None: no floor) and its :class:`Floor`
        self.floor_id: int | None = None
        self.floor: Floor | None = None
        self._solid: set[int] = set()  # obstacles that collide with the robot
        self._robot_friction = False  # True once the links carry ROBOT_FRICTION

    # ------------------------------------------------------------------ state
    def set_state(self, q: np.ndarray, qd: np.ndarray) -> None:
        """Reset the robot to (q, qd), pinocchio's order and conventions (no dynamics).

        Free base: pinocchio's ``q[:7]`` = root link frame position and
        quaternion (x, y, z, w), ``qd[:6]`` = its linear and angular velocity
        in the root frame; pybullet's base state is that of the root's centre
        of mass in world coordinates, converted here.
        """
        c = self.client
        if not self.fixed_base:
            quat = np.asarray(q[3:7], float)
            quat = quat / np.linalg.norm(quat)
            R = _quat_matrix(quat)
            cw = R @ self._base_c  # root origin -> centre of mass, world
            w = R @ np.asarray(qd[3:6], float)
            v = R @ np.asarray(qd[:3], float) + so3.cross(w, cw)
            pos_b = np.asarray(q[:3], float) + cw
            quat_b = _quat_mul(quat, self._base_qin)
            pb.resetBasePositionAndOrientation(self.body, pos_b.tolist(), quat_b.tolist(), physicsClientId=c)
            pb.resetBaseVelocity(self.body, v.tolist(), w.tolist(), physicsClientId=c)
            q, qd = q[7:], qd[6:]
        for j, qi, vi in zip(self.joint_indices, q, qd):
            pb.resetJointState(self.body, j, float(qi), float(vi), physicsClientId=c)

    def get_state(self) -> tuple[np.ndarray, np.ndarray]:
        """(q, qd) in pinocchio's order and conventions (see :meth:`set_state`)."""
        c = self.client
        n = self._n
        states = pb.getJointStates(self.body, self.joint_indices, physicsClientId=c) if n else ()
        q = np.fromiter(map(_FIRST, states), _F64, n)  # the same floats as np.array([s[0] for s in states])
        qd = np.fromiter(map(_SECOND, states), _F64, n)
        if not self.fixed_base:
            pos_b, quat_b = pb.getBasePositionAndOrientation(self.body, physicsClientId=c)
            v, w = pb.getBaseVelocity(self.body, physicsClientId=c)
            quat = _quat_mul(np.asarray(quat_b), self._base_qin_conj)
            R = _quat_matrix(quat)
            cw = R @ self._base_c
            w = np.asarray(w)
            v_origin = np.asarray(v) - so3.cross(w, cw)
            q = np.concatenate([np.asarray(pos_b) - cw, quat, q])
            qd = np.concatenate([R.T @ v_origin, R.T @ w, qd])
        return q, qd

    def _fixed_only(self, what: str) -> None:
        if not self.fixed_base:
            raise InputError(f"{what} is compared on fixed-base robots only; {self.robot.name!r} has a free base")

    def _to_bullet(self, x: np.ndarray) -> list[float]:
        out = np.empty(self._n)
        out[self.dof_order] = x
        return out.tolist()

    def inverse_dynamics(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """pybullet's ``calculateInverseDynamics``, pinocchio order in and out, N·m (fixed base)."""
        self._fixed_only("calculateInverseDynamics")
        tau = pb.calculateInverseDynamics(
            self.body, self._to_bullet(q), self._to_bullet(qd), self._to_bullet(qdd), physicsClientId=self.client
        )
        return np.asarray(tau)[self.dof_order]

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """pybullet's ``calculateMassMatrix``, pinocchio order, kg·m² (fixed base)."""
        self._fixed_only("calculateMassMatrix")
        M = np.asarray(pb.calculateMassMatrix(self.body, self._to_bullet(q), physicsClientId=self.client))
        return M[np.ix_(self.dof_order, self.dof_order)]

    def link_world_position(self, link: str) -> np.ndarray:
        """World position of a URDF link frame (pybullet forward kinematics at the current state), m."""
        j = self._link(link)
        if j == -1:
            pos, orn = pb.getBasePositionAndOrientation(self.body, physicsClientId=self.client)
            info = pb.getDynamicsInfo(self.body, -1, physicsClientId=self.client)
            inv = pb.invertTransform(info[3], info[4])
            return np.array(pb.multiplyTransforms(pos, orn, *inv)[0])
        s = pb.getLinkState(self.body, j, computeForwardKinematics=True, physicsClientId=self.client)
        return np.array(s[4])

    def _link(self, link: str) -> int:
        try:
            return self._link_index[link]
        except (KeyError, TypeError):
            raise UnknownNameError(f"pybullet link of robot {self.robot.name!r}", link, self._link_index) from None

    # ------------------------------------------------------------------ obstacles
    def _give_robot_friction(self) -> None:
        """Set every robot link's lateral friction to :data:`ROBOT_FRICTION` (once, when something solid appears).

        Until then the links keep the zero friction set at load, so a world without a floor or solid
        object steps exactly as before (there is no contact for friction to act in anyway).
        """
        if not self._robot_friction:
            for j in [-1, *range(pb.getNumJoints(self.body, physicsClientId=self.client))]:
                pb.changeDynamics(self.body, j, lateralFriction=ROBOT_FRICTION, physicsClientId=self.client)
            self._robot_friction = True

    def _finish_obstacle(self, body: int, kind: str, solid: bool, friction: float = ROBOT_FRICTION) -> int:
        c = self.client
        pb.changeDynamics(body, -1, lateralFriction=friction, spinningFriction=0.0, rollingFriction=0.0,
                          restitution=0.0, physicsClientId=c)
        if solid:
            self._give_robot_friction()
            self._solid.add(body)
        else:
            for j in [-1, *range(pb.getNumJoints(self.body, physicsClientId=c))]:
                pb.setCollisionFilterPair(self.body, body, j, -1, 0, physicsClientId=c)
        self.obstacles[body] = kind
        return body

    def add_sphere(self, center: Sequence[float], radius: float, *, solid: bool = False, friction: float = 1.0,
                   rgba=(1, 0, 0, 0.6)) -> int:
        """A static sphere (center (3,) m, radius m); returns its obstacle id.

        ``solid=False`` (default): no contact with the robot, distance queries only.
        ``solid=True``: it collides with the robot, with Coulomb friction ``friction`` (μ of the contact).
        """
        center = as_vector(center, "center", 3)
        try:
            ok = float(radius) > 0 and math.isfinite(float(radius))
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise InputError(f"radius must be a positive finite number of metres, got {radius!r}")
        friction = _nonnegative(friction, "friction", "μ")
        c = self.client
        col = pb.createCollisionShape(pb.GEOM_SPHERE, radius=float(radius), physicsClientId=c)
        vis = pb.createVisualShape(pb.GEOM_SPHERE, radius=float(radius), rgbaColor=rgba, physicsClientId=c)
        body = pb.createMultiBody(0.0, col, vis, basePosition=center.tolist(), physicsClientId=c)
        return self._finish_obstacle(body, "sphere", solid, friction)

    def add_box(
        self,
        center: Sequence[float],
        half_extents: Sequence[float],
        *,
        orientation: Sequence[float] = (0.0, 0.0, 0.0, 1.0),
        solid: bool = False,
        friction: float = 1.0,
        mass: float = 0.0,
        rgba=(1, 0, 0, 0.6),
    ) -> int:
        """A box (center (3,) m, half extents (3,) m, quaternion x y z w); returns its id.

        ``solid=False`` (default): a ghost, distance queries only.  ``solid=True``: it collides with the
        robot, Coulomb friction ``friction`` (μ of a robot contact).  ``mass`` kg: 0 (default) is static;
        a positive mass makes a loose box that falls, rests on the floor and can be pushed (a uniform
        solid box's inertia).
        """
        center = as_vector(center, "center", 3)
        half = as_vector(half_extents, "half_extents", 3)
        if (half <= 0).any():
            raise InputError(f"half_extents must be positive (m), got {half.tolist()}")
        quat = as_vector(orientation, "orientation", 4)
        friction = _nonnegative(friction, "friction", "μ")
        mass = _nonnegative(mass, "mass", "kg")
        c = self.client
        col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half.tolist(), physicsClientId=c)
        vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=half.tolist(), rgbaColor=rgba, physicsClientId=c)
        body = pb.createMultiBody(
            mass, col, vis, basePosition=center.tolist(), baseOrientation=(quat / np.linalg.norm(quat)).tolist(),
            physicsClientId=c,
        )
        if mass > 0:
            pb.changeDynamics(body, -1, linearDamping=0.0, angularDamping=0.0, physicsClientId=c)
        return self._finish_obstacle(body, "box", solid, friction)

    def add_table(
        self,
        center: Sequence[float],
        size: Sequence[float],
        height: float,
        *,
        base: float | None = None,
        top_thickness: float = 0.03,
        leg_width: float = 0.04,
        friction: float = 1.0,
        solid: bool = True,
        rgba=(0.6, 0.4, 0.2, 1.0),
    ) -> int:
        """A static table (one obstacle, solid by default): a top and four square legs; returns its id.

        ``center`` (x, y) m: the top's centre; ``size`` (length along x, width along y) m of the top;
        ``height`` m: its upper surface above ``base`` (default the floor's height, 0 without a floor).
        The top is ``top_thickness`` m thick; the legs (``leg_width`` m square) stand flush with the
        top's corners and reach from ``base`` to the top's underside.
        """
        xy = as_vector(center, "center", 2)
        sx, sy = as_vector(size, "size", 2)
        h = _nonnegative(height, "height", "m")
        t = _nonnegative(top_thickness, "top_thickness", "m")
        w = _nonnegative(leg_width, "leg_width", "m")
        if not (0 < t < h and 0 < w <= min(sx, sy) / 2):
            raise InputError(f"a table needs 0 < top_thickness < height and 0 < leg_width <= size/2 (m), got "
                             f"height={h}, top_thickness={t}, leg_width={w}, size={[sx, sy]}")
        z0 = (self.floor.height if self.floor is not None else 0.0) if base is None else float(base)
        if not math.isfinite(z0):
            raise InputError(f"base must be a finite height (m), got {base!r}")
        friction = _nonnegative(friction, "friction", "μ")
        leg = (h - t) / 2
        halves = [[sx / 2, sy / 2, t / 2]] + [[w / 2, w / 2, leg]] * 4
        dx, dy = sx / 2 - w / 2, sy / 2 - w / 2
        frames = [[0.0, 0.0, h - t / 2]] + [[i * dx, j * dy, leg] for i in (-1, 1) for j in (-1, 1)]
        c = self.client
        col = pb.createCollisionShapeArray([pb.GEOM_BOX] * 5, halfExtents=halves, collisionFramePositions=frames,
                                           physicsClientId=c)
        vis = pb.createVisualShapeArray([pb.GEOM_BOX] * 5, halfExtents=halves, visualFramePositions=frames,
                                        rgbaColors=[rgba] * 5, physicsClientId=c)
        body = pb.createMultiBody(0.0, col, vis, basePosition=[float(xy[0]), float(xy[1]), z0], physicsClientId=c)
        return self._finish_obstacle(body, "table", solid, friction)

    def add_floor(self, floor: Floor | None = None) -> int:
        """Add the static floor (default ``Floor()``: z = 0, μ = 1); returns its body id (:attr:`floor_id`).

        A plane that collides with the robot and the loose objects; not an obstacle (``obstacles``,
        ``obstacle_distances`` leave it out: a foot on the floor is no collision), see
        :meth:`floor_distance`.  One floor per world (a second one is an :class:`InputError`).
        """
        floor = Floor() if floor is None else floor
        if not isinstance(floor, Floor):
            raise InputError(f"floor must be a robots.geometry.Floor, got {floor!r}")
        if self.floor_id is not None:
            raise InputError(f"this world has a floor already ({self.floor})")
        c = self.client
        col = pb.createCollisionShape(pb.GEOM_PLANE, planeNormal=[0, 0, 1], physicsClientId=c)
        vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=[10.0, 10.0, 1e-4], visualFramePosition=[0, 0, -1e-4],
                                   rgbaColor=floor.rgba, physicsClientId=c)
        body = pb.createMultiBody(0.0, col, vis, basePosition=[0.0, 0.0, floor.height], physicsClientId=c)
        pb.changeDynamics(body, -1, lateralFriction=floor.friction, spinningFriction=0.0, rollingFriction=0.0,
                          restitution=0.0, physicsClientId=c)
        self._give_robot_friction()
        self.floor_id, self.floor = body, floor
        return body

    def floor_distance(self, link: str | None = None, max_distance: float = 10.0) -> float:
        """Signed height (m) of the robot's (or one link's) lowest collision point above the floor, at the
        current state (negative: below it; ``inf`` beyond ``max_distance``).  :class:`InputError` without a floor."""
        if self.floor_id is None:
            raise InputError("this world has no floor (add_floor)")
        self._refuse_missing(link)
        kw = {} if link is None else {"linkIndexA": self._link(link)}
        pts = pb.getClosestPoints(self.body, self.floor_id, float(max_distance), physicsClientId=self.client, **kw)
        return min((float(p[8]) for p in pts), default=math.inf)

    # ------------------------------------------------------------------ contacts
    def contact_points(self) -> list[ContactPoint]:
        """The robot's contact points with the floor and the solid obstacles that pybullet solved in its
        last ``stepSimulation``, each as the force ON the robot (world frame; see :class:`ContactPoint`).

        Read from the unfiltered ``getContactPoints()``, which keeps pybullet's own order of the pair:
        asked for a pair with the robot as A, pybullet flips the normal when it swaps the pair but not the
        friction directions (measured), so a filtered query would give friction the wrong sign whenever
        the robot is pybullet's body B.  Here: robot = A, force = ``f_n n + f_1 d_1 + f_2 d_2`` (n on B
        towards A); robot = B, the opposite.  Object-object and self contacts are left out.
        """
        others = set(self._solid)
        if self.floor_id is not None:
            others.add(self.floor_id)
        out: list[ContactPoint] = []
        if not others:
            return out
        for p in pb.getContactPoints(physicsClientId=self.client):
            a, b = p[1], p[2]
            if a == self.body and b in others:
                sign, link, other, pos = 1.0, p[3], b, p[5]
            elif b == self.body and a in others:
                sign, link, other, pos = -1.0, p[4], a, p[6]
            else:
                continue
            out.append(ContactPoint(
                link=self.link_names[link], other=other, position=np.array(pos, dtype=float),
                normal=sign * np.array(p[7], dtype=float), normal_force=float(p[9]),
                friction1=sign * p[10] * np.array(p[11], dtype=float),
                friction2=sign * p[12] * np.array(p[13], dtype=float), distance=float(p[8]),
            ))
        return out

    def normal_forces(self) -> dict[str, float]:
        """``{link: N}``: the sum of the normal forces of each robot link's contact points with the floor and the
        solid obstacles in the last step — :meth:`contact_forces`' ``sum(p.normal_force for p in points)``, in
        the same order, without building the points (a touch sensor reads it every step)."""
        others = set(self._solid)
        if self.floor_id is not None:
            others.add(self.floor_id)
        out: dict[str, float] = {}
        if not others:
            return out
        for p in pb.getContactPoints(physicsClientId=self.client):
            a, b = p[1], p[2]
            if a == self.body and b in others:
                link = self.link_names[p[3]]
            elif b == self.body and a in others:
                link = self.link_names[p[4]]
            else:
                continue
            out[link] = out.get(link, 0) + float(p[9])
        return out

    def contact_forces(self) -> dict[str, LinkContact]:
        """``{link: LinkContact}`` for every robot link in contact in the last step (see :meth:`contact_points`)."""
        by_link: dict[str, list[ContactPoint]] = {}
        for p in self.contact_points():
            by_link.setdefault(p.link, []).append(p)
        return {name: LinkContact(name, np.sum([p.force for p in pts], axis=0), tuple(pts))
                for name, pts in by_link.items()}

    def body_link(self, frame: str) -> str:
        """The pybullet link (a URDF link name) that carries the pinocchio ``frame``: the frame itself when it
        is a link pybullet kept, else the first such link up its chain of parent frames (``l_sole`` and an
        alias of it -> ``l_foot``: the copy for pybullet drops massless leaf links).  :class:`UnknownNameError`
        for a name that is neither."""
        if isinstance(frame, str) and frame in self._link_index:
            return frame
        fid = self.robot.frame_id(frame)  # UnknownNameError listing the frames
        model = self.robot.model
        while True:
            f = model.frames[fid]
            if f.name in self._link_index:
                return f.name
            if f.parentFrame == fid:
                break
            fid = f.parentFrame
        raise UnknownNameError(f"pybullet link of robot {self.robot.name!r}", frame, self._link_index)

    def remove_obstacle(self, obstacle_id: int) -> None:
        """Remove an obstacle added by :meth:`add_sphere` / :meth:`add_box`."""
        self._obstacle(obstacle_id)
        pb.removeBody(obstacle_id, physicsClientId=self.client)
        del self.obstacles[obstacle_id]
        self._solid.discard(obstacle_id)

    def _obstacle(self, obstacle_id: int) -> None:
        if obstacle_id not in self.obstacles:
            raise UnknownNameError("obstacle id", obstacle_id, [str(i) for i in self.obstacles])

    def _refuse_missing(self, link: str | None) -> None:
        """:class:`FileFormatError` when a query needs a link whose collision mesh was not found."""
        missing = self.links_without_collision
        if missing and (link is None or link in missing):
            names = [link] if link is not None else sorted(missing)
            raise FileFormatError(
                self.robot.urdf_path,
                "distances are unknown: the collision mesh of link(s) "
                + "; ".join(f"{n!r} ({', '.join(missing[n])})" for n in names)
                + " was not found, so pybullet has no shape for them; pass the directory holding the mesh "
                "package in package_dirs" + ("" if link is not None else ", or query other links with link=..."))

    def link_distances(self, obstacle_id: int, max_distance: float = 1.0) -> dict[str, float]:
        """Signed distance (m, negative = penetration) from each robot link with a
        collision shape to the obstacle, for links closer than ``max_distance``;
        the others are absent from the dict.  At the joints' current state.
        Refused (:class:`FileFormatError`) when a link's collision mesh was not found."""
        self._obstacle(obstacle_id)
        self._refuse_missing(None)
        pts = pb.getClosestPoints(self.body, obstacle_id, float(max_distance), physicsClientId=self.client)
        out: dict[str, float] = {}
        for p in pts:
            name = self.link_names[p[3]]
            d = float(p[8])
            if d < out.get(name, math.inf):
                out[name] = d
        return out

    def min_distance(self, obstacle_id: int, max_distance: float = 1.0, link: str | None = None) -> float:
        """Smallest signed distance (m) between the robot (or one ``link``) and the
        obstacle; ``inf`` when nothing is within ``max_distance``.  Refused
        (:class:`FileFormatError`) for a link whose collision mesh was not found,
        and for the whole robot when it has such a link."""
        self._obstacle(obstacle_id)
        self._refuse_missing(link)
        kw = {}
        if link is not None:
            kw["linkIndexA"] = self._link(link)
        pts = pb.getClosestPoints(self.body, obstacle_id, float(max_distance), physicsClientId=self.client, **kw)
        return min((float(p[8]) for p in pts), default=math.inf)

    def obstacle_distances(self, max_distance: float = 1.0) -> dict[int, float]:
        """Smallest signed distance (m) from the robot to every obstacle (``inf`` beyond ``max_distance``)."""
        return {i: self.min_distance(i, max_distance) for i in self.obstacles}

    # ------------------------------------------------------------------ lifetime
    def close(self) -> None:
        """Disconnect the pybullet client (idempotent)."""
        if not getattr(self, "_closed", True):
            self._closed = True
            try:
                pb.disconnect(physicsClientId=self.client)
            except pb.error:
                pass

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # interpreter shutdown: pybullet may already be gone
            pass

    def __enter__(self) -> "BulletWorld":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
