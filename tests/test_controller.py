"""The controller and the loop: tasks → solver → q̈ → torques (Eq. 14) in the plant."""

import numpy as np
import pytest

import robots
from tasks import ExpertPDTask, FunctionTask, PosturePrior
from wbc import Gaussian, make_solver
from wbc.controller import WholeBodyController
from wbc.errors import ConfigError
from wbc.loop import run


@pytest.fixture(scope="module")
def planar7():
    return robots.load("planar7")


def q_start(robot):
    return np.full(robot.nv, 0.3)


def reaching_controller(robot, solver="bayes", target=(2.0, 3.0, 0.0), kp=25.0, **kw):
    prior = PosturePrior(q_start(robot), kp=1.0, kd=2.0, cov=10.0)
    ee = ExpertPDTask(robot, "ee", target=list(target)[:2], kp=kp, kd=2 * np.sqrt(kp), cov=1e-4, coords="xy")
    return WholeBodyController(robot, prior, [ee], solver, **kw), ee


@pytest.mark.parametrize("solver", ["bayes", "strict", "damped"])
def test_reaching_in_the_kinematic_plant(planar7, solver):
    ctrl, ee = reaching_controller(planar7, solver)
    plant = robots.KinematicPlant(planar7, dt=1e-3)
    rec = robots.Recorder()
    out = run(ctrl, plant, q_start(planar7), None, 3.0, rec, mode="acceleration")
    assert out.ok, out.reason
    err = np.linalg.norm(ee.error(planar7, out.q, out.qd, out.t_end))
    assert err < 1e-3
    data = rec.arrays()
    assert data["q"].shape == (3000, 7) and "task_error/ee_expert" in data


def test_torque_controlled_reaching_in_pybullet(planar7):
    ctrl, ee = reaching_controller(planar7, "bayes")
    with robots.BulletPlant(planar7, dt=1e-3) as plant:
        out = run(ctrl, plant, q_start(planar7), None, 3.0, None, mode="torque")
    assert out.ok, out.reason
    assert np.linalg.norm(ee.error(planar7, out.q, out.qd, out.t_end)) < 2e-3


def test_kinematic_and_torque_modes_agree(planar7):
    """The same controller in both plants: end-effector paths within 1 mm.

    pybullet's semi-implicit Euler leads the exact integration by dt/2 · ẋ
    (0.5 mm per m/s at 1 kHz), so the movement is a moderate one: a 2.3 m
    reach with ωn = 2 rad/s peaks at about 1.8 m/s.
    """
    paths = []
    for Plant, mode in [(robots.KinematicPlant, "acceleration"), (robots.BulletPlant, "torque")]:
        ctrl, _ = reaching_controller(planar7, "bayes", kp=4.0)
        rec = robots.Recorder()
        plant = Plant(planar7, dt=1e-3)
        out = run(ctrl, plant, q_start(planar7), None, 1.0, rec, mode=mode)
        plant.close()
        assert out.ok, out.reason
        qs = rec.arrays()["q"]
        paths.append(np.array([planar7.frame_position(q, "ee") for q in qs[::10]]))
    speed = np.linalg.norm(np.diff(paths[0], axis=0), axis=1).max() / 0.01
    assert 0.5 < speed < 2.0
    assert np.abs(paths[0] - paths[1]).max() < 1e-3


def test_torque_is_inverse_dynamics_of_the_commanded_acceleration(planar7):
    ctrl, _ = reaching_controller(planar7, "bayes")
    q = q_start(planar7)
    qd = np.linspace(-0.2, 0.2, 7)
    step = ctrl.step(q, qd, 0.0)
    np.testing.assert_allclose(step.u, planar7.inverse_dynamics(q, qd, step.qdd), atol=1e-9)
    M = planar7.mass_matrix(q)
    np.testing.assert_allclose(step.u_cov, M @ step.result.cov @ M.T)


def test_mass_weighted_prior_with_a_hard_task_is_the_dynamically_consistent_inverse(planar7):
    """Appendix / Sec. IV-A: Σq = M⁻¹ with Σx → 0 is strict weighting='mass'."""
    prior = PosturePrior(q_start(planar7), kp=1.0, kd=2.0)
    ee = ExpertPDTask(planar7, "ee", target=[2.0, 3.0], kp=25.0, cov=0.0, coords="xy")
    q, qd = q_start(planar7), np.zeros(7)
    a = WholeBodyController(planar7, prior, [ee], "bayes", prior_covariance="mass").step(q, qd, 0.0)
    b = WholeBodyController(planar7, prior, [ee], make_solver("strict", weighting="mass")).step(q, qd, 0.0)
    np.testing.assert_allclose(a.qdd, b.qdd, atol=1e-8)


def test_a_fault_mid_rollout_stops_cleanly_and_keeps_the_recording(planar7):
    def breaks_at_50ms(robot, q, qd, t):
        A = np.zeros((1, robot.nv))
        A[0, 0] = 1.0
        return A, [np.nan if t >= 0.05 else 0.0], [[1.0]]

    prior = PosturePrior(q_start(planar7), kp=1.0)
    ctrl = WholeBodyController(planar7, prior, [FunctionTask("flaky", breaks_at_50ms)], "bayes")
    rec = robots.Recorder()
    out = run(ctrl, robots.KinematicPlant(planar7, dt=1e-3), q_start(planar7), None, 1.0, rec, mode="acceleration")
    assert not out.ok
    assert "flaky" in out.reason and "NaN" in out.reason and "t = 0.05" in out.reason
    assert len(rec) == out.steps == 50


def test_controller_configuration_errors(planar7):
    prior = PosturePrior(q_start(planar7))
    ee = ExpertPDTask(planar7, "ee", target=[2.0, 3.0], coords="xy")
    from tasks import JointLimits

    with pytest.raises(ConfigError, match="limits need a backend"):
        WholeBodyController(planar7, prior, [ee], "bayes", limits=JointLimits(dt=1e-3))
    with pytest.raises(ConfigError, match="unique"):
        WholeBodyController(planar7, prior, [ee, ee], "bayes")
    with pytest.raises(ConfigError, match="unknown solver"):
        WholeBodyController(planar7, prior, [ee], "newton")
    ctrl = WholeBodyController(planar7, prior, [ee], "bayes")
    from wbc.errors import ShapeError

    with pytest.raises(ShapeError, match="q must have 7"):
        ctrl.step(np.zeros(6), np.zeros(7), 0.0)
