"""The floating-base iCub stands on pybullet's floor under our torque controller at 1 kHz, judged on what the
plant did: the run completes with every limit held, the base stays put, and the vertical forces pybullet computed
at the soles are the ones the controller planned. Both contact formulations."""

from __future__ import annotations

import numpy as np
import pytest

import robots
from robots.plant import Floor
from robots.presets import icub_standing_configuration
from tasks import CoMPDTask, PosturePrior
from wbc.contacts import SurfaceContact
from wbc.controller import WholeBodyController
from wbc.loop import Observer, run

#: the sole collision box's bottom face in the sole frames (16 × 7.2 cm, 2.65 cm ahead, 0.5 cm out, 10.5 mm down)
SOLE_CENTRE = {"left": (0.0265, 0.005, -0.0105), "right": (0.0265, -0.005, -0.0105)}


@pytest.fixture(scope="module")
def icub():
    base = robots.load("icub", floating_base=True)
    frames = {"left_sole_centre": ("l_sole", SOLE_CENTRE["left"]), "right_sole_centre": ("r_sole", SOLE_CENTRE["right"])}
    return robots.from_urdf(base.urdf_path, fixed_base=False, frames=frames, package_dirs=base.package_dirs,
                            limit_overrides=robots.limit_tables.ICUB_LIMITS, name="icub_floating")


class Forces(Observer):
    """Planned (controller) and simulated (pybullet) total vertical force at every step."""

    def __init__(self, plant):
        self.plant, self.planned, self.simulated, self.com = plant, [], [], []

    def state(self, k, t, q, qd):
        if k > 0:
            self.simulated.append(sum(c.force[2] for c in self.plant.contact_forces().values()))

    def step(self, k, step, q, qd):
        self.planned.append(sum(step.normal_forces.values()))
        self.com.append(step.robot.com_position(q))


@pytest.mark.parametrize("solver, form", [("bayes", "two_stage"), ("qp", "joint")])
def test_stands_and_shifts_its_weight(icub, solver, form):
    """0.6 s: the CoM asked 2 cm towards the left foot. Planned and simulated vertical forces agree to 1 % of
    m g once pybullet has settled the contacts (after 100 ms: the first steps differ by up to 6 % of m g, measured,
    as the solver's contact points form; from 80 ms on by < 0.5 N); the CoM gets there; the soles do not slide."""
    with robots.BulletPlant(icub, dt=1e-3, floor=Floor(friction=0.8)) as plant:
        q0 = plant.place_on_floor(icub_standing_configuration(icub), clearance=0.0)
        feet = [SurfaceContact(f"{s}_sole_centre", mu=0.8, length=0.16, width=0.072) for s in ("left", "right")]
        target = icub.com_position(q0) + [0.0, 0.02, 0.0]
        ctl = WholeBodyController(icub, PosturePrior(q0, kp=10.0), [CoMPDTask(target, kp=30.0, cov=1e-4)], solver,
                                  contacts=feet, contact_formulation=form)
        obs = Forces(plant)
        feet0 = [icub.frame_position(q0, c.frame) for c in feet]
        out = run(ctl, plant, q0, None, 0.6, observers=[obs])
        assert out.ok, out.reason
        mg = icub.total_mass * 9.81
        planned, sim = np.array(obs.planned[100:]), np.array(obs.simulated[100:])
        assert np.abs(planned - sim).max() < 0.01 * mg, np.abs(planned - sim).max() / mg
        assert abs(obs.com[-1][1] - target[1]) < 0.005
        for c, p0 in zip(feet, feet0):
            assert np.linalg.norm(icub.frame_position(out.q, c.frame) - p0) < 1e-3
