"""The iCub scene of the ``expert`` experiment (Sec. V-B, Fig. 4): two hand targets, the hip fixed.

Fixed before anything was measured:

* ``robots.load("icub")`` has its root (``root_link``, the hip) fixed: the
  "hip should remain fixed" of the paper holds by construction.
* The robot starts at rest at ``HOME_Q``: legs, torso and neck at zero, both
  arms forward and bent (shoulder pitch −0.5, roll 0.5, elbow 1.0 rad).
* Each hand's target is the hand position of a joint configuration within the
  limits (so it is reachable, checked by forward kinematics rather than
  asserted): the left hand forward and in (``LEFT_REACH_Q``, torso pitched
  0.2 rad), the right hand up and out (``RIGHT_REACH_Q``, torso yawed
  0.3 rad); each trial moves each target by U(±``TARGET_JITTER``) per axis.
* The left hand must be there at ``LEFT_TIME`` = 1.0 s, the right at
  ``RIGHT_TIME`` = 2.0 s; the movement lasts ``DURATION`` = 2.5 s.

No demonstrations: both controllers are hand-written by the "expert".
"""

from __future__ import annotations

import numpy as np

from wbc.robot import RobotModel

DURATION = 2.5  # s
LEFT_TIME, RIGHT_TIME = 1.0, 2.0  # s
TARGET_JITTER = 0.03  # m
_ARMS = {"l_shoulder_pitch": -0.5, "l_shoulder_roll": 0.5, "l_elbow": 1.0,
         "r_shoulder_pitch": -0.5, "r_shoulder_roll": 0.5, "r_elbow": 1.0}
_LEFT = {**_ARMS, "l_shoulder_pitch": -1.3, "l_shoulder_roll": 0.3, "l_shoulder_yaw": 0.3, "l_elbow": 0.5,
         "torso_pitch": 0.2}
_RIGHT = {**_ARMS, "r_shoulder_pitch": -1.0, "r_shoulder_roll": 0.6, "r_elbow": 0.9, "torso_yaw": 0.3}


def posture(robot: RobotModel, joints: dict[str, float]) -> np.ndarray:
    """A configuration with the named joints set and all others at zero."""
    names = list(robot.joint_names)
    q = np.zeros(robot.nq)
    for k, v in joints.items():
        q[names.index(k)] = v
    return q


def home_q(robot: RobotModel) -> np.ndarray:
    return posture(robot, _ARMS)


def nominal_targets(robot: RobotModel) -> dict[str, np.ndarray]:
    """Hand targets (m, root frame) as the forward kinematics of the two reach configurations."""
    lo, hi = robot.position_limits
    out = {}
    for frame, joints in (("left_hand", _LEFT), ("right_hand", _RIGHT)):
        q = posture(robot, joints)
        if not ((q >= lo) & (q <= hi)).all():
            raise RuntimeError(f"the {frame} reach configuration violates the joint limits: the scene is inconsistent")
        out[frame] = robot.frame_position(q, frame)
    return out


def sample_targets(robot: RobotModel, rng: np.random.Generator) -> dict[str, np.ndarray]:
    return {f: x + rng.uniform(-TARGET_JITTER, TARGET_JITTER, 3) for f, x in nominal_targets(robot).items()}
