"""The simulated plants: torque control in pybullet, exact kinematic integration, reaching."""

from __future__ import annotations

import numpy as np
import pytest

import robots
from robots import BulletPlant, KinematicPlant, Plant

#: Realised-acceleration agreement per step, relative to max |q̈|.  On the iCub
#: it needs the principal-axis inertias of the pybullet copy: btMultiBody's own
#: diagonalisation of a full tensor left 1.5e-5 (measured).
FD_TOL = {"planar7": 1e-10, "planar_two_arm": 1e-10, "kuka_iiwa": 1e-10, "icub": 1e-10}


def test_both_plants_are_plants(robot):
    for cls in (KinematicPlant, BulletPlant):
        with cls(robot) as p:
            assert isinstance(p, Plant)
            assert p.dt == 1e-3 and p.t == 0.0
            q, qd = p.step_acceleration(np.zeros(robot.nv))
            assert q.shape == (robot.nq,) and qd.shape == (robot.nv,)
            assert p.t == pytest.approx(1e-3) and p.steps == 1


def test_pybullet_steps_with_pinocchios_forward_dynamics(robot, rng):
    """Each pybullet step realises q̈ = aba(q, qd, u) (damping off, gravity matched) and
    integrates semi-implicitly: qd' = qd + dt q̈, q' = q + dt qd'."""
    with BulletPlant(robot) as p:
        p.reset(robot.random_configuration(rng, margin=0.5), 0.2 * rng.normal(size=robot.nv))
        worst = 0.0
        for _ in range(50):  # short: far from the joint limits pybullet enforces
            q, qd = p.q.copy(), p.qd.copy()
            u = robot.gravity_torques(q) + rng.normal(size=robot.nv)
            a = robot.forward_dynamics(q, qd, u)
            p.step_torque(u)
            worst = max(worst, np.abs(p.qdd - a).max() / max(1.0, np.abs(a).max()))
            np.testing.assert_allclose(p.q, q + p.dt * p.qd, atol=1e-12)
        assert worst < FD_TOL[robot.name], worst


def test_kinematic_plant_integrates_exactly(robot, rng):
    with KinematicPlant(robot) as p:
        q0 = robot.random_configuration(rng, margin=0.5)
        qd0 = 0.1 * rng.normal(size=robot.nv)
        a = 0.5 * rng.normal(size=robot.nv)
        p.reset(q0, qd0)
        for _ in range(100):
            p.step_acceleration(a)
        t = p.t
        np.testing.assert_allclose(p.q, q0 + t * qd0 + 0.5 * t**2 * a, atol=1e-12)
        np.testing.assert_allclose(p.qd, qd0 + t * a, atol=1e-12)


def _smooth_qdd(t: float, amp: np.ndarray, T: float) -> np.ndarray:
    """One sine period of acceleration: starts and ends at rest."""
    return amp * np.sin(2 * np.pi * t / T)


def test_kinematic_and_torque_modes_agree_within_1mm_on_the_planar_arm():
    r = robots.load("planar7")
    q0 = np.array([0.3, 0.4, -0.2, 0.5, -0.3, 0.2, 0.1])
    amp = np.array([1.0, -0.8, 1.2, -1.0, 0.9, -1.1, 0.7])
    T = 1.0
    with KinematicPlant(r) as kin, BulletPlant(r) as dyn:
        kin.reset(q0)
        dyn.reset(q0)
        dev, vmax = 0.0, 0.0
        for k in range(int(round(T / kin.dt))):
            qdd = _smooth_qdd(k * kin.dt, amp, T)
            qk, _ = kin.step_acceleration(qdd)
            q, qd = dyn.q, dyn.qd
            u = r.mass_matrix(q) @ qdd + r.nonlinear_effects(q, qd)  # computed torque
            qb, qdb = dyn.step_torque(u)
            dev = max(dev, np.linalg.norm(r.frame_position(qk, "ee") - r.frame_position(qb, "ee")))
            vmax = max(vmax, np.linalg.norm(r.frame_velocity(qb, qdb, "ee")[:3]))
        assert dev < 1e-3, dev
        # the whole gap is pybullet's semi-implicit Euler: positions lead by dt/2 · qd
        assert dev <= 0.5 * kin.dt * vmax * 1.01
        np.testing.assert_allclose(kin.q, dyn.q, atol=1e-9)  # back at rest: the lead is gone
        assert np.linalg.norm(r.frame_position(kin.q, "ee") - r.frame_position(q0, "ee")) > 0.1  # it moved


def _min_jerk(q0, qg, t, T):
    s = np.clip(t / T, 0.0, 1.0)
    p = 10 * s**3 - 15 * s**4 + 6 * s**5
    dp = (30 * s**2 - 60 * s**3 + 30 * s**4) / T if t < T else 0.0
    ddp = (60 * s - 180 * s**2 + 120 * s**3) / T**2 if t < T else 0.0
    d = qg - q0
    return q0 + p * d, dp * d, ddp * d


REACH_FRAME = {"planar7": "ee", "planar_two_arm": "left_ee", "kuka_iiwa": "ee", "icub": "right_hand"}


def test_torque_controlled_reaching_reaches_its_goal(robot, rng):
    """Computed-torque joint PD (ω = 20 rad/s, critically damped) tracking a 1 s
    minimum-jerk path to a random goal, 0.5 s of settling; pybullet at 1 kHz."""
    kp, kd = 400.0, 40.0
    q0 = robot.random_configuration(rng, margin=0.4)
    qg = robot.random_configuration(rng, margin=0.4)
    T = 1.0
    with BulletPlant(robot) as p:
        p.reset(q0)
        for _ in range(int(1.5 / p.dt)):
            qr, qdr, qddr = _min_jerk(q0, qg, p.t, T)
            q, qd = p.q, p.qd
            a = qddr + kp * (qr - q) + kd * (qdr - qd)
            u = robot.mass_matrix(q) @ a + robot.nonlinear_effects(q, qd)
            p.step_torque(u)
        f = REACH_FRAME[robot.name]
        assert np.abs(p.q - qg).max() < 1e-4
        assert np.abs(p.qd).max() < 1e-3
        assert np.linalg.norm(robot.frame_position(p.q, f) - robot.frame_position(qg, f)) < 1e-4


