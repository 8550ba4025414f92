"""Demonstrations for the icub-contacts experiment (Sec. V-D, Table II): single-arm tasks on the iCub.

The scenario, fixed (and checked by IK for reachability of every single task
and of all nine pairs) before anything was measured.  Coordinates are the
iCub's ``root_link`` (the hip, fixed at the origin): **x backwards** (the
robot faces −x), **y to the robot's left is −y** (the left hand is at −y),
z up; the soles are 0.62 m below the hip, the floor 0.63 m.

* Start: both arms at the iCub's usual home posture (``HOME_Q``: shoulder
  pitch −0.52, roll 0.52, elbow 0.87 rad, everything else 0); hands in front
  of the belly at (−0.25, ∓0.19, 0.04) m.
* A table in front of the robot, surface at ``TABLE_Z`` = −0.05 m (0.58 m
  above the floor).  Three *supporting contact* locations for the left palm
  on it (``CONTACTS``): blue (near, front-left), green (far, ahead of the left
  shoulder), red (out to the left).
* Three objects for the right hand (``OBJECTS``): a marker standing upright
  (grasp point high and near), a ball (to the right, needs a torso twist),
  a piece of cake (far ahead and low, needs the torso bent forward).
* Each task is demonstrated with **one arm at a time** (the paper's point):
  the teacher moves the hand from home to the target in about 2 s (IK
  tracking, :mod:`comparisons.demos.ik`, of a Cartesian reference, with the
  torso and that arm's 7 joints; legs, neck and the other arm are out of the
  IK and only follow their posture target: the legs and neck stay at home,
  the other arm settles on a slightly different rest posture per
  demonstration).  Posture targets glide in from home over the first half of
  the movement (``POSTURE_RAMP``), so that every joint starts at rest.

Independent sources of variation per demonstration (docs/promp.md: one source
leaves Σ_u ≈ 0): the teacher's end point (contact: σ = 1 cm on the table
plane, 2 mm in height — the palm rests on the table; objects: 1 cm per axis),
the via point of the approach (σ = 2 cm per axis; the contacts are approached
from 6 cm above, the objects from 4 cm), the null-space posture of torso and
active arm (σ = 0.08 / 0.1 rad per joint), the idle arm's rest posture
(σ = 0.05 rad), duration (±5 %), a time warp, a smooth *wobble* of the hand
about the reference (12 Gaussian bumps per axis, σ = 2 cm, envelope sin²(πτ):
loose in the middle, exact at start and end) and white measurement noise
(1 mrad, 0.5 mm).

Support polygon: each foot's sole is the collision box of the ``l_foot`` /
``r_foot`` link of ``iCubGazeboV2_7`` — 0.16 m × 0.072 m (the brief's
"about 0.12 × 0.06" is the nominal iCub foot; the model's collision box is
what a simulator would stand on), its centre 2.65 cm ahead of the sole frame
and 5 mm outwards (measured in pybullet once, stored in ``SOLE_BOX``).  The
polygon is the convex hull of both boxes on the ground (x–y).  With the
hip fixed it does not move; the centre of mass is projected vertically.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from scipy.spatial import ConvexHull

from wbc.robot import RobotModel

from .format import DemoSet
from .ik import track, via_path
from .ik import wobble as ik_wobble

DURATION = 2.0  # s, nominal
TABLE_Z = -0.05  # m, table surface in root_link
#: left-hand supporting contacts on the table (m, root_link)
CONTACTS: dict[str, np.ndarray] = {
    "blue": np.array([-0.30, -0.25, TABLE_Z]),
    "green": np.array([-0.36, -0.12, TABLE_Z]),
    "red": np.array([-0.26, -0.34, TABLE_Z]),
}
#: right-hand reaching targets (m, root_link)
OBJECTS: dict[str, np.ndarray] = {
    "marker": np.array([-0.32, 0.16, 0.10]),
    "ball": np.array([-0.38, 0.25, 0.02]),
    "cake": np.array([-0.44, 0.08, -0.02]),
}
CONTACT_END_STD = np.array([0.01, 0.01, 0.002])  # m: the teacher's spread at the contact
OBJECT_END_STD = np.array([0.01, 0.01, 0.01])    # m: the teacher's spread at the object
APPROACH_HEIGHT = {"left": 0.06, "right": 0.04}  # m above the straight line, at mid-phase
VIA_STD = 0.02
ACTIVE_POSTURE_STD = {"torso": 0.08, "arm": 0.10}  # rad
IDLE_ARM_STD = 0.05  # rad
WOBBLE_STD = 0.02  # m per bump
WOBBLE_BUMPS = 12
WOBBLE_WIDTH = 0.05  # phase units
NOISE_Q, NOISE_X = 1e-3, 5e-4  # rad, m
POSTURE_RAMP = 0.5  # the posture target glides in over this fraction of the duration (joints start at rest)
#: sole collision box in each sole frame: (centre x, centre y, half length, half width), m
SOLE_BOX = {"left_foot": (0.0265, 0.005, 0.08, 0.036), "right_foot": (0.0265, -0.005, 0.08, 0.036)}

ARM_JOINTS = ("shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow", "wrist_prosup", "wrist_pitch", "wrist_yaw")
TORSO_JOINTS = ("torso_pitch", "torso_roll", "torso_yaw")
HAND = {"left": "left_hand", "right": "right_hand"}


def joint_index(robot: RobotModel) -> dict[str, int]:
    return {n: i for i, n in enumerate(robot.joint_names)}


def torso_joints(robot: RobotModel) -> list[int]:
    ix = joint_index(robot)
    return [ix[n] for n in TORSO_JOINTS]


def arm_joints(robot: RobotModel, side: str) -> list[int]:
    ix = joint_index(robot)
    return [ix[f"{side[0]}_{n}"] for n in ARM_JOINTS]


def leg_joints(robot: RobotModel) -> list[int]:
    return [i for i, n in enumerate(robot.joint_names) if "hip" in n or "knee" in n or "ankle" in n]


def home_posture(robot: RobotModel) -> np.ndarray:
    """``HOME_Q``: arms at the iCub home (shoulder pitch −0.52, roll 0.52, elbow 0.87 rad), all else 0."""
    ix = joint_index(robot)
    q = np.zeros(robot.nq)
    for s in "lr":
        q[ix[f"{s}_shoulder_pitch"]] = -0.52
        q[ix[f"{s}_shoulder_roll"]] = 0.52
        q[ix[f"{s}_elbow"]] = 0.87
    return q


class _ChainView:
    """The robot seen by the IK with only ``joints`` in the frame Jacobian (the others follow the posture)."""

    def __init__(self, robot: RobotModel, joints: Sequence[int]):
        self.robot = robot
        self.nv = robot.nv
        self.position_limits = robot.position_limits
        self._mask = np.zeros(robot.nv)
        self._mask[list(joints)] = 1.0

    def frame_position(self, q: np.ndarray, frame: str) -> np.ndarray:
        return self.robot.frame_position(q, frame)

    def frame_jacobian(self, q: np.ndarray, frame: str) -> np.ndarray:
        return self.robot.frame_jacobian(q, frame) * self._mask


def _sin2(tau: float) -> float:
    return np.sin(np.pi * tau) ** 2


def wobble(rng: np.random.Generator, dim: int = 3) -> Callable[[float], np.ndarray]:
    """:func:`comparisons.demos.ik.wobble` under ``sin²(πτ)``, ``WOBBLE_*`` bumps."""
    return ik_wobble(rng, _sin2, WOBBLE_STD, WOBBLE_BUMPS, WOBBLE_WIDTH, dim)


def task_target(side: str, name: str, targets: dict[str, np.ndarray] | None = None) -> np.ndarray:
    """The target (m, root_link) of task ``name``: from ``targets`` if given, else this module's tables."""
    if targets is not None:
        return np.array(targets[name], dtype=float)
    return (CONTACTS if side == "left" else OBJECTS)[name].copy()


