"""The arms an experiment can run on (``wbc compare EXPERIMENT --robot NAME``): what each needs to know of one.

An experiment written for the KUKA iiwa hard-codes four things about it: where
the arm starts, which frame does the task, where a goal may be drawn so that
the arm reaches it, and (for pushes) which link is pushed.  An
:class:`Arm` holds those four, and whether the experiments' demonstrations
exist for that arm (they are generated through the iiwa's IK, so only the
iiwa has them).  :data:`ARMS` is the table; :func:`arm` looks one up.

The goal region is a square of side ``goal_side`` (m) in the world's x–y
plane centred on ``goal_center`` (m, world frame), drawn uniformly, as the
iiwa library's bottle square is (:func:`comparisons.demos.iiwa_library.sample_goal`);
for the UR5 and the Panda (whose start postures are ``examples/own_robot.py``'s)
the centre sits 22 cm (UR5) and 26 cm (Panda) from the task frame's start position and the square's
side is 15 cm.  Chosen so that the arm reaches all of it: the four corners,
reached by the ``robustness`` expert (nominal, ``bayes`` and ``qp``, pybullet at
200 Hz, limits on), ended 0.01–0.04 cm from the goal with every limit ratio
below 0.9 (measured once when the table was written).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

import robots
from wbc.errors import UnknownNameError

from .demos import iiwa_library as scen


@dataclass(frozen=True)
class Arm:
    """One arm: ``name`` (the ``--robot`` value), how to load it (``preset``: a :func:`robots.load` name, or
    ``urdf``: a file under example-robot-data's ``robots/``), the task ``frame``, the start posture ``q0``
    (rad, at rest), the goal square (``goal_center`` m world frame, side ``goal_side`` m, drawn in x–y),
    the ``push_link`` the push fault pushes, and ``demonstrations``: whether the experiments' demonstrations
    exist for it (False: the learned primitives cannot run on it)."""

    name: str
    title: str
    frame: str
    q0: tuple[float, ...]
    goal_center: tuple[float, float, float]
    goal_side: float
    push_link: str
    demonstrations: bool
    preset: str | None = None
    urdf: str | None = None

    def load(self, inertia_scale: float = 1.0) -> robots.PinocchioRobot:
        """The arm's model (and plant source), link masses and inertias scaled by ``inertia_scale``."""
        return _load(self.name, float(inertia_scale))

    def start(self) -> np.ndarray:
        """The start posture ``q0`` (rad) as an array."""
        return np.array(self.q0, dtype=float)

    def sample_goal(self, rng: np.random.Generator) -> np.ndarray:
        """A goal (m, world frame) drawn uniformly from the arm's square: the centre, its x and y each moved by
        U(−side/2, side/2) — the same draws, in the same order, as the iiwa library's ``sample_goal``."""
        g = np.array(self.goal_center, dtype=float)
        g[:2] += rng.uniform(-self.goal_side / 2, self.goal_side / 2, 2)
        return g


#: The arms, by ``--robot`` name.  The iiwa's fields are exactly those the experiments used before this table.
ARMS: Mapping[str, Arm] = {
    "kuka_iiwa": Arm("kuka_iiwa", "KUKA iiwa", "ee", tuple(float(v) for v in scen.HOME_Q),
                     tuple(float(v) for v in scen.OBJECTS["bottle"]), float(scen.AREA), "lbr_iiwa_link_7",
                     demonstrations=True, preset="kuka_iiwa"),
    "ur5": Arm("ur5", "Universal Robots UR5", "tool0", (0.0, -1.2, 1.5, -1.9, -1.57, 0.0),
               (0.50, 0.25, 0.40), 0.15, "wrist_3_link", demonstrations=False,
               urdf="ur_description/urdf/ur5_robot.urdf"),
    "panda": Arm("panda", "Franka Panda", "panda_hand_tcp", (0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8, 0.02, 0.02),
                 (0.40, 0.20, 0.35), 0.15, "panda_link7", demonstrations=False,
                 urdf="panda_description/urdf/panda.urdf"),
}


def arm(name: str) -> Arm:
    """The arm called ``name`` (:class:`UnknownNameError` listing the known ones)."""
    try:
        return ARMS[name]
    except (KeyError, TypeError):
        raise UnknownNameError("robot", name, list(ARMS)) from None


@lru_cache(maxsize=8)
def _load(name: str, inertia_scale: float) -> Any:
    a = ARMS[name]
    if a.preset is not None:
        return robots.load(a.preset) if inertia_scale == 1.0 else robots.load(a.preset, inertia_scale=inertia_scale)
    return robots.from_urdf(robots.example_robot_data_file(a.urdf), package_dirs=[robots.example_robot_data_share()],
                            inertia_scale=inertia_scale)


__all__ = ["ARMS", "Arm", "arm"]
