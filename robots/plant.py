"""The simulated plant: pybullet under torque control, or exact kinematic integration.

Both plants share one interface (:class:`Plant`)::

    plant.reset(q, qd=None)          # checks the joint limits; time back to 0
    q, qd = plant.step_torque(u)     # hold the torque u (N·m) for dt
    q, qd = plant.step_acceleration(qdd)   # hold the acceleration qdd (rad/s²) for dt
    plant.t, plant.q, plant.qd, plant.qdd, plant.u   # time (s) and the last step
    plant.applied_torque             # (nv,) N·m the plant really applied in the last step
    plant.velocity_cap               # (nv,) rad/s at which the plant silently caps a joint (inf: never)

* :class:`BulletPlant` — pybullet (DIRECT, GUI optional) at ``dt`` = 1 ms,
  gravity on, default velocity motors off, every damping zeroed.  Natively
  torque controlled; ``step_acceleration`` applies the computed torque
  ``u = M(q) q̈ + h(q, qd)`` from the pinocchio model.  pybullet integrates
  with semi-implicit Euler (``qd += dt q̈; q += dt qd``), so against the exact
  integration of :class:`KinematicPlant` its positions lead by ``dt/2 · qd``
  (an end-effector offset of ``dt/2 · ẋ``: 0.5 mm at 1 m/s).
* :class:`KinematicPlant` — integrates q̈ exactly over each step,
  ``q += dt qd + dt²/2 q̈``, ``qd += dt q̈`` (``q ⊕ ...`` on a free base).
  Natively acceleration controlled; ``step_torque`` uses the forward dynamics
  ``q̈ = M⁻¹ (u − h)`` (pinocchio's aba).  No pybullet stepping: a pybullet
  DIRECT world is created on the first geometry query only.

Both accept ``clip_torques=True``: ``step_torque`` then saturates ``u`` at
``±robot.torque_limits`` (``plant.u`` holds the torque actually applied).
In kinematic mode ``plant.u`` is NaN after ``step_acceleration`` (no torque
is computed there).

What the plant really did, for the loop's health checks (:mod:`wbc.health`):
``applied_torque`` is the torque of the last step after clipping and after
zeroing a free base's rows — the command pybullet was given; after the
kinematic plant's ``step_acceleration``, the torque its own model needs for
the q̈ it integrated, ``M(q) q̈ + h(q, q̇)`` at the step's start state (an
ideal actuator; computed when first read).  ``velocity_cap`` is the speed
pybullet silently caps every joint at (``maxJointVelocity``, set by
:class:`robots.geometry.BulletWorld` from the robot's velocity limits), inf
for the kinematic plant and the free base's rows.

pybullet enforces the URDF joint position limits as constraints (a joint
stops at its limit); the kinematic plant does not (the controller's limit
tasks must).

Free base: ``q``/``qd`` follow pinocchio's free-flyer convention (see
:mod:`robots.model`); the base is not actuated, so ``step_torque`` ignores
(zeroes) ``u[:6]``.  ``KinematicPlant.step_acceleration`` integrates any
base acceleration (pure kinematics); ``BulletPlant.step_acceleration``
applies the joint part of ``M q̈ + h`` only, so the base moves as physics
dictates.

Geometry (both): ``add_sphere``, ``add_box``, ``min_distance``,
``link_distances`` at the plant's current configuration (see
:class:`robots.geometry.BulletWorld`).

Floor, solid objects and contact forces (docs/robots.md)::

    plant = BulletPlant(robot, floor=True)          # or floor=Floor(height=0.0, friction=1.0); plant.add_floor(...)
    q0 = plant.place_on_floor(q, clearance=1e-3)    # free base: lowest collision point 1 mm above the floor
    plant.add_box(c, half, solid=True, friction=0.5, mass=0.0)   # solid: collides; mass > 0: a loose box
    plant.add_table((x, y), (length, width), height)             # a solid table, top and four legs
    plant.step_torque(u)
    plant.contact_forces()    # {link: LinkContact(force (3,) N, points)}: the last step's, ON the robot, world frame
    f, m = plant.contact_wrench("left_foot", about=p)   # N, N·m about p (default the frame's origin)

No floor unless asked: without one (and without a solid obstacle) the
plant is bit for bit what it was.  A floor's ``friction`` is the contact's
μ (the robot's links carry 1; pybullet multiplies the two).  Contact forces
are pybullet's own, from the last ``stepSimulation`` (empty after a reset);
links are URDF link names, and ``contact_wrench`` also takes any pinocchio
frame (``l_sole``, ``left_foot`` -> the link ``l_foot`` that carries it).
The kinematic plant has the floor as geometry only (``floor_distance``,
``place_on_floor``) and no contact forces (:class:`InputError`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pybullet as pb

from wbc.errors import InputError
from wbc.validation import FLOAT64 as _F64, as_vector

from .geometry import BulletWorld, ContactPoint, Floor, LinkContact

__all__ = ["BulletPlant", "ContactPoint", "Floor", "KinematicPlant", "LinkContact", "Plant"]
from .model import PinocchioRobot



class Plant:
    """Common state, time keeping and geometry of the two plants."""

    def __init__(self, robot: PinocchioRobot, dt: float = 1e-3, *, clip_torques: bool = False):
        if not (float(dt) > 0):
            raise InputError(f"dt must be positive (s), got {dt!r}")
        self.robot = robot
        self.clip_torques = bool(clip_torques)
        self._umax = robot.torque_limits
        self.dt = float(dt)
        self.t = 0.0
        self.steps = 0
        self.q = robot.neutral()
        self.qd = np.zeros(robot.nv)
        self.qdd = np.zeros(robot.nv)
        self.u = np.zeros(robot.nv)
        self._applied: np.ndarray | None = np.zeros(robot.nv)
        self._world: BulletWorld | None = None
        self._geometry_q: bytes | None = None
        self._ushape = (robot.nv,)

    # ------------------------------------------------------------------ state
    def reset(self, q: Sequence[float], qd: Sequence[float] | None = None, t: float = 0.0) -> None:
        """Put the robot at rest at ``q`` (or moving at ``qd``); time ``t`` s.

        :class:`InputError` if ``q`` is outside the joint limits or ``qd`` beyond the
        velocity limits (each offending joint named).
        """
        q = as_vector(q, "q", self.robot.nq).copy()
        qd = np.zeros(self.robot.nv) if qd is None else as_vector(qd, "qd", self.robot.nv).copy()
        self.robot.check_limits(q)
        self.robot.check_velocity_limits(qd)
        self.q, self.qd = q, qd
        self.qdd = np.zeros(self.robot.nv)
        self.u = np.zeros(self.robot.nv)
        self._applied = np.zeros(self.robot.nv)
        self.t = float(t)
        self.steps = 0
        self._reset_backend()

    def _reset_backend(self) -> None:
        pass

    @property
    def applied_torque(self) -> np.ndarray:
        """(nv,) N·m: the torque the plant applied in its last step (see the module docstring); zeros after reset."""
        return self._applied

    @property
    def velocity_cap(self) -> np.ndarray:
        """(nv,) rad/s: the speed at which the plant silently caps a joint; inf where it never does."""
        return np.full(self.robot.nv, np.inf)

    def _torque(self, u: Sequence[float]) -> np.ndarray:
        """``u`` as a finite (nv,) float64 array owned by the plant (a copy of the caller's)."""
        if (u.__class__ is np.ndarray and (u.dtype is _F64 or u.dtype == _F64) and u.shape == self._ushape
                and math.isfinite(u.dot(u))):
            u = u.copy()  # fast path of the control loop
        else:
            u = as_vector(u, "u", self.robot.nv).copy()
        if not self.robot.fixed_base and u[:6].any():
            u = u.copy()
            u[:6] = 0.0  # the free base is not actuated
        if self.clip_torques:
            u = np.clip(u, -self._umax, self._umax)
        return u

    def _advance(self) -> tuple[np.ndarray, np.ndarray]:
        self.steps += 1
        self.t += self.dt
        return self.q.copy(), self.qd.copy()

    def step_torque(self, u: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
        """Hold the joint torques ``u`` (nv,) N·m for one step; returns the new (q, qd)."""
        raise NotImplementedError

    def step_acceleration(self, qdd: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
        """Hold the joint accelerations ``qdd`` (nv,) rad/s² for one step; returns (q, qd)."""
        raise NotImplementedError

    # ------------------------------------------------------------------ disturbances (robots.faults)
    def apply_wrench(self, link: str, force: Sequence[float], torque: Sequence[float] | None = None,
                     offset: Sequence[float] | None = None) -> None:
        """An external wrench on ``link`` during the next step only (what :class:`robots.faults.Push` uses).

        ``force`` (3,) N and ``torque`` (3,) N·m are world-frame vectors; the
        force acts at ``offset`` (3,) m in the link's frame (default its
        origin).  Its effect is that of the generalized force
        ``τ_ext = J_pᵀ f + J_ωᵀ τ`` with ``J_p = J_v − [p − o]× J_ω`` the
        Jacobian of the point ``p`` (``o`` the link origin, ``J_v``, ``J_ω``
        its world-aligned linear and angular rows): ``M q̈ = u + τ_ext − h``.
        """
        raise NotImplementedError

    def kick(self, dqd: Sequence[float]) -> None:
        """Add ``dqd`` (nv,) rad/s to the velocities now: an impulsive disturbance, no limit check
        (what :class:`robots.faults.Kick` uses)."""
        raise NotImplementedError

    def _wrench_terms(self, link: str, force: Sequence[float], torque: Sequence[float] | None,
                      offset: Sequence[float] | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(force, torque, point): validated world vectors and the world point of application (m)."""
        f = as_vector(force, "force", 3)
        tau = np.zeros(3) if torque is None else as_vector(torque, "torque", 3)
        point = self.robot.frame_position(self.q, link)  # UnknownNameError lists the frames
        if offset is not None:
            point = point + self.robot.frame_rotation(self.q, link) @ as_vector(offset, "offset", 3)
        return f, tau, point

    # ------------------------------------------------------------------ geometry
    def _geometry(self) -> BulletWorld:
        raise NotImplementedError

    def add_sphere(self, center: Sequence[float], radius: float, **kw) -> int:
        """A static sphere obstacle; see :meth:`BulletWorld.add_sphere`."""
        return self._geometry().add_sphere(center, radius, **kw)

    def add_box(self, center: Sequence[float], half_extents: Sequence[float], **kw) -> int:
        """A static box obstacle; see :meth:`BulletWorld.add_box`."""
        return self._geometry().add_box(center, half_extents, **kw)

    def add_table(self, center: Sequence[float], size: Sequence[float], height: float, **kw) -> int:
        """A static table (top and four legs, solid by default); see :meth:`BulletWorld.add_table`."""
        return self._geometry().add_table(center, size, height, **kw)

    def add_floor(self, floor: Floor | bool | None = None, **kw) -> int:
        """Add the floor: a :class:`Floor`, or its fields as keywords (``height`` m, ``friction`` μ);
        returns its body id.  See :meth:`BulletWorld.add_floor` (the kinematic plant: geometry only)."""
        if floor is None or floor is True:
            floor = Floor(**kw)
        elif kw:
            raise InputError("pass a Floor or its fields as keywords, not both")
        return self._geometry().add_floor(floor)

    @property
    def floor(self) -> Floor | None:
        """The :class:`Floor`, or None."""
        return None if self._world is None else self._world.floor

    def floor_distance(self, link: str | None = None, max_distance: float = 10.0) -> float:
        """Signed height (m) of the robot's (or a link's) lowest collision point above the floor, at the current q."""
        return self._synced().floor_distance(link, max_distance)

    def place_on_floor(self, q: Sequence[float], clearance: float = 1e-3) -> np.ndarray:
        """``q`` of a free-base robot with the base raised or lowered so that the robot's lowest collision
        point is ``clearance`` m above the floor (the orientation and the joints untouched; the URDF's
        collision shapes decide, e.g. the iCub's sole boxes).  The plant's own state is not changed.

        ``z' = z + clearance − d(q)`` with ``d`` the signed robot-floor distance at ``q``: exact for a
        horizontal plane.  :class:`InputError` on a fixed base or without a floor.
        """
        if self.robot.fixed_base:
            raise InputError(f"place_on_floor moves a free base; {self.robot.name!r} has a fixed base")
        q = as_vector(q, "q", self.robot.nq).copy()
        if not math.isfinite(float(clearance)):
            raise InputError(f"clearance must be a finite number of metres, got {clearance!r}")
        w = self._geometry()
        if w.floor is None:
            raise InputError("this plant has no floor (add_floor)")
        w.set_state(q, np.zeros(self.robot.nv))
        d = w.floor_distance()
        w.set_state(self.q, self.qd)
        self._geometry_q = None
        q[2] += float(clearance) - d
        return q

    def contact_forces(self) -> dict[str, LinkContact]:
        """``{link: LinkContact}``: the contact forces of the last step, ON the robot, world frame (BulletPlant)."""
        raise InputError(f"{type(self).__name__} simulates no contacts; contact forces come from BulletPlant")

    def contact_wrench(self, link: str, about: Sequence[float] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(force (3,) N, moment (3,) N·m) of the last step's contacts on ``link`` (BulletPlant)."""
        raise InputError(f"{type(self).__name__} simulates no contacts; contact forces come from BulletPlant")

    def remove_obstacle(self, obstacle_id: int) -> None:
        self._geometry().remove_obstacle(obstacle_id)

    def min_distance(self, obstacle_id: int, max_distance: float = 1.0, link: str | None = None) -> float:
        """Smallest signed robot-obstacle distance at the current q (m; inf beyond ``max_distance``)."""
        return self._synced().min_distance(obstacle_id, max_distance, link)

    def link_distances(self, obstacle_id: int, max_distance: float = 1.0) -> dict[str, float]:
        """Per-link signed distances (m) at the current q, links within ``max_distance``."""
        return self._synced().link_distances(obstacle_id, max_distance)

    def obstacle_distances(self, max_distance: float = 1.0) -> dict[int, float]:
        """{obstacle id: smallest signed distance (m)} at the current q."""
        return self._synced().obstacle_distances(max_distance)

    def _synced(self) -> BulletWorld:
        return self._geometry()

    # ------------------------------------------------------------------ lifetime
    def close(self) -> None:
        """Release the pybullet client, if any."""
        if self._world is not None:
            self._world.close()
            self._world = None

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class KinematicPlant(Plant):
    """Exact integration of q̈ held over each step (see the module docstring)."""

    def step_acceleration(self, qdd: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
        qdd = as_vector(qdd, "qdd", self.robot.nv)
        dt = self.dt
        self._from = (self.q, self.qd, qdd)  # the torque it took is computed if asked (applied_torque)
        self._applied = None
        self.q = self.robot.integrate(self.q, dt * self.qd + 0.5 * dt * dt * qdd)
        self.qd = self.qd + dt * qdd
        self.qdd = qdd.copy()
        self.u = np.full(self.robot.nv, np.nan)  # not computed in kinematic mode
        return self._advance()

    def step_torque(self, u: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
        u = self._torque(u)
        tau_ext, self._tau_ext = self._tau_ext, None
        qdd = self.robot.forward_dynamics(self.q, self.qd, u if tau_ext is None else u + tau_ext)
        out = self.step_acceleration(qdd)
        self.u = u.copy()
        self._applied = self.u
        return out

    _tau_ext: np.ndarray | None = None

    def _reset_backend(self) -> None:
        self._tau_ext = None  # a wrench pending from before the reset does not act after it

    def apply_wrench(self, link: str, force: Sequence[float], torque: Sequence[float] | None = None,
                     offset: Sequence[float] | None = None) -> None:
        """See :meth:`Plant.apply_wrench`; here ``τ_ext`` enters the forward dynamics of the next
        :meth:`step_torque` (a :meth:`step_acceleration` imposes q̈ and ignores it)."""
        f, tau, point = self._wrench_terms(link, force, torque, offset)
        J = self.robot.frame_jacobian(self.q, link)
        r = point - self.robot.frame_position(self.q, link)
        Jp = J[:3] - np.cross(r, J[3:].T).T  # v_p = v_o + ω × r = J_v q̇ − [r]× J_ω q̇
        t_ext = Jp.T @ f + J[3:].T @ tau
        self._tau_ext = t_ext if self._tau_ext is None else self._tau_ext + t_ext

    def kick(self, dqd: Sequence[float]) -> None:
        self.qd = self.qd + as_vector(dqd, "dqd", self.robot.nv)

    @property
    def applied_torque(self) -> np.ndarray:
        """(nv,) N·m: the torque of the last ``step_torque``; after ``step_acceleration``, ``M(q) q̈ + h(q, q̇)``
        of the plant's own model at the step's start state, the torque an ideal actuator applied."""
        if self._applied is None:
            q, qd, qdd = self._from
            self._applied = self.robot.inverse_dynamics(q, qd, qdd)
        return self._applied

    def _geometry(self) -> BulletWorld:
        if self._world is None:
            self._world = BulletWorld(self.robot, dt=self.dt)
        return self._world

    def _synced(self) -> BulletWorld:
        w = self._geometry()
        key = self.q.tobytes()
        if key != self._geometry_q:
            w.set_state(self.q, np.zeros(self.robot.nv))
            self._geometry_q = key
        return w


class BulletPlant(Plant):
    """pybullet torque-controlled simulation (see the module docstring).

    ``gui=True`` opens the pybullet GUI instead of DIRECT.  ``self.world``
    is the :class:`BulletWorld` (obstacles, pybullet's own dynamics).
    """

    def __init__(self, robot: PinocchioRobot, dt: float = 1e-3, *, gui: bool = False, clip_torques: bool = False,
                 floor: Floor | bool | None = None):
        super().__init__(robot, dt, clip_torques=clip_torques)
        self._world = BulletWorld(robot, gui=gui, dt=self.dt)
        self.world = self._world
        self._joints = self._world.joint_indices
        self._nbase = 0 if robot.fixed_base else 6
        self._world.set_state(self.q, self.qd)
        self._cap = np.full(robot.nv, self._world.velocity_cap)
        self._cap[:self._nbase] = np.inf
        self._contacts: dict[str, LinkContact] | None = {}  # None: not read yet since the last step
        self._normals: dict[str, float] | None = {}
        if floor is not None and floor is not False:
            try:
                self.add_floor(floor)
            except Exception:
                self.close()
                raise

    @property
    def velocity_cap(self) -> np.ndarray:
        """(nv,) rad/s: pybullet's ``maxJointVelocity`` on every joint (inf on a free base's rows)."""
        return self._cap.copy()

    def _reset_backend(self) -> None:
        self._world.set_state(self.q, self.qd)
        self._contacts = {}  # pybullet still holds the last step's points: not this state's
        self._normals = {}

    def contact_forces(self) -> dict[str, LinkContact]:
        """``{link: LinkContact}``: every robot link (a URDF link name) touching the floor or a solid object
        in the last step, with the total force (3,) N and the contact points pybullet solved, each the
        force ON the robot in the world frame (normal force along the normal pointing into the robot,
        two friction forces); see :class:`robots.geometry.ContactPoint`.  Empty before the first step
        after a reset.  The dict is the plant's; treat it as read-only."""
        if self._contacts is None:
            self._contacts = self._world.contact_forces()
        return self._contacts

    def normal_forces(self) -> dict[str, float]:
        """``{link: N}``: each touching link's summed normal force in the last step (what :meth:`contact_forces`'
        points sum to, without building them); empty before the first step after a reset."""
        if self._contacts is not None:
            return {k: sum(p.normal_force for p in lc.points) for k, lc in self._contacts.items()}
        if self._normals is None:
            self._normals = self._world.normal_forces()
        return self._normals

    def contact_wrench(self, link: str, about: Sequence[float] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(force (3,) N, moment (3,) N·m) of the last step's contacts ON ``link``, world frame.

        ``f = Σ_i f_i`` and ``m = Σ_i (p_i − a) × f_i`` over the link's contact points ``p_i`` about
        the point ``a`` = ``about`` (3,) m (default: the frame's origin at the current q).  ``link`` is a
        URDF link name or any pinocchio frame (``"l_sole"``, an alias such as ``"left_foot"``), taken as
        the link that carries it.  Zeros for a link not in contact; :class:`UnknownNameError` for a name
        that is not a frame.
        """
        body = self._world.body_link(link)
        a = self.robot.frame_position(self.q, link) if about is None else as_vector(about, "about", 3)
        c = self.contact_forces().get(body)
        if c is None:
            return np.zeros(3), np.zeros(3)
        return c.force.copy(), c.moment(a)

    def step_torque(self, u: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
        u = self._torque(u)
        qd_before = self.qd
        w = self._world
        pb.setJointMotorControlArray(
            w.body, self._joints, pb.TORQUE_CONTROL, forces=(u[self._nbase:] if self._nbase else u).tolist(),
            physicsClientId=w.client
        )
        pb.stepSimulation(physicsClientId=w.client)
        self._contacts = self._normals = None
        self.q, self.qd = w.get_state()
        self.qdd = (self.qd - qd_before) / self.dt  # the acceleration pybullet realised
        self.u = u
        self._applied = u
        return self._advance()

    def step_acceleration(self, qdd: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
        u = self.robot.inverse_dynamics(self.q, self.qd, qdd)  # M q̈ + h in one pass (rnea)
        return self.step_torque(u)

    def apply_wrench(self, link: str, force: Sequence[float], torque: Sequence[float] | None = None,
                     offset: Sequence[float] | None = None) -> None:
        """See :meth:`Plant.apply_wrench`; here pybullet's ``applyExternalForce`` / ``applyExternalTorque``
        (world frame), which pybullet clears after the next ``stepSimulation``."""
        f, tau, point = self._wrench_terms(link, force, torque, offset)
        w = self._world
        j = w._link(link)
        pb.applyExternalForce(w.body, j, f.tolist(), point.tolist(), pb.WORLD_FRAME, physicsClientId=w.client)
        if tau.any():
            pb.applyExternalTorque(w.body, j, tau.tolist(), pb.WORLD_FRAME, physicsClientId=w.client)

    def kick(self, dqd: Sequence[float]) -> None:
        self.qd = self.qd + as_vector(dqd, "dqd", self.robot.nv)
        self._world.set_state(self.q, self.qd)

    def _geometry(self) -> BulletWorld:
        return self._world

    def close(self) -> None:
        super().close()