def demonstrate(robot: RobotModel, side: str, name: str, rng: np.random.Generator, record_dt: float = 0.01,
                sub_dt: float = 0.002, targets: dict[str, np.ndarray] | None = None
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One single-arm demonstration of task ``name`` with the ``side`` hand; ``(t, q, x_hand, end)``.

    ``targets`` (``{name: (3,)}``, root_link) replaces this module's ``CONTACTS``/``OBJECTS`` (another scenario,
    e.g. :mod:`comparisons.demos.icub_balance_scenario`); the legs stay at home (they are out of the IK)."""
    home = home_posture(robot)
    frame = HAND[side]
    other = "right" if side == "left" else "left"
    active = torso_joints(robot) + arm_joints(robot, side)
    end = task_target(side, name, targets) + (CONTACT_END_STD if side == "left" else OBJECT_END_STD) * rng.standard_normal(3)
    duration = DURATION * (1 + rng.uniform(-0.05, 0.05))
    x0 = robot.frame_position(home, frame)
    via = 0.5 * (x0 + end) + np.array([0.0, 0.0, APPROACH_HEIGHT[side]]) + VIA_STD * rng.standard_normal(3)
    post = home.copy()
    post[torso_joints(robot)] += ACTIVE_POSTURE_STD["torso"] * rng.standard_normal(3)
    post[arm_joints(robot, side)] += ACTIVE_POSTURE_STD["arm"] * rng.standard_normal(7)
    post[arm_joints(robot, other)] += IDLE_ARM_STD * rng.standard_normal(7)
    lo, hi = robot.position_limits
    post = np.clip(post, lo + 0.02, hi - 0.02)
    base = via_path(x0, via, end, duration, rng.uniform(-0.2, 0.2))
    wob = wobble(rng)
    t, q, x = track(_ChainView(robot, active), frame, home, duration,
                    lambda s: base(s) + wob(min(max(s / duration, 0.0), 1.0)),
                    q_posture=post, record_dt=record_dt, sub_dt=sub_dt, posture_ramp=POSTURE_RAMP * duration)
    q = np.clip(q + NOISE_Q * rng.standard_normal(q.shape), lo, hi)
    x = x + NOISE_X * rng.standard_normal(x.shape)
    q[0], x[0] = home, x0  # every demonstration starts at rest at home
    return t, q, x, end


def task_demos(robot: RobotModel, side: str, name: str, n: int, rng: np.random.Generator,
               record_dt: float = 0.01, sub_dt: float = 0.002, targets: dict[str, np.ndarray] | None = None) -> DemoSet:
    """``n`` single-arm demonstrations of one task: channels ``q`` (rad), ``hand`` (m), ``com`` (m)."""
    ts, qs, xs, cs, ends = [], [], [], [], []
    for _ in range(n):
        t, q, x, end = demonstrate(robot, side, name, rng, record_dt, sub_dt, targets)
        ts.append(t), qs.append(q), xs.append(x), ends.append(end.tolist())
        cs.append(np.array([robot.com_position(qk) for qk in q]))
    return DemoSet(f"{side}-{name}", ts, {"q": qs, "hand": xs, "com": cs},
                   {"side": side, "task": name, "frame": HAND[side], "target": task_target(side, name, targets).tolist(),
                    "ends": ends, "generator": __name__})


# ------------------------------------------------------------------ support polygon
def sole_corners(robot: RobotModel, q: np.ndarray, foot: str) -> np.ndarray:
    """The four ground corners (x, y) of a sole's collision box at posture ``q``."""
    cx, cy, hx, hy = SOLE_BOX[foot]
    p, R = robot.frame_position(q, foot), robot.frame_rotation(q, foot)
    local = np.array([[cx + sx * hx, cy + sy * hy, 0.0] for sx in (-1, 1) for sy in (-1, 1)])
    return (p + local @ R.T)[:, :2]


