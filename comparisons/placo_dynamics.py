"""placo's ``DynamicsSolver`` as the torque-level peer with contacts, posed exactly.

:class:`PlacoDynamics` builds placo's solver once for a free-base
:class:`robots.PinocchioRobot`, a list of contacts and a list of tasks given as
plain data, and returns per state ``(q, q̇)`` placo's ``q̈`` (our ordering and
velocity convention), the joint torques and the contact forces in our
convention.  :func:`placo_qp` writes the same QP on *our* pinocchio model, so
that our QP can be checked against it term by term; :func:`describe` gives the
objective as data; :func:`placo_dynamics_us` times placo's step for the bench.

What placo 0.10.2 solves (read in its sources, ``src/placo/dynamics/`` and
``src/placo/problem/problem.cpp``, and checked against the solution by
``tests/comparisons/test_placo_dynamics.py``).  Unknowns ``x = [q̈ (nv), f_1,
…, f_k]``; with ``S = [0 I]`` selecting the joints and
``τ(x) = M q̈ + h − Σ_c J_cᵀ f_c`` (``h = C q̇ + G``, placo's ``damping``
and ``extra_force`` left at 0)::

    min_x  ½ Σ_t w_t ‖A_t q̈ − b_t‖²  +  ½ w_τ ‖S τ(x)‖²  +  ½ ε ‖x‖²
    s.t.   τ(x)[:6] = 0                                  (the floating base is not actuated)
           J_c q̈ + J̇_c q̇ = 0      for every contact c   (contact frames do not accelerate)
           f_c ∈ K_c               for every contact c   (linearised cone, CoP; below)
           |S τ(x)| ≤ τ_max        only with torque_limits=True

* ``w_t`` the task's ``weight`` (placo's ``configure(name, "soft", w)``);
  ``w_τ = torque_cost`` (placo's ``DynamicsSolver.torque_cost``, default
  1e-3, in (N·m)⁻² relative to the tasks' (m/s²)⁻²) on the joint torques
  only; ``ε = 1e-8`` (``Problem.regularization``) on every unknown, q̈ and
  forces alike (placo puts it on the free variables left after eliminating
  the equalities with a column-pivoted QR; the basis is orthonormal, so on the
  feasible set that is ``½ ε ‖x‖²`` up to a constant).  No other force
  regularisation: the contacts' ``weight_forces``, ``weight_tangentials``,
  ``weight_moments`` are 0.
* A task's row is its acceleration, ``A_t q̈ + J̇_t q̇``, set to a PD
  reference: ``b_t = kp e + kd (v* − J_t q̇) + a* − J̇_t q̇``, with
  ``kd = 2√kp`` when not given.  ``position``: the frame origin, world
  coordinates, ``e = p* − p``, ``J_t`` the linear rows of the
  LOCAL_WORLD_ALIGNED Jacobian; ``com``: the centre of mass; ``orientation``:
  ``e = log₃(R* Rᵀ)`` (world), ``J_t`` the angular rows; ``posture``: one row
  per joint, ``e = q*_j − q_j``.  The contacts' own tasks are hard with
  ``kp = kd = 0``, so their rows are exactly ``J_c q̈ = −J̇_c q̇``.
* Planar contact (``add_planar_contact``: a 6-D wrench ``w = [f; m]`` in the
  *local* frame of the contact frame, at its origin; 9 rows):
  ``f_z ≥ 0``; ``|f_x| ≤ μ f_z``, ``|f_y| ≤ μ f_z`` (a 4-facet pyramid
  circumscribing the circular cone: its edges are at ``μ√2``); CoP in a
  ``length × width`` rectangle centred at the origin, ``length`` along local
  x: ``|m_y| ≤ length/2 · f_z``, ``|m_x| ≤ width/2 · f_z``; ``m_z`` free (no
  torsional friction).
* Point contact (``add_unilateral_point_contact``: a force ``f`` in world
  coordinates; 5 rows): with ``R = R_world_surface`` (identity for the
  normal +z; otherwise ``[t₁ t₂ n]`` built by :func:`surface_rotation`),
  ``nᵀf ≥ 0``, ``|t₁ᵀf| ≤ μ nᵀf``, ``|t₂ᵀf| ≤ μ nᵀf`` (4 facets again).
* Solver: eiquadprog (a dual active-set method) after eliminating the hard
  equalities; it fails (we raise :class:`InfeasibleError`) when they are rank
  deficient.

Our convention for the forces returned: world-aligned at the contact frame's
origin, ``[f (N); m (N·m)]`` for a planar contact (``R w_local``, each half
rotated), ``f`` for a point contact, so that the generalized force is
``J_cᵀ f`` with the LOCAL_WORLD_ALIGNED frame Jacobians of our model (its 6
rows, or its 3 linear rows).  q, q̇ are pinocchio's free-flyer convention (the
base's velocity in the base frame) in both libraries; joints are mapped by name.

Contacts (all hard)::

    {"kind": "planar", "frame": "l_sole", "length": L, "width": W, "mu": mu}
    {"kind": "point", "frame": "l_hand", "mu": mu, "normal": (0, 0, 1)}   # normal: world, optional

Tasks (all soft unless ``"hard": True``)::

    {"kind": "position", "frame": f, "target": (3,), "kp": .., "kd": .., "weight": ..}
    {"kind": "orientation", "frame": f, "target": (3, 3) rotation, ...}
    {"kind": "com", "target": (3,), ...}
    {"kind": "posture", "target": (n joints,) in robot.actuated_joint_names order, or {joint: rad}, ...}

optional ``"velocity"`` and ``"acceleration"`` give ``v*`` and ``a*`` (for an
orientation, ω* and ω̇*, world; for a posture, one entry per joint).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from wbc.errors import (
    InfeasibleError,
    InputError,
    SolverNotInstalledError,
    UnknownNameError,
)
from wbc.validation import as_matrix, as_vector

from .bench.timer import median_us

#: placo's defaults that enter the objective (DynamicsSolver.torque_cost, Problem.regularization).
TORQUE_COST = 1e-3
REGULARIZATION = 1e-8
#: Facets of placo's linearised friction cone (|f_x| ≤ μ f_z and |f_y| ≤ μ f_z), per contact.
FRICTION_FACETS = 4
CONTACT_KINDS = ("planar", "point")
TASK_KINDS = ("position", "orientation", "com", "posture")
#: Unknowns per contact.
CONTACT_SIZE = {"planar": 6, "point": 3}
#: A "no limit" torque handed to placo for a joint that our model leaves unlimited (N·m).
_NO_TORQUE_LIMIT = 1e10


# ----------------------------------------------------------------------------- inputs
def _positive(spec: Mapping[str, Any], key: str, what: str, default: float | None = None,
              allow_zero: bool = False) -> float:
    if key not in spec:
        if default is None:
            raise InputError(f"{what} needs {key!r}")
        return default
    try:
        v = float(spec[key])
    except (TypeError, ValueError):
        raise InputError(f"{what}: {key!r} must be a number, got {spec[key]!r}") from None
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        raise InputError(f"{what}: {key!r} must be a finite number {'≥' if allow_zero else '>'} 0, got {v!r}")
    return v


def surface_rotation(normal: Sequence[float]) -> np.ndarray:
    """``R_world_surface = [t₁ t₂ n]`` for a point contact's surface normal ``n`` (world).

    ``t₁`` is world x projected on the surface (world y when n is within
    25° of x), ``t₂ = n × t₁``; for ``n = +z`` this is the identity, placo's default.
    """
    n = as_vector(normal, "contact normal", 3)
    norm = float(np.linalg.norm(n))
    if norm < 1e-9:
        raise InputError("contact normal must be a non-zero vector")
    n = n / norm
    a = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    t1 = a - (a @ n) * n
    t1 /= np.linalg.norm(t1)
    return np.column_stack([t1, np.cross(n, t1), n])


@dataclass(frozen=True)
class Contact:
    """A checked contact: ``kind`` "planar" (length, width in m) or "point" (``R`` = R_world_surface)."""

    kind: str
    frame: str
    mu: float
    length: float = 0.0
    width: float = 0.0
    R: np.ndarray | None = None

    @property
    def size(self) -> int:
        return CONTACT_SIZE[self.kind]


@dataclass(frozen=True)
class Task:
    """A checked task; ``target``/``velocity``/``acceleration`` in our units, posture per actuated joint."""

    kind: str
    frame: str | None
    target: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    kp: float
    kd: float
    weight: float
    hard: bool
    joints: tuple[str, ...] = ()


def check_contacts(robot, contacts: Sequence[Mapping[str, Any]]) -> tuple[Contact, ...]:
    """The contact dicts (see the module docstring) as :class:`Contact`; bad input raises a named error."""
    out = []
    for i, c in enumerate(contacts):
        what = f"contact {i}"
        if not isinstance(c, Mapping):
            raise InputError(f"{what} must be a dict, got {type(c).__name__}")
        kind = c.get("kind")
        if kind not in CONTACT_KINDS:
            raise UnknownNameError(f"contact kind ({what})", kind, CONTACT_KINDS)
        frame = c.get("frame")
        robot.frame_id(frame)  # UnknownNameError listing the frames
        mu = _positive(c, "mu", what)
        if kind == "planar":
            out.append(Contact(kind, frame, mu, _positive(c, "length", what), _positive(c, "width", what)))
        else:
            out.append(Contact(kind, frame, mu, R=surface_rotation(c.get("normal", (0.0, 0.0, 1.0)))))
    frames = [c.frame for c in out]
    if len(set(frames)) != len(frames):
        raise InputError(f"two contacts on the same frame: {frames}")
    return tuple(out)


def check_tasks(robot, tasks: Sequence[Mapping[str, Any]]) -> tuple[Task, ...]:
    """The task dicts (see the module docstring) as :class:`Task`; bad input raises a named error."""
    out = []
    joints_all = tuple(robot.actuated_joint_names)
    for i, t in enumerate(tasks):
        what = f"task {i}"
        if not isinstance(t, Mapping):
            raise InputError(f"{what} must be a dict, got {type(t).__name__}")
        kind = t.get("kind")
        if kind not in TASK_KINDS:
            raise UnknownNameError(f"task kind ({what})", kind, TASK_KINDS)
        kp = _positive(t, "kp", what, allow_zero=True)
        kd = _positive(t, "kd", what, default=2.0 * math.sqrt(kp), allow_zero=True)
        weight = _positive(t, "weight", what, default=1.0)
        frame = None
        joints: tuple[str, ...] = ()
        if kind in ("position", "orientation"):
            frame = t.get("frame")
            robot.frame_id(frame)
        if "target" not in t:
            raise InputError(f"{what} needs 'target'")
        if kind == "orientation":
            target = as_matrix(t["target"], f"{what} target", 3, 3)
            if not (np.allclose(target.T @ target, np.eye(3), atol=1e-9) and np.linalg.det(target) > 0):
                raise InputError(f"{what} target is not a rotation matrix (orthonormal, det +1)")
            size = 3
        elif kind == "posture":
            if isinstance(t["target"], Mapping):
                for name in t["target"]:
                    if name not in joints_all:
                        raise UnknownNameError(f"joint ({what})", name, joints_all)
                joints = tuple(t["target"])
                target = as_vector([t["target"][n] for n in joints], f"{what} target")
            else:
                joints = joints_all
                target = as_vector(t["target"], f"{what} target", len(joints))
            size = len(joints)
        else:
            target = as_vector(t["target"], f"{what} target", 3)
            size = 3
        vel = as_vector(t.get("velocity", np.zeros(size)), f"{what} velocity", size)
        acc = as_vector(t.get("acceleration", np.zeros(size)), f"{what} acceleration", size)
        out.append(Task(kind, frame, target, vel, acc, kp, kd, weight, bool(t.get("hard", False)), joints))
    return tuple(out)


# ----------------------------------------------------------------------------- the objective as data
def describe(contacts: Sequence[Contact], tasks: Sequence[Task], torque_cost: float = TORQUE_COST,
             torque_limits: bool = False) -> dict[str, Any]:
    """The QP placo solves for these contacts and tasks, as data (see the module docstring for the math)."""
    variables: list[dict[str, Any]] = [{"name": "qdd", "size": "nv", "units": "ours (free flyer, base frame)"}]
    equalities = ["tau[:6] = 0 (6 rows): the floating base is not actuated"]
    inequalities: list[str] = []
    cdesc = []
    for c in contacts:
        variables.append({"name": f"f[{c.frame}]", "size": c.size,
                          "placo_frame": "local (the contact frame)" if c.kind == "planar" else "world",
                          "returned_as": "world-aligned at the frame origin"})
        rows = ["f_n >= 0", "|f_t1| <= mu f_n", "|f_t2| <= mu f_n"]
        if c.kind == "planar":
            rows += ["|m_y| <= length/2 f_z", "|m_x| <= width/2 f_z"]
        equalities.append(f"J q̈ + J̇ q̇ = 0 at {c.frame} ({c.size} rows, world-aligned, kp = kd = 0)")
        inequalities += [f"{c.frame}: {r}" for r in rows]
        cdesc.append({"kind": c.kind, "frame": c.frame, "mu": c.mu, "length": c.length, "width": c.width,
                      "R_world_surface": None if c.R is None else c.R.tolist(),
                      "inequality_rows": 9 if c.kind == "planar" else 5, "friction_facets": FRICTION_FACETS,
                      "cone": "square pyramid circumscribing the circular cone (edges at mu*sqrt(2))",
                      "constraints": rows, "torsion": "m_z free (even at f_z = 0)" if c.kind == "planar" else None,
                      "weight_forces": 0.0, "weight_tangentials": 0.0, "weight_moments": 0.0})
    if torque_limits:
        inequalities.append("|tau_j| <= tau_max_j for every joint (our model's torque limits)")
    return {
        "variables": variables,
        "cost": "½ Σ_t w_t ‖A_t q̈ − b_t‖² + ½ torque_cost ‖τ[6:]‖² + ½ regularization ‖x‖², "
                "τ = M q̈ + h − Σ J_cᵀ f_c, x = [q̈, f...]",
        "task_rows": "A_t q̈ = b_t, b_t = kp e + kd (v* − J q̇) + a* − J̇ q̇",
        "tasks": [{"kind": t.kind, "frame": t.frame, "weight": t.weight, "kp": t.kp, "kd": t.kd,
                   "priority": "hard" if t.hard else "soft", "rows": 3 if t.kind != "posture" else len(t.joints)}
                  for t in tasks],
        "torque_cost": torque_cost,
        "torque_cost_on": "joint torques τ[6:] (N·m), not the base",
        "regularization": REGULARIZATION,
        "regularization_on": "every unknown: q̈ and the contact forces",
        "contacts": cdesc,
        "hard_equalities": equalities + [f"task {i} ({t.kind})" for i, t in enumerate(tasks) if t.hard],
        "inequalities": inequalities,
        "torque_limits": torque_limits,
        "solver": "eiquadprog after eliminating the hard equalities (column-pivoted QR of their matrix)",
    }


# ----------------------------------------------------------------------------- placo's side
def _placo_urdf(robot) -> str:
    """The URDF as our model reads it: without visuals/collisions, inertias scaled as ours, continuous joints
    as revolute (see :func:`robots.model.build_model`)."""
    from robots import urdf as _urdf

    root = _urdf.parse(robot.urdf_path)
    for link in root.findall("link"):
        for tag in ("visual", "collision"):
            for e in link.findall(tag):
                link.remove(e)
    if robot.inertia_scale:
        _urdf.scale_inertials(root, robot.inertia_scale)
    for j in root.findall("joint"):
        if j.get("type") == "continuous":
            j.set("type", "revolute")
            lim = j.find("limit")
            if lim is None:
                lim = ET.SubElement(j, "limit", effort="0", velocity="0")
            lim.set("lower", "-1e300")
            lim.set("upper", "1e300")
    return ET.tostring(root, encoding="unicode")


def _placo_frame(robot, model: pin.Model, frame: str) -> str:
    """placo's name for our ``frame``: the same name, or the parent of an alias of ours (identity offset)."""
    fr = robot.model.frames[robot.frame_id(frame)]
    if model.existFrame(fr.name):
        return fr.name
    parent = robot.model.frames[fr.parentFrame]
    if fr.placement.isApprox(parent.placement, 1e-12) and model.existFrame(parent.name):
        return parent.name
    raise InputError(f"frame {frame!r} is an offset frame of ours that placo's model of {robot.urdf_path} does not "
                     "have; give a URDF link (or an alias of one)")


