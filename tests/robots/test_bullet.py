"""The same description in pybullet: joint order, kinematics and dynamics agree with pinocchio."""

from __future__ import annotations

import numpy as np
import pytest

from robots.geometry import BulletWorld

#: Inverse-dynamics agreement required (N·m).  For the iCub it holds only because
#: the pybullet copy writes normalised joint axes and principal-axis inertias
#: (robots.urdf.bullet_copy); from the raw file the gap was 2e-8.
ID_TOL = {"planar7": 1e-8, "planar_two_arm": 1e-8, "kuka_iiwa": 1e-8, "icub": 1e-8}


@pytest.fixture
def world(robot):
    w = BulletWorld(robot)
    yield w
    w.close()


def test_same_joints_in_pybullet(robot, world):
    assert len(world.joint_indices) == robot.nv
    for i, j in enumerate(world.joint_indices):
        import pybullet as pb

        assert pb.getJointInfo(world.body, j, physicsClientId=world.client)[1].decode() == robot.joint_names[i]


def test_inverse_dynamics_and_mass_matrix_agree_with_pybullet(robot, world, rng):
    worst_id = worst_m = 0.0
    for _ in range(5):
        q = robot.random_configuration(rng)
        qd, qdd = rng.normal(size=robot.nv), rng.normal(size=robot.nv)
        tau = robot.mass_matrix(q) @ qdd + robot.nonlinear_effects(q, qd)
        worst_id = max(worst_id, np.abs(tau - world.inverse_dynamics(q, qd, qdd)).max())
        worst_id = max(worst_id, np.abs(robot.inverse_dynamics(q, qd, qdd) - world.inverse_dynamics(q, qd, qdd)).max())
        worst_m = max(worst_m, np.abs(robot.mass_matrix(q) - world.mass_matrix(q)).max())
    assert worst_id < ID_TOL[robot.name], worst_id
    assert worst_m < ID_TOL[robot.name], worst_m


def test_link_frames_agree_with_pybullet(robot, world, rng):
    q = robot.random_configuration(rng)
    world.set_state(q, np.zeros(robot.nv))
    for link in world.link_names.values():
        # pybullet reports link frames in single precision
        np.testing.assert_allclose(world.link_world_position(link), robot.frame_position(q, link), atol=1e-6)


def test_joint_damping_and_friction_are_zeroed(robot, world):
    import pybullet as pb

    for j in world.joint_indices:
        info = pb.getJointInfo(world.body, j, physicsClientId=world.client)
        assert info[6] == 0.0 and info[7] == 0.0  # damping, friction
