"""The pybullet plant with a floor, solid objects and contact forces (robots/plant.py, robots/geometry.py).

Physics balances, no controller: a block pushed below its friction limit feels
exactly the opposite friction; sliding, the friction is μ times the normal
force, inside the cone; an iCub whose joints are held by a PD stands on its
soles and the floor carries its weight.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pybullet as pb
import pytest

import robots
from robots.geometry import ROBOT_FRICTION, Floor
from robots.plant import BulletPlant, KinematicPlant
from wbc.errors import InputError, UnknownNameError

G = 9.81

BLOCK_URDF = """<?xml version="1.0"?>
<robot name="block">
  <link name="block">
    <inertial><origin xyz="0 0 0"/><mass value="{m}"/>
      <inertia ixx="{ix}" ixy="0" ixz="0" iyy="{iy}" iyz="0" izz="{iz}"/></inertial>
    <collision><origin xyz="0 0 0"/><geometry><box size="{a} {b} {c}"/></geometry></collision>
  </link>
</robot>
"""
BLOCK_MASS, BLOCK_SIZE = 2.0, (0.2, 0.2, 0.1)


@pytest.fixture(scope="module")
def block(tmp_path_factory):
    """A free 2 kg box, 20 x 20 x 10 cm (a free-base robot with no joints: nq = 7, nv = 6)."""
    m, (a, b, c) = BLOCK_MASS, BLOCK_SIZE
    path = tmp_path_factory.mktemp("block") / "block.urdf"
    path.write_text(BLOCK_URDF.format(m=m, a=a, b=b, c=c, ix=m * (b * b + c * c) / 12,
                                      iy=m * (a * a + c * c) / 12, iz=m * (a * a + b * b) / 12))
    return robots.from_urdf(path, fixed_base=False)


@pytest.fixture(scope="module")
def icub():
    import icub_models

    return robots.from_urdf(icub_models.get_model_file("iCubGazeboV2_7"), fixed_base=False,
                            frames={"left_foot": "l_sole", "right_foot": "r_sole",
                                    "left_hand": "l_hand", "right_hand": "r_hand"})


def _push(plant: BulletPlant, force, steps: int) -> list[dict]:
    """Push the block at the centre of its bottom face for ``steps`` steps; the contacts of each step."""
    out = []
    for _ in range(steps):
        plant.apply_wrench("block", force, offset=(0.0, 0.0, -BLOCK_SIZE[2] / 2))
        plant.step_torque(np.zeros(6))
        out.append(plant.contact_forces())
    return out


def _total(contacts: dict) -> np.ndarray:
    return np.sum([c.force for c in contacts.values()], axis=0) if contacts else np.zeros(3)


# ---------------------------------------------------------------------------------------- unchanged without a floor
def test_no_floor_unless_asked_and_an_untouched_floor_changes_nothing():
    r = robots.load("kuka_iiwa")
    q0 = np.array([0.3, 0.5, -0.2, -1.2, 0.1, 0.8, 0.0])
    u = np.array([1.0, -2.0, 0.5, 1.0, 0.0, 0.2, 0.0])
    runs = []
    for floor in (None, Floor(height=-5.0, friction=0.7)):
        with BulletPlant(r, floor=floor) as p:
            w = p.world
            frictions = {pb.getDynamicsInfo(w.body, j, physicsClientId=w.client)[1]
                         for j in [-1, *range(pb.getNumJoints(w.body, physicsClientId=w.client))]}
            assert frictions == ({0.0} if floor is None else {ROBOT_FRICTION})
            assert (w.floor_id is None) == (floor is None) and p.floor == floor
            assert pb.getNumBodies(physicsClientId=w.client) == (1 if floor is None else 2)
            p.reset(q0)
            qs = [p.step_torque(u)[0] for _ in range(300)]
            assert p.contact_forces() == {}
            runs.append((np.array(qs), p.velocity_cap))
    np.testing.assert_array_equal(runs[0][0], runs[1][0])  # bit for bit
    np.testing.assert_array_equal(runs[0][1], runs[1][1])


def test_bad_input_gets_named_errors(block):
    for kw in ({"friction": -1.0}, {"friction": math.inf}, {"friction": "x"}, {"height": math.nan}):
        with pytest.raises(InputError):
            Floor(**kw)
    with BulletPlant(block) as p:
        with pytest.raises(InputError, match="no floor"):
            p.place_on_floor(block.neutral())
        with pytest.raises(InputError, match="no floor"):
            p.floor_distance()
        p.add_floor(height=0.1)
        with pytest.raises(InputError, match="floor already"):
            p.add_floor()
        with pytest.raises(InputError):
            p.add_floor(Floor(), height=1.0)
        with pytest.raises(UnknownNameError):
            p.contact_wrench("no_such_link")
        with pytest.raises(InputError):
            p.add_box([0, 0, 1], [0.1, 0.1, 0.1], solid=True, friction=-0.1)
        with pytest.raises(InputError):
            p.add_table([0, 0], [1.0, 0.5], 0.02)  # lower than its top is thick
        with pytest.raises(InputError):
            p.add_table([0, 0, 0], [1.0, 0.5], 0.7)
    with KinematicPlant(block) as k, pytest.raises(InputError, match="BulletPlant"):
        k.contact_forces()
    with BulletPlant(robots.load("planar7"), floor=True) as p, pytest.raises(InputError, match="fixed base"):
        p.place_on_floor(np.zeros(7))


# ---------------------------------------------------------------------------------------- friction and sign
def test_pybullet_multiplies_the_two_frictions(block):
    """Sliding, |f_t| / f_n is the product of the floor's and the robot link's coefficients (measured)."""
    for mu_floor, mu_link in ((0.5, 1.0), (0.5, 0.6), (0.8, 0.25)):
        with BulletPlant(block, floor=Floor(friction=mu_floor)) as p:
            w = p.world
            pb.changeDynamics(w.body, -1, lateralFriction=mu_link, physicsClientId=w.client)
            p.reset(p.place_on_floor(block.neutral(), 0.0))
            steps = _push(p, (30.0, 0.0, 0.0), 200)[50:]
            ft = sum(np.linalg.norm(c["block"].force[:2]) for c in steps)
            fn = sum(c["block"].force[2] for c in steps)
            assert ft / fn == pytest.approx(mu_floor * mu_link, rel=1e-3)


@pytest.mark.parametrize("mu", [0.3, 1.0])
def test_static_friction_is_the_opposite_of_the_push(block, mu):
    """Below the limit the block stays: the contact force ON it is (−F_x, −F_y, m g)."""
    with BulletPlant(block, floor=Floor(friction=mu)) as p:
        p.reset(p.place_on_floor(block.neutral(), 1e-3))
        push = 0.8 * mu * BLOCK_MASS * G * np.array([0.6, -0.8, 0.0])
        steps = _push(p, push, 400)
        assert set(steps[-1]) == {"block"}
        mean = np.mean([_total(c) for c in steps[-100:]], axis=0)
        np.testing.assert_allclose(mean, [-push[0], -push[1], BLOCK_MASS * G], rtol=0, atol=1e-3 * BLOCK_MASS * G)
        assert np.abs(p.qd[:3]).max() < 1e-3  # it holds (pybullet creeps by ~1e-4 m/s)
        for pt in steps[-1]["block"].points:
            assert pt.other == p.world.floor_id
            np.testing.assert_allclose(pt.normal, [0, 0, 1], atol=1e-12)  # into the robot
            assert pt.normal_force >= 0


@pytest.mark.parametrize("mu", [0.4, 1.0])
def test_sliding_friction_is_mu_times_normal_inside_the_cone(block, mu):
    """Pushed at 45° past the limit: per point |f_t| <= μ f_n (a cone; a pyramid would reach √2 μ f_n),
    and over the slide Σ|f_t| = μ Σ f_n; the friction opposes the sliding velocity."""
    with BulletPlant(block, floor=Floor(friction=mu)) as p:
        p.reset(p.place_on_floor(block.neutral(), 1e-3))
        push = 1.5 * mu * BLOCK_MASS * G * np.array([math.sqrt(0.5), math.sqrt(0.5), 0.0])
        steps = _push(p, push, 300)
        worst = 0.0
        for c in steps:
            for pt in c["block"].points:
                assert np.linalg.norm(pt.friction) <= mu * pt.normal_force * (1 + 1e-9) + 1e-12
                if pt.normal_force > 0:
                    worst = max(worst, np.linalg.norm(pt.friction) / pt.normal_force)
        assert worst == pytest.approx(mu, rel=1e-6)
        tot = np.array([_total(c) for c in steps[100:]])
        assert np.linalg.norm(tot[:, :2], axis=1).sum() / tot[:, 2].sum() == pytest.approx(mu, rel=2e-2)
        v = p.qd[:2] / np.linalg.norm(p.qd[:2])
        assert tot[-1, :2] @ v < -0.99 * np.linalg.norm(tot[-1, :2])


# ---------------------------------------------------------------------------------------- objects
def test_a_table_and_a_solid_box_carry_the_block_a_ghost_does_not(block):
    with BulletPlant(block) as p:
        table = p.add_table([0.0, 0.0], [0.6, 0.4], 0.7, friction=0.5)
        top = pb.getAABB(table, -1, physicsClientId=p.world.client)[1][2]
        q = block.neutral()
        q[2] = 0.7 + BLOCK_SIZE[2] / 2 + 1e-3
        p.reset(q)
        steps = _push(p, (0.4 * 0.5 * BLOCK_MASS * G, 0.0, 0.0), 400)
        assert {pt.other for pt in steps[-1]["block"].points} == {table}
        mean = np.mean([_total(c) for c in steps[-100:]], axis=0)
        np.testing.assert_allclose(mean, [-0.4 * 0.5 * BLOCK_MASS * G, 0, BLOCK_MASS * G], atol=2e-2)
        assert abs(p.q[2] - 0.7 - BLOCK_SIZE[2] / 2) < 1e-3 and top >= 0.7
    for solid in (True, False):
        with BulletPlant(block) as p:
            box = p.add_box([0.0, 0.0, 0.25], [0.3, 0.3, 0.25], solid=solid, friction=0.4)
            q = block.neutral()
            q[2] = 0.5 + BLOCK_SIZE[2] / 2 + 1e-3
            p.reset(q)
            steps = _push(p, (0.0, 0.0, 0.0), 300)
            if solid:
                assert {pt.other for pt in steps[-1]["block"].points} == {box}
                np.testing.assert_allclose(_total(steps[-1]), [0, 0, BLOCK_MASS * G], atol=1e-2)
            else:
                assert all(c == {} for c in steps) and p.q[2] < 0.3  # falling through the ghost


def test_a_loose_box_on_the_floor_is_no_robot_contact(block):
    with BulletPlant(block, floor=True) as p:
        p.reset(p.place_on_floor(block.neutral(), 1e-3))
        box = p.add_box([0.8, 0.0, 0.1 + 1e-3], [0.1, 0.1, 0.1], solid=True, mass=1.0)
        assert p.contact_forces() == {}  # before any step
        steps = _push(p, (0.0, 0.0, 0.0), 300)
        c = p.world.client
        assert any(pt[2] == box or pt[1] == box for pt in pb.getContactPoints(physicsClientId=c))  # it rests
        assert pb.getBasePositionAndOrientation(box, physicsClientId=c)[0][2] == pytest.approx(0.1, abs=2e-3)
        for cs in steps[-50:]:
            assert set(cs) == {"block"} and {pt.other for pt in cs["block"].points} == {p.world.floor_id}
        p.reset(p.q)
        assert p.contact_forces() == {}  # the last step's points are not the new state's


# ---------------------------------------------------------------------------------------- the iCub on the floor
def _sole_box(path, link: str):
    """(xyz, size) of ``link``'s box collision in the URDF."""
    for el in ET.parse(path).getroot().iter("link"):
        if el.get("name") == link:
            col = el.find("collision")
            box = col.find("geometry/box")
            return (np.array(col.find("origin").get("xyz").split(), float),
                    np.array(box.get("size").split(), float))
    raise AssertionError(link)


