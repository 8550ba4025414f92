"""robots.faults: each fault does to the plant what its physics says, reproducibly, in the stated order."""

from __future__ import annotations

import numpy as np
import pytest

import robots
from robots.faults import ActuatorNoise, Delay, Fault, Kick, Push, SensorNoise, TorqueLimit, with_faults
from wbc.errors import InputError, UnknownNameError

Q0 = np.array([0.3, 0.5, -0.2, -1.2, 0.1, 0.8, 0.0])
LINK = "lbr_iiwa_link_5"


@pytest.fixture(scope="module")
def iiwa():
    return robots.load("kuka_iiwa")


def _point_jacobian_fd(robot, q, link, offset, h=1e-7):
    """Jacobian of the world point ``o + R offset`` of ``link`` by central differences."""
    def p(q):
        return robot.frame_position(q, link) + robot.frame_rotation(q, link) @ offset
    J = np.zeros((3, robot.nv))
    for i in range(robot.nv):
        e = np.zeros(robot.nv)
        e[i] = h
        J[:, i] = (p(q + e) - p(q - e)) / (2 * h)
    return J


def test_a_push_on_the_kinematic_plant_adds_M_inverse_J_transpose_F_to_the_acceleration(iiwa):
    f, tau, offset = np.array([30.0, -20.0, 10.0]), np.array([0.0, 2.0, -1.0]), np.array([0.02, 0.0, 0.05])
    qd0 = np.linspace(-0.5, 0.5, 7)
    u = iiwa.gravity_torques(Q0)
    plain = robots.KinematicPlant(iiwa)
    plain.reset(Q0, qd0)
    plain.step_torque(u)
    pushed = with_faults(robots.KinematicPlant(iiwa), Push(LINK, f, t0=0.0, duration=1e-3, torque=tau, offset=offset))
    pushed.reset(Q0, qd0)
    pushed.step_torque(u)
    J = iiwa.frame_jacobian(Q0, LINK)
    Jp = _point_jacobian_fd(iiwa, Q0, LINK, offset)
    expected = np.linalg.solve(iiwa.mass_matrix(Q0), Jp.T @ f + J[3:].T @ tau)
    np.testing.assert_allclose(pushed.qdd - plain.qdd, expected, rtol=1e-6, atol=1e-8)
    # the wrench is not a torque of the actuators: the applied torque is the command
    np.testing.assert_array_equal(pushed.u, u)


def test_a_push_in_pybullet_matches_the_pinocchio_prediction(iiwa):
    """One step: pybullet's semi-implicit Euler gives q̇₁ − q̇₁(no push) = dt M⁻¹ (J_pᵀ f + J_ωᵀ τ) exactly (to its
    float precision); over a 50 ms window the velocity change matches the exact (kinematic-plant) integration of
    the same pushed dynamics to 2 % (the difference is pybullet's integrator, O(dt))."""
    f, tau = np.array([40.0, 25.0, -30.0]), np.array([1.0, -2.0, 0.5])
    dt = 1e-3
    out = {}
    for name, faults in (("plain", ()), ("pushed", (Push(LINK, f, t0=0.0, duration=dt, torque=tau),))):
        with with_faults(robots.BulletPlant(iiwa), *faults) as plant:
            plant.reset(Q0)
            plant.step_torque(iiwa.gravity_torques(Q0))
            out[name] = plant.qd.copy()
    J = iiwa.frame_jacobian(Q0, LINK)
    expected = dt * np.linalg.solve(iiwa.mass_matrix(Q0), J[:3].T @ f + J[3:].T @ tau)
    np.testing.assert_allclose(out["pushed"] - out["plain"], expected, rtol=1e-6, atol=1e-9)

    window = 0.05
    finals = {}
    for name, make in (("bullet", robots.BulletPlant), ("exact", robots.KinematicPlant)):
        with with_faults(make(iiwa), Push(LINK, f, t0=0.01, duration=window)) as plant:
            plant.reset(Q0)
            for _ in range(70):
                plant.step_torque(iiwa.gravity_torques(plant.q))
            finals[name] = plant.qd.copy()
            assert plant.steps == 70
    dv = finals["exact"]
    assert np.linalg.norm(dv) > 0.1  # the push moved the arm
    np.testing.assert_allclose(finals["bullet"], dv, rtol=0.02, atol=0.02 * np.abs(dv).max())