@dataclass(frozen=True)
class PlacoDynamicsResult:
    """placo's solution in our conventions.

    ``qdd`` (nv,) our ordering; ``tau`` (n joints,) N·m in
    ``robot.actuated_joint_names`` order; ``forces`` per contact, world-aligned
    at the frame origin (planar (6,) ``[f; m]``, point (3,)), so that
    ``M q̈ + h = [0; tau] + Σ J_cᵀ f_c``; ``wrenches`` placo's own values
    (planar: local frame; point: world).
    """

    qdd: np.ndarray
    tau: np.ndarray
    forces: tuple[np.ndarray, ...]
    wrenches: tuple[np.ndarray, ...]
    frames: tuple[str, ...]


class PlacoDynamics:
    """placo's DynamicsSolver for one robot, contact set and task set; built once, :meth:`solve` per state.

    ``torque_cost``: placo's ``torque_cost`` (its default 1e-3);
    ``torque_limits``: placo's torque limits on, set to our model's
    (``robot.torque_limits``; an unlimited joint gets 1e10 N·m).
    """

    def __init__(self, robot, contacts: Sequence[Mapping[str, Any]], tasks: Sequence[Mapping[str, Any]], *,
                 torque_cost: float = TORQUE_COST, torque_limits: bool = False):
        try:
            import placo
        except ImportError as e:  # pragma: no cover - placo is a dependency
            raise SolverNotInstalledError(f"the placo dynamics peer needs the placo package: {e}") from None
        if robot.fixed_base:
            raise InputError(f"robot {robot.name!r} has a fixed base; placo's DynamicsSolver peer needs a free base "
                             "(robots.from_urdf(..., fixed_base=False))")
        self.robot = robot
        self.contacts = check_contacts(robot, contacts)
        self.tasks = check_tasks(robot, tasks)
        self.torque_cost = _positive({"torque_cost": torque_cost}, "torque_cost", "PlacoDynamics", allow_zero=True)
        self.torque_limits = bool(torque_limits)
        pr = placo.RobotWrapper("", placo.Flags.ignore_collisions, _placo_urdf(robot))
        pr.set_gravity(np.asarray(robot.gravity, dtype=float))
        self._map_joints(pr)
        self.placo_robot = pr
        solver = placo.DynamicsSolver(pr)
        solver.torque_cost = self.torque_cost
        solver.enable_torque_limits(self.torque_limits)
        if self.torque_limits:
            lim = robot.torque_limits
            for name, i in zip(robot.actuated_joint_names, self._ov):
                solver.set_torque_limit(name, float(lim[i]) if np.isfinite(lim[i]) else _NO_TORQUE_LIMIT)
        self.solver = solver
        self.set_state(robot.neutral(), np.zeros(robot.nv))  # tasks read the state when they are built
        self._placo_contacts = [self._add_contact(c) for c in self.contacts]
        self._placo_tasks = [self._add_task(i, t) for i, t in enumerate(self.tasks)]
        self.objective = describe(self.contacts, self.tasks, self.torque_cost, self.torque_limits)

    # -- model and state
    def _map_joints(self, pr) -> None:
        robot = self.robot
        model = pr.model
        theirs = [model.names[j] for j in range(2, model.njoints)]
        if sorted(theirs) != sorted(robot.actuated_joint_names) or model.nv != robot.nv:
            raise InputError(f"placo's model of {robot.urdf_path} has other joints than ours: {theirs}")
        ids = [robot.model.getJointId(n) for n in robot.actuated_joint_names]
        self._oq = np.array([robot.model.joints[j].idx_q for j in ids])
        self._ov = np.array([robot.model.joints[j].idx_v for j in ids])
        self._pq = np.array([pr.get_joint_offset(n) for n in robot.actuated_joint_names])
        self._pv = np.array([pr.get_joint_v_offset(n) for n in robot.actuated_joint_names])
        q0 = robot.neutral()
        pr.state.q = self._to_placo_q(q0)
        pr.state.qd = np.zeros(robot.nv)
        pr.update_kinematics()
        M = robot.mass_matrix(q0)
        Mp = self._from_placo_matrix(np.asarray(pr.mass_matrix()))
        if not np.allclose(Mp, M, rtol=1e-9, atol=1e-12 * np.abs(M).max()):
            raise InputError(f"placo's mass matrix of {robot.urdf_path} differs from ours by "
                             f"{np.abs(Mp - M).max():.3g}; the two models are not the same robot")

    def _to_placo_q(self, q: np.ndarray) -> np.ndarray:
        out = np.empty(self.robot.nq)
        out[:7] = q[:7]
        out[self._pq] = q[self._oq]
        return out

    def _to_placo_v(self, v: np.ndarray) -> np.ndarray:
        out = np.empty(self.robot.nv)
        out[:6] = v[:6]
        out[self._pv] = v[self._ov]
        return out

    def _from_placo_v(self, v: np.ndarray) -> np.ndarray:
        out = np.empty(self.robot.nv)
        out[:6] = v[:6]
        out[self._ov] = v[self._pv]
        return out

    def _from_placo_matrix(self, A: np.ndarray) -> np.ndarray:
        perm = np.empty(self.robot.nv, dtype=int)  # ours[i] = theirs[perm[i]]
        perm[:6] = np.arange(6)
        perm[self._ov] = self._pv
        return A[np.ix_(perm, perm)]

    def set_state(self, q: np.ndarray, qd: np.ndarray) -> None:
        """Hand ``(q, q̇)`` (ours) to placo and run its kinematics (``update_kinematics``)."""
        pr = self.placo_robot
        pr.state.q = self._to_placo_q(as_vector(q, "q", self.robot.nq))
        pr.state.qd = self._to_placo_v(as_vector(qd, "qd", self.robot.nv))
        pr.update_kinematics()

    # -- building
    def _add_contact(self, c: Contact):
        s, name = self.solver, _placo_frame(self.robot, self.placo_robot.model, c.frame)
        if c.kind == "planar":
            ft = s.add_frame_task(name, self.placo_robot.get_T_world_frame(name))
            ft.configure(f"contact_{c.frame}", "hard", 1.0, 1.0)
            for t in (ft.position(), ft.orientation()):
                t.kp, t.kd = 0.0, 0.0  # the frame does not accelerate: J q̈ = −J̇ q̇
            pc = s.add_planar_contact(ft)
            pc.length, pc.width = c.length, c.width
        else:
            pt = s.add_position_task(name, self.placo_robot.get_T_world_frame(name)[:3, 3])
            pt.configure(f"contact_{c.frame}", "hard", 1.0)
            pt.kp, pt.kd = 0.0, 0.0
            pc = s.add_unilateral_point_contact(pt)
            pc.R_world_surface = c.R
        pc.mu = c.mu
        pc.weight_forces = pc.weight_tangentials = pc.weight_moments = 0.0
        return pc

    def _add_task(self, i: int, t: Task):
        s = self.solver
        if t.kind == "position":
            task = s.add_position_task(_placo_frame(self.robot, self.placo_robot.model, t.frame), t.target)
            task.dtarget_world, task.ddtarget_world = t.velocity, t.acceleration
        elif t.kind == "com":
            task = s.add_com_task(t.target)
            task.dtarget_world, task.ddtarget_world = t.velocity, t.acceleration
        elif t.kind == "orientation":
            task = s.add_orientation_task(_placo_frame(self.robot, self.placo_robot.model, t.frame), t.target)
            task.omega_world, task.domega_world = t.velocity, t.acceleration
        else:
            task = s.add_joints_task()
            for n, q, v, a in zip(t.joints, t.target, t.velocity, t.acceleration):
                task.set_joint(n, float(q), float(v), float(a))
        task.configure(f"task_{i}_{t.kind}", "hard" if t.hard else "soft", t.weight)
        task.kp, task.kd = t.kp, t.kd
        return task

    # -- per step
    def step(self, q: np.ndarray, qd: np.ndarray):
        """placo's step (state, ``update_kinematics``, ``solve``): what :func:`placo_dynamics_us` times."""
        self.set_state(q, qd)
        return self.solver.solve(False)

    def solve(self, q: np.ndarray, qd: np.ndarray) -> PlacoDynamicsResult:
        """placo's solution at ``(q, q̇)`` in our conventions (:class:`PlacoDynamicsResult`)."""
        res = self.step(q, qd)
        if not res.success:
            raise InfeasibleError("placo's DynamicsSolver found no solution (its QP raised)", "placo dynamics")
        qdd = self._from_placo_v(np.asarray(res.qdd))
        tau = np.asarray(res.tau)[self._pv].copy()
        forces, wrenches = [], []
        for c, pc in zip(self.contacts, self._placo_contacts):
            w = np.array(pc.wrench, dtype=float)
            wrenches.append(w)
            if c.kind == "planar":
                R = self.robot.frame_rotation(q, c.frame)
                forces.append(np.concatenate([R @ w[:3], R @ w[3:]]))
            else:
                forces.append(w.copy())
        return PlacoDynamicsResult(qdd, tau, tuple(forces), tuple(wrenches), tuple(c.frame for c in self.contacts))


