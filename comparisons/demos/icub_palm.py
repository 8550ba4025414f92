"""How the iCub's left hand can carry its share of the weight on the table within its torque limits (study).

The problem (:mod:`comparisons.demos.icub_balance_scenario`): each of the
nine pair postures is statically supported by the soles and a
:class:`~wbc.contacts.PointContact` at ``l_hand`` (the ``l_wrist_yaw`` joint
origin), but the least normal force there, 38–44 N, needs more than the
wrist's torque limits (``l_wrist_pitch`` 0.65 N·m, ``l_wrist_prosup``
0.45 N·m, :data:`robots.limit_tables.ICUB_LIMITS`): the point is 2 cm off the
pitch axis.  And ``l_hand`` is no point of the hand's surface: in pybullet the
table touches the hand's collision hull somewhere else.

This module gives the geometry, an IK variant and the measurements that
compare three ways of leaning on the table (``python -m
comparisons.demos.icub_palm``; the figures are in the branch's report):

``"point"``  the scenario as it is (PointContact at ``l_hand``, the scenario's IK);
``"heel"``   the **heel of the palm flat** on the table: a
             :class:`~wbc.contacts.SurfaceContact` at the frame
             ``left_palm_heel``, a rectangle inscribed in the face of the hand's
             collision hull next to the wrist (:func:`palm_patch`);
``"palm"``   the palm flat on its largest face (``left_palm``, palm and fingers);
``"tips"``   the hand pointing down, the fingertips on the table
             (PointContact at ``left_fingertips``, the hull's extreme point along
             the fingers).

Geometry.  pybullet collides the convex hull of each collision mesh (docs/
robots.md); ``l_hand``'s mesh (``sim_sea_2-5_l_hand_prt-binary.stl``, hand
and fingers in one rigid piece) is read from the URDF and its hull computed
(:func:`hand_hull`, ``l_hand`` link coordinates, m).  A *face* is a set of
hull facets that share a plane (normals within 2.6°, offsets within 1 mm,
:func:`hull_faces`).  The thickness of the hand is along ``l_hand``'s y (from
−1.8 to +3.3 cm), the fingers along its x (to 14.9 cm); the **palm is the −y
side**: flat, with the thumb flush with it, while the +y side is the sloping
back of the hand.  A face's patch is the largest rectangle inscribed in the
face's polygon with its x along the fingers' direction projected on the face
(:func:`inscribed_rectangle`); its frame (the SurfaceContact's): origin the
rectangle's centre, z the face's normal *into* the hand, x along its length.

Wrist axes.  With ``a_j`` a point of joint ``j``'s axis and ``u_j`` its
direction, a force ``f`` at a point ``p`` loads the joint with
``τ_j = u_j · ((p − a_j) × f) = J_p[:, j]ᵀ f`` (``J_p`` the world-aligned
linear Jacobian of the point ``p`` fixed in the hand, :func:`point_jacobian`);
the *lever* of a vertical force at ``p`` is ``J_p[z, j]`` (m, N·m per N).

IK variant (:func:`reach_flat`).  Damped least squares from home over torso +
both arms (as :func:`comparisons.demos.icub_reaching.reach_check`), on the
rows: the right hand's position, the left contact frame's position, and two
rows that turn the contact frame's z axis ``z_c`` onto the world's ``+z``:
``e = z_c × e_z`` (the rotation that aligns them), projected on two unit
vectors ``t₁, t₂ ⊥ z_c`` (the rotation about ``z_c`` itself — the hand's yaw on
the table — stays free, for the posture), with rows ``t_iᵀ J_ω``.

Statics (as :mod:`comparisons.demos.icub_balance_study`).  With ``q̇ = q̈ = 0``:
``J_bᵀ f = h_b`` on the free base and ``τ = h_j − J_jᵀ f``;
:func:`wbc.contact_forces.supporting_forces` with ``|τ| ≤ τ_max`` (the
preset's limits) finds the least-norm forces or None; :func:`torque_scale`
is the LP ``min s`` subject to the same cones and ``|τ_j| ≤ s τ_max,j``: the
least scale of the torque limits for which the posture can be held (≤ 1:
feasible within the limits).  Units: m, N, N·m, rad.

pybullet (:func:`bullet_hold`).  The free iCub at the posture, placed on the
floor (``place_on_floor``, 1 mm), the table a solid box whose top is at the
scenario's height, joints held by the stiff PD of
``tests/robots/test_floor_contacts.py`` (``u = S (ω² (q0 − q) − 2ω q̇)``, ω =
200 rad/s) plus, optionally, the feed-forward torques of our statics; after
1.5 s at 1 kHz the mean over the last 100 ms of each link's contact points
with the table: the link, the points relative to the wrist axes, the force.

Findings (``python -m comparisons.demos.icub_palm --bullet``, ``--sweep``; the
table slab moved 1.2 cm ahead, :func:`leg_clear_shift`: the scenario's table top
cuts 6.2 mm into the knees).  ``point``: torque-limit scale 0.95–1.24; in
pybullet the hull touches at the fingertips, 14 cm ahead of ``l_hand``, and
with saturated torques the wrist gives way (0.10–0.37 rad).  ``heel``
(recommended): 8 of 9 pairs reached (blue–marker needs a joint within 0.03 rad
of its limit), all 8 held within the limits at scale 0.21–0.26, least hand
force 28–38 N; in pybullet only the heel face touches and the robot stands at
saturated torques (drift ≤ 0.02 rad, slip ≤ 1 mm).  ``palm``: held in the
statics at 0.60–0.93 but in pybullet it rocks onto one corner and the wrist
gives way.  ``tips``: 0.19–0.25 and stands in pybullet, but on one hull vertex
of the (in reality tendon-driven) fingers with prosup and yaw saturated.

The figures above were measured on the scenario as it was before the grasp study re-placed the table, the
contacts and the objects for the right hand's grasp frame (tests/comparisons/test_icub_palm.py pins those
constants, ``STUDIED``); the re-placed scenario's pairs are checked with the heel, within the torque limits
under the headroom force objective, by tests/comparisons/test_icub_balance_scenario.py.
"""

from __future__ import annotations

import argparse
import itertools
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.optimize import linprog, minimize
from scipy.spatial import ConvexHull

from wbc.contact_forces import stack_contacts, supporting_forces
from wbc.contacts import PointContact, SurfaceContact, tangent_basis
from wbc.errors import InputError, UnknownNameError
from wbc.robot import RobotModel

from . import icub_balance_scenario as sc
from . import icub_balance_study as st
from . import icub_reaching as base
from .ik import bounded_dls_step

CM = 100.0
HAND_LINK = "l_hand"
WRIST_JOINTS = ("l_wrist_prosup", "l_wrist_pitch", "l_wrist_yaw")
#: faces of the hull are merged when their unit normals agree to this dot product (2.6°) ...
FACE_COS = 0.999
#: ... and their offsets to this (m)
FACE_TOL = 1e-3


