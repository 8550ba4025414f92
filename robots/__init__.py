"""robots: robot models (pinocchio) and the simulated plant (pybullet).

::

    import robots
    r = robots.load("planar7")          # "planar_two_arm", "kuka_iiwa", "icub"
    r = robots.from_urdf("my.urdf", frames={"tool": ("link_6", (0, 0, 0.1))})
    plant = robots.BulletPlant(r)       # or robots.KinematicPlant(r)
    plant.reset(q0)
    q, qd = plant.step_torque(u)        # plant.step_acceleration(qdd)

A robot implements :class:`wbc.robot.RobotModel` (see :mod:`robots.model`).
"""

from __future__ import annotations

import inspect
import os
from collections.abc import Mapping, Sequence

from wbc.errors import UnknownNameError

from .model import FrameSpec, PinocchioRobot, build_model
from .presets import PRESETS
from .plant import BulletPlant, KinematicPlant, Plant

__all__ = [
    "PRESETS",
    "BulletPlant",
    "KinematicPlant",
    "PinocchioRobot",
    "Plant",
    "from_urdf",
    "load",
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


def from_urdf(
    path: str | os.PathLike,
    *,
    frames: Mapping[str, FrameSpec] | None = None,
    fixed_base: bool = True,
    name: str | None = None,
    package_dirs: Sequence[str | os.PathLike] = (),
    gravity: Sequence[float] = (0.0, 0.0, -9.81),
    info: str = "",
) -> PinocchioRobot:
    """A robot from its URDF, in pinocchio (and, through the plants, in pybullet).

    ``frames`` adds named frames: ``{"tool": "link_7"}`` (an alias) or
    ``{"tool": ("link_7", xyz)}`` / ``("link_7", xyz, R)`` (an offset in the
    parent frame, m; rotation matrix).  Every URDF link is a frame already.
    ``fixed_base=False`` adds a free flyer (see :mod:`robots.model` for its
    conventions).  ``package_dirs`` resolve ``package://`` mesh paths for
    pybullet.  ``gravity`` (m/s², world frame) is used by both simulators.
    A file that does not load raises :class:`wbc.errors.FileFormatError` with
    the path and the parser's message.
    """
    model = build_model(path, fixed_base)
    return PinocchioRobot(
        model,
        name or model.name or os.path.basename(str(path)),
        urdf_path=path,
        fixed_base=fixed_base,
        frames=frames,
        package_dirs=package_dirs,
        gravity=gravity,
        info=info,
    )
