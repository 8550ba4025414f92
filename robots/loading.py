"""A robot from its URDF: the one constructor every robot goes through (the presets too)."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence

from .model import FrameSpec, PinocchioRobot, apply_limit_overrides, build_model, inertia_scale_map

__all__ = ["from_urdf"]


def _not_one(scale: object) -> bool:
    """Whether ``inertia_scale`` asks for anything (not the plain 1 / 1.0 default)."""
    return isinstance(scale, Mapping) or not (isinstance(scale, (int, float)) and scale == 1)


def from_urdf(
    path: str | os.PathLike,
    *,
    frames: Mapping[str, FrameSpec] | None = None,
    fixed_base: bool = True,
    name: str | None = None,
    package_dirs: Sequence[str | os.PathLike] = (),
    gravity: Sequence[float] = (0.0, 0.0, -9.81),
    info: str = "",
    inertia_scale: float | Mapping[str, float] = 1.0,
    limit_overrides: Mapping[str, Mapping[str, float]] | None = None,
) -> PinocchioRobot:
    """A robot from its URDF, in pinocchio (and, through the plants, in pybullet).

    ``frames`` adds named frames: ``{"tool": "link_7"}`` (an alias) or
    ``{"tool": ("link_7", xyz)}`` / ``("link_7", xyz, R)`` (an offset in the
    parent frame, m; rotation matrix).  Every URDF link is a frame already.
    ``fixed_base=False`` adds a free flyer (see :mod:`robots.model` for its
    conventions).  ``package_dirs`` resolve ``package://`` mesh paths for
    pybullet.  ``gravity`` (m/s², world frame) is used by both simulators.
    A file that does not load raises :class:`wbc.errors.FileFormatError` with
    the path and the parser's message; so does inertial data that no body has
    (a negative mass, an indefinite inertia tensor, a mass of 0 with a tensor,
    a joint that moves no inertia: see :func:`robots.urdf.check_inertials`).

    ``inertia_scale`` builds a robot whose link masses and rotational
    inertias (about each link's centre of mass, which stays put) are those of
    the URDF times a factor: one number for every link, or ``{link: factor}``
    (the others unchanged).  The scaled robot is that robot in both
    simulators (pinocchio's model and the pybullet copy the plants load);
    model mismatch is a controller built on one robot and a plant on another
    (docs/robots.md, "Model mismatch").  With one factor ``s`` for every link,
    ``M``, ``C q̇`` and ``G`` are ``s`` times the URDF's, exactly.

    ``limit_overrides`` replaces joints' effort (N·m) and velocity (rad/s)
    limits: ``{"torso_pitch": {"effort": 36.0, "velocity": 2.09}}`` (the iCub
    preset's table: :mod:`robots.limit_tables`).
    """
    scale = inertia_scale_map(path, inertia_scale) if _not_one(inertia_scale) else {}
    model = build_model(path, fixed_base, scale)
    if limit_overrides:
        apply_limit_overrides(model, limit_overrides, path)
    return PinocchioRobot(
        model,
        name or model.name or os.path.basename(str(path)),
        urdf_path=path,
        fixed_base=fixed_base,
        frames=frames,
        package_dirs=package_dirs,
        gravity=gravity,
        info=info,
        inertia_scale=scale,
    )
