"""The preset geometry (paper Sec. V) and robots loaded from a user's URDF."""

from __future__ import annotations

import itertools
import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

import robots
from robots import urdf_planar


def test_planar7_geometry():
    r = robots.load("planar7")
    assert r.nv == 7
    np.testing.assert_allclose(r.frame_position(np.zeros(7), "ee"), [7, 0, 0], atol=1e-12)
    q = np.zeros(7)
    q[0] = math.pi / 2
    np.testing.assert_allclose(r.frame_position(q, "ee"), [0, 7, 0], atol=1e-12)
    np.testing.assert_allclose(r.gravity, [0, -9.81, 0])
    assert r.total_mass == pytest.approx(7.0)
    # motion stays in the plane: no z rows, no roll/pitch
    J = r.frame_jacobian(np.random.default_rng(0).uniform(-2, 2, 7), "ee")
    np.testing.assert_allclose(J[[2, 3, 4]], 0, atol=1e-12)


def test_two_arm_geometry():
    r = robots.load("planar_two_arm")
    assert r.nv == 13
    assert r.joint_names[:3] == ("torso_joint_1", "torso_joint_2", "torso_joint_3")
    q = np.zeros(13)
    np.testing.assert_allclose(r.frame_position(q, "hip"), [0, 3, 0], atol=1e-12)
    np.testing.assert_allclose(r.frame_position(q, "left_ee"), [-5, 3, 0], atol=1e-12)
    np.testing.assert_allclose(r.frame_position(q, "right_ee"), [5, 3, 0], atol=1e-12)
    # the left arm moves only the left end-effector
    J = r.frame_jacobian(q, "right_ee")
    np.testing.assert_allclose(J[:, 3:8], 0, atol=1e-14)


def _ik(r, targets, q0, iters=300):
    """Damped least squares on the stacked position tasks (x, y rows only)."""
    q = q0.copy()
    for _ in range(iters):
        e = np.concatenate([(x - r.frame_position(q, f))[:2] for f, x in targets.items()])
        J = np.vstack([r.frame_jacobian(q, f)[:2] for f in targets])
        q = q + J.T @ np.linalg.solve(J @ J.T + 1e-4 * np.eye(len(e)), e)
        lo, hi = r.position_limits
        q = np.clip(q, lo, hi)
    return q, np.abs(e).max()


@pytest.mark.parametrize(
    "left,right",
    list(itertools.product([(-4, 1), (-4, 4), (-2, 6)], [(4, 1), (4, 4), (2, 6)])),
)
def test_paper_targets_are_reachable_with_the_hip_at_2_5m(left, right):
    """Sec. V-B/V-C: hip at height 2.5 m and both end-effectors on their targets."""
    r = robots.load("planar_two_arm")
    targets = {"hip": np.array([0.0, 2.5, 0.0]), "left_ee": np.r_[left, 0.0], "right_ee": np.r_[right, 0.0]}
    rng = np.random.default_rng(0)
    best = np.inf
    for _ in range(10):  # a few restarts: damped least squares can stall in a fold
        q0 = np.r_[0.5, -1.0, 0.5, rng.uniform(-0.5, 0.5, 10)]  # bent torso: hip below 3 m
        q, err = _ik(r, targets, q0, iters=300)
        best = min(best, err)
        if err < 1e-6:
            break
    assert best < 1e-6, (left, right, best)
    assert r.frame_position(q, "hip")[1] == pytest.approx(2.5, abs=1e-6)
    lo, hi = r.position_limits
    assert ((q >= lo) & (q <= hi)).all()


def test_generated_urdfs_have_an_inertial_on_every_link():
    for text in (urdf_planar.planar7_urdf(), urdf_planar.planar_two_arm_urdf()):
        root = ET.fromstring(text)
        links = root.findall("link")
        assert all(l.find("inertial") is not None for l in links)
        moving = [l for l in links if l.find("collision") is not None]
        assert len(moving) in (7, 13)