# ------------------------------------------------------------------ the hand's collision hull
def _collision_mesh(urdf: str | Path, link: str) -> tuple[str, np.ndarray, np.ndarray]:
    """(mesh filename, origin xyz (3,), scale (3,)) of ``link``'s collision mesh in the URDF (rpy must be 0)."""
    for el in ET.parse(urdf).getroot().iter("link"):
        if el.get("name") != link:
            continue
        col = el.find("collision")
        mesh = None if col is None else col.find("geometry/mesh")
        if mesh is None:
            raise InputError(f"link {link!r} of {urdf} has no collision mesh")
        org = col.find("origin")
        xyz = np.zeros(3) if org is None else np.array(org.get("xyz", "0 0 0").split(), float)
        rpy = np.zeros(3) if org is None else np.array(org.get("rpy", "0 0 0").split(), float)
        if np.abs(rpy).max() > 1e-12:
            raise InputError(f"link {link!r}: a rotated collision origin is not handled (rpy {rpy})")
        scale = np.array(mesh.get("scale", "1 1 1").split(), float)
        return mesh.get("filename"), xyz, scale
    raise UnknownNameError("URDF link", link, [])


def _resolve(filename: str, urdf: str | Path, package_dirs: tuple) -> Path:
    """A ``package://pkg/...`` or relative mesh filename as a file on disk."""
    if filename.startswith("package://"):
        rel = filename[len("package://"):]
        dirs = [Path(d) for d in package_dirs] + [p for p in Path(urdf).resolve().parents]
        for d in dirs:
            if (d / rel).is_file():
                return d / rel
        raise InputError(f"mesh {filename} not found under {[str(d) for d in dirs[:3]]} ...")
    p = Path(filename)
    return p if p.is_absolute() else Path(urdf).parent / p


def read_stl(path: str | Path) -> np.ndarray:
    """The vertices (k, 3) of a binary STL file (file units), duplicates removed."""
    raw = Path(path).read_bytes()
    n = int(np.frombuffer(raw[80:84], np.uint32)[0])
    if len(raw) < 84 + 50 * n:
        raise InputError(f"{path}: not a binary STL ({n} triangles announced, {len(raw)} bytes)")
    tri = np.frombuffer(raw[84:84 + 50 * n], np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")]))
    return np.unique(tri["v"].reshape(-1, 3).astype(float), axis=0)


def hand_hull(robot: RobotModel, link: str = HAND_LINK) -> np.ndarray:
    """The vertices (k, 3) of the convex hull of ``link``'s collision mesh, in the link's frame (m)."""
    fn, xyz, scale = _collision_mesh(robot.urdf_path, link)
    v = read_stl(_resolve(fn, robot.urdf_path, tuple(getattr(robot, "package_dirs", ()))))
    v = v * scale + xyz
    return v[ConvexHull(v).vertices]


@dataclass
class Face:
    """A plane face of a convex hull: outward unit normal ``n``, offset ``c`` (``n·p = c`` on it), its area (m²)
    and the hull vertices on it (within :data:`FACE_TOL`)."""

    n: np.ndarray
    c: float
    area: float
    points: np.ndarray


def hull_faces(v: np.ndarray) -> list[Face]:
    """The faces of the hull of ``v``, largest first (coplanar facets merged, module docstring)."""
    h = ConvexHull(v)
    groups: list[list] = []
    order = np.argsort([-_tri_area(v[s]) for s in h.simplices])
    for i in order:
        n, c, a = h.equations[i, :3], -h.equations[i, 3], _tri_area(v[h.simplices[i]])
        for g in groups:
            if g[0] @ n > FACE_COS and abs(g[1] - c) < FACE_TOL:
                g[2] += a
                break
        else:
            groups.append([n.copy(), c, a])
    out = []
    for n, c, a in groups:
        pts = v[np.abs(v @ n - c) < FACE_TOL]
        out.append(Face(n, float(c), float(a), pts))
    return sorted(out, key=lambda f: -f.area)


def _tri_area(p: np.ndarray) -> float:
    return 0.5 * float(np.linalg.norm(np.cross(p[1] - p[0], p[2] - p[0])))


def face_near(faces: list[Face], direction: np.ndarray, rank: int = 0, min_cos: float = 0.95) -> Face:
    """The ``rank``-th largest face whose outward normal is within acos(``min_cos``) of ``direction``."""
    d = np.asarray(direction, float) / np.linalg.norm(direction)
    near = [f for f in faces if f.n @ d >= min_cos]
    if len(near) <= rank:
        raise InputError(f"no face number {rank} within acos({min_cos}) of {d}")
    return near[rank]


# ------------------------------------------------------------------ contact patches and frames
@dataclass
class Patch:
    """A contact patch on the hand: a rectangle in a hull face (``frame_R`` columns = the frame's x, y, z in the
    link's coordinates; z into the hand), ``centre`` (3,) m, ``length`` along x and ``width`` along y (m), the
    face's polygon ``polygon`` (k, 2) in the frame's (x, y) (m) and the face's area (m²)."""

    name: str
    link: str
    centre: np.ndarray
    frame_R: np.ndarray
    length: float
    width: float
    polygon: np.ndarray
    face_area: float

    def frame_spec(self) -> tuple[str, tuple, np.ndarray]:
        """``robots.from_urdf(frames=...)`` value of the patch's frame."""
        return (self.link, tuple(float(x) for x in self.centre), self.frame_R)

    def corners(self) -> np.ndarray:
        """The rectangle's four corners (4, 3) in the link's coordinates."""
        X, Y = self.length / 2, self.width / 2
        loc = np.array([[sx * X, sy * Y, 0.0] for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
        return self.centre + loc @ self.frame_R.T


def inscribed_rectangle(poly: np.ndarray) -> tuple[np.ndarray, float, float]:
    """The largest axis-aligned rectangle inside the convex polygon ``poly`` (k, 2):
    ``(centre (2,), length (x), width (y))``; maximises ``log a + log b`` (a, b the half sizes) subject to
    the four corners inside every edge's half-plane (SLSQP, linear constraints)."""
    P = poly[ConvexHull(poly).vertices]
    a, b = P, np.roll(P, -1, axis=0)
    e = b - a
    nrm = np.stack([e[:, 1], -e[:, 0]], axis=1) / np.linalg.norm(e, axis=1)[:, None]  # outward of a ccw polygon
    off = np.einsum("ij,ij->i", nrm, a)
    signs = np.array([[sx, sy] for sx in (-1, 1) for sy in (-1, 1)])

    def cons(x: np.ndarray) -> np.ndarray:
        c, hw = x[:2], x[2:]
        return np.concatenate([off - nrm @ (c + s * hw) for s in signs])

    x0 = np.concatenate([P.mean(axis=0), 1e-4 * np.ones(2)])
    res = minimize(lambda x: -np.log(x[2]) - np.log(x[3]), x0, method="SLSQP",
                   constraints=[{"type": "ineq", "fun": cons}], bounds=[(None, None)] * 2 + [(1e-6, None)] * 2,
                   options={"ftol": 1e-12, "maxiter": 500})
    c, hw = res.x[:2], res.x[2:]
    return c, 2 * float(hw[0]), 2 * float(hw[1])


def face_patch(name: str, face: Face, along: np.ndarray = (1.0, 0.0, 0.0), link: str = HAND_LINK,
               angles: int = 36) -> Patch:
    """The patch of ``face``: frame z = −n (into the hand); the largest rectangle inscribed in the face's
    polygon over ``angles`` orientations (every 180°/angles) of its x axis in the face, measured from
    ``along`` projected on the face (the fingers' direction)."""
    z = -face.n
    x0 = np.asarray(along, float) - (np.asarray(along, float) @ z) * z
    x0 /= np.linalg.norm(x0)
    y0 = np.cross(z, x0)
    o = face.c * face.n  # a point of the face's plane
    best = None
    for k in range(angles):
        th = np.pi * k / angles
        x = np.cos(th) * x0 + np.sin(th) * y0
        R = np.column_stack([x, np.cross(z, x), z])
        uv = (face.points - o) @ R[:, :2]
        c2, L, W = inscribed_rectangle(uv)
        if best is None or L * W > best[2] * best[3]:
            best = (R, c2, L, W, uv)
    R, c2, L, W, uv = best
    return Patch(name, link, o + R[:, :2] @ c2, R, L, W, uv - c2, face.area)


def point_jacobian(robot: RobotModel, q: np.ndarray, p_link: np.ndarray, link: str = HAND_LINK) -> np.ndarray:
    """(3, nv): the world-aligned linear Jacobian of the point ``p_link`` fixed in ``link`` (link coordinates):
    ``J_p = J_v − [R p]ₓ J_ω`` with ``(J_v, J_ω)`` the link frame's rows."""
    J = robot.frame_jacobian(q, link)
    r = robot.frame_rotation(q, link) @ np.asarray(p_link, float)
    rx = np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])
    return J[:3] - rx @ J[3:]


def wrist_levers(robot: RobotModel, q: np.ndarray, points: np.ndarray, n_link: np.ndarray) -> dict[str, np.ndarray]:
    """``{joint: (k,)}``: the torque (N·m per N) of each wrist joint for a unit force along ``−n_link`` (the
    table pushing on the hand, ``n_link`` the face's outward normal in link coordinates) at each point:
    ``τ_j = J_p[:, j]ᵀ f``."""
    ix = {n: i for i, n in enumerate(robot.joint_names)}
    f = -robot.frame_rotation(q, HAND_LINK) @ np.asarray(n_link, float)
    out = {j: np.empty(len(points)) for j in WRIST_JOINTS}
    for k, p in enumerate(points):
        Jp = point_jacobian(robot, q, p)
        for j in WRIST_JOINTS:
            out[j][k] = float(Jp[:, robot.nv - robot.nq + ix[j]] @ f) if robot.nv != robot.nq else float(Jp[:, ix[j]] @ f)
    return out


def palm_patches(robot: RobotModel) -> dict[str, Patch]:
    """``{"palm": ..., "heel": ...}``: two faces of the hand's hull on its palm side (outward normal within
    18° of −y of ``l_hand``) and their patches (:func:`face_patch`).

    ``palm``: the largest such face (palm and fingers).  ``heel``: the largest such face across which the
    wrist pitch joint's lever changes sign (:func:`wrist_levers` at the robot's neutral posture, wrist at 0):
    a force normal to it can pass through the pitch axis, which then needs no torque — the heel of the hand,
    next to the wrist.  (A rule stated before any statics was computed.)"""
    key = str(robot.urdf_path)
    if key not in _PATCHES:
        _PATCHES[key] = _palm_patches(robot)
    return _PATCHES[key]


_PATCHES: dict[str, dict[str, Patch]] = {}  # per URDF: they depend on its mesh and its kinematics only


def _palm_patches(robot: RobotModel) -> dict[str, Patch]:
    faces = hull_faces(hand_hull(robot))
    side = [f for f in faces if f.n @ np.array([0.0, -1.0, 0.0]) >= 0.95]
    q0 = robot.neutral()

    def crosses(f: Face) -> bool:
        lev = wrist_levers(robot, q0, f.points, f.n)["l_wrist_pitch"]
        return bool(lev.min() < 0 < lev.max())

    heel = next(f for f in side if crosses(f))
    return {"palm": face_patch("left_palm", side[0]), "heel": face_patch("left_palm_heel", heel)}


def fingertip_point(robot: RobotModel) -> tuple[np.ndarray, np.ndarray]:
    """(point (3,), frame R): the hull's extreme vertex along the fingers (l_hand +x), frame z = −x (a table
    touched by the fingertips pushes along −x of the hand)."""
    v = hand_hull(robot)
    p = v[np.argmax(v[:, 0])]
    z = np.array([-1.0, 0.0, 0.0])
    R = np.column_stack([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], z])  # x, y, z: right-handed (x × y = z)
    return p, R