def test_a_push_acts_over_its_window_only(iiwa):
    plant = with_faults(robots.KinematicPlant(iiwa), Push(LINK, (50.0, 0, 0), t0=0.010, duration=0.005))
    plain = robots.KinematicPlant(iiwa)
    plant.reset(Q0)
    plain.reset(Q0)
    pushed_steps = []
    for k in range(30):
        u = iiwa.gravity_torques(plain.q)
        plain.step_torque(u)
        plant.step_torque(iiwa.gravity_torques(plant.q))
        if not np.allclose(plant.qdd, plain.qdd, atol=1e-9):
            pushed_steps.append(k)
        plant.reset(plain.q, plain.qd, plain.t)  # compare the step alone (the plant's time goes on)
    assert pushed_steps == [10, 11, 12, 13, 14]  # [t0, t0 + duration): round(0.005 / 0.001) steps


@pytest.mark.parametrize("make", [robots.KinematicPlant, robots.BulletPlant])
def test_a_kick_changes_the_velocity_once_at_its_time(iiwa, make):
    dqd = np.array([0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0])
    with with_faults(make(iiwa), Kick(dqd, t=0.003)) as plant:
        plant.reset(Q0)
        qds = []
        for _ in range(6):
            qd_before = plant.qd.copy()
            plant.step_torque(iiwa.gravity_torques(plant.q))
            qds.append(plant.qd - qd_before)
        jumps = [k for k, d in enumerate(qds) if abs(d[3]) > 1.0]
        assert jumps == [3]
        assert qds[3][3] == pytest.approx(2.0, abs=0.05)


def _run(plant, n=50, u=None):
    out = []
    for _ in range(n):
        out.append(plant.step_torque(u if u is not None else plant.robot.gravity_torques(plant.q)))
    return out


def test_sensor_noise_is_reproducible_to_the_bit_and_leaves_the_true_state_alone(iiwa):
    def measured(seed):
        p = with_faults(robots.KinematicPlant(iiwa), SensorNoise(q_std=1e-3, qd_std=1e-2, q_bias=0.01), seed=seed)
        p.reset(Q0)
        return np.array([np.concatenate(m) for m in _run(p, 20, u=np.zeros(7))]), p.true_q.copy()

    a, qa = measured(5)
    b, qb = measured(5)
    c, _ = measured(6)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    ref = robots.KinematicPlant(iiwa)
    ref.reset(Q0)
    _run(ref, 20, u=np.zeros(7))
    np.testing.assert_array_equal(qa, ref.q)  # the noise is in the measurement only


def test_sensor_noise_has_the_stated_bias_and_spread(iiwa):
    n = 4000
    p = with_faults(robots.KinematicPlant(iiwa, dt=1e-3), SensorNoise(q_std=2e-3, qd_std=[0.01] * 7, qd_bias=0.05),
                    seed=1)
    p.reset(Q0)
    err_q, err_qd = [], []
    for _ in range(n):
        q, qd = p.step_acceleration(np.zeros(7))
        err_q.append(q - p.true_q)
        err_qd.append(qd - p.true_qd)
    err_q, err_qd = np.array(err_q), np.array(err_qd)
    se = 4.0 / np.sqrt(n)  # 4 standard errors
    np.testing.assert_allclose(err_q.mean(0), 0.0, atol=4 * 2e-3 / np.sqrt(n))
    np.testing.assert_allclose(err_qd.mean(0), 0.05, atol=4 * 0.01 / np.sqrt(n))
    np.testing.assert_allclose(err_q.std(0), 2e-3, rtol=se)
    np.testing.assert_allclose(err_qd.std(0), 0.01, rtol=se)


def test_delay_returns_the_state_of_k_steps_ago(iiwa):
    k = 3
    p = with_faults(robots.KinematicPlant(iiwa), Delay(steps=k))
    ref = robots.KinematicPlant(iiwa)
    p.reset(Q0)
    ref.reset(Q0)
    truth = [(Q0.copy(), np.zeros(7))]
    seen = []
    for _ in range(10):
        u = np.full(7, 1.0)
        seen.append(p.step_torque(u))
        truth.append(ref.step_torque(u))
    for i, (q, qd) in enumerate(seen, start=1):
        tq, tqd = truth[max(i - k, 0)]
        np.testing.assert_array_equal(q, tq)
        np.testing.assert_array_equal(qd, tqd)
    np.testing.assert_array_equal(p.true_q, truth[-1][0])


def test_actuator_noise_and_torque_limit_act_on_the_applied_torque_in_the_order_given(iiwa):
    limits = iiwa.torque_limits
    big = np.full(7, 1000.0)
    clip_then_noise = with_faults(robots.KinematicPlant(iiwa), TorqueLimit(fraction=0.5), ActuatorNoise(std=1.0),
                                  seed=3)
    noise_then_clip = with_faults(robots.KinematicPlant(iiwa), ActuatorNoise(std=1.0), TorqueLimit(fraction=0.5),
                                  seed=3)
    for p in (clip_then_noise, noise_then_clip):
        p.reset(Q0)
        p.step_torque(big)
        np.testing.assert_array_equal(p.commanded_u, big)
    # limit last: exactly at the weakened limit; noise last: the limit plus the noise
    np.testing.assert_array_equal(noise_then_clip.u, 0.5 * limits)
    eps = np.random.default_rng(np.random.SeedSequence(3).spawn(2)[1]).standard_normal(7)
    np.testing.assert_allclose(clip_then_noise.u, 0.5 * limits + eps, rtol=0, atol=1e-12)