def test_generated_urdfs_get_their_own_file_per_content():
    a = robots.load("planar7").urdf_path
    b = robots.load("planar_two_arm").urdf_path
    assert a != b and a.exists() and b.exists()
    assert robots.load("planar7").urdf_path == a


def _user_urdf(tmp_path):
    """A 3-link spatial arm written by hand, with a tool frame on a fixed joint."""
    text = urdf_planar.planar_urdf(
        "user",
        [
            urdf_planar.Link("l1", "base", "j1", xyz=(0, 0, 0.1)),
            urdf_planar.Link("l2", "l1", "j2", xyz=(0.5, 0, 0), length=0.5),
            urdf_planar.Link("l3", "l2", "j3", xyz=(0.5, 0, 0), length=0.3),
        ],
        [urdf_planar.Tip("tool", "l3", xyz=(0.3, 0, 0))],
    )
    # make joint 2 spatial: rotate about y
    root = ET.fromstring(text)
    base = root.find("link[@name='base']/inertial")  # a massive base (a free massless base is singular)
    base.find("mass").set("value", "2.0")
    base.find("origin").set("xyz", "0.02 0.01 -0.03")
    base.find("inertia").attrib.update(ixx="0.01", iyy="0.02", izz="0.015", ixy="0.001")
    for j in root.findall("joint"):
        if j.get("name") == "j2":
            j.find("axis").set("xyz", "0 1 0")
    path = tmp_path / "user.urdf"
    path.write_text(ET.tostring(root, encoding="unicode"))
    return path


def test_from_urdf_fixed_base_in_pinocchio_and_pybullet(tmp_path):
    from robots.geometry import BulletWorld

    path = _user_urdf(tmp_path)
    r = robots.from_urdf(path, frames={"tcp": ("tool", (0.0, 0.0, 0.05))}, name="user")
    assert r.name == "user" and r.nv == 3 and "tcp" in r.frames and "tool" in r.frames
    q = np.array([0.3, -0.5, 0.8])
    np.testing.assert_allclose(r.frame_position(q, "tcp") - r.frame_position(q, "tool"),
                               r.frame_rotation(q, "tool") @ [0, 0, 0.05], atol=1e-12)
    w = BulletWorld(r)
    try:
        assert [w.link_names[j] for j in w.joint_indices] == ["l1", "l2", "l3"]
        w.set_state(q, np.zeros(3))
        np.testing.assert_allclose(w.link_world_position("tool"), r.frame_position(q, "tool"), atol=1e-6)
        qd, qdd = np.array([0.1, -0.4, 0.9]), np.array([1.0, 2.0, -3.0])
        np.testing.assert_allclose(w.inverse_dynamics(q, qd, qdd), r.inverse_dynamics(q, qd, qdd), atol=1e-10)
    finally:
        w.close()


def test_from_urdf_free_base(tmp_path):
    path = _user_urdf(tmp_path)
    r = robots.from_urdf(path, fixed_base=False)
    assert (r.nq, r.nv) == (10, 9)
    assert r.joint_names[:6] == ("base_x", "base_y", "base_z", "base_wx", "base_wy", "base_wz")
    rng = np.random.default_rng(3)
    q = r.random_configuration(rng)
    J = r.frame_jacobian(q, "tool")
    assert J.shape == (6, 9)
    # FD through the free-flyer group: d/dε p(q ⊕ ε e_i)
    h = 1e-6
    for i in range(9):
        dq = np.zeros(9)
        dq[i] = h
        fd = (r.frame_position(r.integrate(q, dq), "tool") - r.frame_position(r.integrate(q, -dq), "tool")) / (2 * h)
        np.testing.assert_allclose(J[:3, i], fd, atol=1e-7)
    with robots.KinematicPlant(r) as p:
        p.reset(q)
        p.step_acceleration(np.ones(9))
        assert p.q.shape == (10,) and np.linalg.norm(p.q[3:7]) == pytest.approx(1.0)



