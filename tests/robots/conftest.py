"""Shared fixtures: the four preset robots (loaded once per session)."""

from __future__ import annotations

import numpy as np
import pytest

import robots

ROBOTS = ("planar7", "planar_two_arm", "kuka_iiwa", "icub")

#: Frames checked on each robot.
FRAMES = {
    "planar7": ("ee", "link_4"),
    "planar_two_arm": ("hip", "left_ee", "right_ee"),
    "kuka_iiwa": ("ee", "lbr_iiwa_link_4"),
    "icub": ("left_hand", "right_hand", "torso", "left_foot", "r_sole", "head"),
}


@pytest.fixture(scope="session")
def robot_cache():
    return {}


@pytest.fixture(params=ROBOTS)
def robot(request, robot_cache):
    name = request.param
    if name not in robot_cache:
        robot_cache[name] = robots.load(name)
    return robot_cache[name]


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
