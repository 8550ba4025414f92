"""Floating-base robots: the free-flyer iCub and the Go2 quadruped.

Derivatives are checked against finite differences taken on the manifold:
``q ⊕ ε e_i = robot.integrate(q, ε e_i)``.  The rotation part of a frame
Jacobian is ``log(R(q ⊕ ε e_i) R(q ⊖ ε e_i)ᵀ) / 2ε`` (world-aligned, as the
Jacobian's angular rows).  The drifts ``J̇ q̇`` are checked along the curve
``q(t) = q ⊕ t q̇``: on the free flyer a constant ``q̇`` (base twist in the
base frame) is a screw motion, and ``integrate`` follows exactly that curve,
on which the twist stays constant, so ``q̈ = 0`` there in pinocchio's sense
and the second time derivative of a point's position is the drift alone.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import robots
from robots.geometry import BulletWorld
from robots.presets import (
    GO2_FEET,
    GO2_FOOT_RADIUS,
    go2_standing_configuration,
    icub_standing_configuration,
)
from wbc.errors import InputError, UnknownNameError

FLOATING = ("icub_floating", "go2")
LOADERS = {"icub_floating": lambda: robots.load("icub", floating_base=True), "go2": lambda: robots.load("go2")}
JOINTS = {"icub_floating": 32, "go2": 12}
STANDING = {"icub_floating": icub_standing_configuration, "go2": go2_standing_configuration}
FRAMES = {
    "icub_floating": ("left_hand", "right_hand", "torso", "left_foot", "r_sole", "head", "root_link"),
    "go2": ("front_left_foot", "rear_right_foot", "FR_calf", "base"),
}

#: central difference step (rad, m): truncation ~ε² × third derivative, rounding ~1e-16 / ε
EPS = 1e-6
#: step of the second difference along q ⊕ t q̇ (s): truncation ~h² × fourth derivative, rounding ~1e-16 / h²
H2 = 1e-4


@pytest.fixture(scope="module", params=FLOATING)
def robot(request):
    return LOADERS[request.param]()


def _states(robot, n=3, seed=7):
    """Random (q, qd): joints inside their limits, base anywhere near the origin, any orientation."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        q = robot.random_configuration(rng)
        q[:3] = rng.uniform(-1.0, 1.0, 3)
        qd = rng.uniform(-1.0, 1.0, robot.nv)
        out.append((q, qd))
    return out


def _e(robot, i, eps):
    d = np.zeros(robot.nv)
    d[i] = eps
    return d


def _along(robot, q, qd, t):
    """q(t) = q ⊕ t qd."""
    return robot.integrate(q, t * qd)


# ------------------------------------------------------------------ shapes, frames, limits
def test_dimensions(robot):
    n = JOINTS[robot.name]
    assert robot.nv == 6 + n and robot.nq == robot.nv + 1
    assert not robot.fixed_base
    assert robot.joint_names[:6] == ("base_x", "base_y", "base_z", "base_wx", "base_wy", "base_wz")
    assert len(robot.actuated_joint_names) == n
    q = robot.neutral()
    assert q.shape == (robot.nq,) and np.array_equal(q[3:7], [0, 0, 0, 1])
    for f in FRAMES[robot.name]:
        assert robot.frame_jacobian(q, f).shape == (6, robot.nv)
    assert robot.com_jacobian(q).shape == (3, robot.nv)
    assert robot.mass_matrix(q).shape == (robot.nv, robot.nv)