def _bullet_com(world):
    """Centre of mass from pybullet's own link states (m)."""
    import pybullet as pb

    c = world.client
    pos, _ = pb.getBasePositionAndOrientation(world.body, physicsClientId=c)
    m = pb.getDynamicsInfo(world.body, -1, physicsClientId=c)[0]
    total, mass = m * np.asarray(pos), m
    for j in range(pb.getNumJoints(world.body, physicsClientId=c)):
        mj = pb.getDynamicsInfo(world.body, j, physicsClientId=c)[0]
        total = total + mj * np.asarray(pb.getLinkState(world.body, j, computeForwardKinematics=True, physicsClientId=c)[0])
        mass += mj
    return total / mass


def test_free_base_in_pybullet_matches_pinocchio(tmp_path):
    """A free-floating arm in zero gravity driven by joint torques: pybullet's base
    state, converted to pinocchio's convention, gives pinocchio the same centre of
    mass as pybullet's own links, and follows the kinematic plant (aba + exact
    integration) closely."""
    r = robots.from_urdf(_user_urdf(tmp_path), fixed_base=False, gravity=(0, 0, 0))
    q0 = r.neutral()
    q0[:3] = [0.2, -0.1, 0.5]
    q0[3:7] = np.array([0.1, 0.2, 0.3, 0.9]) / np.linalg.norm([0.1, 0.2, 0.3, 0.9])
    q0[7:] = [0.3, -0.4, 0.5]
    qd0 = np.r_[0.1, -0.2, 0.05, 0.3, -0.1, 0.2, 0.0, 0.1, -0.1]
    with robots.BulletPlant(r) as b, robots.KinematicPlant(r) as k:
        b.reset(q0, qd0)
        q_rt, qd_rt = b.world.get_state()  # round trip of the conversion
        np.testing.assert_allclose(q_rt, q0, atol=1e-12)
        np.testing.assert_allclose(qd_rt, qd0, atol=1e-12)
        k.reset(q0, qd0)
        dev = com_gap = 0.0
        for i in range(300):
            u = np.r_[np.full(6, 99.0), 0.3 * np.sin(i * 0.01), -0.1, 0.05]  # base part ignored
            qb, _ = b.step_torque(u)
            qk, _ = k.step_torque(u)
            com_gap = max(com_gap, np.linalg.norm(r.com_position(qb) - _bullet_com(b.world)))
            dev = max(dev, np.linalg.norm(r.frame_position(qb, "tool") - r.frame_position(qk, "tool")))
        assert com_gap < 1e-6, com_gap  # pybullet reports link states in single precision
        assert np.array_equal(b.u[:6], np.zeros(6))
        assert dev < 1e-3, dev  # O(dt) apart: pybullet integrates the base in world coordinates
        assert np.linalg.norm(r.frame_position(qb, "tool") - r.frame_position(q0, "tool")) > 0.05  # it moved


def test_continuous_joints_are_one_unlimited_coordinate(tmp_path):
    from robots.geometry import BulletWorld

    root = ET.parse(_user_urdf(tmp_path)).getroot()
    j3 = [j for j in root.findall("joint") if j.get("name") == "j3"][0]
    j3.set("type", "continuous")
    j3.remove(j3.find("limit"))
    path = tmp_path / "cont.urdf"
    path.write_text(ET.tostring(root, encoding="unicode"))
    r = robots.from_urdf(path)
    assert r.nq == r.nv == 3
    lo, hi = r.position_limits
    assert lo[2] == -np.inf and hi[2] == np.inf and np.isfinite(lo[:2]).all()
    assert r.velocity_limits[2] == np.inf and r.torque_limits[2] == np.inf
    q, qd, qdd = np.array([0.2, 0.3, 12.0]), np.array([0.1, 0.2, 0.3]), np.array([1.0, -1.0, 2.0])
    with BulletWorld(r) as w:
        np.testing.assert_allclose(w.inverse_dynamics(q, qd, qdd), r.inverse_dynamics(q, qd, qdd), atol=1e-10)
    with robots.BulletPlant(r) as p:
        p.reset(q)  # 12 rad is fine on a continuous joint
        p.step_torque(r.gravity_torques(q))
        assert p.q[2] == pytest.approx(12.0, abs=1e-9)
