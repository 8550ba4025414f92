"""Your own robot: ``robots.from_urdf`` on a description that pip installs (example-robot-data), and
``robots.from_mjcf`` (pinocchio's MJCF parser), checked against finite differences and the same arm as a URDF."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import robots
from wbc.errors import FileFormatError, InputError


@pytest.fixture(scope="module")
def ur5():
    return robots.from_urdf(robots.example_robot_data_file("ur_description/urdf/ur5_robot.urdf"),
                            package_dirs=[robots.example_robot_data_share()],
                            frames={"tool": ("tool0", (0.0, 0.0, 0.05))})


def test_the_ur5_of_example_robot_data_loads_with_its_joints_and_limits(ur5):
    assert (ur5.nq, ur5.nv) == (6, 6)
    assert ur5.joint_names == ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint",
                               "wrist_2_joint", "wrist_3_joint")
    assert np.all(np.isfinite(ur5.torque_limits)) and np.all(ur5.torque_limits > 0)
    assert "tool" in ur5.frames and "tool0" in ur5.frames


def test_a_missing_example_robot_data_file_lists_the_robots():
    with pytest.raises(FileFormatError, match="ur_description"):
        robots.example_robot_data_file("ur_description/urdf/ur99.urdf")


def test_the_ur5_frame_jacobian_matches_finite_differences(ur5):
    """Linear rows against central differences of the position, angular rows against the rotation's
    (log of R(q − ε e_i)ᵀ R(q + ε e_i) / 2ε, world frame), at random configurations; ε = 1e-6 gives
    errors of about 1e-9 (tolerance 1e-7)."""
    rng = np.random.default_rng(5)
    eps = 1e-6
    for _ in range(5):
        q = ur5.random_configuration(rng)
        J = ur5.frame_jacobian(q, "tool")
        for i in range(ur5.nv):
            dq = np.zeros(ur5.nv)
            dq[i] = eps
            lin = (ur5.frame_position(q + dq, "tool") - ur5.frame_position(q - dq, "tool")) / (2 * eps)
            Rp, Rm = ur5.frame_rotation(q + dq, "tool"), ur5.frame_rotation(q - dq, "tool")
            ang = pin.log3(Rp @ Rm.T) / (2 * eps)
            assert np.allclose(J[:3, i], lin, atol=1e-7), (i, J[:3, i], lin)
            assert np.allclose(J[3:, i], ang, atol=1e-7), (i, J[3:, i], ang)


def test_the_ur5_in_pybullet_holds_still_under_gravity_compensation(ur5):
    """Pinocchio's G(q) applied in pybullet at a random configuration: the arm stays (|q̇| < 1e-6 rad/s after
    50 ms), so both simulators read the same masses from the URDF."""
    rng = np.random.default_rng(1)
    q = ur5.random_configuration(rng, margin=0.5)
    with robots.BulletPlant(ur5, dt=1e-3) as plant:
        plant.reset(q)
        for _ in range(50):
            qn, qd = plant.step_torque(ur5.gravity_torques(plant.q))
    assert np.abs(qd).max() < 1e-6


# ---------------------------------------------------------------------------------------------- MJCF
ARM_MJCF = """<mujoco model="arm3">
  <compiler angle="{angle}"/>
  <worldbody>
    <body name="link1" pos="0 0 0.1">
      <joint name="j1" type="hinge" axis="0 0 1" range="{lo} {hi}"/>
      <inertial pos="0 0 0.15" mass="1.0" diaginertia="0.011 0.011 0.0008"/>
      <geom type="capsule" fromto="0 0 0 0 0 0.3" size="0.04" {geom}/>
      <body name="link2" pos="0 0 0.3" quat="0.9238795 0 0.3826834 0">
        <joint name="j2" type="hinge" axis="0 1 0" range="{lo} {hi}"/>
        <inertial pos="0.15 0 0" mass="0.8" diaginertia="0.0004 0.008 0.008"/>
        <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.03" {geom}/>
        <body name="link3" pos="0.3 0 0">
          <joint name="j3" type="hinge" axis="1 0 1" range="{lo} {hi}"/>
          <inertial pos="0.125 0.01 0" mass="0.5" diaginertia="0.0002 0.0036 0.0037"/>
          <geom type="capsule" fromto="0 0 0 0.25 0 0" size="0.03" {geom}/>
          <site name="tip" pos="0.25 0 0"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""