def test_actuator_noise_has_the_stated_spread(iiwa):
    p = with_faults(robots.KinematicPlant(iiwa), ActuatorNoise(std=0.5, bias=[0, 0, 0, 1.0, 0, 0, 0]), seed=0)
    p.reset(Q0)
    d = []
    for _ in range(3000):
        p.step_torque(iiwa.gravity_torques(p.q))
        d.append(p.u - p.commanded_u)
    d = np.array(d)
    np.testing.assert_allclose(d.mean(0), [0, 0, 0, 1.0, 0, 0, 0], atol=4 * 0.5 / np.sqrt(3000))
    np.testing.assert_allclose(d.std(0), 0.5, rtol=4 / np.sqrt(3000))


def test_wrappers_compose_and_acceleration_commands_become_torques_under_actuator_faults(iiwa):
    inner = with_faults(robots.KinematicPlant(iiwa), TorqueLimit(limits=np.full(7, 5.0)))
    outer = with_faults(inner, Delay(steps=1), Push(LINK, (0, 0, 10.0), t0=0.0, duration=0.01))
    outer.reset(Q0)
    q1, _ = outer.step_acceleration(np.full(7, 10.0))
    np.testing.assert_array_equal(q1, Q0)  # delayed by one step
    assert np.abs(outer.u).max() <= 5.0  # the computed torque went through the inner TorqueLimit
    assert not np.array_equal(outer.true_q, Q0)


def test_the_loop_takes_a_wrapped_plant_and_the_true_state_stays_available(iiwa):
    from tasks import ExpertPDTask, PosturePrior
    from wbc.controller import WholeBodyController
    from wbc.loop import run

    ee = ExpertPDTask(iiwa, "ee", target=iiwa.frame_position(Q0, "ee") + [0.05, 0, 0], kp=25.0, cov=1e-4)
    ctrl = WholeBodyController(iiwa, PosturePrior(Q0, kp=4.0, cov=1.0), [ee], "bayes")
    plant = with_faults(robots.KinematicPlant(iiwa), SensorNoise(q_std=1e-4), Delay(steps=2), seed=2)
    r = run(ctrl, plant, Q0, None, 0.2)
    assert r.ok and r.steps == 200
    np.testing.assert_array_equal(r.q, plant.measured_q)  # the loop saw the measurement
    assert not np.array_equal(plant.true_q, plant.measured_q)
    assert np.abs(plant.true_q - plant.measured_q).max() < 0.01


def test_bad_faults_are_refused_by_name(iiwa):
    with pytest.raises(UnknownNameError, match="link of robot 'kuka_iiwa' to push"):
        with_faults(robots.KinematicPlant(iiwa), Push("hand", (1, 0, 0), t0=0, duration=0.1))
    for bad in (lambda: Push(LINK, (1, 0), t0=0, duration=0.1), lambda: Push(LINK, (1, 0, 0), t0=0, duration=-1),
                lambda: Push(LINK, (1, 0, 0), t0=float("nan"), duration=1), lambda: Delay(-1), lambda: Delay(1.5),
                lambda: SensorNoise(q_std=-1), lambda: ActuatorNoise(std=float("inf")), lambda: TorqueLimit(),
                lambda: TorqueLimit(0.5, limits=[1] * 7), lambda: TorqueLimit(fraction=0), lambda: Kick([1] * 7, t=-1)):
        with pytest.raises(InputError):
            bad()
    with pytest.raises(InputError, match="Fault objects"):
        with_faults(robots.KinematicPlant(iiwa), "push")
    with pytest.raises(InputError, match="SensorNoise q_std must have 7"):
        with_faults(robots.KinematicPlant(iiwa), SensorNoise(q_std=[1e-3] * 3))


def test_a_fault_subclass_needs_only_its_hook(iiwa):
    class Stuck(Fault):
        """Joint 0's encoder reads a constant."""

        def measure(self, k, t, q, qd):
            q = q.copy()
            q[0] = 0.123
            return q, qd

    p = with_faults(robots.KinematicPlant(iiwa), Stuck())
    p.reset(Q0)
    q, _ = p.step_acceleration(np.ones(7))
    assert q[0] == 0.123 and p.true_q[0] != 0.123
