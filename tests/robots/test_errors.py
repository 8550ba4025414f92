"""Bad input: each error says what was wrong and what is valid."""

from __future__ import annotations

import numpy as np
import pytest

import robots
from wbc.errors import FileFormatError, InputError, ShapeError, UnknownNameError


@pytest.fixture(scope="module")
def arm():
    return robots.load("planar7")


def test_unknown_frame_lists_the_valid_ones(arm):
    with pytest.raises(UnknownNameError) as e:
        arm.frame_position(np.zeros(7), "hand")
    msg = str(e.value)
    assert "'hand'" in msg and "ee" in msg and "link_3" in msg
    assert isinstance(e.value, KeyError)
    for call in (
        lambda: arm.frame_jacobian(np.zeros(7), "tool"),
        lambda: arm.frame_jdot_qd(np.zeros(7), np.zeros(7), "tool"),
        lambda: arm.frame_rotation(np.zeros(7), "tool"),
    ):
        with pytest.raises(UnknownNameError, match="valid: .*ee"):
            call()


def test_unknown_robot_lists_the_presets():
    with pytest.raises(UnknownNameError, match="valid: go2, icub, kuka_iiwa, planar7, planar_two_arm"):
        robots.load("lwr")


def test_wrong_shapes(arm):
    with pytest.raises(ShapeError, match="q must have 7 entries, got 6"):
        arm.frame_position(np.zeros(6), "ee")
    with pytest.raises(ShapeError, match="qd must have 7"):
        arm.frame_jdot_qd(np.zeros(7), np.zeros(8), "ee")
    with pytest.raises(ShapeError, match="1-D"):
        arm.mass_matrix(np.zeros((7, 1)))
    with pytest.raises(ValueError, match="NaN"):
        arm.nonlinear_effects(np.full(7, np.nan), np.zeros(7))


def test_urdf_that_does_not_load_names_path_and_parser_message(tmp_path):
    bad = tmp_path / "broken.urdf"
    bad.write_text("<robot name='x'><link name='a'></robot>")
    with pytest.raises(FileFormatError) as e:
        robots.from_urdf(bad)
    assert str(bad) in str(e.value) and "mismatched tag" in str(e.value)
    missing = tmp_path / "nope.urdf"
    with pytest.raises(FileFormatError, match="nope.urdf: no such URDF file"):
        robots.from_urdf(missing)
    # well-formed XML that pinocchio's URDF parser rejects: a joint to an undefined link
    odd = tmp_path / "dangling.urdf"
    odd.write_text(
        "<robot name='x'><link name='a'/><joint name='j' type='revolute'><parent link='a'/>"
        "<child link='ghost'/><axis xyz='0 0 1'/><limit lower='-1' upper='1' effort='1' velocity='1'/></joint></robot>"
    )
    with pytest.raises(FileFormatError) as e:
        robots.from_urdf(odd)
    assert str(odd) in str(e.value) and "pinocchio cannot load it" in str(e.value)


def test_extra_frame_on_unknown_parent_lists_the_valid_ones():
    import pybullet_data

    path = pybullet_data.getDataPath() + "/kuka_iiwa/model.urdf"
    with pytest.raises(UnknownNameError, match="lbr_iiwa_link_7"):
        robots.from_urdf(path, frames={"tool": ("link_7", (0, 0, 0.1))})
    with pytest.raises(InputError, match="already exists"):
        robots.from_urdf(path, frames={"lbr_iiwa_link_7": "lbr_iiwa_link_6"})


def test_limits_check_names_every_offending_joint(arm):
    q = np.zeros(7)
    q[2], q[5] = 4.0, -3.5
    with pytest.raises(InputError) as e:
        arm.check_limits(q)
    assert "joint_3 = 4" in str(e.value) and "joint_6 = -3.5" in str(e.value)
    arm.check_limits(np.zeros(7))


def test_non_finite_states_are_rejected_on_every_cached_path(arm):
    from wbc.errors import NonFiniteError

    bad = np.zeros(7)
    bad[3] = np.nan
    for call in (
        lambda: arm.frame_position(bad, "ee"),
        lambda: arm.frame_jacobian(bad, "ee"),
        lambda: arm.frame_jdot_qd(np.zeros(7), bad, "ee"),
        lambda: arm.com_position(bad),
        lambda: arm.com_jdot_qd(np.zeros(7), bad),
        lambda: arm.mass_matrix(bad),
        lambda: arm.nonlinear_effects(np.zeros(7), bad),
    ):
        with pytest.raises(NonFiniteError, match="index \\(3,\\)"):
            call()


def test_unknown_preset_option_lists_the_valid_ones():
    with pytest.raises(UnknownNameError, match="option of robot 'planar7' 'links'; valid: gravity"):
        robots.load("planar7", links=5)


def test_reset_rejects_velocities_beyond_the_limits(arm):
    with robots.KinematicPlant(arm) as p:
        qd = np.zeros(7)
        qd[4] = -11.0  # 10 rad/s limit
        with pytest.raises(InputError, match="joint_5: \\|-11\\| > 10 rad/s"):
            p.reset(np.zeros(7), qd)


def test_parser_message_is_in_the_error(tmp_path):
    bad = tmp_path / "badlimit.urdf"
    bad.write_text(
        "<robot name='x'><link name='a'/><link name='b'/><joint name='j' type='revolute'><parent link='a'/>"
        "<child link='b'/><axis xyz='0 0 1'/><limit lower='low' upper='1' effort='1' velocity='1'/></joint></robot>"
    )
    with pytest.raises(FileFormatError) as e:
        robots.from_urdf(bad)
    msg = str(e.value)
    assert str(bad) in msg and "parser:" in msg and "lower value (low) is not a valid float" in msg


def test_extra_frame_rotation_must_be_a_rotation():
    import pybullet_data

    path = pybullet_data.getDataPath() + "/kuka_iiwa/model.urdf"
    with pytest.raises(InputError, match="not a rotation matrix"):
        robots.from_urdf(path, frames={"tool": ("lbr_iiwa_link_7", (0, 0, 0.1), 2 * np.eye(3))})
    R = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])
    r = robots.from_urdf(path, frames={"tool": ("lbr_iiwa_link_7", (0, 0, 0.1), R)})
    q = np.full(7, 0.3)
    np.testing.assert_allclose(r.frame_rotation(q, "tool"), r.frame_rotation(q, "lbr_iiwa_link_7") @ R, atol=1e-12)
