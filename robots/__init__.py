"""robots: robot models (pinocchio) and the simulated plant (pybullet).

::

    import robots
    r = robots.load("planar7")          # "planar_two_arm", "kuka_iiwa", "icub", "go2"
    r = robots.load("icub", floating_base=True)   # free flyer: nq = nv + 1 = 39
    r = robots.from_urdf("my.urdf", frames={"tool": ("link_6", (0, 0, 0.1))})
    r = robots.from_mjcf("arm.xml")     # a MuJoCo model, for robots.KinematicPlant (docs/userdata.md)
    plant = robots.BulletPlant(r)       # or robots.KinematicPlant(r)
    plant.reset(q0)
    q, qd = plant.step_torque(u)        # plant.step_acceleration(qdd)
    plant = robots.with_faults(plant, robots.faults.Push("ee", (50, 0, 0), t0=0.5, duration=0.1))

A robot implements :class:`wbc.robot.RobotModel` (see :mod:`robots.model`).
"""

from __future__ import annotations

import inspect

from wbc.errors import UnknownNameError

from . import faults
from .faults import with_faults
from .loading import from_mjcf, from_urdf
from .model import PinocchioRobot
from .presets import PRESETS, example_robot_data_file, example_robot_data_share
from .plant import BulletPlant, KinematicPlant, Plant

__all__ = [
    "PRESETS",
    "BulletPlant",
    "KinematicPlant",
    "PinocchioRobot",
    "Plant",
    "example_robot_data_file",
    "example_robot_data_share",
    "faults",
    "from_mjcf",
    "from_urdf",
    "load",
    "with_faults",
]


def load(name: str, **options) -> PinocchioRobot:
    """One of the preset robots (:data:`PRESETS`); ``options`` go to the preset (e.g. ``gravity``)."""
    try:
        factory = PRESETS[name]
    except (KeyError, TypeError):
        raise UnknownNameError("robot", name, PRESETS) from None
    valid = [p for p in inspect.signature(factory).parameters]
    for key in options:
        if key not in valid:
            raise UnknownNameError(f"option of robot {name!r}", key, valid)
    return factory(**options)