def _standing_q(icub) -> np.ndarray:
    q = icub.neutral()
    for name in ("l_elbow", "r_elbow"):  # 0 is outside their limits [0.26, 1.85]
        q[1 + icub.joint_names.index(name)] = 0.5
    return q


def test_icub_soles_touch_the_floor_at_the_clearance(icub):
    """The feet stand on the URDF's sole boxes (l_foot, r_foot: 16 x 7.2 x 0.1 cm); the ankle meshes are higher."""
    clearance = 1e-3
    with BulletPlant(icub, floor=Floor(height=0.2)) as p:
        q0 = _standing_q(icub)
        q = p.place_on_floor(q0, clearance)
        np.testing.assert_array_equal(q[3:], q0[3:])
        for link in ("l_foot", "r_foot"):  # pinocchio's kinematics and the URDF's box give the same height
            xyz, size = _sole_box(icub.urdf_path, link)
            np.testing.assert_allclose(size, [0.16, 0.072, 0.001])
            R, o = icub.frame_rotation(q, link), icub.frame_position(q, link)
            corners = [o + R @ (xyz + 0.5 * size * s) for s in np.array(np.meshgrid(*[[-1, 1]] * 3)).T.reshape(-1, 3)]
            assert min(c[2] for c in corners) == pytest.approx(0.2 + clearance, abs=1e-9)
        p.reset(q)
        assert p.floor_distance() == pytest.approx(clearance, abs=1e-9)
        assert p.floor_distance("l_foot") == pytest.approx(clearance, abs=1e-9)
        assert p.floor_distance("l_ankle_2") > clearance + 0.01
        assert p.world.body_link("left_foot") == "l_foot" and p.world.body_link("r_sole") == "r_foot"


