"""A robot from its URDF: the one constructor every robot goes through (the presets too)."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence

from .model import FrameSpec, PinocchioRobot, build_model

__all__ = ["from_urdf"]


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