def placo_dynamics(robot, q: np.ndarray, qd: np.ndarray, contacts: Sequence[Mapping[str, Any]],
                   tasks: Sequence[Mapping[str, Any]], **options: Any) -> PlacoDynamicsResult:
    """One call of placo's DynamicsSolver (builds :class:`PlacoDynamics`; for a loop, build it once)."""
    return PlacoDynamics(robot, contacts, tasks, **options).solve(q, qd)


def placo_dynamics_us(robot, contacts: Sequence[Mapping[str, Any]], tasks: Sequence[Mapping[str, Any]],
                      states: Sequence[tuple[np.ndarray, np.ndarray]], repeat: int = 3, **options: Any) -> float:
    """µs per placo step (state + ``update_kinematics`` + ``solve``), every state ``repeat`` times
    (:func:`comparisons.bench.timer.median_us`, as ``wbc bench control`` times its steps)."""
    pd = PlacoDynamics(robot, contacts, tasks, **options)
    states = [(as_vector(q, "q", robot.nq), as_vector(qd, "qd", robot.nv)) for q, qd in states]
    if not states:
        raise InputError("placo_dynamics_us needs at least one state")
    return median_us(pd.step, states, min_calls=repeat * len(states), min_time=0.0)


# ----------------------------------------------------------------------------- the same QP on our model
def contact_jacobian(robot, q: np.ndarray, contacts: Sequence[Contact]) -> np.ndarray:
    """(Σ sizes, nv): the contacts' LOCAL_WORLD_ALIGNED frame Jacobians (6 rows planar, 3 linear rows point)."""
    return np.vstack([robot.frame_jacobian(q, c.frame)[: c.size] for c in contacts])


