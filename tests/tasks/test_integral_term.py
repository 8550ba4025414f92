"""The PD tasks' integral term: off it changes nothing, on it integrates the error as stated, and it removes
the steady-state error that a wrong model leaves."""

from __future__ import annotations

import numpy as np
import pytest

import robots
from tasks import CoMPDTask, ExpertPDTask, PosturePrior
from wbc.controller import WholeBodyController
from wbc.errors import InputError
from wbc.loop import run

Q0 = np.array([0.0, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0])


@pytest.fixture(scope="module")
def iiwa():
    return robots.load("kuka_iiwa")


def test_with_ki_zero_the_task_is_the_pd_bit_for_bit(iiwa):
    rng = np.random.default_rng(0)
    target = [0.4, 0.1, 0.6]
    plain = ExpertPDTask(iiwa, "ee", target=target, kp=[50.0, 60.0, 70.0], cov=1e-3)
    zero = ExpertPDTask(iiwa, "ee", target=target, kp=[50.0, 60.0, 70.0], cov=1e-3, ki=0.0, integral_max=1.0)
    for k in range(5):
        q, qd = iiwa.random_configuration(rng), rng.normal(size=7)
        a, b = plain.constraint(iiwa, q, qd, 0.01 * k), zero.constraint(iiwa, q, qd, 0.01 * k)
        np.testing.assert_array_equal(a.b, b.b)
        np.testing.assert_array_equal(a.A, b.A)
        x, J, drift = plain.coordinates.terms(iiwa, q, qd)
        ref = np.diag(plain.kp) * (np.asarray(target) - x) + np.diag(plain.kd) * (-J @ qd) - drift
        np.testing.assert_array_equal(a.b, ref)
    np.testing.assert_array_equal(zero.integral, 0.0)


def test_the_integral_is_the_sum_of_the_errors_times_the_step(iiwa):
    task = ExpertPDTask(iiwa, "ee", target=[0.4, 0.1, 0.6], kp=100.0, ki=50.0)
    plain = ExpertPDTask(iiwa, "ee", target=[0.4, 0.1, 0.6], kp=100.0)
    q, qd = Q0, np.zeros(7)
    e = np.array([0.4, 0.1, 0.6]) - iiwa.frame_position(q, "ee")
    dt = 2e-3
    for k, t in enumerate([0.0, dt, 2 * dt, 3 * dt]):
        b = task.constraint(iiwa, q, qd, t).b
        np.testing.assert_allclose(task.integral, k * dt * e, rtol=1e-15, atol=1e-18)
        np.testing.assert_allclose(b - plain.constraint(iiwa, q, qd, t).b, 50.0 * k * dt * e, rtol=1e-12, atol=1e-15)
    task.constraint(iiwa, q, qd, 3 * dt)  # the same time again: nothing more is integrated
    np.testing.assert_allclose(task.integral, 3 * dt * e, rtol=1e-15)
    task.constraint(iiwa, q, qd, 0.0)  # time went back: a new run
    np.testing.assert_array_equal(task.integral, 0.0)
    task.constraint(iiwa, q, qd, dt)
    task.reset_integral()
    np.testing.assert_array_equal(task.integral, 0.0)


def test_anti_windup_holds_the_integral_acceleration_at_its_bound(iiwa):
    task = ExpertPDTask(iiwa, "ee", target=[2.0, 2.0, 2.0], kp=100.0, ki=100.0, integral_max=[0.5, 1.0, 2.0])
    for k in range(2000):
        task.constraint(iiwa, Q0, np.zeros(7), 1e-3 * k)
    np.testing.assert_allclose(100.0 * np.abs(task.integral), [0.5, 1.0, 2.0], rtol=1e-12)


def test_bad_integral_gains_are_refused(iiwa):
    with pytest.raises(InputError, match=r"ki < kp·kd = \[2000.0"):
        ExpertPDTask(iiwa, "ee", target=[0, 0, 1], kp=100.0, ki=2000.0)  # kd = 2 √kp = 20
    with pytest.raises(InputError, match="must not be negative"):
        ExpertPDTask(iiwa, "ee", target=[0, 0, 1], ki=-1.0)
    with pytest.raises(InputError, match="diagonal"):
        ExpertPDTask(iiwa, "ee", target=[0, 0, 1], ki=np.ones((3, 3)))
    with pytest.raises(InputError, match="integral_max"):
        ExpertPDTask(iiwa, "ee", target=[0, 0, 1], ki=10.0, integral_max=0.0)
    with pytest.raises(InputError, match="diagonal kp and kd"):
        ExpertPDTask(iiwa, "ee", target=[0, 0, 1], kp=np.array([[100, 1, 0], [1, 100, 0], [0, 0, 100.0]]), kd=20.0,
                     ki=10.0)
    assert CoMPDTask(target=[0, 0, 0.5], ki=10.0).ki.tolist() == [10.0, 10.0, 10.0]


def _reach_error(true, scale: float, ki: float) -> float:
    """A reach 17 cm away on the iiwa in pybullet at 1 kHz, the controller's model with masses and inertias
    ``scale`` times the plant's; the end-effector's distance to the target after 3 s (m), on the true state."""
    model = robots.load("kuka_iiwa", inertia_scale=scale)
    target = true.frame_position(Q0, "ee") + np.array([0.1, 0.1, -0.1])
    ee = ExpertPDTask(model, "ee", target=target, kp=100.0, cov=1e-4, ki=ki)
    ctrl = WholeBodyController(model, PosturePrior(Q0, kp=4.0, cov=1.0), [ee], "bayes")
    with robots.BulletPlant(true) as plant:
        r = run(ctrl, plant, Q0, None, 3.0)
        assert r.ok
        return float(np.linalg.norm(true.frame_position(plant.q, "ee") - target))


@pytest.mark.parametrize("scale", [0.8, 1.2])
def test_the_integral_term_removes_the_steady_state_error_of_a_20_percent_mass_error(iiwa, scale):
    without = _reach_error(iiwa, scale, ki=0.0)
    with_ki = _reach_error(iiwa, scale, ki=400.0)
    assert without > 0.015  # 2.8 cm (0.8) and 2.0 cm (1.2) measured: the PD alone cannot remove it
    assert with_ki < 1e-3  # 0.16 mm and 0.08 mm measured
