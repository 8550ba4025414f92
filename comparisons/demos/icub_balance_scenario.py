"""A Sec. V-D scenario in which reaching without support *does* topple the iCub (proposal; not wired in).

Why a new scenario.  In :mod:`comparisons.demos.icub_reaching` the centre of
mass (CoM) never leaves the feet's support polygon (smallest margin 0.64 cm
inside), so the experiment cannot show balance.  A measurement (``python -m
comparisons.demos.icub_balance_study --reach-limit``) shows that with the legs
straight (``HOME_Q``) it cannot be done by moving the objects at all: over
every posture of torso + right arm within the joint limits (0.05 rad inside),
the whole-body CoM (free-base model, 33.06 kg with the 5.09 kg ``root_link``
that the fixed-root model's ``com_position`` leaves out) stays at least
2.03 cm inside the front edge of the feet; with both arms it stays 0.27 cm
inside in its best direction.  The upper body cannot carry the CoM past toes
that reach 9 cm ahead of it.  At the stance below the same bound is +4.85 cm
outside (right arm) and +5.91 cm (both arms).  So this scenario changes one more
thing than the brief asked, the **stance**:

* ``STANCE``: knees bent by ``KNEE_BEND`` = 0.3 rad and the ankles by the same
  amount (``knee = ankle_pitch = −0.3``, hips 0): the thighs stay parallel
  to the trunk, the shanks lean forward, the soles stay flat (checked) and
  the hip moves 5.9 cm forward over the feet (and 0.9 cm down) — an ordinary
  "ready" stance at a table (at 0.40 rad: 7.9 cm forward, 1.6 cm down).  The legs hold this stance throughout (they are
  out of the IK chain, as in :mod:`~comparisons.demos.icub_reaching`), the
  root stays fixed relative to the feet, so every IK result in ``root_link``
  coordinates is unchanged: only the leg entries of a posture differ
  (:func:`with_stance`).  Rule: the *least* multiple of 0.05 rad (from
  0.30) for which rules 2–4 below succeed, keeping the CoM at home ≥ 2 cm
  inside the polygon: 0.40 rad (home margin 2.59 cm; 0.45 rad would leave
  1.78 cm).  A first version of this rule (the largest κ with ≥ 3.5 cm at
  home, objects ≥ 3 cm out) found no objects at all and was replaced.

Frames.  ``CONTACTS``, ``OBJECTS``, ``TABLE_Z`` are in the fixed-root
``root_link`` coordinates of :mod:`~comparisons.demos.icub_reaching` (x
backwards: the robot faces −x; the left hand at −y; z up), which the IK
uses.  The **world** frame is the sole-level frame: origin on the floor
midway between the centres of the two sole collision boxes (at ``STANCE``),
axes parallel to ``root_link`` (the stance keeps the trunk upright).  A point
maps as ``p_world = p_root + ROOT_IN_WORLD`` (no rotation); the free-base
model's ``q = [ROOT_IN_WORLD, 0, 0, 0, 1, joints]`` (:func:`free_posture`).

The rule for the objects, the table and the contacts (stated before any
experiment figure existed; the search that applies it is
:func:`comparisons.demos.icub_balance_study.choose`):

1. The table is a box whose top is horizontal at ``TABLE_Z``; its near edge
   ``TABLE_GAP`` ahead of the toes: the nearest on a 1 cm grid from 3 cm at
   which every robot link at home clears the table by ≥ ``TABLE_CLEARANCE``
   = 1 cm in pybullet (the first version, 3 cm, had the thighs 6 mm *inside*
   the table top, measured by ``plant.link_distances`` before any experiment
   ran: the bent knees carry the thighs forward; 4 cm leaves 4 mm, 5 cm
   leaves 14 mm); 0.60 m wide (y), 0.40 m deep, legs
   to the floor.  Objects rest on it: the marker stands upright and is grasped
   ``GRASP_HEIGHT["marker"]`` = 12 cm above the top, the ball (r = 4 cm) at its
   centre, 4 cm, the cake (a 3 cm slice) on top, 3 cm.
2. Each object keeps its lateral place of the old scenario (y: marker 0.16,
   ball 0.25, cake 0.08 m: the ball farthest right, the cake nearly ahead).
   Its forward distance is the *nearest* point on a 1 cm grid (from the table
   edge outwards) at which the right hand's IK posture (the grasp frame palm
   down since the second version, below; first ``reach_check`` on ``r_hand``; left
   arm at home) is reachable (< 1 mm, every joint ≥ ``JOINT_MARGIN`` inside
   its limits) and puts the CoM ≥ ``OUT_MARGIN`` outside the polygon (a
   first version asked 1 cm more, for the teacher's end spread, and found
   no place for the marker and the cake at any κ ≤ 0.40 and table height).
3. ``TABLE_Z``: the highest top on a 1 cm grid for which rule 2 finds all
   three objects and all nine pairs pass the checks below (a higher table is
   the more natural one; a lower one bends the robot more).
4. Contacts for the left palm on the table top, keeping the old pattern
   (blue near front-left, green far ahead, red out to the left): green
   straight ahead of the left sole box, ``CONTACT_REACH`` = 20 cm beyond the
   table edge; blue 10 cm nearer and 5 cm further left; red 5 cm nearer and
   10 cm further left (pairwise 11.2, 11.2 and 7.1 cm apart).

Checks (``tests/comparisons/test_icub_balance_scenario.py``; (3) in its
second version below, with the heel): (1) every single
task and all nine pairs reachable (< 1 mm, ``JOINT_MARGIN``); (2) each
object's single-arm posture has the CoM ≥ ``OUT_MARGIN`` outside the feet's
polygon and no static forces on the soles alone (``supporting_forces`` → None,
soles as :class:`wbc.contacts.SurfaceContact` at the collision boxes); (3)
each pair's posture with the left palm on the table is statically supported
by soles + a :class:`~wbc.contacts.PointContact` (μ = 0.5, +z) with the CoM
≥ ``IN_MARGIN`` inside the hull of soles and hand; (4) the objects and the
contacts ≥ 10 cm apart, objects above the table top and inside its footprint.

The right hand's grasp frame (second version of the rules; the first placed
the objects for ``r_hand``, the wrist, and at the ball and the cake the
hand's hull then reached 2.1 and 6.4 cm into the table, pybullet distances).
``right_grasp`` (:data:`GRASP_FRAME`, :func:`grasp_point`): on ``r_hand``,
origin the centre of the largest rectangle inscribed in the largest face of
the hand's collision hull whose outward normal is within 18° of the link's
−y (the palm, as :mod:`~comparisons.demos.icub_palm` finds it for the left
hand; the fingers along −x), 7.6 cm along the fingers from the wrist: the
palm's centre; z the face's normal *into* the hand.  The whole hull lies on
the hand's side of that face.  Rule changes that its measurements forced:

* **The palm faces down at the grasp** (the IK turns the grasp frame's z
  onto +z, :func:`comparisons.demos.icub_balance_study.reach_flat`; rotation
  about the vertical free).  With positions only the hand keeps about its
  home orientation and at every grid point of rule 2 the fingers were 1.7–2.6
  cm (ball) and 3.0–4.1 cm (cake) inside the table.  Palm down, the hand's
  lowest point is the grasp point: it clears the top by the grasp height.
  (The palm's centre *at* the grasp point — the ball's centre — is a point
  to reach, not a hand closed around the object.)
* **Rule 2 asks one more check**: at the single-arm posture no link of the
  right arm and hand (:data:`RIGHT_ARM_LINKS`) is closer than
  ``TABLE_CLEARANCE`` = 1 cm to the table (pybullet, the robot on the floor).
* **Rule 3 checks the pairs with the left heel of the palm flat**
  (:mod:`~comparisons.demos.icub_palm`'s recommendation, a SurfaceContact;
  :func:`comparisons.demos.icub_balance_study.heel_ok`): reached (< 1 mm and
  1 mrad, ``JOINT_MARGIN``), supported within the torque limits with the
  "torques" force objective (``supporting_forces(..., torque_weights=
  headroom_weights(τ_max))``), the CoM ≥ ``IN_MARGIN`` inside soles + heel,
  the right arm ≥ 1 cm from the table.
* **Rule 4's CONTACT_REACH is searched** (second version): the least on a
  1 cm grid from 20 cm for which the nine pairs pass, inside rule 3.  Forced
  by the measurement: at κ = 0.40 rule 2 finds all three objects for the first
  time at the table top −0.24 (−0.20 to −0.23: no place for the marker, whose
  CoM stays inside the feet up to the far edge), and there blue–marker and
  blue–cake stay 18.7 and 22.1 mm short with 0.20 (8.0 / 41 mm at 0.21,
  1.6 / 4.5 mm at 0.22): the blue contact, 10 cm nearer than green, is too
  near for a right hand that reaches 33–46 cm beyond the edge.  At 0.23 all
  nine pass (the flat-palm blue–marker problem of icub_palm is gone with it).
  Lower tops at 0.20 (−0.25, −0.26) fail the same two pairs; κ = 0.30 finds
  the marker at no top down to −0.30; κ = 0.35 only at −0.29 and −0.30, where
  no CONTACT_REACH in 0.20–0.25 passes (at both all nine pairs fail: the
  heel does not reach the table flat, green–ball 17 mm short at 0.20, 52 mm
  at 0.25).
  Result (``python -m comparisons.demos.icub_balance_study --choose``):
  κ = 0.40, ``TABLE_Z`` = −0.24 (0.374 m above the floor), ``CONTACT_REACH``
  = 0.23; objects 39 (marker, the table's far edge), 26 (ball) and 33 cm
  (cake) beyond the table edge, CoM 2.05–2.16 cm outside the feet; the nine
  heel pairs at 0.25–0.28 of the torque limits (r_wrist_pitch, l_elbow), heel
  normal force 91–126 N, CoM 2.6–6.4 cm inside soles + heel.

Timing (stated before any combined measurement).  The CoM leaves the feet
late in a right-hand demonstration, and the left hand reaches the table only
at the end of its own (touch: its frame within :data:`TOUCH_TOL` = 5 mm of
its end point).  Rule: **the teacher waits until the left hand is on the
table**: the right-hand demonstration starts :data:`RIGHT_DELAY` =
1.05 · ``icub_reaching.DURATION`` = 2.1 s after the left one, the longest left
duration (``demonstrate`` draws 2 s ± 5 %), so every touch precedes the right
hand's start; from the touch on the heel stays where it touched.
Measured (``--timing``, seeds 0–2, 9 pairs): the CoM leaves the feet at
0.59–0.74 of the right demonstration (3.24–3.58 s on the joint clock), the
heel touches at 1.80–1.96 s: 1.44–1.70 s before; from the touch on the
CoM stays 3.7–6.3 cm inside the polygon of feet + heel (pair IK along the
right hand's path, heel flat at its end point, errors ≤ 2 mm).  The
demonstrations track positions only (the palms are not turned flat on the
way) and end 1.2–2.2 cm outside the feet (the teacher's end spread).
"""