def convex_polygon(points: np.ndarray) -> np.ndarray:
    """Vertices of the convex hull of 2-D ``points``, counter-clockwise."""
    pts = np.asarray(points, dtype=float)
    return pts[ConvexHull(pts).vertices]


def support_polygon(robot: RobotModel, q: np.ndarray, extra: Sequence[np.ndarray] = ()) -> np.ndarray:
    """Convex hull of both soles (plus ``extra`` ground points, e.g. a projected hand contact)."""
    pts = [sole_corners(robot, q, f) for f in ("left_foot", "right_foot")]
    if len(extra):
        pts.append(np.atleast_2d(np.asarray(extra, dtype=float))[:, :2])
    return convex_polygon(np.vstack(pts))


def polygon_margin(poly: np.ndarray, p: np.ndarray) -> float:
    """Signed distance (m) from ``p`` (x, y) to the edge of convex ``poly`` (ccw): positive inside."""
    p = np.asarray(p, dtype=float)[:2]
    a, b = poly, np.roll(poly, -1, axis=0)
    e = b - a
    L = np.linalg.norm(e, axis=1)
    inward = np.stack([-e[:, 1], e[:, 0]], axis=1) / L[:, None]  # left normal of a ccw edge
    side = np.einsum("ij,ij->i", p - a, inward)
    if (side >= 0).all():
        return float(side.min())
    s = np.clip(np.einsum("ij,ij->i", p - a, e) / L**2, 0.0, 1.0)
    return -float(np.min(np.linalg.norm(a + s[:, None] * e - p, axis=1)))


def reach_check(robot: RobotModel, targets: dict[str, np.ndarray], iters: int = 600) -> tuple[np.ndarray, float]:
    """Damped least-squares IK from home for ``frame → position`` targets with torso and both arms.

    The scenario check (every single task and all nine pairs must be
    reachable within the joint limits): returns the posture and the largest
    remaining position error (m).
    """
    idx = torso_joints(robot) + arm_joints(robot, "left") + arm_joints(robot, "right")
    lo, hi = robot.position_limits
    q = home_posture(robot)
    err = np.inf
    for _ in range(iters):
        e = np.concatenate([np.asarray(x, dtype=float) - robot.frame_position(q, f) for f, x in targets.items()])
        err = float(np.max(np.linalg.norm(e.reshape(-1, 3), axis=1)))
        if err < 1e-5:
            break
        Jm = np.vstack([robot.frame_jacobian(q, f)[:3][:, idx] for f in targets])
        q[idx] = np.clip(q[idx] + Jm.T @ np.linalg.solve(Jm @ Jm.T + 1e-4 * np.eye(len(e)), e), lo[idx] + 1e-3,
                         hi[idx] - 1e-3)
    return q, err
