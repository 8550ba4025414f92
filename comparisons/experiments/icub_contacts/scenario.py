"""The scenario's fixed parts: the nine combinations, the paper's Table II, the robot, the posture prior, the settings."""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import lru_cache
from typing import Any

import numpy as np

import robots
from tasks import PosturePrior

from ...demos import icub_reaching as scen
from ...settings import PlantKind, Settings, ShrinkageTarget

CONTACTS = tuple(scen.CONTACTS)   # blue, green, red
OBJECTS = tuple(scen.OBJECTS)     # marker, ball, cake
COMBOS = tuple((c, o) for c in CONTACTS for o in OBJECTS)
SIDES = ("left", "right")
#: Table II of the paper: (left mean, left std, right mean, right std), cm
PAPER = {
    ("blue", "marker"): (2.38, 0.91, 3.09, 1.22), ("blue", "ball"): (2.34, 0.96, 3.18, 1.10),
    ("blue", "cake"): (2.05, 0.71, 3.56, 1.45), ("green", "marker"): (2.21, 0.64, 1.70, 0.81),
    ("green", "ball"): (2.47, 0.89, 2.28, 1.26), ("green", "cake"): (2.97, 0.84, 3.85, 1.02),
    ("red", "marker"): (3.67, 0.76, 2.89, 1.66), ("red", "ball"): (2.82, 0.75, 2.43, 1.13),
    ("red", "cake"): (3.31, 1.26, 4.23, 1.62),
}


def combo_key(contact: str, obj: str) -> str:
    """``"blue-marker"``: the key of a combination in the JSON."""
    return f"{contact}-{obj}"


KEYS = tuple(combo_key(*c) for c in COMBOS)


@dataclass(frozen=True)
class PriorStd:
    """The posture prior's standard deviations, rad/s²: legs and neck ``held``, torso and arms ``free``."""

    held: float = 0.1
    free: float = 100.0


@dataclass(frozen=True)
class ICubContactsSettings(Settings):
    """``icub-contacts``: ``trials`` reproductions of the nine combinations, each from ``demos`` freshly drawn
    single-arm demonstrations per task (recorded every ``record_dt`` s from an IK loop at ``ik_dt`` s);
    hand ProMPs with ``n_basis`` basis functions, the joint ProMP prior with ``joint_n_basis``, Σ_w shrunk
    by ``shrinkage`` towards ``shrinkage_target``; ``plant`` at ``dt`` s, robust tracking if ``robust``,
    a path point every ``record_every`` steps; posture prior PD ``prior_kp`` (1/s²) with ``prior_std``;
    the cases ``strict``, ``alone``, ``joint_prior`` and the order ones if their flag is set;
    ``ablation_prior_free`` (rad/s², None: off): σ_free of the ``tight_prior`` case."""

    plant: PlantKind = "kinematic"
    robust: bool = True
    shrinkage: float = 0.5
    shrinkage_target: ShrinkageTarget = "diagonal"
    prior_kp: float = 10.0
    prior_std: PriorStd = PriorStd()
    strict_case: bool = True
    alone_case: bool = True
    ablation_prior_free: float | None = 10.0
    joint_prior_case: bool = True
    order_case: bool = True
    demos: int = 10
    n_basis: int = 20
    joint_n_basis: int = 20
    dt: float = 0.005
    record_dt: float = 0.01
    ik_dt: float = 0.002
    record_every: int = 10

    positive = ("ablation_prior_free", "demos", "n_basis", "joint_n_basis", "dt", "record_dt", "ik_dt",
                "record_every")


FULL = ICubContactsSettings(trials=10)
SMOKE = replace(FULL, trials=1, demos=5, joint_n_basis=8, dt=0.01, record_dt=0.02, ik_dt=0.005, record_every=5,
                order_case=False)


@lru_cache(maxsize=1)
def icub() -> Any:
    """The iCub, root fixed (loaded once per process)."""
    return robots.load("icub")


def posture_prior(robot: Any, settings: ICubContactsSettings, free: float | None = None) -> PosturePrior:
    """PD towards the home posture (``prior_kp``), σ ``prior_std.held`` on legs and neck and ``free``
    (default ``prior_std.free``) on the torso and both arms, rad/s²."""
    free = settings.prior_std.free if free is None else free
    std = np.full(robot.nv, settings.prior_std.held)
    std[scen.torso_joints(robot) + scen.arm_joints(robot, "left") + scen.arm_joints(robot, "right")] = free
    return PosturePrior(scen.home_posture(robot), kp=settings.prior_kp, cov=np.diag(std**2), name="posture")