from __future__ import annotations

import numpy as np

from wbc.robot import RobotModel

from . import icub_reaching as base

#: rad: knee flexion of the stance (knee = ankle_pitch = −KNEE_BEND on both legs, hips 0)
KNEE_BEND = 0.40
#: m: the soles' collision boxes, bottom face, in each sole frame (URDF: box centre 1 cm below the
#: frame, 1 mm thick); x, y as ``icub_reaching.SOLE_BOX``
SOLE_BOTTOM_Z = -0.0105
#: m: where the root (``root_link``) is in the world frame at STANCE (p_world = p_root + this)
ROOT_IN_WORLD = np.array([-0.0589, 0.0, 0.6141])  # = root_in_world(icub), to 0.1 mm (tested)

JOINT_MARGIN = 0.03  # rad: every joint this far inside its limits in the checked postures
OUT_MARGIN = 0.02  # m: CoM at least this far outside the feet's polygon without support
IN_MARGIN = 0.01  # m: CoM at least this far inside the hull of the soles and the hand with support
HAND_MU = 0.5  # the palm on the table
SOLE_MU = 0.8  # the soles on the floor
TABLE_GAP = 0.05  # m: table's near edge ahead of the toes (rule 1)
TABLE_CLEARANCE = 0.01  # m: the robot at home at least this far from the table (rule 1)
TABLE_SIZE = (0.40, 0.60)  # m: depth (x), width (y)
GRASP_HEIGHT = {"marker": 0.12, "ball": 0.04, "cake": 0.03}  # m above the table top
OBJECT_Y = {"marker": 0.16, "ball": 0.25, "cake": 0.08}  # m, root_link (the old scenario's)
CONTACT_REACH = 0.23  # m: green's distance ahead of the table edge (rule 4, second version: the least from 0.20)
TOUCH_TOL = 0.005  # m: the left hand has touched when its contact frame is this close to its end point