def contact_frames(robot: RobotModel) -> dict[str, tuple]:
    """The extra frames of the candidates: ``left_palm_heel``, ``left_palm``, ``left_fingertips``."""
    pts = palm_patches(robot)
    p, R = fingertip_point(robot)
    return {pts["heel"].name: pts["heel"].frame_spec(), pts["palm"].name: pts["palm"].frame_spec(),
            "left_fingertips": (HAND_LINK, tuple(float(x) for x in p), R)}


# ------------------------------------------------------------------ robots with the contact frames
def load_fixed(limits: bool = True):
    """The fixed-root iCub of :func:`robots.load` (``"icub"``) with :func:`contact_frames` and the right hand's
    grasp frame (:data:`~comparisons.demos.icub_balance_scenario.FIXED_FRAMES`) added."""
    import icub_models

    import robots
    from robots.limit_tables import ICUB_LIMITS

    plain = robots.load("icub")
    frames = {**sc.FIXED_FRAMES, **contact_frames(plain)}  # the standard frames, the right grasp frame
    return robots.from_urdf(icub_models.get_model_file("iCubGazeboV2_7"), name="icub", frames=frames,
                            package_dirs=plain.package_dirs, limit_overrides=ICUB_LIMITS if limits else None)


def load_free(fixed: RobotModel | None = None, limits: bool = True):
    """The free-base iCub of :func:`comparisons.demos.icub_balance_scenario.load_free` with the contact frames."""
    import icub_models

    import robots
    from robots.limit_tables import ICUB_LIMITS

    fixed = load_fixed() if fixed is None else fixed
    frames = {**sc.FREE_FRAMES, **contact_frames(fixed)}
    return robots.from_urdf(icub_models.get_model_file("iCubGazeboV2_7"), fixed_base=False, frames=frames,
                            name="icub_free", package_dirs=fixed.package_dirs,
                            limit_overrides=ICUB_LIMITS if limits else None)


