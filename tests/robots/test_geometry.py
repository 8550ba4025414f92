"""Distance queries between the robot and obstacles, in both plants."""

from __future__ import annotations

import math

import numpy as np
import pytest

import robots
from robots import BulletPlant, KinematicPlant
from wbc.errors import InputError, UnknownNameError

#: Bullet keeps a collision margin around convex shapes (measured 1 mm).
TOL = 2e-3


@pytest.fixture(scope="module")
def arm():
    return robots.load("planar7")


@pytest.mark.parametrize("cls", [KinematicPlant, BulletPlant])
def test_sphere_distance_to_the_straight_arm(arm, cls):
    with cls(arm) as p:
        p.reset(np.zeros(7))  # along +x, link cylinders of radius 5 cm
        s = p.add_sphere([2.5, 1.0, 0.0], 0.2)
        assert p.min_distance(s, 2.0) == pytest.approx(1.0 - 0.05 - 0.2, abs=TOL)
        per_link = p.link_distances(s, 2.0)
        assert min(per_link, key=per_link.get) == "link_3"
        assert per_link["link_3"] == pytest.approx(0.75, abs=TOL)
        assert per_link["link_2"] == pytest.approx(math.hypot(0.5, 0.95) - 0.2, abs=TOL)
        assert p.min_distance(s, 2.0, link="link_1") == pytest.approx(per_link["link_1"], abs=1e-9)
        assert p.min_distance(s, 0.5) == math.inf  # nothing within 0.5 m


def test_kinematic_plant_queries_follow_its_configuration(arm):
    with KinematicPlant(arm) as p:
        p.reset(np.zeros(7))
        box = p.add_box([3.0, 2.0, 0.0], [0.5, 0.5, 0.5])
        far = p.min_distance(box, 5.0)
        assert far == pytest.approx(2.0 - 0.5 - 0.05, abs=TOL)
        # rotate the whole arm by 45°: its axis y = x grazes the box corner (2.5, 2.5)
        p.reset(np.array([math.pi / 4, 0, 0, 0, 0, 0, 0]))
        d = p.min_distance(box, 5.0)
        assert d == pytest.approx(-0.05, abs=TOL)
        # same query in the dynamic plant at the same configuration
        with BulletPlant(arm) as b:
            b.reset(p.q)
            box_b = b.add_box([3.0, 2.0, 0.0], [0.5, 0.5, 0.5])
            assert b.min_distance(box_b, 5.0) == pytest.approx(d, abs=1e-9)


def test_penetration_is_negative(arm):
    with KinematicPlant(arm) as p:
        p.reset(np.zeros(7))
        s = p.add_sphere([4.0, 0.1, 0.0], 0.2)
        assert p.min_distance(s, 1.0) == pytest.approx(0.1 - 0.2 - 0.05, abs=TOL)


def test_ghost_obstacles_do_not_touch_the_dynamics(arm):
    """A ghost sphere in the arm's path changes nothing; a solid one stops it."""
    finals = {}
    for solid in (None, False, True):
        with BulletPlant(robots.load("planar7", gravity=(0, 0, 0))) as p:
            p.reset(np.zeros(7))
            s = p.add_sphere([0.9, 0.5, 0.0], 0.2, solid=bool(solid)) if solid is not None else None
            closest = math.inf
            for _ in range(400):  # link_1 sweeps up through the sphere
                p.step_torque(np.r_[50.0, np.zeros(6)])
                if s is not None:
                    closest = min(closest, p.min_distance(s, 1.0))
            finals[solid] = p.q.copy()
            if solid is False:
                assert closest < -0.1  # went right through it
            if solid is True:
                assert closest > -0.01  # stopped at its surface
    np.testing.assert_array_equal(finals[False], finals[None])
    assert np.abs(finals[True] - finals[None]).max() > 1e-2


def test_obstacle_errors(arm):
    with KinematicPlant(arm) as p:
        with pytest.raises(UnknownNameError, match="obstacle id"):
            p.min_distance(12345)
        with pytest.raises(InputError, match="radius"):
            p.add_sphere([0, 0, 0], -1.0)
        with pytest.raises(InputError, match="half_extents"):
            p.add_box([0, 0, 0], [0.1, 0.0, 0.1])
        s = p.add_sphere([0, 0, 1], 0.1)
        with pytest.raises(UnknownNameError, match="pybullet link"):
            p.min_distance(s, 1.0, link="hand")
        p.remove_obstacle(s)
        with pytest.raises(UnknownNameError):
            p.min_distance(s)


REACH = {"planar7": "ee", "planar_two_arm": "left_ee", "kuka_iiwa": "ee", "icub": "r_hand"}


def test_distance_queries_on_every_robot(robot, rng):
    """A sphere 15 cm above the end-effector origin is seen by the links around it
    (the iCub and the iiwa use their collision meshes)."""
    with KinematicPlant(robot) as p:
        q = robot.random_configuration(rng, margin=0.3)
        p.reset(q)
        c = robot.frame_position(q, REACH[robot.name])
        s = p.add_sphere(c + np.array([0.0, 0.0, 0.15]), 0.05)
        d = p.link_distances(s, 0.3)
        assert d and min(d.values()) == pytest.approx(p.min_distance(s, 0.3))
        assert -0.05 < p.min_distance(s, 0.3) < 0.1 + 1e-3
        assert p.min_distance(s, 0.3) < p.min_distance(p.add_sphere(c + [0.0, 0.0, 0.25], 0.05), 0.3)


def test_obstacle_distances_cover_every_obstacle(arm):
    with KinematicPlant(arm) as p:
        p.reset(np.zeros(7))
        a = p.add_sphere([2.5, 1.0, 0.0], 0.2)
        b = p.add_box([0.0, 5.0, 0.0], [0.1, 0.1, 0.1])
        d = p.obstacle_distances(2.0)
        assert set(d) == {a, b}
        assert d[a] == pytest.approx(0.75, abs=TOL) and d[b] == math.inf