def contact_drift(robot, q: np.ndarray, qd: np.ndarray, contacts: Sequence[Contact]) -> np.ndarray:
    """(Σ sizes,): the contacts' J̇ q̇ (classical, world-aligned), stacked as :func:`contact_jacobian`."""
    return np.concatenate([robot.frame_jdot_qd(q, qd, c.frame)[: c.size] for c in contacts])


def task_rows(robot, q: np.ndarray, qd: np.ndarray, t: Task) -> tuple[np.ndarray, np.ndarray]:
    """``(A_t, b_t)`` of one task on our model, as placo forms them (module docstring)."""
    if t.kind == "posture":
        idx = [robot.model.joints[robot.model.getJointId(n)].idx_q for n in t.joints]
        idv = [robot.model.joints[robot.model.getJointId(n)].idx_v for n in t.joints]
        A = np.eye(robot.nv)[idv]
        return A, t.kp * (t.target - q[idx]) + t.kd * (t.velocity - qd[idv]) + t.acceleration
    if t.kind == "com":
        J, x, drift = robot.com_jacobian(q), robot.com_position(q), robot.com_jdot_qd(q, qd)
        e = t.target - x
    elif t.kind == "position":
        J, drift = robot.frame_jacobian(q, t.frame)[:3], robot.frame_jdot_qd(q, qd, t.frame)[:3]
        e = t.target - robot.frame_position(q, t.frame)
    else:
        J, drift = robot.frame_jacobian(q, t.frame)[3:], robot.frame_jdot_qd(q, qd, t.frame)[3:]
        e = pin.log3(t.target @ robot.frame_rotation(q, t.frame).T)
    return J, t.kp * e + t.kd * (t.velocity - J @ qd) + t.acceleration - drift