def test_reset_rejects_a_state_outside_the_joint_limits(robot):
    lo, hi = robot.position_limits
    q = 0.5 * (lo + hi)
    q[-1] = hi[-1] + 0.1
    for cls in (KinematicPlant, BulletPlant):
        with cls(robot) as p:
            with pytest.raises(ValueError, match=robot.joint_names[-1]) as e:
                p.reset(q)
            assert "joint limits" in str(e.value)


def test_reset_checks_shapes(robot):
    from wbc.errors import ShapeError

    with KinematicPlant(robot) as p:
        with pytest.raises(ShapeError, match="q must have"):
            p.reset(np.zeros(robot.nq + 1))
        with pytest.raises(ShapeError, match="qd must have"):
            p.reset(np.zeros(robot.nq), np.zeros(2))
        with pytest.raises(ShapeError, match="qdd"):
            p.step_acceleration(np.zeros(robot.nv - 1))


def test_gravity_off_keeps_the_planar_arm_still():
    r = robots.load("planar7", gravity=(0.0, 0.0, 0.0))
    with BulletPlant(r) as p:
        p.reset(np.full(7, 0.3))
        for _ in range(100):
            p.step_torque(np.zeros(7))
        np.testing.assert_allclose(p.q, 0.3, atol=1e-12)


@pytest.mark.parametrize("cls", [KinematicPlant, BulletPlant])
def test_clip_torques_saturates_at_the_limits(cls):
    r = robots.load("kuka_iiwa")  # 300 N·m on every joint
    with cls(r, clip_torques=True) as p, cls(r) as free:
        q0 = np.full(7, 0.2)
        p.reset(q0)
        free.reset(q0)
        u = np.r_[1e4, -1e4, np.zeros(5)]
        p.step_torque(u)
        free.step_torque(np.r_[300.0, -300.0, np.zeros(5)])
        np.testing.assert_array_equal(p.u, np.r_[300.0, -300.0, np.zeros(5)])
        np.testing.assert_allclose(p.q, free.q, atol=1e-14)


# ---------------------------------------------------------------- what the plant applied, pybullet's cap

def wheel(tmp_path, velocity):
    """One disc (1 kg, 0.01 kg·m²) spinning about the vertical: no position or effort limit, a speed limit
    of ``velocity`` rad/s (0: none)."""
    path = tmp_path / f"wheel{velocity}.urdf"
    zero = 'ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"'
    path.write_text(f"""<?xml version="1.0"?>
<robot name="wheel"><link name="base"><inertial><mass value="0"/><inertia {zero}/></inertial></link>
<link name="disc"><inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
</inertial></link>
<joint name="spin" type="continuous"><parent link="base"/><child link="disc"/><axis xyz="0 0 1"/>
<limit effort="0" velocity="{velocity}"/></joint></robot>""")
    return robots.from_urdf(path)


@pytest.mark.parametrize("velocity, cap", [(30.0, 300.0), (0, 100.0)])
def test_pybullets_speed_cap_is_ten_times_the_robots_fastest_limit(tmp_path, velocity, cap):
    """pybullet caps every joint at one maxJointVelocity, 100 rad/s unless set: the world sets it to ten times
    the largest finite velocity limit (pybullet's 100 without one), and the plant reports it."""
    r = wheel(tmp_path, velocity)
    with BulletPlant(r) as p:
        assert p.world.velocity_cap == cap
        np.testing.assert_array_equal(p.velocity_cap, [cap])
        top = 0.0
        for _ in range(400):  # 50 N·m on 0.01 kg·m²: 5000 rad/s², the cap within 0.06 s
            top = max(top, abs(p.step_torque([50.0])[1][0]))
        assert top == pytest.approx(cap, rel=1e-9)  # before: 100 whatever the limit
    with KinematicPlant(r) as p:
        np.testing.assert_array_equal(p.velocity_cap, [np.inf])


@pytest.mark.parametrize("cls", [KinematicPlant, BulletPlant])
def test_applied_torque_is_what_the_plant_applied(cls):
    r = robots.load("kuka_iiwa")
    q0 = np.full(7, 0.2)
    with cls(r, clip_torques=True) as p:
        p.reset(q0)
        np.testing.assert_array_equal(p.applied_torque, np.zeros(7))
        p.step_torque(np.r_[1e4, -1e4, np.ones(5)])
        np.testing.assert_array_equal(p.applied_torque, np.r_[300.0, -300.0, np.ones(5)])
        q, qd = p.q.copy(), p.qd.copy()
        qdd = np.linspace(-1.0, 1.0, 7)
        p.step_acceleration(qdd)
        # acceleration mode: the torque of the plant's own model for the q̈ it realised, from the step's start
        np.testing.assert_allclose(p.applied_torque, r.mass_matrix(q) @ qdd + r.nonlinear_effects(q, qd),
                                   rtol=1e-12, atol=1e-9)


def test_the_free_base_rows_are_never_capped(tmp_path):
    wheel(tmp_path, 30.0)
    r = robots.from_urdf(tmp_path / "wheel30.0.urdf", fixed_base=False)
    with BulletPlant(r) as p:
        np.testing.assert_array_equal(p.velocity_cap, [np.inf] * 6 + [300.0])