# ------------------------------------------------------------------ the IK variant
def reach_flat(robot: RobotModel, targets: dict[str, np.ndarray], flat: str | tuple[str, ...] | None,
               iters: int = 1500, up: np.ndarray = (0.0, 0.0, 1.0), q0: np.ndarray | None = None,
               damping: float = 1e-4, tol: float = 1e-6, margin: float = sc.JOINT_MARGIN + 0.005
               ) -> tuple[np.ndarray, float, float]:
    """Damped least squares from home (``q0``) over torso + both arms (module docstring, "IK variant").

    ``targets``: ``{frame: position (3,)}`` (root_link, m); ``flat``: the frame (or frames) whose z axis is
    turned onto ``up`` (None: positions only): per frame the two rows ``t_iᵀ J_ω`` with ``t₁, t₂ ⊥ z``, the
    error ``z × up`` scaled to the angle; the rotation about ``z`` stays free.  Returns ``(q, position error
    (m, the largest), the largest angle of a flat frame's z to up (rad))``; joints are kept ``margin`` (rad)
    inside their limits (a joint on its bound that the step pushes outwards leaves the step; clipped after
    each step; the scenario's checks ask :data:`~comparisons.demos.icub_balance_scenario.JOINT_MARGIN`).
    """
    flats = () if flat is None else ((flat,) if isinstance(flat, str) else tuple(flat))
    up = np.asarray(up, float) / np.linalg.norm(up)
    idx = base.torso_joints(robot) + base.arm_joints(robot, "left") + base.arm_joints(robot, "right")
    lo, hi = robot.position_limits
    q = base.home_posture(robot) if q0 is None else np.array(q0, float)
    err = ang = np.inf
    for _ in range(iters):
        e_pos = [np.asarray(x, float) - robot.frame_position(q, f) for f, x in targets.items()]
        rows = [robot.frame_jacobian(q, f)[:3][:, idx] for f in targets]
        err = float(max(np.linalg.norm(e) for e in e_pos))
        ang = 0.0
        for c in flats:
            z = robot.frame_rotation(q, c)[:, 2]
            w = np.cross(z, up)  # rotate by w (|w| = sin of the angle) to bring z onto up
            a = float(np.arctan2(np.linalg.norm(w), z @ up))
            ang = max(ang, a)
            t1, t2 = tangent_basis(z)
            Jw = robot.frame_jacobian(q, c)[3:][:, idx]
            scale = a / np.linalg.norm(w) if np.linalg.norm(w) > 1e-12 else 1.0
            e_pos.append(np.array([t1 @ w, t2 @ w]) * scale)
            rows.append(np.vstack([t1 @ Jw, t2 @ Jw]))
        if err < tol and ang < tol:
            break
        e, J = np.concatenate(e_pos), np.vstack(rows)
        dq = bounded_dls_step(J, e, q[idx], lo[idx], hi[idx], margin, damping)
        q[idx] = np.clip(q[idx] + dq, lo[idx] + margin, hi[idx] - margin)
    return q, err, ang