#: m, root_link: table top (world: 0.374 m above the floor)
TABLE_Z = -0.24
#: m: x (root_link) of the table's near edge, TABLE_GAP ahead of the toes at the stance
TABLE_EDGE_X = -0.071
#: left-palm supporting contacts on the table top (m, root_link; ``icub_balance_study.choose``, rounded to 1 mm)
CONTACTS: dict[str, np.ndarray] = {
    "blue": np.array([-0.201, -0.125, TABLE_Z]),
    "green": np.array([-0.301, -0.075, TABLE_Z]),
    "red": np.array([-0.251, -0.175, TABLE_Z]),
}
#: the grasp frame's points (m, root_link), on the table: TABLE_Z + GRASP_HEIGHT (rule 2, the grasp frame)
OBJECTS: dict[str, np.ndarray] = {
    "marker": np.array([-0.461, 0.16, TABLE_Z + 0.12]),
    "ball": np.array([-0.331, 0.25, TABLE_Z + 0.04]),
    "cake": np.array([-0.401, 0.08, TABLE_Z + 0.03]),
}


def right_delay(duration: float = base.DURATION) -> float:
    """s: when the right-hand demonstration starts after the left one (module docstring, "Timing"): the teacher
    waits until the left hand is on the table, the longest left demonstration (``icub_reaching.demonstrate``
    draws ``duration·(1 ± 0.05)``), ``1.05 · duration``."""
    return 1.05 * duration