@pytest.fixture(scope="module")
def standing(icub):
    """The iCub dropped 1 mm onto the floor, joints held at q0 by a PD, 1.5 s at 1 kHz.

    ``u = S (ω² (q0 − q) − 2ω q̇)`` with ``S = ((M⁻¹)_jj)⁻¹`` (32 x 32, at q0) the joints' inertia with the
    base free: each joint then responds as a critically damped ω = 200 rad/s oscillator in the air.
    (Diagonal gains ``ω² M_jj`` were unstable at ω = 60: M_jj overstates the inertia a joint feels
    when the base floats; ``S`` stood for ω = 100 ... 500, ω = 200 is in the middle.)
    """
    omega = 200.0
    with BulletPlant(icub, floor=Floor(friction=1.0)) as p:
        q0 = p.place_on_floor(_standing_q(icub), 1e-3)
        p.reset(q0)
        S = np.linalg.inv(np.linalg.inv(icub.mass_matrix(q0))[6:, 6:])
        S = 0.5 * (S + S.T)
        u = np.zeros(icub.nv)
        steps = []
        for k in range(1500):
            u[6:] = S @ (omega ** 2 * (q0[7:] - p.q[7:]) - 2 * omega * p.qd[6:])
            p.step_torque(u)
            if k >= 1400:
                cs = p.contact_forces()
                com = icub.com_position(p.q)
                steps.append({"contacts": cs, "com": com, "sole": icub.frame_position(p.q, "left_foot"),
                              "wrench": p.contact_wrench("left_foot"), "wrench_com": p.contact_wrench("l_sole", com)})
        yield {"steps": steps, "q0": q0, "q": p.q.copy(), "qd": p.qd.copy(), "cap": p.velocity_cap,
               "floor": p.world.floor_id}


