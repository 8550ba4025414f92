"""The pinocchio model against finite differences, on random configurations of every robot."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from wbc.errors import NonFiniteError
from wbc.robot import RobotModel

from .conftest import FRAMES

H = 1e-6  # central-difference step, rad
HT = 1e-4  # second-difference step along a trajectory, s


def _fd_jacobian(robot, q, frame):
    Jp = np.zeros((3, robot.nv))
    Jw = np.zeros((3, robot.nv))
    for i in range(robot.nv):
        dq = np.zeros(robot.nv)
        dq[i] = H
        Jp[:, i] = (robot.frame_position(q + dq, frame) - robot.frame_position(q - dq, frame)) / (2 * H)
        R1, R0 = robot.frame_rotation(q + dq, frame), robot.frame_rotation(q - dq, frame)
        Jw[:, i] = Rotation.from_matrix(R1 @ R0.T).as_rotvec() / (2 * H)
    return np.vstack([Jp, Jw])


def test_implements_the_protocol(robot):
    assert isinstance(robot, RobotModel)
    assert robot.nq == robot.nv == len(robot.joint_names)
    lo, hi = robot.position_limits
    assert lo.shape == hi.shape == (robot.nv,) and (lo < hi).all()
    assert robot.velocity_limits.shape == robot.torque_limits.shape == (robot.nv,)
    assert (robot.velocity_limits > 0).all() and (robot.torque_limits > 0).all()
    for f in FRAMES[robot.name]:
        assert f in robot.frames


def test_frame_jacobian_matches_finite_differences(robot, rng):
    worst = 0.0
    for _ in range(3):
        q = robot.random_configuration(rng)
        for f in FRAMES[robot.name]:
            J = robot.frame_jacobian(q, f)
            assert J.shape == (6, robot.nv)
            worst = max(worst, np.abs(J - _fd_jacobian(robot, q, f)).max())
    assert worst < 1e-7, worst


def test_jdot_qd_is_the_classical_acceleration_drift(robot, rng):
    """Along q(t) = q + t qd (q̈ = 0), p̈ = J̇q̇ and ω̇ = d/dt (J_ω qd)."""
    for _ in range(3):
        q = robot.random_configuration(rng, margin=0.2)
        qd = rng.normal(size=robot.nv)
        for f in FRAMES[robot.name]:
            a = robot.frame_jdot_qd(q, qd, f)
            p = lambda t: robot.frame_position(q + t * qd, f)  # noqa: E731
            afd = (p(HT) - 2 * p(0.0) + p(-HT)) / HT**2
            wfd = (robot.frame_jacobian(q + HT * qd, f)[3:] - robot.frame_jacobian(q - HT * qd, f)[3:]) @ qd / (2 * HT)
            scale = max(1.0, np.abs(afd).max())
            assert np.abs(a[:3] - afd).max() < 1e-5 * scale, (f, a[:3], afd)
            assert np.abs(a[3:] - wfd).max() < 1e-5 * max(1.0, np.abs(wfd).max()), (f, a[3:], wfd)
            # and the velocity is J qd
            np.testing.assert_allclose(robot.frame_velocity(q, qd, f), robot.frame_jacobian(q, f) @ qd, atol=1e-12)


def test_com_jacobian_and_drift_match_finite_differences(robot, rng):
    for _ in range(3):
        q = robot.random_configuration(rng)
        qd = rng.normal(size=robot.nv)
        Jfd = np.zeros((3, robot.nv))
        for i in range(robot.nv):
            dq = np.zeros(robot.nv)
            dq[i] = H
            Jfd[:, i] = (robot.com_position(q + dq) - robot.com_position(q - dq)) / (2 * H)
        assert np.abs(robot.com_jacobian(q) - Jfd).max() < 1e-7
        c = lambda t: robot.com_position(q + t * qd)  # noqa: E731
        cfd = (c(HT) - 2 * c(0.0) + c(-HT)) / HT**2
        assert np.abs(robot.com_jdot_qd(q, qd) - cfd).max() < 1e-5 * max(1.0, np.abs(cfd).max())


def test_dynamics_are_consistent(robot, rng):
    q = robot.random_configuration(rng)
    qd, qdd = rng.normal(size=robot.nv), rng.normal(size=robot.nv)
    M = robot.mass_matrix(q)
    assert np.array_equal(M, M.T)
    assert np.linalg.eigvalsh(M)[0] > 0
    h = robot.nonlinear_effects(q, qd)
    np.testing.assert_allclose(M @ qdd + h, robot.inverse_dynamics(q, qd, qdd), atol=1e-9)
    np.testing.assert_allclose(robot.forward_dynamics(q, qd, M @ qdd + h), qdd, atol=1e-7)
    np.testing.assert_allclose(robot.nonlinear_effects(q, np.zeros(robot.nv)), robot.gravity_torques(q), atol=1e-10)


def test_gravity_potential_gradient(robot, rng):
    """G(q) = dV/dq with V = -m gᵀ c(q): ties gravity, the masses and the CoM together."""
    q = robot.random_configuration(rng)
    m = robot.total_mass
    G = robot.gravity_torques(q)
    np.testing.assert_allclose(G, -m * robot.com_jacobian(q).T @ robot.gravity, atol=1e-9 * max(1, np.abs(G).max()))


def test_cache_never_returns_a_stale_result(robot, rng):
    f = FRAMES[robot.name][0]
    qa, qb = robot.random_configuration(rng), robot.random_configuration(rng)
    qd = rng.normal(size=robot.nv)
    pa, Ja, Ma, ha = robot.frame_position(qa, f), robot.frame_jacobian(qa, f), robot.mass_matrix(qa), robot.nonlinear_effects(qa, qd)
    da = robot.frame_jdot_qd(qa, qd, f)
    # other states in between, interleaved in every order
    robot.frame_jdot_qd(qb, qd, f)
    robot.com_jdot_qd(qb, 2 * qd)
    robot.mass_matrix(qb)
    robot.frame_position(qb, f)
    assert np.array_equal(robot.frame_jdot_qd(qa, qd, f), da)
    assert not np.array_equal(robot.frame_jdot_qd(qa, 2 * qd, f), da)
    assert np.array_equal(robot.frame_position(qa, f), pa)
    assert np.array_equal(robot.frame_jacobian(qa, f), Ja)
    assert np.array_equal(robot.mass_matrix(qa), Ma)
    assert np.array_equal(robot.nonlinear_effects(qa, qd), ha)
    # the caller's array changing in place is seen (keys are values, not ids)
    q = qa.copy()
    p0 = robot.frame_position(q, f)
    q += 0.3
    assert not np.array_equal(robot.frame_position(q, f), p0)
    # returned arrays are copies
    p = robot.frame_position(qa, f)
    p[:] = 1e9
    assert np.array_equal(robot.frame_position(qa, f), pa)
    M = robot.mass_matrix(qa)
    M[:] = 0
    assert np.array_equal(robot.mass_matrix(qa), Ma)


def test_fused_update_and_frame_state_equal_the_separate_passes(robot, rng):
    """update(q, qd) (one fused pass) and frame_state give what a fresh model computes query by query,
    whatever was computed before (the passes share one pinocchio Data)."""
    def reference(q, qd, f):  # plain pinocchio, one new Data per pass
        import pinocchio as pin
        m, fid, lwa = robot.model, robot.frame_id(f), pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        d = m.createData()
        pin.computeJointJacobians(m, d, q)
        pin.updateFramePlacements(m, d)
        dv = m.createData()
        pin.forwardKinematics(m, dv, q, qd, np.zeros(robot.nv))
        return (d.oMf[fid].translation.copy(), pin.getFrameJacobian(m, d, fid, lwa),
                pin.getFrameClassicalAcceleration(m, dv, fid, lwa).vector.copy())

    states = [(robot.random_configuration(rng), rng.normal(size=robot.nv)) for _ in range(3)]
    q0, qd0 = states[0]
    # interleavings: fused then another q by position only, then back; velocity only changing; q only changing
    sequence = [("update", 0), ("position", 1), ("state", 0), ("update", 1), ("state", 1), ("vel", 2),
                ("state", 2), ("update", 2), ("jac", 0), ("state", 2), ("state", 0)]
    for kind, i in sequence:
        q, qd = states[i]
        if kind == "update":
            robot.update(q, qd)
        elif kind == "position":
            robot.frame_position(q, FRAMES[robot.name][0])
        elif kind == "jac":
            robot.frame_jacobian(q, FRAMES[robot.name][-1])
        elif kind == "vel":
            robot.frame_jdot_qd(q, 2 * qd, FRAMES[robot.name][0])
        else:
            for f in FRAMES[robot.name]:
                p, J, a = robot.frame_state(q, qd, f)
                pr, Jr, ar = reference(q, qd, f)
                np.testing.assert_allclose(p, pr, rtol=0, atol=1e-14)
                np.testing.assert_allclose(J, Jr, rtol=0, atol=1e-14)
                np.testing.assert_allclose(a, ar, rtol=0, atol=1e-12)
                assert np.array_equal(robot.frame_jdot_qd(q, qd, f), a)
                assert np.array_equal(robot.frame_jacobian(q, f), J)
    # returned arrays are writeable copies: modifying them corrupts no cache
    p, J, a = robot.frame_state(q0, qd0, FRAMES[robot.name][0])
    assert p.flags.writeable and J.flags.writeable and a.flags.writeable
    p[:], J[:], a[:] = 1e9, 1e9, 1e9
    p2, J2, a2 = robot.frame_state(q0, qd0, FRAMES[robot.name][0])
    assert np.abs(p2).max() < 1e3 and np.abs(J2).max() < 1e3 and np.abs(a2).max() < 1e6
    # ... and they do not change when the robot moves on to another state
    J0, a0 = J2.copy(), a2.copy()
    robot.update(*states[1])
    robot.frame_state(*states[1], FRAMES[robot.name][0])
    assert np.array_equal(J2, J0) and np.array_equal(a2, a0)


def test_inverse_dynamics_is_mass_matrix_times_qdd_plus_nonlinear_effects(robot, rng):
    q, qd, qdd = robot.random_configuration(rng), rng.normal(size=robot.nv), rng.normal(size=robot.nv)
    u = robot.inverse_dynamics(q, qd, qdd)
    ref = robot.mass_matrix(q) @ qdd + robot.nonlinear_effects(q, qd)
    np.testing.assert_allclose(u, ref, rtol=0, atol=1e-10 * max(1.0, np.abs(ref).max()))


def test_inverse_dynamics_names_a_non_finite_input(robot, rng):
    q, qd, qdd = robot.random_configuration(rng), rng.normal(size=robot.nv), rng.normal(size=robot.nv)
    for i, name in enumerate(("q", "qd", "qdd")):
        args = [q.copy(), qd.copy(), qdd.copy()]
        args[i][-1] = np.nan if i != 1 else np.inf
        with pytest.raises(NonFiniteError, match=rf"^{name}\b"):
            robot.inverse_dynamics(*args)
    with np.errstate(over="ignore"):
        big = robot.inverse_dynamics(q, qd, np.full(robot.nv, 1e200))  # huge but finite torques are returned
        assert np.isfinite(big).all()
        with pytest.raises(NonFiniteError, match="torques overflow"):
            robot.inverse_dynamics(q, np.full(robot.nv, 1e200), qdd)  # C(q, q̇) q̇ ~ q̇² overflows


def test_returned_arrays_own_their_memory(robot, rng):
    """No query returns a view into a temporary pinocchio object (``Motion.vector`` of a returned
    temporary is such a view: its memory is freed with the temporary)."""
    f = FRAMES[robot.name][0]
    q, qd = robot.random_configuration(rng), rng.normal(size=robot.nv)
    for out in (robot.frame_position(q, f), robot.frame_rotation(q, f), robot.frame_jacobian(q, f),
                robot.frame_jdot_qd(q, qd, f), robot.frame_velocity(q, qd, f), *robot.frame_state(q, qd, f),
                robot.com_position(q), robot.com_jacobian(q), robot.com_jdot_qd(q, qd), robot.mass_matrix(q),
                robot.nonlinear_effects(q, qd), robot.inverse_dynamics(q, qd, qd)):
        assert out.flags.owndata or out.base is not None
    np.testing.assert_allclose(robot.frame_velocity(q, qd, f), robot.frame_jacobian(q, f) @ qd, atol=1e-12)