def track_flat(robot: RobotModel, frame: str, q0: np.ndarray, duration: float, x_ref, joints: list[int],
               up: np.ndarray = (0.0, 0.0, 1.0), q_posture: np.ndarray | None = None, record_dt: float = 0.01,
               sub_dt: float = 0.002, kx: float = 50.0, kr: float = 20.0, kn: float = 5.0
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A demonstration that brings ``frame`` along ``x_ref(t)`` and turns it flat (its z onto ``up``) on the way:
    :func:`comparisons.demos.ik.track` with two more rows (module docstring, "IK variant").

    The frame's normal follows ``n*(t)``, the rotation of its start normal ``n₀`` towards ``up`` by the angle
    ``s(t/duration) θ₀`` (``s`` the minimum-jerk profile, ``θ₀`` the start angle), so that it starts at rest
    and arrives flat; rows ``t_iᵀ J_ω`` (``t₁, t₂ ⊥ n``) get ``ṅ* + k_r (n × n*)`` projected, the position rows
    ``ẋ* + k_x (x* − x)``, the rest the posture ``k_n (q_post − q)`` in the null space; only ``joints`` move.
    Returns ``(t, q, x, tilt)`` at ``record_dt`` (tilt: the normal's angle to ``up``, rad)."""
    from .ik import minimum_jerk

    up = np.asarray(up, float) / np.linalg.norm(up)
    q = np.array(q0, float)
    post = q.copy() if q_posture is None else np.asarray(q_posture, float)
    lo, hi = robot.position_limits
    mask = np.zeros(robot.nv)
    mask[list(joints)] = 1.0
    n0 = robot.frame_rotation(q, frame)[:, 2]
    axis = np.cross(n0, up)
    th0 = float(np.arctan2(np.linalg.norm(axis), n0 @ up))
    axis = axis / np.linalg.norm(axis) if np.linalg.norm(axis) > 1e-12 else np.array([1.0, 0.0, 0.0])

    def n_ref(t: float) -> np.ndarray:
        a = th0 * minimum_jerk(t / duration)
        return (np.cos(a) * n0 + np.sin(a) * np.cross(axis, n0) + (1 - np.cos(a)) * (axis @ n0) * axis)

    n_rec = round(duration / record_dt)
    sub = max(1, round(record_dt / sub_dt))
    h = record_dt / sub
    ts, qs, xs, tilts = [], [], [], []
    t = 0.0
    for k in range(n_rec + 1):
        nz = robot.frame_rotation(q, frame)[:, 2]
        ts.append(k * record_dt)
        qs.append(q.copy())
        xs.append(robot.frame_position(q, frame))
        tilts.append(float(np.arctan2(np.linalg.norm(np.cross(nz, up)), nz @ up)))
        if k == n_rec:
            break
        for _ in range(sub):
            J = robot.frame_jacobian(q, frame) * mask
            nz = robot.frame_rotation(q, frame)[:, 2]
            t1, t2 = tangent_basis(nz)
            w_ref = np.cross(n_ref(t - 1e-4), n_ref(t + 1e-4)) / 2e-4  # the reference normal's angular rate
            w = w_ref + kr * np.cross(nz, n_ref(t))
            xd = (x_ref(t + 1e-4) - x_ref(t - 1e-4)) / 2e-4 + kx * (x_ref(t) - robot.frame_position(q, frame))
            A = np.vstack([J[:3], t1 @ J[3:], t2 @ J[3:]])
            b = np.concatenate([xd, [t1 @ w, t2 @ w]])
            Ap = A.T @ np.linalg.inv(A @ A.T + 1e-6 * np.eye(5))
            qd = Ap @ b + (np.eye(robot.nv) - Ap @ A) @ (kn * (post - q) * mask)
            q = np.clip(q + h * qd, lo + 1e-3, hi - 1e-3)
            t += h
    return np.asarray(ts), np.asarray(qs), np.asarray(xs), np.asarray(tilts)


# ------------------------------------------------------------------ candidates
#: the candidates (module docstring): the contact frame on the hand, whether its IK turns it flat on the table
CANDIDATES = {"point": ("left_hand", False), "heel": ("left_palm_heel", True), "palm": ("left_palm", True),
              "tips": ("left_fingertips", True)}


def load_scene(kappa: float = sc.KNEE_BEND) -> st.Scene:
    """The study's :class:`~comparisons.demos.icub_balance_study.Scene` with the contact frames in both models."""
    fixed = load_fixed()
    return st.Scene(fixed, load_free(fixed), kappa)


def hand_contact(S: st.Scene, candidate: str):
    """The left hand's contact of ``candidate``: a PointContact (``point``, ``tips``: μ = HAND_MU, +z) or a
    SurfaceContact of the patch's rectangle (``heel``, ``palm``)."""
    frame, _ = _candidate(candidate)
    if candidate in ("heel", "palm"):
        p = palm_patches(S.robot)[candidate]
        return SurfaceContact(frame, sc.HAND_MU, name=frame, length=p.length, width=p.width)
    return PointContact(frame, sc.HAND_MU, name=frame, normal=(0.0, 0.0, 1.0))


def _candidate(candidate: str) -> tuple[str, bool]:
    if candidate not in CANDIDATES:
        raise UnknownNameError("candidate", candidate, list(CANDIDATES))
    return CANDIDATES[candidate]


def pair_posture(S: st.Scene, candidate: str, contact: np.ndarray, obj: np.ndarray
                 ) -> tuple[np.ndarray, float, float]:
    """The fixed-root pair posture (stance legs) with the candidate's frame at ``contact`` and the right hand at
    ``obj``: ``(q, position error (m), tilt of the contact frame's z from +z (rad))``.  ``point``: the
    scenario's IK (:func:`comparisons.demos.icub_balance_study.reach`); the others :func:`reach_flat` from
    home, and when that leaves more than 1 mm or 1 mrad, again from the posture that puts the hand alone."""
    frame, flat = _candidate(candidate)
    if not flat:
        q, err = st.reach(S, {"left_hand": contact, "right_hand": obj})
        return q, err, 0.0
    targets = {frame: contact, "right_hand": obj}
    q, err, ang = reach_flat(S.robot, targets, frame)
    if err > 1e-3 or ang > 1e-3:
        q1, _, _ = reach_flat(S.robot, {frame: contact}, frame)
        q2, e2, a2 = reach_flat(S.robot, targets, frame, q0=q1)
        if max(e2, a2) < max(err, ang):
            q, err, ang = q2, e2, a2
    return sc.with_stance(S.robot, q, S.kappa), err, ang


# ------------------------------------------------------------------ statics
def contact_stack(S: st.Scene, q_fixed: np.ndarray, candidate: str | None, torque_limits: bool,
                  scale: float = 1.0) -> tuple:
    """``(stack, M, h)`` at the posture on the floor: the soles (+ the candidate's hand contact); torque rows
    ``|τ| ≤ scale · τ_max`` when ``torque_limits``."""
    contacts = st.sole_contacts() + ([] if candidate is None else [hand_contact(S, candidate)])
    free, qf = S.free, sc.free_posture(q_fixed, S.root)
    qd = np.zeros(free.nv)
    tl = scale * free.torque_limits if torque_limits else None
    return (stack_contacts(contacts, free, qf, qd, tl), free.mass_matrix(qf), free.nonlinear_effects(qf, qd))


def _hand_normal_row(s) -> np.ndarray:
    """(nf,): the row that gives the hand contact's (the last one's) normal force, world +z."""
    c = np.zeros(s.nf)
    sl = s.slices[-1]
    c[sl.start + 2] = 1.0  # PointContact normal +z, and a SurfaceContact flat on the table: F_z
    return c


def torque_scale(S: st.Scene, q_fixed: np.ndarray, candidate: str) -> tuple[float | None, np.ndarray | None]:
    """The LP ``min s`` s.t. ``J_bᵀ f = h_b``, ``C f ≤ d``, ``|h_j − J_jᵀ f| ≤ s τ_max`` (module docstring):
    ``(s, f)`` at the optimum, or ``(None, None)`` when no forces hold the posture at all."""
    s, _, h = contact_stack(S, q_fixed, candidate, torque_limits=True)
    nf, nb = s.nf, s.nb
    fin = np.isfinite(s.tau_max)
    T = -s.J[:, nb:][:, fin].T  # τ = g + T f
    g, tl = h[nb:][fin], s.tau_max[fin]
    A_ub = np.vstack([np.hstack([s.C, np.zeros((s.C.shape[0], 1))]),
                      np.hstack([T, -tl[:, None]]), np.hstack([-T, -tl[:, None]])])
    b_ub = np.concatenate([s.d, -g, g])
    A_eq = np.hstack([s.J[:, :nb].T, np.zeros((nb, 1))])
    cost = np.zeros(nf + 1)
    cost[-1] = 1.0
    res = linprog(cost, A_ub=A_ub, b_ub=b_ub, A_eq=A_eq, b_eq=h[:nb], bounds=[(None, None)] * nf + [(0, None)],
                  method="highs")
    return (float(res.x[-1]), res.x[:nf]) if res.status == 0 else (None, None)


def joint_torques(S: st.Scene, q_fixed: np.ndarray, s, h: np.ndarray, f: np.ndarray) -> np.ndarray:
    """(nv − 6,): ``τ = h_j − J_jᵀ f`` (static)."""
    return h[s.nb:] - s.J[:, s.nb:].T @ f


def least_hand_force(S: st.Scene, q_fixed: np.ndarray, candidate: str, torque_limits: bool = False
                     ) -> float | None:
    """The least normal force (N) of the hand with which the posture is held (LP; None: impossible)."""
    s, _, h = contact_stack(S, q_fixed, candidate, torque_limits)
    rows, lo_hi = [s.C], [s.d]
    if torque_limits:
        fin = np.isfinite(s.tau_max)
        T = -s.J[:, s.nb:][:, fin].T
        g, tl = h[s.nb:][fin], s.tau_max[fin]
        rows += [T, -T]
        lo_hi += [tl - g, tl + g]
    res = linprog(_hand_normal_row(s), A_ub=np.vstack(rows), b_ub=np.concatenate(lo_hi), A_eq=s.J[:, :s.nb].T,
                  b_eq=h[:s.nb], bounds=(None, None), method="highs")
    return float(res.fun) if res.status == 0 else None


@dataclass
class Statics:
    """One pair posture's statics with a candidate's hand contact (N, N·m, m)."""

    candidate: str
    contact: str
    obj: str
    ik_error: float  # m
    tilt: float  # rad, the contact frame's z from +z (flat candidates)
    joint_margin: float  # rad
    feet_alone: bool  # the soles alone hold it (no torque limits)
    supported: bool  # soles + hand, no torque limits
    supported_in_limits: bool  # soles + hand, |τ| ≤ τ_max (supporting_forces)
    hand_force: float | None  # N, normal force of supporting_forces within the limits
    least_hand_force: float | None  # N, LP, no torque limits
    torque_scale: float | None  # the least scale of the torque limits that holds it
    worst: list = field(default_factory=list)  # [(joint, τ, τ_max)] at the torque_scale optimum, worst first
    wrist: dict = field(default_factory=dict)  # {joint: τ / τ_max} at supporting_forces' forces (or the LP's)


def statics(S: st.Scene, candidate: str, contact: np.ndarray, obj: np.ndarray, names: tuple[str, str] = ("", ""),
            q: np.ndarray | None = None) -> Statics:
    """The checks of one pair (module docstring, "Statics")."""
    if q is None:
        q, err, tilt = pair_posture(S, candidate, contact, obj)
    else:
        err, tilt = 0.0, 0.0
    s0, M, h = contact_stack(S, q, None, False)
    feet = supporting_forces(np.zeros(S.free.nv), M, h, s0) is not None
    s1, M, h = contact_stack(S, q, candidate, False)
    sup = supporting_forces(np.zeros(S.free.nv), M, h, s1) is not None
    s2, M, h = contact_stack(S, q, candidate, True)
    f = supporting_forces(np.zeros(S.free.nv), M, h, s2)
    ts, f_lp = torque_scale(S, q, candidate)
    names_j = S.free.joint_names[s2.nb:]
    worst, wrist = [], {}
    if ts is not None:
        tau = joint_torques(S, q, s2, h, f_lp)
        r = np.abs(tau) / s2.tau_max
        worst = [(names_j[i], float(tau[i]), float(s2.tau_max[i])) for i in np.argsort(-r)[:3]]
        ff = f if f is not None else f_lp
        tau = joint_torques(S, q, s2, h, ff)
        wrist = {j: float(tau[names_j.index(j)] / s2.tau_max[names_j.index(j)]) for j in WRIST_JOINTS}
    hf = None if f is None else float(_hand_normal_row(s2) @ f)
    return Statics(candidate, names[0], names[1], err, tilt, st.joint_margin(S.robot, q), feet, sup, f is not None,
                   hf, least_hand_force(S, q, candidate), ts, worst, wrist)


def pair_statics(S: st.Scene, candidate: str, objects: dict[str, np.ndarray] | None = None) -> list[Statics]:
    """:func:`statics` for the nine pairs (``objects``: the scenario's by default)."""
    objects = sc.OBJECTS if objects is None else objects
    return [statics(S, candidate, sc.CONTACTS[c], objects[o], (c, o)) for c, o in itertools.product(sc.CONTACTS, objects)]


# ------------------------------------------------------------------ pybullet
@dataclass
class LinkTouch:
    """One robot link's contact with the table over the measured window (means; N, m, N·m)."""

    link: str
    force: np.ndarray  # (3,) N on the robot, world
    points: np.ndarray  # (k, 3) the contact points of the last step, in l_hand coordinates (m)
    wrist_moment: dict  # {joint: N·m}: Σ J_p[:, j]ᵀ f_i, the load this link's contacts put on each wrist joint


@dataclass
class Hold:
    """The outcome of :func:`bullet_hold`."""

    touches: dict  # {link: LinkTouch} of the table contacts
    feet_force: float  # N, vertical, both soles
    weight: float  # N, m g
    joint_drift: float  # rad, max |q − q0| over the joints at the end
    hand_slip: float  # m, how far the candidate's frame moved (horizontally) from the start
    wrist_ratio: dict  # {joint: mean |u| / τ_max over the window}
    clipped: bool  # the torques were saturated at the limits
    penetration: dict  # {link: signed distance (m)} of the links within 2 mm of the table at the start
    hand_force: float  # N, vertical, all the table's contacts


def _pd_gains(free: RobotModel, q0: np.ndarray) -> np.ndarray:
    """``S = ((M⁻¹)_jj)⁻¹`` at ``q0``: the joints' inertia with the base free (tests/robots/test_floor_contacts)."""
    S = np.linalg.inv(np.linalg.inv(free.mass_matrix(q0))[6:, 6:])
    return 0.5 * (S + S.T)


#: m: the table's top slab in the pybullet check (module docstring, "pybullet")
SLAB_THICKNESS = 0.03
#: m (root_link y): the solid part of the table is its left part, y ≤ this (the right hand's objects stand on
#: the rest, which the right hand's hull would touch: ``Hold.penetration`` of a full table shows it)
SLAB_RIGHT_EDGE = -0.02


def table_slab(S: st.Scene, top: float, edge_shift: float = 0.0, full: bool = False
               ) -> tuple[np.ndarray, np.ndarray]:
    """(centre (3,), half extents (3,)) in the world of the table's top slab for ``plant.add_box``: top at
    world height ``top``, near edge at ``TABLE_EDGE_X − edge_shift`` (root x), depth 0.40 m less the shift,
    across y ∈ [−0.30, SLAB_RIGHT_EDGE] (``full``: [−0.30, 0.30])."""
    depth, width = sc.TABLE_SIZE
    x_near = S.root[0] + sc.TABLE_EDGE_X - edge_shift
    x_far = S.root[0] + sc.TABLE_EDGE_X - depth
    y0, y1 = -width / 2, (width / 2 if full else SLAB_RIGHT_EDGE)
    centre = np.array([(x_near + x_far) / 2, (y0 + y1) / 2, top - SLAB_THICKNESS / 2])
    return centre, np.array([(x_near - x_far) / 2, (y1 - y0) / 2, SLAB_THICKNESS / 2])


LEFT_ARM_LINKS = ("l_hand", "l_wrist_1", "l_forearm", "l_elbow_1")
#: m: how far below the planned top :func:`bullet_hold` probes for the left arm's lowest point (``touch``)
PROBE_DEPTH = 0.15
LEG_LINKS = ("l_upper_leg", "r_upper_leg", "l_lower_leg", "r_lower_leg", "l_hip_3", "r_hip_3")
#: m: the legs' least clearance to the slab that :func:`leg_clear_shift` asks
LEG_CLEARANCE = 0.005


def leg_clear_shift(S: st.Scene, step: float = 0.001, limit: float = 0.05) -> tuple[float, float]:
    """``(shift, d0)``: how far (m, a ``step`` grid) the slab's near edge must move ahead of ``TABLE_EDGE_X``
    for the legs at the stance (home posture) to clear it by :data:`LEG_CLEARANCE`, and their signed distance
    to the unshifted slab (m; negative: the knees are inside the table top)."""
    import robots
    from robots.geometry import Floor

    qf = sc.free_posture(sc.home(S.robot, S.kappa), S.root)
    top = float(S.root[2] + sc.TABLE_Z)
    with robots.BulletPlant(S.free, floor=Floor()) as p:
        p.reset(p.place_on_floor(qf, 1e-3))
        d0 = None
        for k in range(round(limit / step) + 1):
            c, hx = table_slab(S, top, k * step, full=True)
            b = p.add_box(c, hx, solid=False)
            d = p.world.link_distances(b, 0.1)
            p.remove_obstacle(b)
            dl = min(d.get(n, np.inf) for n in LEG_LINKS)
            d0 = dl if d0 is None else d0
            if dl >= LEG_CLEARANCE:
                return k * step, float(d0)
    raise InputError(f"the legs do not clear the table even {limit} m further")


def bullet_hold(S: st.Scene, q_fixed: np.ndarray, candidate: str | None = None, feedforward: np.ndarray | None = None,
                clip: bool = False, seconds: float = 1.5, window: float = 0.1, omega: float = 200.0,
                clearance: float = 1e-3, touch: bool = False, edge_shift: float = 0.0, full: bool = False) -> Hold:
    """Hold the posture in pybullet with the table (module docstring) and measure the contacts.

    ``u_j = S (ω² (q0 − q) − 2ω q̇) + feedforward`` (the static torques of our forces, (nv − 6,) N·m, or
    none), saturated at the torque limits when ``clip``.  Floor μ = SOLE_MU, table μ = HAND_MU (the robot's
    links carry 1; pybullet multiplies).  The table is its top slab (:func:`table_slab`), top at ``TABLE_Z``
    below the root as planned (the root planned with the soles at z = 0, then raised by ``clearance``; the
    robot settles onto both) — or, with ``touch``, lowered until the left arm's hulls just touch it (for
    ``"point"``, whose ``l_hand`` origin lies inside the hand).  ``Hold.penetration``: links within 2 mm of
    the slab before the first step (negative: inside)."""
    import robots
    from robots.geometry import Floor

    free = S.free
    qf = sc.free_posture(q_fixed, S.root)
    frame = None if candidate is None else _candidate(candidate)[0]
    with robots.BulletPlant(free, floor=Floor(friction=sc.SOLE_MU), clip_torques=clip) as p:
        q0 = p.place_on_floor(qf, clearance)
        top = float(S.root[2] + sc.TABLE_Z)  # the hand planned at TABLE_Z below the unraised root
        p.reset(q0)
        if touch:  # a probe slab well below: the gap to it (positive) is where the arm's lowest point is
            c, hx = table_slab(S, top - PROBE_DEPTH, edge_shift, full)
            probe = p.add_box(c, hx, solid=False)
            d = p.world.link_distances(probe, 2 * PROBE_DEPTH)
            top += -PROBE_DEPTH + min(d.get(k, np.inf) for k in LEFT_ARM_LINKS) - clearance
            p.remove_obstacle(probe)
        c, hx = table_slab(S, top, edge_shift, full)
        table = p.add_box(c, hx, solid=True, friction=sc.HAND_MU)
        pen = {k: v for k, v in p.world.link_distances(table, 0.01).items() if v < 2e-3}
        Sg = _pd_gains(free, q0)
        ff = np.zeros(free.nv - 6) if feedforward is None else np.asarray(feedforward, float)
        u = np.zeros(free.nv)
        tl = free.torque_limits
        ix = {n: i for i, n in enumerate(free.joint_names)}
        n_steps, n_win = round(seconds / p.dt), round(window / p.dt)
        start = None if frame is None else free.frame_position(q0, frame)
        acc: dict[str, list] = {}
        feet, uw = [], {j: [] for j in WRIST_JOINTS}
        for k in range(n_steps):
            u[6:] = Sg @ (omega ** 2 * (q0[7:] - p.q[7:]) - 2 * omega * p.qd[6:]) + ff
            p.step_torque(u)
            if k < n_steps - n_win:
                continue
            applied = np.clip(u, -tl, tl) if clip else u
            for j in WRIST_JOINTS:
                uw[j].append(abs(applied[ix[j]]) / tl[ix[j]])
            cs = p.contact_forces()
            feet.append(sum(c.force[2] for name, c in cs.items() if name in ("l_foot", "r_foot")))
            for name, c in cs.items():
                pts = [pt for pt in c.points if pt.other == table]
                if pts:
                    acc.setdefault(name, []).append(pts)
        q_end = p.q.copy()
    touches = {}
    o, R = free.frame_position(q_end, HAND_LINK), free.frame_rotation(q_end, HAND_LINK)
    for name, steps in acc.items():
        F = np.sum([pt.force for pts in steps for pt in pts], axis=0) / n_win
        mom = {j: 0.0 for j in WRIST_JOINTS}
        for pts in steps:
            for pt in pts:
                Jp = point_jacobian(free, q_end, R.T @ (pt.position - o))
                for j in WRIST_JOINTS:
                    mom[j] += float(Jp[:, ix[j]] @ pt.force) / n_win
        last = np.array([(pt.position - o) @ R for pt in steps[-1]])
        touches[name] = LinkTouch(name, F, last, mom)
    slip = 0.0 if frame is None else float(np.linalg.norm((free.frame_position(q_end, frame) - start)[:2]))
    return Hold(touches, float(np.mean(feet)), free.total_mass * 9.81, float(np.abs(q_end[7:] - q0[7:]).max()), slip,
                {j: float(np.mean(v)) for j, v in uw.items()}, clip, pen,
                float(sum(t.force[2] for t in touches.values())))


def static_feedforward(S: st.Scene, q_fixed: np.ndarray, candidate: str) -> np.ndarray | None:
    """(nv − 6,): the joint torques ``h_j − J_jᵀ f`` of the :func:`torque_scale` optimum (the forces that leave
    every joint the most headroom), or None."""
    s, _, h = contact_stack(S, q_fixed, candidate, torque_limits=True)
    ts, f = torque_scale(S, q_fixed, candidate)
    return None if ts is None else joint_torques(S, q_fixed, s, h, f)


def hold_pairs(S: st.Scene, candidate: str, pairs: list[tuple[str, str]] | None = None, clip: bool = True,
               edge_shift: float | None = None) -> list[tuple[str, str, Hold, Statics]]:
    """:func:`bullet_hold` (the feed-forward of :func:`static_feedforward`, torques saturated when ``clip``)
    for the pairs (default all nine), the slab's edge moved by :func:`leg_clear_shift`; ``"point"`` with the
    slab lowered to touch (``touch``)."""
    pairs = list(itertools.product(sc.CONTACTS, sc.OBJECTS)) if pairs is None else pairs
    shift = leg_clear_shift(S)[0] if edge_shift is None else edge_shift
    out = []
    for c, o in pairs:
        q, err, tilt = pair_posture(S, candidate, sc.CONTACTS[c], sc.OBJECTS[o])
        stt = statics(S, candidate, sc.CONTACTS[c], sc.OBJECTS[o], (c, o), q=q)
        stt.ik_error, stt.tilt = err, tilt
        ff = static_feedforward(S, q, candidate)
        h = bullet_hold(S, q, candidate, feedforward=ff, clip=clip, touch=candidate == "point", edge_shift=shift)
        out.append((c, o, h, stt))
    return out


# ------------------------------------------------------------------ (c) how far out the CoM goes
def margin_sweep(S: st.Scene, needs: tuple[float, ...] = (0.0, 0.005, 0.01, 0.015, 0.02),
                 candidates: tuple[str, ...] = ("point", "heel")) -> list[dict]:
    """Per ``need`` (m, the scenario's OUT_MARGIN: how far outside the feet the single-arm postures put the
    CoM), the objects placed by the scenario's rule 2 (:func:`comparisons.demos.icub_balance_study.object_point`
    at the scenario's table) and, per candidate, the nine pairs' least hand force (N) and torque-limit scale
    (min, max over the pairs; None where a pair's IK fails or no forces exist)."""
    rows = []
    for need in needs:
        objs = {n: st.object_point(S, n, sc.TABLE_Z, sc.TABLE_EDGE_X, need) for n in sc.OBJECT_Y}
        row: dict = {"need": need, "objects": {n: None if p is None else p.round(3).tolist() for n, p in objs.items()}}
        if any(p is None for p in objs.values()):
            rows.append(row)
            continue
        for cand in candidates:
            res = pair_statics(S, cand, objs)
            ok = [r for r in res if r.ik_error < 1e-3 and r.tilt < 1e-3]
            lf = [r.least_hand_force for r in ok if r.least_hand_force is not None]
            ts = [r.torque_scale for r in ok if r.torque_scale is not None]
            row[cand] = {"pairs_reached": len(ok), "least_hand_force": (min(lf), max(lf)) if lf else None,
                         "torque_scale": (min(ts), max(ts)) if ts else None,
                         "in_limits": sum(r.supported_in_limits for r in ok),
                         "binding": sorted({r.worst[0][0] for r in ok if r.worst})}
        rows.append(row)
    return rows


# ------------------------------------------------------------------ report
def _f(x: float | None, fmt: str = ".1f") -> str:
    return "none" if x is None else format(x, fmt)


def print_geometry(S: st.Scene) -> None:
    faces = [f for f in hull_faces(hand_hull(S.robot)) if f.n @ np.array([0.0, -1.0, 0.0]) >= 0.95]
    print(f"l_hand hull: {len(hand_hull(S.robot))} vertices; palm-side faces (outward normal within 18 deg of -y): "
          f"{len(faces)}, largest {1e4 * faces[0].area:.1f} cm2")
    for k, p in palm_patches(S.robot).items():
        lv = wrist_levers(S.robot, S.robot.neutral(), np.vstack([p.centre, p.corners()]), -p.frame_R[:, 2])
        print(f"{k}: frame {p.name} at {np.round(100 * p.centre, 2).tolist()} cm (l_hand), normal into the hand "
              f"{np.round(p.frame_R[:, 2], 3).tolist()}, rectangle {100 * p.length:.2f} x {100 * p.width:.2f} cm "
              f"in a face of {1e4 * p.face_area:.1f} cm2; lever of a normal force at the centre / corners (cm): "
              + ", ".join(f"{j} {100 * v[0]:+.2f} [{100 * v[1:].min():+.2f}, {100 * v[1:].max():+.2f}]"
                          for j, v in lv.items()))
    p, _ = fingertip_point(S.robot)
    lv = wrist_levers(S.robot, S.robot.neutral(), p[None], np.array([1.0, 0.0, 0.0]))
    print(f"tips: frame left_fingertips at {np.round(100 * p, 2).tolist()} cm; lever of a force along -x (cm): "
          + ", ".join(f"{j} {100 * v[0]:+.2f}" for j, v in lv.items()))


def print_statics(S: st.Scene, candidate: str) -> None:
    print(f"\n### {candidate}: statics of the nine pairs (torque limits: robots.limit_tables.ICUB_LIMITS)")
    print("| pair | IK error (mm) | tilt (mrad) | joint margin (rad) | least hand force (N) | torque-limit scale | "
          "binding joints (tau / limit, N·m) | in limits | supporting_forces hand force (N) | wrist tau/limit there |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in pair_statics(S, candidate):
        worst = ", ".join(f"{j} {t:+.2f}/{m:.2f}" for j, t, m in r.worst[:2])
        wr = " ".join(f"{j[8:]} {v:+.2f}" for j, v in r.wrist.items())
        print(f"| {r.contact}–{r.obj} | {1e3 * r.ik_error:.3f} | {1e3 * r.tilt:.2f} | {r.joint_margin:.3f} | "
              f"{_f(r.least_hand_force)} | {_f(r.torque_scale, '.3f')} | {worst} | {r.supported_in_limits} | "
              f"{_f(r.hand_force)} | {wr} |")


def print_holds(S: st.Scene, candidate: str, clip: bool) -> None:
    shift, d0 = leg_clear_shift(S)
    print(f"\n### {candidate}: pybullet hold ({'torques saturated at the limits' if clip else 'no saturation'}; "
          f"slab edge moved {100 * shift:.1f} cm ahead: the knees were {-1e3 * d0:.1f} mm inside the table top)")
    print("| pair | links touching the table | hand contact points (cm, l_hand frame: x fingers, y palm normal) | "
          "table force z (N) | feet z (N) | wrist load from the contacts (N·m) | wrist |u|/limit | joint drift (rad) "
          "| slip (mm) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for c, o, h, _ in hold_pairs(S, candidate, clip=clip, edge_shift=shift):
        pts = "; ".join(f"{n}: " + " ".join(f"({p[0]:.1f},{p[1]:.1f},{p[2]:.1f})" for p in 100 * t.points)
                        for n, t in h.touches.items())
        load = " ".join(f"{j[8:]} {v:+.2f}" for j, v in
                        {j: sum(t.wrist_moment[j] for t in h.touches.values()) for j in WRIST_JOINTS}.items())
        wr = " ".join(f"{j[8:]} {v:.2f}" for j, v in h.wrist_ratio.items())
        print(f"| {c}–{o} | {', '.join(h.touches) or 'none'} | {pts} | {h.hand_force:.1f} | {h.feet_force:.1f} | {load} "
              f"| {wr} | {h.joint_drift:.4f} | {1e3 * h.hand_slip:.1f} |")


def study(args: argparse.Namespace) -> None:
    S = load_scene()
    print_geometry(S)
    for cand in args.candidates:
        print_statics(S, cand)
        if args.bullet:
            for clip in (False, True):
                print_holds(S, cand, clip)
    if args.sweep:
        print("\n### (c) OUT_MARGIN sweep")
        for row in margin_sweep(S):
            print(row)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--candidates", nargs="+", default=list(CANDIDATES), choices=list(CANDIDATES))
    ap.add_argument("--bullet", action="store_true", help="also hold each pair in pybullet")
    ap.add_argument("--sweep", action="store_true", help="(c): the objects re-placed for smaller OUT_MARGIN")
    study(ap.parse_args(argv))


if __name__ == "__main__":
    main()