def test_floating_icub_has_the_fixed_icubs_frames_and_limits():
    fixed, free = robots.load("icub"), robots.load("icub", floating_base=True)
    assert (fixed.nq, fixed.nv, free.nq, free.nv) == (32, 32, 39, 38)
    assert fixed.name == "icub" and free.name == "icub_floating"
    assert set(free.frames) == set(fixed.frames)
    assert free.actuated_joint_names == fixed.actuated_joint_names
    for a, b in zip(fixed.position_limits, free.position_limits):
        np.testing.assert_array_equal(b[6:], a)
        assert np.isinf(b[:6]).all()
    np.testing.assert_array_equal(free.velocity_limits[6:], fixed.velocity_limits)
    np.testing.assert_array_equal(free.torque_limits[6:], fixed.torque_limits)
    assert np.isinf(free.velocity_limits[:6]).all() and np.isinf(free.torque_limits[:6]).all()
    # pinocchio's fixed-root model keeps root_link's mass (5.09 kg) on the universe, which its centre-of-mass
    # algorithms leave out; robots counts it (a fixed root's mass does not move, but it is where it is)
    assert free.model.inertias[1].mass > 1.0
    assert free.total_mass == pytest.approx(fixed.total_mass, rel=1e-12)
    # the same robot: with the root at the identity, the same kinematics and joint-space inertia
    qf = 0.1 * np.arange(32) % 0.5
    qfree = np.r_[0, 0, 0, 0, 0, 0, 1, qf]
    for f in ("left_hand", "r_sole", "torso"):
        np.testing.assert_allclose(free.frame_position(qfree, f), fixed.frame_position(qf, f), atol=1e-14)
        np.testing.assert_allclose(free.frame_jacobian(qfree, f)[:, 6:], fixed.frame_jacobian(qf, f), atol=1e-14)
    np.testing.assert_allclose(free.mass_matrix(qfree)[6:, 6:], fixed.mass_matrix(qf), atol=1e-12)
    np.testing.assert_allclose(free.com_position(qfree), fixed.com_position(qf), atol=1e-14)
    np.testing.assert_allclose(free.com_jacobian(qfree)[:, 6:], fixed.com_jacobian(qf), atol=1e-14)
    qd = np.r_[np.zeros(6), 0.3 * np.cos(np.arange(32))]
    np.testing.assert_allclose(free.com_jdot_qd(qfree, qd), fixed.com_jdot_qd(qf, qd[6:]), atol=1e-13)


def test_go2_preset():
    r = robots.load("go2")
    assert r.name == "go2" and (r.nq, r.nv) == (19, 18)
    assert set(GO2_FEET) <= set(r.frames)
    q = r.neutral()
    for alias, link in GO2_FEET.items():
        np.testing.assert_array_equal(r.frame_position(q, alias), r.frame_position(q, link))
    # limits read from the URDF: finite, no placeholders
    assert np.isfinite(r.velocity_limits[6:]).all() and np.isfinite(r.torque_limits[6:]).all()
    assert r.velocity_limits[6:].max() < 100 and r.torque_limits[6:].max() < 100
    lo, hi = r.position_limits
    assert np.isfinite(lo[6:]).all() and np.isfinite(hi[6:]).all()
    with pytest.raises(UnknownNameError, match="floating_base"):
        robots.load("go2", floating_base=True)  # always floating: no such option


# ------------------------------------------------------------------ Jacobians on the manifold
def test_frame_jacobians_against_manifold_differences(robot):
    for q, _ in _states(robot):
        for f in FRAMES[robot.name]:
            J = robot.frame_jacobian(q, f)
            fd = np.empty_like(J)
            for i in range(robot.nv):
                qp, qm = robot.integrate(q, _e(robot, i, EPS)), robot.integrate(q, _e(robot, i, -EPS))
                fd[:3, i] = (robot.frame_position(qp, f) - robot.frame_position(qm, f)) / (2 * EPS)
                fd[3:, i] = pin.log3(robot.frame_rotation(qp, f) @ robot.frame_rotation(qm, f).T) / (2 * EPS)
            np.testing.assert_allclose(J, fd, atol=1e-7, err_msg=f"{robot.name} {f}")


def test_com_jacobian_against_manifold_differences(robot):
    for q, _ in _states(robot):
        J = robot.com_jacobian(q)
        fd = np.column_stack([
            (robot.com_position(robot.integrate(q, _e(robot, i, EPS)))
             - robot.com_position(robot.integrate(q, _e(robot, i, -EPS)))) / (2 * EPS)
            for i in range(robot.nv)
        ])
        np.testing.assert_allclose(J, fd, atol=1e-8)


def test_frame_velocity_is_the_derivative_along_q_plus_t_qd(robot):
    for q, qd in _states(robot):
        for f in FRAMES[robot.name]:
            p = [robot.frame_position(_along(robot, q, qd, t), f) for t in (-EPS, EPS)]
            v = robot.frame_velocity(q, qd, f)
            np.testing.assert_allclose(v[:3], (p[1] - p[0]) / (2 * EPS), atol=1e-7)
            np.testing.assert_allclose(v, robot.frame_jacobian(q, f) @ qd, atol=1e-12)


