"""Per-robot tables of joint limits that replace a URDF's placeholders.

``iCubGazeboV2_7`` (icub-models) gives the torso, arm, wrist and neck joints
an effort limit of 50000 N·m and a velocity limit of 50000 rad/s: values
that stand for "unlimited", which would make every limit check on those
joints check nothing.  :data:`ICUB_LIMITS` replaces them with published iCub
figures (docs/robots.md, "iCub joint limits", states the sources):

* effort (N·m): the joint effort limits of the ``iCubGenova03`` model in the
  same icub-models package (a real iCub's generated model, the same joint
  names), which carry per-joint values for these joints;
* velocity (rad/s): the ``LIMITS.jntVelMax`` of the iCub motor-control
  configuration files in robotology's ``robots-configuration``
  (``iCubGenova09/hardware/motorControl/*-mc.xml``): 120 °/s for the torso,
  shoulders and elbows, 1000 °/s for the wrists and the neck.

The legs keep the URDF's own values (55.5 / 37 N·m, 5.1 / 7.64 rad/s).
"""

from __future__ import annotations

import math

_DEG = math.pi / 180.0

#: rad/s: 120 °/s (torso, shoulder, elbow) and 1000 °/s (wrist, neck), robots-configuration iCubGenova09 jntVelMax
_SLOW = 120.0 * _DEG
_FAST = 1000.0 * _DEG

#: ``{joint: {"effort": N·m, "velocity": rad/s}}`` for the iCub preset (see the module docstring).
ICUB_LIMITS: dict[str, dict[str, float]] = {
    "torso_pitch": {"effort": 36.0, "velocity": _SLOW},
    "torso_roll": {"effort": 80.0, "velocity": _SLOW},
    "torso_yaw": {"effort": 80.0, "velocity": _SLOW},
    "neck_pitch": {"effort": 20.0, "velocity": _FAST},
    "neck_roll": {"effort": 20.0, "velocity": _FAST},
    "neck_yaw": {"effort": 20.0, "velocity": _FAST},
}
for _side in ("l", "r"):
    ICUB_LIMITS.update({
        f"{_side}_shoulder_pitch": {"effort": 84.0, "velocity": _SLOW},
        f"{_side}_shoulder_roll": {"effort": 84.0, "velocity": _SLOW},
        f"{_side}_shoulder_yaw": {"effort": 34.0, "velocity": _SLOW},
        f"{_side}_elbow": {"effort": 20.0, "velocity": _SLOW},
        f"{_side}_wrist_prosup": {"effort": 0.45, "velocity": _FAST},
        f"{_side}_wrist_pitch": {"effort": 0.65, "velocity": _FAST},
        f"{_side}_wrist_yaw": {"effort": 0.65, "velocity": _FAST},
    })
del _side