def test_icub_stands_and_the_floor_carries_its_weight(icub, standing):
    mg = icub.total_mass * G
    steps = standing["steps"]
    totals = np.array([_total(s["contacts"]) for s in steps])
    mean = totals.mean(axis=0)
    # (a) over the last 100 ms the vertical contact forces carry m g (measured 0.99999 m g)
    assert abs(mean[2] / mg - 1) < 0.02
    assert np.linalg.norm(mean[:2]) < 0.01 * mg
    assert np.abs(standing["qd"]).max() < 0.05 and np.abs(standing["q"][7:] - standing["q0"][7:]).max() < 0.01
    for s in steps:
        assert set(s["contacts"]) == {"l_foot", "r_foot"}
        for c in s["contacts"].values():
            assert c.force[2] > 0.2 * mg  # (b) ON the robot: up, each foot carries its share
            for pt in c.points:
                assert pt.other == standing["floor"]
                np.testing.assert_allclose(pt.normal, [0, 0, 1], atol=1e-9)
                assert pt.normal_force >= 0
                assert np.linalg.norm(pt.friction) <= 1.0 * pt.normal_force * (1 + 1e-9) + 1e-12  # (c)
                assert abs(pt.friction @ pt.normal) < 1e-9 * (1 + np.linalg.norm(pt.friction))
        # contact_wrench of the alias frames is the sum over the sole's points
        c = s["contacts"]["l_foot"]
        f, m = s["wrench"]  # about the frame's origin by default
        np.testing.assert_allclose(f, c.force, atol=1e-12)
        np.testing.assert_allclose(m, c.moment(s["sole"]), atol=1e-12)
        np.testing.assert_allclose(s["wrench_com"][1], c.moment(s["com"]), atol=1e-12)
    # at rest the centre of pressure is under the centre of mass
    cop = np.mean([sum(pt.normal_force * pt.position for c in s["contacts"].values() for pt in c.points)
                   / sum(pt.normal_force for c in s["contacts"].values() for pt in c.points) for s in steps], axis=0)
    com = np.mean([s["com"] for s in steps], axis=0)
    assert np.linalg.norm(cop[:2] - com[:2]) < 3e-3


def test_contact_wrench_moves_its_moment_between_points(icub, standing):
    s = standing["steps"][-1]
    c = s["contacts"]["l_foot"]
    a, b = np.array([0.1, -0.2, 0.0]), np.array([-0.3, 0.4, 0.5])
    np.testing.assert_allclose(c.moment(a), c.moment(b) + np.cross(b - a, c.force), atol=1e-9)
    direct = sum(np.cross(pt.position - a, pt.force) for pt in c.points)
    np.testing.assert_allclose(c.moment(a), direct, atol=1e-12)


def test_the_floor_leaves_the_limits_alone(icub, standing):
    assert np.isinf(icub.torque_limits[:6]).all() and np.isfinite(icub.torque_limits[6:]).all()
    with BulletPlant(icub) as p:
        np.testing.assert_array_equal(standing["cap"], p.velocity_cap)