#: s: :func:`right_delay` at the demonstrations' nominal duration
RIGHT_DELAY = 1.05 * base.DURATION


def stance_legs(robot: RobotModel, kappa: float = KNEE_BEND) -> dict[int, float]:
    """``{joint index: angle}`` of the stance: knee = ankle_pitch = −κ (rad) on both legs, hips 0."""
    ix = base.joint_index(robot)
    out = {}
    for s in "lr":
        for j in ("hip_pitch", "hip_roll", "hip_yaw", "ankle_roll"):
            out[ix[f"{s}_{j}"]] = 0.0
        out[ix[f"{s}_knee"]] = -kappa
        out[ix[f"{s}_ankle_pitch"]] = -kappa
    return out


def with_stance(robot: RobotModel, q: np.ndarray, kappa: float = KNEE_BEND) -> np.ndarray:
    """``q`` (fixed-root) with its leg joints replaced by the stance (the legs are out of the IK chain)."""
    q = np.array(q, dtype=float)
    for i, v in stance_legs(robot, kappa).items():
        q[..., i] = v
    return q


def home(robot: RobotModel, kappa: float = KNEE_BEND) -> np.ndarray:
    """``icub_reaching.home_posture`` at the stance."""
    return with_stance(robot, base.home_posture(robot), kappa)


def sole_bottom_centres(robot: RobotModel, q: np.ndarray) -> np.ndarray:
    """(2, 3): the centres of the bottom faces of the left and right sole boxes, in ``root_link`` (m)."""
    out = []
    for foot in ("left_foot", "right_foot"):
        cx, cy, _, _ = base.SOLE_BOX[foot]
        out.append(robot.frame_position(q, foot) + robot.frame_rotation(q, foot) @ np.array([cx, cy, SOLE_BOTTOM_Z]))
    return np.array(out)


def root_in_world(robot: RobotModel, kappa: float = KNEE_BEND) -> np.ndarray:
    """The root's position in the world frame (module docstring): minus the soles' midpoint in root_link."""
    return -sole_bottom_centres(robot, home(robot, kappa)).mean(axis=0)


def to_world(p_root: np.ndarray) -> np.ndarray:
    """``root_link`` point(s) → world (sole-level) frame."""
    return np.asarray(p_root, dtype=float) + ROOT_IN_WORLD


def free_posture(q_fixed: np.ndarray, root: np.ndarray | None = None) -> np.ndarray:
    """The free-base posture ``[root, quat (0, 0, 0, 1), joints]`` of a fixed-root one (``root``: ROOT_IN_WORLD)."""
    root = ROOT_IN_WORLD if root is None else np.asarray(root, dtype=float)
    return np.concatenate([root, [0.0, 0.0, 0.0, 1.0], np.asarray(q_fixed, dtype=float)])


#: the right hand's grasp frame (module docstring, "The right hand's grasp frame"): its link and origin (m, link
#: coordinates; :func:`grasp_point` to 0.1 mm, tested), axes those of the link
GRASP_FRAME = "right_grasp"
GRASP_LINK = "r_hand"
GRASP_IN_HAND = np.array([-0.0763, -0.0113, 0.0306])
#: the grasp frame's z in ``r_hand`` coordinates: the palm face's normal *into* the hand (:func:`grasp_point`,
#: to 1e-4, tested); the IK turns it onto the world's +z (the palm faces down, rule 2)
GRASP_Z_IN_HAND = np.array([0.1169, 0.9906, 0.0711])


