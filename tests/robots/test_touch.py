"""A contact switched on by touch: the iiwa's tool comes down on a solid box; when pybullet reports the touch the
point contact goes on, and from then the tool stays where it touched."""

from __future__ import annotations

import numpy as np
import pytest

import robots
from robots.touch import TouchSwitch
from tasks import ExpertPDTask, PosturePrior
from wbc.contacts import PointContact
from wbc.controller import WholeBodyController
from wbc.errors import InputError
from wbc.loop import Observer, run


class Path(Observer):
    def __init__(self, robot):
        self.robot, self.t, self.z = robot, [], []

    def state(self, k, t, q, qd):
        self.t.append(t)
        self.z.append(self.robot.frame_position(q, "ee")[2])


def test_the_tool_touches_the_box_and_stays():
    arm = robots.load("kuka_iiwa")
    q0 = np.array([0.0, 0.6, 0.0, -1.2, 0.0, 0.9, 0.0])
    x0 = arm.frame_position(q0, "ee")
    with robots.BulletPlant(arm, dt=1e-3) as plant:
        top = x0[2] - 0.05
        plant.add_box((x0[0], x0[1], top - 0.05), (0.1, 0.1, 0.05), solid=True, friction=0.8)
        tool = PointContact("ee", mu=0.8, active=False)
        task = ExpertPDTask(arm, "ee", x0 - [0.0, 0.0, 0.10], kp=30.0, cov=1e-3)  # 5 cm into the box
        ctl = WholeBodyController(arm, PosturePrior(q0, kp=5.0), [task], "bayes", contacts=[tool])
        switch = TouchSwitch(plant, tool, link="ee", on_force=1.0, allow_off=False)
        path = Path(arm)
        out = run(ctl, plant, q0, None, 1.0, observers=[switch, path])
    assert out.ok, out.reason
    assert [e[1] for e in switch.events] == ["on"]
    t_on = switch.events[0][0]
    assert 0.05 < t_on < 0.8
    t = np.array(path.t)
    z = np.array(path.z)[t >= t_on]
    # the tool arrives moving and pybullet's contact gives a little: it sinks 3 mm after the touch (measured),
    # then the contact's constraint holds it
    assert z.max() - z.min() < 5e-3
    late = np.array(path.z)[t >= t_on + 0.3]
    assert late.max() - late.min() < 5e-4
    assert abs(z[-1] - top) < 0.02  # the tool's frame sits at the box top, within the tool's geometry


def test_touch_switch_needs_a_plant_with_contact_forces():
    arm = robots.load("kuka_iiwa")
    with robots.KinematicPlant(arm) as plant, pytest.raises(InputError, match="contact forces"):
        TouchSwitch(plant, PointContact("ee", mu=0.5), link="ee")


def test_a_contact_that_starts_on_is_switched_off_when_nothing_touches():
    """The tool's contact given active, the tool in the air: at the first reading (k = 1) the plant reports no
    force and the switch turns the contact off (it stayed on: only a contact the switch had turned on could go off)."""
    arm = robots.load("kuka_iiwa")
    q0 = np.array([0.0, 0.6, 0.0, -1.2, 0.0, 0.9, 0.0])
    with robots.BulletPlant(arm, dt=1e-3) as plant:
        tool = PointContact("ee", mu=0.8, active=True)
        ctl = WholeBodyController(arm, PosturePrior(q0, kp=5.0), [], "bayes", contacts=[tool])
        switch = TouchSwitch(plant, tool, link="ee")
        out = run(ctl, plant, q0, None, 0.005, observers=[switch])
    assert out.ok, out.reason
    assert switch.events == [(pytest.approx(1e-3), "off")] and not tool.active


def test_touch_switch_refuses_bad_arguments_by_name():
    arm = robots.load("kuka_iiwa")
    with robots.BulletPlant(arm, dt=1e-3) as plant:
        with pytest.raises(InputError, match="on_force"):
            TouchSwitch(plant, PointContact("ee", mu=0.5), link="ee", on_force="2")
        with pytest.raises(InputError, match="Contact"):
            TouchSwitch(plant, "ee", link="ee")


def test_the_plants_normal_forces_are_the_sums_of_its_contact_points_to_the_bit():
    """``normal_forces()`` (what the switch reads each step) equals ``sum(p.normal_force for p in points)`` of
    ``contact_forces()`` for every touching link, whichever is read first after a step."""
    arm = robots.load("kuka_iiwa")
    q0 = np.array([0.0, 0.6, 0.0, -1.2, 0.0, 0.9, 0.0])
    x0 = arm.frame_position(q0, "ee")

    class Compare(Observer):
        def __init__(self, plant):
            self.plant, self.touching = plant, 0

        def state(self, k, t, q, qd):
            # on odd steps the plant's own reading comes first (pybullet's points, summed without the points);
            # on every step the world's direct sum is compared too, so each step tests the summation itself
            first = self.plant.normal_forces() if k % 2 else None
            sums = {n: sum(p.normal_force for p in lc.points) for n, lc in self.plant.contact_forces().items()}
            assert self.plant.world.normal_forces() == sums
            assert (first if first is not None else self.plant.normal_forces()) == sums
            self.touching += bool(sums)

    with robots.BulletPlant(arm, dt=1e-3) as plant:
        assert plant.normal_forces() == {}
        plant.add_box((x0[0], x0[1], x0[2] - 0.1), (0.1, 0.1, 0.05), solid=True, friction=0.8)
        task = ExpertPDTask(arm, "ee", x0 - [0.0, 0.0, 0.10], kp=30.0, cov=1e-3)
        ctl = WholeBodyController(arm, PosturePrior(q0, kp=5.0), [task], "bayes")
        watch = Compare(plant)
        run(ctl, plant, q0, None, 0.6, observers=[watch])
    assert watch.touching > 100  # the tool rested on the box for most of the run
