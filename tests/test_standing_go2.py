"""Nothing iCub-specific: the Go2 quadruped stands on four point feet on pybullet's floor under our torque
controller at 1 kHz and moves its centre of mass; planned and simulated vertical forces agree."""

from __future__ import annotations

import numpy as np

import robots
from robots.plant import Floor
from robots.presets import GO2_FEET, go2_standing_configuration
from tasks import CoMPDTask, PosturePrior
from wbc.contacts import PointContact
from wbc.controller import WholeBodyController
from wbc.loop import Observer, run


class Forces(Observer):
    def __init__(self, plant):
        self.plant, self.planned, self.simulated = plant, [], []

    def state(self, k, t, q, qd):
        if k > 0:
            self.simulated.append(sum(c.force[2] for c in self.plant.contact_forces().values()))

    def step(self, k, step, q, qd):
        self.planned.append(sum(step.normal_forces.values()))


def test_go2_stands_on_point_feet_and_moves_its_com():
    """1 s: the CoM asked 3 cm forward and 2 cm down. Measured: planned and simulated Σ f_z within 1.5 % of m g
    after 100 ms (the feet are spheres: pybullet's contact point is 2.3 cm below the foot frame our contact
    holds), the CoM within 3 mm of its target."""
    robot = robots.load("go2")
    with robots.BulletPlant(robot, dt=1e-3, floor=Floor(friction=0.8)) as plant:
        q0 = plant.place_on_floor(go2_standing_configuration(robot), clearance=0.0)
        feet = [PointContact(f, mu=0.8) for f in GO2_FEET]
        target = robot.com_position(q0) + [0.03, 0.0, -0.02]
        ctl = WholeBodyController(robot, PosturePrior(q0, kp=10.0), [CoMPDTask(target, kp=30.0, cov=1e-4)], "bayes",
                                  contacts=feet)
        obs = Forces(plant)
        out = run(ctl, plant, q0, None, 1.0, observers=[obs])
    assert out.ok, out.reason
    mg = robot.total_mass * 9.81
    planned, sim = np.array(obs.planned[100:]), np.array(obs.simulated[100:])
    assert np.abs(planned - sim).max() < 0.03 * mg
    assert np.linalg.norm(robot.com_position(out.q) - target) < 0.005