def _cone_rows(c: Contact, R: np.ndarray) -> np.ndarray:
    """``G`` with ``G f ≤ 0`` for one contact's world-aligned force (rows as in placo's contacts.cpp)."""
    if c.kind == "planar":
        Rt = np.zeros((6, 6))
        Rt[:3, :3] = Rt[3:, 3:] = R.T  # local wrench = Rt @ world-aligned wrench
        fx, fy, fz, mx, my = np.eye(6)[:5]
        hl, hw = c.length / 2, c.width / 2
        L = np.array([-fz, my - hl * fz, -my - hl * fz, mx - hw * fz, -mx - hw * fz,
                      fx - c.mu * fz, -fx - c.mu * fz, fy - c.mu * fz, -fy - c.mu * fz])
        return L @ Rt
    fx, fy, fz = np.eye(3)
    L = np.array([-fz, fx - c.mu * fz, -fx - c.mu * fz, fy - c.mu * fz, -fy - c.mu * fz])
    return L @ c.R.T


def placo_qp(robot, q: np.ndarray, qd: np.ndarray, contacts: Sequence[Mapping[str, Any]],
             tasks: Sequence[Mapping[str, Any]], torque_cost: float = TORQUE_COST,
             torque_limits: bool = False) -> dict[str, np.ndarray]:
    """placo's QP written on our pinocchio model: ``min ½ xᵀPx + cᵀx`` s.t. ``A x = b``, ``G x ≤ h``.

    ``x = [q̈ (nv, ours); f_1; …]`` with the forces world-aligned at the
    frame origins (the convention of :class:`PlacoDynamicsResult`); the cost
    and constraints are those of the module docstring, term by term.
    """
    cs, ts = check_contacts(robot, contacts), check_tasks(robot, tasks)
    q, qd = as_vector(q, "q", robot.nq), as_vector(qd, "qd", robot.nv)
    nv, nf = robot.nv, sum(c.size for c in cs)
    n = nv + nf
    M, h = robot.mass_matrix(q), robot.nonlinear_effects(q, qd)
    Jc = contact_jacobian(robot, q, cs) if cs else np.zeros((0, nv))
    T = np.hstack([M, -Jc.T])  # τ = T x + h
    P, c = REGULARIZATION * np.eye(n), np.zeros(n)
    Aeq, beq = [T[:6]], [-h[:6]]
    for t in ts:
        At, bt = task_rows(robot, q, qd, t)
        At = np.hstack([At, np.zeros((At.shape[0], nf))])
        if t.hard:
            Aeq.append(At)
            beq.append(bt)
        else:
            P += t.weight * At.T @ At
            c -= t.weight * At.T @ bt
    P += torque_cost * T[6:].T @ T[6:]
    c += torque_cost * T[6:].T @ h[6:]
    if cs:
        Aeq.append(np.hstack([Jc, np.zeros((Jc.shape[0], nf))]))
        beq.append(-contact_drift(robot, q, qd, cs))
    G = np.zeros((0, n))
    k = nv
    for ct in cs:
        R = robot.frame_rotation(q, ct.frame)
        rows = _cone_rows(ct, R)
        block = np.zeros((rows.shape[0], n))
        block[:, k:k + ct.size] = rows
        G = np.vstack([G, block])
        k += ct.size
    hvec = np.zeros(G.shape[0])
    if torque_limits:
        lim = robot.torque_limits[6:]
        lim = np.where(np.isfinite(lim), lim, _NO_TORQUE_LIMIT)
        G = np.vstack([G, T[6:], -T[6:]])
        hvec = np.concatenate([hvec, lim - h[6:], lim + h[6:]])
    return {"P": P, "c": c, "A": np.vstack(Aeq), "b": np.concatenate(beq), "G": G, "h": hvec}


def split_solution(robot, contacts: Sequence[Mapping[str, Any]], x: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
    """``(q̈, [f_1, …])`` from a solution ``x`` of :func:`placo_qp`."""
    cs = check_contacts(robot, contacts)
    x = as_vector(x, "x", robot.nv + sum(c.size for c in cs))
    out, k = [], robot.nv
    for c in cs:
        out.append(x[k:k + c.size].copy())
        k += c.size
    return x[: robot.nv].copy(), out


__all__ = [
    "CONTACT_KINDS", "FRICTION_FACETS", "REGULARIZATION", "TASK_KINDS", "TORQUE_COST", "Contact",
    "PlacoDynamics", "PlacoDynamicsResult", "Task", "check_contacts", "check_tasks", "contact_drift",
    "contact_jacobian", "describe", "placo_dynamics", "placo_dynamics_us", "placo_qp", "split_solution",
    "surface_rotation", "task_rows",
]