#: The same arm written as a URDF (rotation of link2: 45° about y, the quaternion above)
ARM_URDF = """<robot name="arm3">
  <link name="world"/>
  <link name="link1"><inertial><origin xyz="0 0 0.15"/><mass value="1.0"/>
    <inertia ixx="0.011" iyy="0.011" izz="0.0008" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="link2"><inertial><origin xyz="0.15 0 0"/><mass value="0.8"/>
    <inertia ixx="0.0004" iyy="0.008" izz="0.008" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="link3"><inertial><origin xyz="0.125 0.01 0"/><mass value="0.5"/>
    <inertia ixx="0.0002" iyy="0.0036" izz="0.0037" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="tip"/>
  <joint name="j1" type="revolute"><parent link="world"/><child link="link1"/><origin xyz="0 0 0.1"/>
    <axis xyz="0 0 1"/><limit lower="-2" upper="2" effort="10" velocity="5"/></joint>
  <joint name="j2" type="revolute"><parent link="link1"/><child link="link2"/>
    <origin xyz="0 0 0.3" rpy="0 0.7853981633974483 0"/>
    <axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="10" velocity="5"/></joint>
  <joint name="j3" type="revolute"><parent link="link2"/><child link="link3"/><origin xyz="0.3 0 0"/>
    <axis xyz="0.7071067811865476 0 0.7071067811865476"/><limit lower="-2" upper="2" effort="10" velocity="5"/></joint>
  <joint name="tip_joint" type="fixed"><parent link="link3"/><child link="tip"/><origin xyz="0.25 0 0"/></joint>
</robot>
"""


def mjcf(tmp_path: Path, name: str = "arm.xml", angle: str = "radian", lo: str = "-2", hi: str = "2",
         geom: str = "") -> Path:
    p = tmp_path / name
    p.write_text(ARM_MJCF.format(angle=angle, lo=lo, hi=hi, geom=geom))
    return p


def test_an_mjcf_arm_equals_the_same_arm_as_a_urdf(tmp_path):
    """FK, Jacobian, J̇q̇, M and h of the MJCF model against the URDF model of the same arm, at random
    states: equal to 1e-9 (the quaternion in the MJCF is given to 7 digits: measured differences ~1e-8 in
    the tip position would show a wrong parse at the 1e-2 level; tolerance 1e-6)."""
    a = robots.from_mjcf(mjcf(tmp_path))
    (tmp_path / "arm.urdf").write_text(ARM_URDF)
    b = robots.from_urdf(tmp_path / "arm.urdf")
    assert a.joint_names == b.joint_names == ("j1", "j2", "j3")
    assert np.allclose(a.position_limits, b.position_limits)
    rng = np.random.default_rng(0)
    for _ in range(5):
        q, qd = rng.uniform(-1.5, 1.5, 3), rng.normal(0, 1, 3)
        for fa, fb in (("tip", "tip"), ("link3", "link3")):
            assert np.allclose(a.frame_position(q, fa), b.frame_position(q, fb), atol=1e-6)
            assert np.allclose(a.frame_jacobian(q, fa), b.frame_jacobian(q, fb), atol=1e-6)
            assert np.allclose(a.frame_jdot_qd(q, qd, fa), b.frame_jdot_qd(q, qd, fb), atol=1e-6)
        assert np.allclose(a.mass_matrix(q), b.mass_matrix(q), atol=1e-6)
        assert np.allclose(a.nonlinear_effects(q, qd), b.nonlinear_effects(q, qd), atol=1e-6)


def test_mjcf_ranges_are_in_degrees_unless_the_compiler_says_radians(tmp_path):
    r = robots.from_mjcf(mjcf(tmp_path, angle="degree", lo="-90", hi="45"))
    lo, hi = r.position_limits
    assert np.allclose(lo, -np.pi / 2) and np.allclose(hi, np.pi / 4)


