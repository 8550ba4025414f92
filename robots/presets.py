"""The robots of the paper's experiments and a floating-base quadruped, as presets of :func:`robots.from_urdf`.

=================  =====  ==================================================  ===============
name               nv     frames added to the URDF links                      gravity (m/s²)
=================  =====  ==================================================  ===============
``planar7``        7      ``ee`` (tip of the 7th 1 m link)                    (0, −9.81, 0)
``planar_two_arm`` 13     ``hip`` (top of the torso), ``left_ee``,            (0, −9.81, 0)
                          ``right_ee``
``kuka_iiwa``      7      ``ee`` (4.5 cm along z of ``lbr_iiwa_link_7``)       (0, 0, −9.81)
``icub``           32     ``left_hand``/``right_hand`` (= ``l_hand``/         (0, 0, −9.81)
                          ``r_hand``), ``torso`` (= ``chest``), ``hip``
                          (= ``root_link``), ``left_foot``/``right_foot``
                          (= ``l_sole``/``r_sole``)
``icub``,          38     the same (nq = 39: a free flyer at ``root_link``)   (0, 0, −9.81)
``floating_base``
``=True``
``go2``            18     ``front_left_foot``, ``front_right_foot``,          (0, 0, −9.81)
                          ``rear_left_foot``, ``rear_right_foot``
                          (= ``FL_foot`` ...; nq = 19, always floating)
=================  =====  ==================================================  ===============

Every preset takes ``inertia_scale`` (a factor for every link's mass and
inertia, or ``{link: factor}``; see :func:`robots.from_urdf`).  The planar robots move in the x-y plane, y up, with gravity in the plane
(along −y) by default; ``load("planar7", gravity=(0, 0, 0))`` turns it off
(both the pinocchio model and the plants follow ``robot.gravity``).  The iCub
has its root (``root_link``, the hip) fixed at the origin, as in Sec. V-B, or
free (``floating_base=True``); its centre of mass is given by the ``com_*``
methods.  The Go2 (Unitree, from example-robot-data 6.0.0) has point feet
where the iCub has soles.  :func:`icub_standing_configuration` and
:func:`go2_standing_configuration` give configurations standing on z = 0.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Union

import numpy as np
import pinocchio as pin

from wbc.errors import FileFormatError, InputError

from . import urdf as _urdf
from . import urdf_planar
from .limit_tables import ICUB_LIMITS
from .loading import from_urdf
from .model import PinocchioRobot

PLANAR_GRAVITY = (0.0, -9.81, 0.0)
WORLD_GRAVITY = (0.0, 0.0, -9.81)


#: What every preset's ``inertia_scale`` option takes (see :func:`robots.from_urdf`).
InertiaScale = Union[float, Mapping[str, float]]


def _from_text(text: str, stem: str, name: str, gravity: Sequence[float], info: str,
               inertia_scale: InertiaScale) -> PinocchioRobot:
    path = _urdf.write_unique(text, stem)
    return from_urdf(path, name=name, gravity=gravity, info=info, inertia_scale=inertia_scale)


def planar7(gravity: Sequence[float] = PLANAR_GRAVITY, inertia_scale: InertiaScale = 1.0) -> PinocchioRobot:
    """The 7-link planar arm of Sec. V-A (1 m, 1 kg links; base at the origin; q = 0 along +x)."""
    return _from_text(urdf_planar.planar7_urdf(), "planar7", "planar7", gravity, "Sec. V-A planar arm", inertia_scale)


def planar_two_arm(gravity: Sequence[float] = PLANAR_GRAVITY, inertia_scale: InertiaScale = 1.0) -> PinocchioRobot:
    """The 13-DoF two-arm planar robot of Sec. V-B/V-C (see :func:`robots.urdf_planar.planar_two_arm_urdf`)."""
    return _from_text(
        urdf_planar.planar_two_arm_urdf(), "planar_two_arm", "planar_two_arm", gravity,
        "Sec. V-B/V-C two-arm planar robot", inertia_scale,
    )


def kuka_iiwa(gravity: Sequence[float] = WORLD_GRAVITY, inertia_scale: InertiaScale = 1.0) -> PinocchioRobot:
    """The KUKA LBR iiwa 7-DoF from pybullet_data (joint damping is zeroed in the plants)."""
    import pybullet_data

    path = f"{pybullet_data.getDataPath()}/kuka_iiwa/model.urdf"
    return from_urdf(
        path, name="kuka_iiwa", frames={"ee": ("lbr_iiwa_link_7", (0.0, 0.0, 0.045))}, gravity=gravity,
        info="KUKA LBR iiwa (pybullet_data)", inertia_scale=inertia_scale,
    )


def icub(gravity: Sequence[float] = WORLD_GRAVITY, inertia_scale: InertiaScale = 1.0,
         floating_base: bool = False) -> PinocchioRobot:
    """iCub (icub-models ``iCubGazeboV2_7``), 32 revolute joints; its root fixed, or free.

    ``floating_base=False`` (default): ``root_link`` (the hip) fixed at the
    origin, as in the paper's Sec. V-B; ``nq = nv = 32``, name ``"icub"``.
    ``floating_base=True``: a free flyer at ``root_link`` (pinocchio's
    convention, :mod:`robots.model`): ``nq = 39``, ``nv = 38 = 6 + 32``, name
    ``"icub_floating"``; the same frames and limits.
    :func:`icub_standing_configuration` gives a ``q`` standing on the ground.

    The URDF's placeholder effort and velocity limits (50000) of the torso,
    arms and neck are replaced by :data:`robots.limit_tables.ICUB_LIMITS`.
    """
    import icub_models

    path = icub_models.get_model_file("iCubGazeboV2_7")
    share = path.parents[3] if len(path.parents) > 3 else path.parent  # .../share (holds iCub/meshes)
    frames = {
        "left_hand": "l_hand",
        "right_hand": "r_hand",
        "torso": "chest",
        "hip": "root_link",
        "left_foot": "l_sole",
        "right_foot": "r_sole",
    }
    floating = bool(floating_base)
    return from_urdf(path, name="icub_floating" if floating else "icub", frames=frames, fixed_base=not floating,
                     package_dirs=[share], gravity=gravity,
                     info="iCubGazeboV2_7" + (", floating base" if floating else ""),
                     inertia_scale=inertia_scale, limit_overrides=ICUB_LIMITS)


def example_robot_data_share() -> Path:
    """The ``share`` directory of the ``example-robot-data`` wheel (holds ``example-robot-data/robots``).

    example-robot-data 6.0.0 is a cmeel wheel of data only (no Python module:
    ``import example_robot_data`` fails; the loaders live in
    ``example-robot-data-loaders``).  Its files sit under
    ``site-packages/cmeel.prefix/share/example-robot-data/robots``; the
    distribution's own file record locates them.  :class:`FileFormatError`
    when the package is not installed.
    """
    from importlib import metadata

    try:
        dist = metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError:
        raise FileFormatError("example-robot-data", "the package is not installed "
                              "(pip install example-robot-data==6.0.0)") from None
    share = Path(str(dist.locate_file("cmeel.prefix/share")))
    if not (share / "example-robot-data" / "robots").is_dir():
        raise FileFormatError(share, "example-robot-data is installed but holds no robots/ directory here")
    return share


def example_robot_data_file(relative: str) -> Path:
    """A file of example-robot-data by its path under ``robots/``, e.g.
    ``"ur_description/urdf/ur5_robot.urdf"`` or ``"panda_description/urdf/panda.urdf"``.

    Give :func:`example_robot_data_share` as ``package_dirs`` to
    :func:`robots.from_urdf` so that its ``package://`` meshes resolve for
    pybullet.  A path that is not there raises :class:`FileFormatError`
    listing the robots' directories.
    """
    robots_dir = example_robot_data_share() / "example-robot-data" / "robots"
    path = robots_dir / relative
    if not path.is_file():
        found = sorted(d.name for d in robots_dir.iterdir() if d.is_dir())
        raise FileFormatError(path, f"not in example-robot-data; its robots/ holds {found}")
    return path


#: Go2's feet, clear names for the URDF's foot links (the centre of each rounded foot).
GO2_FEET = {
    "front_left_foot": "FL_foot",
    "front_right_foot": "FR_foot",
    "rear_left_foot": "RL_foot",
    "rear_right_foot": "RR_foot",
}
#: m: how far the foot's collision mesh reaches below the foot frame (along the foot link's −z, 0.0229 m)
GO2_FOOT_RADIUS = 0.023


def go2(gravity: Sequence[float] = WORLD_GRAVITY, inertia_scale: InertiaScale = 1.0) -> PinocchioRobot:
    """Unitree Go2 quadruped (example-robot-data 6.0.0, ``go2_description``), always on a free base.

    12 revolute joints (``FL_``/``FR_``/``RL_``/``RR_`` × ``hip``, ``thigh``,
    ``calf``), ``nq = 19``, ``nv = 18``; 16.1 kg.  The root is the ``base``
    link (x forward, z up).  Point feet: :data:`GO2_FEET` names the foot
    frames (``front_left_foot`` = ``FL_foot``, ...), at the centre of each
    rounded foot, about :data:`GO2_FOOT_RADIUS` above its contact point.
    Effort and velocity limits are the URDF's own (23.7 N·m and 30.1 rad/s
    at hip and thigh, 45.43 N·m and 15.7 rad/s at the calf: no
    placeholders).  :func:`go2_standing_configuration` gives a standing ``q``.
    """
    share = example_robot_data_share()
    path = share / "example-robot-data" / "robots" / "go2_description" / "urdf" / "go2.urdf"
    return from_urdf(path, name="go2", frames=GO2_FEET, fixed_base=False, package_dirs=[share], gravity=gravity,
                     info="Unitree Go2 (example-robot-data 6.0.0)", inertia_scale=inertia_scale)


# ---------------------------------------------------------------------- standing configurations
def _require(robot: PinocchioRobot, joints: Sequence[str], what: str) -> None:
    missing = [j for j in joints if j not in robot.joint_names]
    if robot.fixed_base or missing:
        raise InputError(f"{what} needs the floating-base robot ({robot.name!r} has "
                         + ("a fixed base" if robot.fixed_base else f"no joints {missing}") + ")")


def _joint_index(robot: PinocchioRobot, joint: str) -> tuple[int, int]:
    """(index in q, index in qd) of a 1-DoF joint."""
    j = robot.model.getJointId(joint)
    return robot.model.joints[j].idx_q, robot.model.joints[j].idx_v


#: rad: the arm joints of :func:`icub_standing_configuration` that are not 0, per side (``l_``/``r_``):
#: 0 is outside the elbow's range ([0.26, 1.85] rad) and on the shoulder roll's lower limit
#: (pybullet stops a joint there: measured, a free-floating iCub's shoulders stuck at 0)
ICUB_STANDING_ARMS = {"shoulder_roll": 0.3, "elbow": 0.5}


def icub_standing_configuration(robot: PinocchioRobot, knee_bend: float = 0.35, *,
                                max_iter: int = 50, tol: float = 1e-12) -> np.ndarray:
    """A standing ``q`` (39,) of the floating iCub: both soles flat on z = 0.

    Chosen: every joint 0 except the legs, the shoulder rolls and the
    elbows (:data:`ICUB_STANDING_ARMS`: 0 is on or past their limits); both knees bent by ``knee_bend``
    rad (``l_knee = r_knee = −knee_bend``: slightly bent is better for
    balance); the hip and ankle pitches of each leg (four unknowns) solve,
    by Gauss–Newton on the kinematics with the base at the identity,

    * each sole parallel to the root as at q = 0, ``log(R_sole R_sole(0)ᵀ) = 0``
      (the hip, knee and ankle pitch axes are parallel);
    * both soles at the same height (the model's legs differ by 0.1 mm);
    * the centre of mass above the midpoint of the two soles' origins along
      the walking direction (x).

    The base orientation then makes both soles' rotations the identity (x
    forward, z up, y to the left): the iCub's ``root_link`` has x backwards,
    so the root is yawed by π.  The base position puts the midpoint of the
    soles at the world origin, so both soles are on z = 0 (to ``tol``, m).  :class:`InputError` when ``knee_bend`` is outside
    the knees' range or the solution breaks a joint limit.
    """
    legs = ("l", "r")
    joints = [f"{s}_{j}" for s in legs for j in ("hip_pitch", "knee", "ankle_pitch", *ICUB_STANDING_ARMS)]
    _require(robot, joints, "icub_standing_configuration")
    bend = float(knee_bend)
    lo, hi = robot.position_limits
    _, vk = _joint_index(robot, "l_knee")
    if not (math.isfinite(bend) and lo[vk] <= -bend <= hi[vk]):
        raise InputError(f"knee_bend must be in [{-hi[vk]:.4g}, {-lo[vk]:.4g}] rad, got {knee_bend!r}")
    q = robot.neutral()  # base at the origin, identity: the root frame is the world frame while solving
    q0 = q.copy()
    R0 = {s: robot.frame_rotation(q0, f"{s}_sole") for s in legs}
    for s in legs:
        q[_joint_index(robot, f"{s}_knee")[0]] = -bend
        for joint, angle in ICUB_STANDING_ARMS.items():
            q[_joint_index(robot, f"{s}_{joint}")[0]] = angle
    hip = [_joint_index(robot, f"{s}_hip_pitch") for s in legs]
    ankle = [_joint_index(robot, f"{s}_ankle_pitch") for s in legs]

    cols = [v for _, v in hip] + [v for _, v in ankle]  # unknowns: h_l, h_r, a_l, a_r
    rows = [iq for iq, _ in hip] + [iq for iq, _ in ankle]

    def residual(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p = {s: robot.frame_position(q, f"{s}_sole") for s in legs}
        J = {s: robot.frame_jacobian(q, f"{s}_sole") for s in legs}
        rot = [pin.log3(robot.frame_rotation(q, f"{s}_sole") @ R0[s].T) for s in legs]
        com_x = robot.com_position(q)[0] - 0.5 * (p["l"][0] + p["r"][0])
        e = np.concatenate([*rot, [p["l"][2] - p["r"][2], com_x]])
        Jc = robot.com_jacobian(q)[0] - 0.5 * (J["l"][0] + J["r"][0])
        A = np.vstack([J["l"][3:], J["r"][3:], J["l"][2] - J["r"][2], Jc])[:, cols]
        return e, A

    for _ in range(max_iter):
        e, A = residual(q)
        if e.dot(e) < tol**2:
            break
        q[rows] += np.linalg.lstsq(A, -e, rcond=None)[0]
    else:
        raise InputError(f"icub_standing_configuration did not converge for knee_bend={bend} "
                         f"(residual {np.linalg.norm(e):.3g})")
    # base pose: sole rotations -> identity, midpoint of the soles -> origin
    Rb = R0["l"].T
    mid = 0.5 * (robot.frame_position(q, "l_sole") + robot.frame_position(q, "r_sole"))
    q[:3] = -Rb @ mid
    q[3:7] = pin.Quaternion(Rb).coeffs()
    robot.check_limits(q)
    return q


def go2_standing_configuration(robot: PinocchioRobot, thigh: float = 0.8, calf: float = -1.5) -> np.ndarray:
    """A standing ``q`` (19,) of the Go2: every leg at (hip 0, ``thigh``, ``calf``) rad, base level.

    Chosen: a common Go2 standing posture (thigh 0.8, calf −1.5 rad, knees
    bent backwards); the base at x = y = 0 with the identity orientation, its
    height such that the four foot centres are at z = :data:`GO2_FOOT_RADIUS`
    (the feet then touch z = 0, to the accuracy of a round foot of that
    radius).  :class:`InputError` when the angles break a joint limit.
    """
    joints = [f"{leg}_{j}_joint" for leg in ("FL", "FR", "RL", "RR") for j in ("hip", "thigh", "calf")]
    _require(robot, joints, "go2_standing_configuration")
    q = robot.neutral()
    for leg in ("FL", "FR", "RL", "RR"):
        q[_joint_index(robot, f"{leg}_thigh_joint")[0]] = float(thigh)
        q[_joint_index(robot, f"{leg}_calf_joint")[0]] = float(calf)
    robot.check_limits(q)
    z = np.mean([robot.frame_position(q, f)[2] for f in GO2_FEET])
    q[2] = GO2_FOOT_RADIUS - z
    return q


PRESETS: dict[str, Callable[..., PinocchioRobot]] = {
    "planar7": planar7,
    "planar_two_arm": planar_two_arm,
    "kuka_iiwa": kuka_iiwa,
    "icub": icub,
    "go2": go2,
}
