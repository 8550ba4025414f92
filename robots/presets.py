"""The four robots of the paper's experiments, as presets of :func:`robots.from_urdf`.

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
=================  =====  ==================================================  ===============

Every preset takes ``inertia_scale`` (a factor for every link's mass and
inertia, or ``{link: factor}``; see :func:`robots.from_urdf`).  The planar robots move in the x-y plane, y up, with gravity in the plane
(along −y) by default; ``load("planar7", gravity=(0, 0, 0))`` turns it off
(both the pinocchio model and the plants follow ``robot.gravity``).  The iCub
has its root (``root_link``, the hip) fixed at the origin, as in Sec. V-B; its
centre of mass is given by the ``com_*`` methods.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Union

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


def icub(gravity: Sequence[float] = WORLD_GRAVITY, inertia_scale: InertiaScale = 1.0) -> PinocchioRobot:
    """iCub (icub-models ``iCubGazeboV2_7``) with its root fixed; 32 revolute joints.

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
    return from_urdf(path, name="icub", frames=frames, package_dirs=[share], gravity=gravity, info="iCubGazeboV2_7",
                     inertia_scale=inertia_scale, limit_overrides=ICUB_LIMITS)


PRESETS: dict[str, Callable[..., PinocchioRobot]] = {
    "planar7": planar7,
    "planar_two_arm": planar_two_arm,
    "kuka_iiwa": kuka_iiwa,
    "icub": icub,
}
