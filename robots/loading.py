"""A robot from its description: :func:`from_urdf` (the one constructor every preset goes through) and
:func:`from_mjcf` (a MuJoCo MJCF model, kinematic plant only; docs/userdata.md)."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import pinocchio as pin

from wbc.errors import FileFormatError

from .model import FrameSpec, PinocchioRobot, _captured_stderr, apply_limit_overrides, build_model, inertia_scale_map

__all__ = ["from_mjcf", "from_urdf"]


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


def from_mjcf(
    path: str | os.PathLike,
    *,
    frames: Mapping[str, FrameSpec] | None = None,
    name: str | None = None,
    gravity: Sequence[float] = (0.0, 0.0, -9.81),
    info: str = "",
    limit_overrides: Mapping[str, Mapping[str, float]] | None = None,
) -> PinocchioRobot:
    """A robot from a MuJoCo MJCF file, through pinocchio's MJCF parser (``pinocchio.buildModelFromMJCF``).

    The same :class:`PinocchioRobot` as :func:`from_urdf` gives — frames (every
    ``<body>`` and ``<site>`` is one; ``frames`` adds more), Jacobians, ``M``,
    ``h`` — for :class:`robots.KinematicPlant` (exact integration of q̈) and
    the controller.  Not for :class:`robots.BulletPlant`: pybullet reads only
    a subset of MJCF and gives no joint order to match, so a pybullet plant of
    an MJCF robot raises :class:`FileFormatError` (convert the model to a URDF
    for torque control in pybullet).

    What pinocchio 3.8 reads (docs/userdata.md, checked by tests/robots/test_own_robot.py
    against the same arm as a URDF): hinge and slide joints, ``range`` in the
    units of ``<compiler angle=...>`` (MuJoCo's default is degrees), bodies'
    ``<inertial>`` and, without one, the inertia of their geoms from ``mass``
    or ``density`` (default 1000 kg/m³) — but only of geoms that collide:
    a geom with ``contype="0" conaffinity="0"`` counts as visual and adds no
    mass (MuJoCo counts it).  Velocity and effort limits are not read
    (unlimited; give them with ``limit_overrides``, ``{joint: {"effort": N·m,
    "velocity": rad/s}}``).  A ball or free joint inside the tree, or several
    joints in one body, make a multi-DoF joint that this robot model refuses
    (:class:`~wbc.errors.InputError` naming it).  The base floats when the
    root body has a ``<freejoint/>`` (alone in that body), MuJoCo's own way
    of saying so: pinocchio 3.8's MJCF parser ignores a root joint passed to
    it, so there is no ``fixed_base`` switch here; the robot then has
    ``fixed_base = False`` and the free-flyer conventions of
    :mod:`robots.model`.

    Refused with :class:`FileFormatError` naming the file: a file pinocchio
    cannot parse (with its message), and a joint that moves no mass (a
    massless subtree: ``M(q)`` would be singular) — the usual cause is a
    model whose geoms are all visual-only.
    """
    p = Path(path)
    if not p.is_file():
        raise FileFormatError(p, "no such MJCF file")
    with _captured_stderr() as err:
        try:
            model = pin.buildModelFromMJCF(str(p))
        except (ValueError, RuntimeError, OSError) as e:
            failure: Exception | None = e
        else:
            failure = None
    if failure is not None:
        detail = " ".join(line.strip() for line in err["text"].splitlines() if line.strip())
        raise FileFormatError(p, f"pinocchio cannot load it as MJCF: {failure}"
                                 + (f" [parser: {detail}]" if detail else "")) from None
    if model.nv == 0:
        raise FileFormatError(p, "the MJCF model has no joint that moves: nothing to control")
    _check_moving_mass(model, p)
    if limit_overrides:
        apply_limit_overrides(model, limit_overrides, p)
    floating = model.njoints > 1 and model.joints[1].shortname() == "JointModelFreeFlyer"
    return PinocchioRobot(
        model,
        name or model.name or p.stem,
        urdf_path=p,
        fixed_base=not floating,
        frames=frames,
        gravity=gravity,
        info=info or f"MJCF {p.name} (pinocchio {pin.__version__})",
    )


def _check_moving_mass(model: pin.Model, path: Path) -> None:
    """Every joint must move some mass (its subtree's): :class:`FileFormatError` naming those that do not."""
    massless = []
    for j in range(1, model.njoints):
        if sum(model.inertias[k].mass for k in model.subtrees[j]) <= 0.0:
            massless.append(model.names[j])
    if massless:
        raise FileFormatError(path, f"joint(s) {massless} move no mass, so M(q) is singular; pinocchio reads a "
                                    f"body's mass from its <inertial>, or from geoms that collide (a geom with "
                                    f'contype="0" conaffinity="0" counts as visual and adds none)')
