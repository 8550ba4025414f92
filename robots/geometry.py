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
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pybullet as pb

from wbc.errors import FileFormatError, InputError, UnknownNameError, WbcError
from wbc.validation import as_vector

from . import urdf as _urdf
from .model import PinocchioRobot

#: pybullet's speed cap, in multiples of the robot's largest finite velocity limit (see the module docstring).
CAP_FACTOR = 10.0
#: pybullet's own cap, rad/s, kept for a robot without a finite velocity limit.
PYBULLET_DEFAULT_CAP = 100.0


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
            v = R @ np.asarray(qd[:3], float) + np.cross(w, cw)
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
        states = pb.getJointStates(self.body, self.joint_indices, physicsClientId=c)
        q = np.array([s[0] for s in states])
        qd = np.array([s[1] for s in states])
        if not self.fixed_base:
            pos_b, quat_b = pb.getBasePositionAndOrientation(self.body, physicsClientId=c)
            v, w = pb.getBaseVelocity(self.body, physicsClientId=c)
            quat = _quat_mul(np.asarray(quat_b), self._base_qin_conj)
            R = _quat_matrix(quat)
            cw = R @ self._base_c
            w = np.asarray(w)
            v_origin = np.asarray(v) - np.cross(w, cw)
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
    def _finish_obstacle(self, body: int, kind: str, solid: bool) -> int:
        if not solid:
            for j in [-1, *range(pb.getNumJoints(self.body, physicsClientId=self.client))]:
                pb.setCollisionFilterPair(self.body, body, j, -1, 0, physicsClientId=self.client)
        self.obstacles[body] = kind
        return body

    def add_sphere(self, center: Sequence[float], radius: float, *, solid: bool = False, rgba=(1, 0, 0, 0.6)) -> int:
        """A static sphere (center (3,) m, radius m); returns its obstacle id.

        ``solid=False`` (default): no contact with the robot, distance queries only.
        """
        center = as_vector(center, "center", 3)
        try:
            ok = float(radius) > 0 and math.isfinite(float(radius))
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise InputError(f"radius must be a positive finite number of metres, got {radius!r}")
        c = self.client
        col = pb.createCollisionShape(pb.GEOM_SPHERE, radius=float(radius), physicsClientId=c)
        vis = pb.createVisualShape(pb.GEOM_SPHERE, radius=float(radius), rgbaColor=rgba, physicsClientId=c)
        body = pb.createMultiBody(0.0, col, vis, basePosition=center.tolist(), physicsClientId=c)
        return self._finish_obstacle(body, "sphere", solid)

    def add_box(
        self,
        center: Sequence[float],
        half_extents: Sequence[float],
        *,
        orientation: Sequence[float] = (0.0, 0.0, 0.0, 1.0),
        solid: bool = False,
        rgba=(1, 0, 0, 0.6),
    ) -> int:
        """A static box (center (3,) m, half extents (3,) m, quaternion x y z w); returns its id."""
        center = as_vector(center, "center", 3)
        half = as_vector(half_extents, "half_extents", 3)
        if (half <= 0).any():
            raise InputError(f"half_extents must be positive (m), got {half.tolist()}")
        quat = as_vector(orientation, "orientation", 4)
        c = self.client
        col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half.tolist(), physicsClientId=c)
        vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=half.tolist(), rgbaColor=rgba, physicsClientId=c)
        body = pb.createMultiBody(
            0.0, col, vis, basePosition=center.tolist(), baseOrientation=(quat / np.linalg.norm(quat)).tolist(),
            physicsClientId=c,
        )
        return self._finish_obstacle(body, "box", solid)

    def remove_obstacle(self, obstacle_id: int) -> None:
        """Remove an obstacle added by :meth:`add_sphere` / :meth:`add_box`."""
        self._obstacle(obstacle_id)
        pb.removeBody(obstacle_id, physicsClientId=self.client)
        del self.obstacles[obstacle_id]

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