def test_an_mjcf_robot_runs_on_the_kinematic_plant_and_is_refused_by_pybullet(tmp_path):
    r = robots.from_mjcf(mjcf(tmp_path), frames={"tool": ("tip", (0.0, 0.0, 0.02))})
    with robots.KinematicPlant(r, dt=1e-3) as plant:
        plant.reset(np.zeros(3))
        q, qd = plant.step_acceleration(np.ones(3))
    assert np.allclose(qd, 1e-3) and np.allclose(q, 0.5e-6)
    with pytest.raises(FileFormatError, match="MJCF model .* robots.KinematicPlant"):
        robots.BulletPlant(r)


def test_an_mjcf_arm_of_visual_geoms_only_is_refused_as_massless(tmp_path):
    """pinocchio counts only colliding geoms' mass: a model whose geoms are all contype=conaffinity=0
    and have no <inertial> has massless joints, refused by name."""
    text = ARM_MJCF.format(angle="radian", lo="-2", hi="2", geom='contype="0" conaffinity="0"')
    text = "\n".join(line for line in text.splitlines() if "<inertial" not in line)
    p = tmp_path / "visual.xml"
    p.write_text(text)
    with pytest.raises(FileFormatError, match=r"joint\(s\) \['j1', 'j2', 'j3'\] move no mass"):
        robots.from_mjcf(p)
    # the same geoms, colliding, give their mass from the default density (1000 kg/m³)
    p.write_text(text.replace(' contype="0" conaffinity="0"', ""))
    r = robots.from_mjcf(p)
    capsule = 1000 * (np.pi * 0.04**2 * 0.3 + 4 / 3 * np.pi * 0.04**3)
    assert r.model.inertias[1].mass == pytest.approx(capsule, rel=1e-9)


def test_bad_mjcf_files_are_named(tmp_path):
    with pytest.raises(FileFormatError, match="no such MJCF file"):
        robots.from_mjcf(tmp_path / "absent.xml")
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><body name='a'>")
    with pytest.raises(FileFormatError, match="pinocchio cannot load it as MJCF"):
        robots.from_mjcf(bad)
    ball = tmp_path / "ball.xml"
    ball.write_text(ARM_MJCF.format(angle="radian", lo="-2", hi="2", geom="").replace(
        '<joint name="j2" type="hinge" axis="0 1 0" range="-2 2"/>', '<joint name="j2" type="ball"/>'))
    with pytest.raises(InputError, match="joint 'j2' .* has 3 DoF"):
        robots.from_mjcf(ball)


def test_an_mjcf_arm_on_a_free_base_and_with_limit_overrides(tmp_path):
    """A ``<freejoint/>`` in the root body makes the base float (nq = nv + 1, the free-flyer conventions);
    ``limit_overrides`` gives the effort and velocity limits that pinocchio does not read from MJCF."""
    text = ARM_MJCF.format(angle="radian", lo="-2", hi="2", geom="").replace(
        '<joint name="j1" type="hinge" axis="0 0 1" range="-2 2"/>', '<freejoint name="root"/>')
    p = tmp_path / "free.xml"
    p.write_text(text)
    r = robots.from_mjcf(p, limit_overrides={"j2": {"effort": 12.0, "velocity": 3.0}})
    assert not r.fixed_base and (r.nq, r.nv) == (9, 8) and r.joint_names[6:] == ("j2", "j3")
    assert r.torque_limits[6] == 12.0 and r.velocity_limits[6] == 3.0
    assert np.isinf(r.torque_limits[7]) and np.isinf(r.velocity_limits[:6]).all()
    q = r.neutral()
    q[:3] = (0.2, -0.1, 0.3)  # the base moved: every frame moves with it
    fixed = robots.from_mjcf(mjcf(tmp_path))
    assert fixed.fixed_base
    assert np.allclose(r.frame_position(q, "tip"), fixed.frame_position(np.zeros(3), "tip") + (0.2, -0.1, 0.3))