# ------------------------------------------------------------------ drifts along the screw motion
def test_frame_jdot_qd_is_the_acceleration_along_q_plus_t_qd(robot):
    for q, qd in _states(robot):
        for f in FRAMES[robot.name]:
            a = robot.frame_jdot_qd(q, qd, f)
            p = [robot.frame_position(_along(robot, q, qd, t), f) for t in (-H2, 0.0, H2)]
            np.testing.assert_allclose(a[:3], (p[0] - 2 * p[1] + p[2]) / H2**2, atol=1e-6, err_msg=f)
            # angular: the time derivative of the world angular velocity J[3:] qd along the same curve
            w = [robot.frame_jacobian(_along(robot, q, qd, t), f)[3:] @ qd for t in (-EPS, EPS)]
            np.testing.assert_allclose(a[3:], (w[1] - w[0]) / (2 * EPS), atol=1e-7, err_msg=f)


def test_com_jdot_qd_is_the_acceleration_along_q_plus_t_qd(robot):
    for q, qd in _states(robot):
        c = [robot.com_position(_along(robot, q, qd, t)) for t in (-H2, 0.0, H2)]
        np.testing.assert_allclose(robot.com_jdot_qd(q, qd), (c[0] - 2 * c[1] + c[2]) / H2**2, atol=1e-6)


# ------------------------------------------------------------------ dynamics
def test_mass_matrix_symmetric_positive_definite(robot):
    for q, _ in _states(robot):
        M = robot.mass_matrix(q)
        assert np.array_equal(M, M.T)
        assert np.linalg.eigvalsh(M).min() > 0
        # the base block's translational part is the total mass (any orientation, base frame)
        np.testing.assert_allclose(M[:3, :3], robot.total_mass * np.eye(3), atol=1e-12)


def test_gravity_rows_of_the_base_are_the_weight(robot):
    """G = ∂V/∂q with V = −m gᵀ c: the base's rows are the wrench that holds the
    weight, in the base frame at its origin: G[:3] = −m Rᵀ g, G[3:6] = −m c_b × Rᵀ g."""
    m, g = robot.total_mass, robot.gravity
    q = robot.neutral()
    q[:3] = [0.3, -0.2, 0.7]
    G = robot.nonlinear_effects(q, np.zeros(robot.nv))
    np.testing.assert_allclose(G[:3], [0, 0, m * 9.81], rtol=1e-12, atol=1e-12)  # root at the identity: −m g
    for q, _ in _states(robot):
        G = robot.nonlinear_effects(q, np.zeros(robot.nv))
        np.testing.assert_allclose(G, robot.gravity_torques(q), atol=1e-10)
        R = pin.Quaternion(q[3:7]).toRotationMatrix()
        gb = R.T @ g
        cb = R.T @ (robot.com_position(q) - q[:3])
        np.testing.assert_allclose(G[:3], -m * gb, atol=1e-10)
        np.testing.assert_allclose(G[3:6], -m * np.cross(cb, gb), atol=1e-10)


def test_integrate_keeps_the_quaternion_unit(robot):
    rng = np.random.default_rng(11)
    q = robot.random_configuration(rng)
    for _ in range(50):
        q = robot.integrate(q, rng.normal(scale=3.0, size=robot.nv))
        assert np.linalg.norm(q[3:7]) == pytest.approx(1.0, abs=1e-12)
    # integrate by a pure base rotation about z rotates the base by that angle
    q0 = robot.neutral()
    q1 = robot.integrate(q0, np.r_[0, 0, 0, 0, 0, 0.4, np.zeros(robot.nv - 6)])
    np.testing.assert_allclose(pin.Quaternion(q1[3:7]).toRotationMatrix(), pin.rpy.rpyToMatrix(0, 0, 0.4), atol=1e-14)