def grasp_rotation() -> np.ndarray:
    """(3, 3): the grasp frame's axes (columns x, y, z) in ``r_hand`` coordinates: z = GRASP_Z_IN_HAND
    (normalised), x = the fingers' direction (``r_hand`` −x) projected on the palm's plane, y = z × x."""
    z = GRASP_Z_IN_HAND / np.linalg.norm(GRASP_Z_IN_HAND)
    fingers = np.array([-1.0, 0.0, 0.0])
    x = fingers - (fingers @ z) * z
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])

#: the links of the right arm and hand (the clearance check of rule 2)
RIGHT_ARM_LINKS = ("r_shoulder_1", "r_shoulder_2", "r_shoulder_3", "r_upper_arm", "r_elbow_1", "r_forearm",
                   "r_wrist_1", "r_hand")

#: the fixed-root model's frames (``robots.load("icub")``'s, and the grasp frame)
FIXED_FRAMES = {"left_hand": "l_hand", "right_hand": "r_hand", "torso": "chest", "hip": "root_link",
                "left_foot": "l_sole", "right_foot": "r_sole",
                GRASP_FRAME: (GRASP_LINK, tuple(float(x) for x in GRASP_IN_HAND), grasp_rotation())}
#: extra frames of the free-base model: the sole boxes' bottom-face centres (the SurfaceContacts' frames)
SOLE_FRAMES = {
    "left_sole_box": ("l_sole", (base.SOLE_BOX["left_foot"][0], base.SOLE_BOX["left_foot"][1], SOLE_BOTTOM_Z)),
    "right_sole_box": ("r_sole", (base.SOLE_BOX["right_foot"][0], base.SOLE_BOX["right_foot"][1], SOLE_BOTTOM_Z)),
}
FREE_FRAMES = {**FIXED_FRAMES, **SOLE_FRAMES}


def grasp_point(robot: RobotModel) -> tuple[np.ndarray, np.ndarray]:
    """The grasp frame's origin (3,) and z axis (3,) in ``r_hand`` coordinates (m), by the rule of the module
    docstring: the centre of the largest rectangle inscribed in the largest face of ``r_hand``'s collision hull
    whose outward normal is within 18° of the link's −y (the palm side; the fingers along −x), its length along
    the fingers' direction projected on the face (:func:`comparisons.demos.icub_palm.face_patch`); z the
    face's normal into the hand."""
    from . import icub_palm as ip  # icub_palm imports this module

    faces = ip.hull_faces(ip.hand_hull(robot, GRASP_LINK))
    palm = ip.face_near(faces, np.array([0.0, -1.0, 0.0]))
    return ip.face_patch(GRASP_FRAME, palm, along=(-1.0, 0.0, 0.0), link=GRASP_LINK).centre, -palm.n


def _icub(fixed_base: bool, frames: dict, limits: bool) -> RobotModel:
    import icub_models

    import robots
    from robots.limit_tables import ICUB_LIMITS

    path = icub_models.get_model_file("iCubGazeboV2_7")
    share = path.parents[3] if len(path.parents) > 3 else path.parent  # as robots.presets.icub (the meshes)
    return robots.from_urdf(path, fixed_base=fixed_base, frames=frames, name="icub" if fixed_base else "icub_free",
                            package_dirs=[share], limit_overrides=ICUB_LIMITS if limits else None)


def load_fixed(limits: bool = True, extra: dict | None = None) -> RobotModel:
    """The fixed-root iCub of ``robots.load("icub")`` with :data:`FIXED_FRAMES` (+ ``extra`` frames): the IK's."""
    return _icub(True, {**FIXED_FRAMES, **(extra or {})}, limits)


def load_free(limits: bool = True, extra: dict | None = None) -> RobotModel:
    """The free-base iCub (``iCubGazeboV2_7``) with :data:`FREE_FRAMES` (+ ``extra``); ``limits``: the preset's
    ICUB_LIMITS."""
    return _icub(False, {**FREE_FRAMES, **(extra or {})}, limits)


def table_in_world(table_z: float | None = None, edge_x: float | None = None
                   ) -> tuple[np.ndarray, tuple[float, float], float]:
    """``(centre (x, y), (depth, width), top height)`` of the table in the world frame (m), for
    :meth:`robots.BulletPlant.add_table`; ``table_z``, ``edge_x`` (root_link): TABLE_Z, TABLE_EDGE_X by default."""
    z = TABLE_Z if table_z is None else table_z
    x = TABLE_EDGE_X if edge_x is None else edge_x
    centre = to_world(np.array([x - TABLE_SIZE[0] / 2.0, 0.0, z]))
    return centre[:2], TABLE_SIZE, float(centre[2])