# ------------------------------------------------------------------ pybullet
def test_pybullet_round_trip(robot):
    """set_state then get_state gives (q, qd) back.  A quaternion and its negative are
    one orientation, and the sign does not survive pybullet (its base is the root's
    inertial frame, a product of quaternions): the quaternion is compared up to sign."""
    with BulletWorld(robot) as w:
        for k, (q, qd) in enumerate(_states(robot, n=6, seed=3)):
            if k % 2:
                q[3:7] = -q[3:7]  # either sign goes in
            w.set_state(q, qd)
            q2, qd2 = w.get_state()
            sign = np.sign(q2[3:7] @ q[3:7])
            assert abs(q2[3:7] @ q[3:7]) == pytest.approx(1.0, abs=1e-12)
            np.testing.assert_allclose(np.r_[q2[:3], sign * q2[3:7], q2[7:]], q, atol=1e-9)
            np.testing.assert_allclose(qd2, qd, atol=1e-9)
            for f in FRAMES[robot.name]:  # the same pose, as pinocchio sees it
                np.testing.assert_allclose(robot.frame_position(q2, f), robot.frame_position(q, f), atol=1e-9)


def test_pybullet_follows_pinocchio_in_free_flight(robot):
    """Zero gravity, from the standing configuration with a random twist and joint
    rates, small joint torques: pybullet's motion (base converted to pinocchio's
    convention) follows the kinematic plant (aba, exact integration) to O(dt), and
    pybullet's own centre of mass is pinocchio's.  No joint comes near a limit
    (pybullet would stop it there; pinocchio would not)."""
    from tests.robots.test_presets import _bullet_com

    free = robots.load("go2", gravity=(0, 0, 0)) if robot.name == "go2" else robots.load(
        "icub", floating_base=True, gravity=(0, 0, 0))
    q0 = STANDING[free.name](free)
    qd0 = np.random.default_rng(0).uniform(-0.3, 0.3, free.nv)
    n = free.nv - 6
    scale = 0.05 * np.minimum(1.0, free.torque_limits[6:])  # N·m: wrists 0.45 N·m at most
    lo, hi = free.position_limits
    frame = FRAMES[free.name][0]
    with robots.BulletPlant(free) as b, robots.KinematicPlant(free) as k:
        b.reset(q0, qd0)
        k.reset(q0, qd0)
        dev = com_gap = 0.0
        for i in range(200):
            u = np.r_[np.zeros(6), scale * np.sin(0.01 * i + np.arange(n))]
            qb, _ = b.step_torque(u)
            qk, _ = k.step_torque(u)
            assert (qk[7:] > lo[6:] + 0.05).all() and (qk[7:] < hi[6:] - 0.05).all()
            com_gap = max(com_gap, np.linalg.norm(free.com_position(qb) - _bullet_com(b.world)))
            dev = max(dev, np.linalg.norm(free.frame_position(qb, frame) - free.frame_position(qk, frame)))
        moved = np.linalg.norm(free.frame_position(qb, frame) - free.frame_position(q0, frame))
    assert com_gap < 1e-6, com_gap
    assert moved > 0.03, moved
    assert dev < 1e-3, dev


# ------------------------------------------------------------------ standing configurations
def test_icub_standing_configuration():
    r = robots.load("icub", floating_base=True)
    for bend in (0.0, 0.35, 1.0):
        q = icub_standing_configuration(r, bend)
        r.check_limits(q)
        for f in ("l_sole", "r_sole"):
            assert abs(r.frame_position(q, f)[2]) < 1e-9
            np.testing.assert_allclose(r.frame_rotation(q, f), np.eye(3), atol=1e-9)
        mid = 0.5 * (r.frame_position(q, "l_sole") + r.frame_position(q, "r_sole"))
        assert abs(r.com_position(q)[0] - mid[0]) < 1e-9
        assert r.frame_position(q, "l_sole")[1] > 0  # left foot at +y: x forward, z up
        assert q[r.model.joints[r.model.getJointId("l_knee")].idx_q] == -bend
    with pytest.raises(InputError, match="knee_bend"):
        icub_standing_configuration(r, -0.5)
    with pytest.raises(InputError, match="floating-base"):
        icub_standing_configuration(robots.load("icub"))


def test_go2_standing_configuration():
    r = robots.load("go2")
    q = go2_standing_configuration(r)
    for f in GO2_FEET:
        assert r.frame_position(q, f)[2] == pytest.approx(GO2_FOOT_RADIUS, abs=1e-12)
    c = r.com_position(q)
    feet = np.array([r.frame_position(q, f) for f in GO2_FEET])
    assert feet[:, 0].min() < c[0] < feet[:, 0].max() and feet[:, 1].min() < c[1] < feet[:, 1].max()
    with pytest.raises(InputError):
        go2_standing_configuration(r, calf=0.0)  # the knee cannot bend forwards
