"""Bad URDF input is refused by name, missing collision meshes are not silently ignored, and model mismatch
(``inertia_scale``) scales exactly what it says."""

from __future__ import annotations

import warnings
import xml.etree.ElementTree as ET

import numpy as np
import pybullet_data
import pytest

import robots
from robots import urdf
from wbc.errors import FileFormatError, InputError, UnknownNameError

IIWA = pybullet_data.getDataPath() + "/kuka_iiwa/model.urdf"


def _two_links(arm_inertial: str, extra: str = "", arm_extra: str = "") -> str:
    return f"""<robot name="r">
      <link name="base"><inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>
      <link name="arm">{arm_inertial}{arm_extra}</link>
      <joint name="j" type="revolute"><parent link="base"/><child link="arm"/><axis xyz="0 0 1"/>
        <origin xyz="0 0 0.1"/><limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
      {extra}
    </robot>"""


def _inertial(mass: str, ixx="0.1", ixy="0", ixz="0", iyy="0.1", iyz="0", izz="0.1", xyz="0.2 0 0") -> str:
    return (f'<inertial><origin xyz="{xyz}"/><mass value="{mass}"/>'
            f'<inertia ixx="{ixx}" ixy="{ixy}" ixz="{ixz}" iyy="{iyy}" iyz="{iyz}" izz="{izz}"/></inertial>')


def _write(tmp_path, text: str, name: str = "r.urdf"):
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.mark.parametrize("mass", ["-1", "-1e93"])
def test_a_negative_mass_is_refused_naming_the_link_and_the_value(tmp_path, mass):
    p = _write(tmp_path, _two_links(_inertial(mass)))
    with pytest.raises(FileFormatError) as e:
        robots.from_urdf(p)
    msg = str(e.value)
    assert str(p) in msg and "link 'arm'" in msg and "negative mass" in msg and repr(float(mass)) in msg


def test_an_indefinite_inertia_tensor_is_refused_with_its_eigenvalues(tmp_path):
    # positive diagonal, but |ixy| > sqrt(ixx iyy): eigenvalues 0.1 ± 0.5
    p = _write(tmp_path, _two_links(_inertial("1", ixy="0.5")))
    with pytest.raises(FileFormatError, match=r"link 'arm': its inertia tensor is not positive semi-definite .*-0\.4"):
        robots.from_urdf(p)
    p = _write(tmp_path, _two_links(_inertial("1", izz="-1e93")), "neg.urdf")
    with pytest.raises(FileFormatError, match="link 'arm'.*not positive semi-definite"):
        robots.from_urdf(p)


def test_the_refused_tensor_is_the_one_whose_mass_matrix_is_indefinite(tmp_path):
    """What the check protects against: pinocchio alone builds such a model, and its M(q) is not positive."""
    import pinocchio as pin

    p = _write(tmp_path, _two_links(_inertial("1", xyz="0 0 0", izz="-1e93")))
    model = pin.buildModelFromUrdf(str(p))
    M = pin.crba(model, model.createData(), np.zeros(1))
    assert M[0, 0] < 0  # -1e93: what the unchecked loader handed the controller
    with pytest.raises(FileFormatError):
        robots.from_urdf(p)


def test_zero_mass_with_a_tensor_is_refused_but_massless_frames_load(tmp_path):
    p = _write(tmp_path, _two_links(_inertial("0")))
    with pytest.raises(FileFormatError, match="link 'arm' has mass 0 kg but an inertia tensor"):
        robots.from_urdf(p)
    # a massless frame (explicit zeros, as in icub-models) on a fixed joint is a frame, not a body
    frame = ('<link name="imu">' + _inertial("0", "0", "0", "0", "0", "0", "0", xyz="0 0 0") + "</link>"
             '<joint name="f" type="fixed"><parent link="arm"/><child link="imu"/></joint>')
    r = robots.from_urdf(_write(tmp_path, _two_links(_inertial("1"), extra=frame), "frame.urdf"))
    assert "imu" in r.frames and r.mass_matrix(np.zeros(1))[0, 0] > 0
    # the iiwa's fixed root has mass 0 and a tensor: it never enters M(q), and the preset loads
    assert robots.load("kuka_iiwa").nv == 7


def test_a_joint_that_moves_no_inertia_is_refused(tmp_path):
    p = _write(tmp_path, _two_links(""))  # <link name="arm"></link>: nothing moves with j
    with pytest.raises(FileFormatError, match="joint 'j' moves only massless links .*singular"):
        robots.from_urdf(p)


def test_non_numbers_and_nan_are_refused(tmp_path):
    with pytest.raises(FileFormatError, match="link 'arm'.*NaN or inf"):
        robots.from_urdf(_write(tmp_path, _two_links(_inertial("nan")), "nan.urdf"))


# ---------------------------------------------------------------- missing collision meshes
def _mesh_robot(tmp_path):
    box = '<collision><geometry><box size="0.05 0.05 0.05"/></geometry></collision>'
    lost = '<collision><geometry><mesh filename="package://nowhere/arm.stl"/></geometry></collision>'
    text = _two_links(_inertial("1"), arm_extra=lost).replace(
        "<link name=\"base\">", "<link name=\"base\">" + box)
    return _write(tmp_path, text, "mesh.urdf")


def test_a_missing_collision_mesh_warns_naming_the_link_and_distance_queries_refuse_it(tmp_path):
    p = _mesh_robot(tmp_path)
    assert urdf.missing_collision_meshes(p) == {"arm": ["package://nowhere/arm.stl"]}
    r = robots.from_urdf(p)
    with pytest.warns(urdf.MissingMeshWarning, match=r"arm \(package://nowhere/arm.stl\)"):
        plant = robots.KinematicPlant(r)
        s = plant.add_sphere([0.0, 0.0, 0.6], 0.05)
    with plant:
        with pytest.raises(FileFormatError, match="collision mesh of link.*'arm'.*not found"):
            plant.min_distance(s)  # the whole robot: the arm's distance is unknown, not inf
        with pytest.raises(FileFormatError, match="'arm'"):
            plant.min_distance(s, link="arm")
        with pytest.raises(FileFormatError):
            plant.link_distances(s)
        with pytest.raises(FileFormatError):
            plant.obstacle_distances()
        # a link whose shape is there still answers (the box on the base, 0.6 - 0.025 - 0.05 away)
        assert plant.min_distance(s, link="base") == pytest.approx(0.525, abs=2e-3)


def test_without_the_check_the_dropped_mesh_read_as_no_obstacle_in_range(tmp_path):
    """The defect the refusal replaces: pybullet, given the copy without the mesh, reports nothing in range."""
    import pybullet as pb

    p = _mesh_robot(tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", urdf.MissingMeshWarning)
        copy = urdf.bullet_copy(p)
    c = pb.connect(pb.DIRECT)
    try:
        body = pb.loadURDF(str(copy), useFixedBase=True, physicsClientId=c)
        sphere = pb.createMultiBody(0, pb.createCollisionShape(pb.GEOM_SPHERE, radius=0.05, physicsClientId=c),
                                    basePosition=[0.0, 0.0, 0.12], physicsClientId=c)  # inside the arm's volume
        assert pb.getClosestPoints(body, sphere, 1.0, linkIndexA=0, physicsClientId=c) == ()
    finally:
        pb.disconnect(physicsClientId=c)


def test_the_presets_lose_no_collision_mesh():
    for name in ("kuka_iiwa", "icub"):
        r = robots.load(name)
        assert urdf.missing_collision_meshes(r.urdf_path, r.package_dirs) == {}, name


# ---------------------------------------------------------------- model mismatch: inertia_scale
@pytest.mark.parametrize("s", [0.8, 1.2])
def test_a_uniform_inertia_scale_scales_M_C_and_G_exactly(s):
    nominal, scaled = robots.load("kuka_iiwa"), robots.load("kuka_iiwa", inertia_scale=s)
    rng = np.random.default_rng(3)
    for _ in range(5):
        q, qd = nominal.random_configuration(rng), rng.normal(size=7)
        np.testing.assert_allclose(scaled.mass_matrix(q), s * nominal.mass_matrix(q), rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(scaled.nonlinear_effects(q, qd), s * nominal.nonlinear_effects(q, qd),
                                   rtol=1e-12, atol=1e-13)
    assert scaled.total_mass == pytest.approx(s * nominal.total_mass, rel=1e-14)
    # kinematics untouched
    np.testing.assert_array_equal(scaled.frame_position(q, "ee"), nominal.frame_position(q, "ee"))


def test_one_link_scaled_equals_the_urdf_edited_by_hand(tmp_path):
    root = ET.parse(IIWA).getroot()
    for link in root.findall("link"):
        if link.get("name") == "lbr_iiwa_link_7":
            m = link.find("inertial/mass")
            m.set("value", repr(2.0 * float(m.get("value"))))
            t = link.find("inertial/inertia")
            for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"):
                t.set(k, repr(2.0 * float(t.get(k, "0"))))
    (tmp_path / "meshes").symlink_to(pybullet_data.getDataPath() + "/kuka_iiwa/meshes")
    edited = robots.from_urdf(_write(tmp_path, ET.tostring(root, encoding="unicode"), "edited.urdf"))
    scaled = robots.from_urdf(IIWA, inertia_scale={"lbr_iiwa_link_7": 2.0})
    nominal = robots.from_urdf(IIWA)
    q = nominal.random_configuration(np.random.default_rng(0))
    np.testing.assert_allclose(scaled.mass_matrix(q), edited.mass_matrix(q), rtol=1e-14, atol=1e-15)
    assert not np.allclose(scaled.mass_matrix(q), nominal.mass_matrix(q))


def test_the_scaled_robot_is_scaled_in_pybullet_too_and_moves_differently():
    nominal, scaled = robots.load("kuka_iiwa"), robots.load("kuka_iiwa", inertia_scale=1.2)
    q0 = np.array([0.3, 0.5, -0.2, -1.2, 0.1, 0.8, 0.0])
    u = np.full(7, 2.0)
    out = {}
    for name, r in (("nominal", nominal), ("scaled", scaled)):
        with robots.BulletPlant(r) as plant:
            np.testing.assert_allclose(plant.world.mass_matrix(q0), r.mass_matrix(q0), rtol=1e-12, atol=1e-14)
            plant.reset(q0)
            plant.step_torque(u)
            out[name] = plant.qdd.copy()  # pybullet's realised acceleration
            np.testing.assert_allclose(out[name], r.forward_dynamics(q0, np.zeros(7), u), rtol=1e-8, atol=1e-8)
    # the same torque accelerates the 20 % heavier arm differently: what a controller with a wrong model meets
    assert np.abs(out["scaled"] - out["nominal"]).max() > 0.1


@pytest.mark.parametrize("bad, err", [(0.0, InputError), (-1.0, InputError), (float("nan"), InputError),
                                      ("heavy", InputError), ({"no_such_link": 1.1}, UnknownNameError),
                                      ({"lbr_iiwa_link_3": 0}, InputError)])
def test_a_bad_inertia_scale_is_refused_by_name(bad, err):
    with pytest.raises(err):
        robots.from_urdf(IIWA, inertia_scale=bad)


# ---------------------------------------------------------------- iCub: no placeholder limits
def test_no_icub_joint_keeps_a_placeholder_limit():
    from robots.limit_tables import ICUB_LIMITS

    r = robots.load("icub")
    assert (r.torque_limits < 1e4).all() and (r.velocity_limits < 1e4).all()
    assert np.isfinite(r.torque_limits).all() and np.isfinite(r.velocity_limits).all()
    names = list(r.joint_names)
    for joint, lim in ICUB_LIMITS.items():
        i = names.index(joint)
        assert r.torque_limits[i] == lim["effort"] and r.velocity_limits[i] == lim["velocity"]
    # the legs keep the URDF's own figures
    assert r.torque_limits[names.index("l_hip_pitch")] == 55.5 and r.velocity_limits[names.index("l_knee")] == 7.64


def test_the_icub_urdf_itself_holds_the_placeholders_the_table_replaces():
    raw = robots.from_urdf(robots.load("icub").urdf_path)
    assert raw.torque_limits.max() >= 1e4 and raw.velocity_limits.max() >= 1e4


def test_limit_overrides_are_checked():
    with pytest.raises(UnknownNameError, match="lbr_iiwa_joint_1"):
        robots.from_urdf(IIWA, limit_overrides={"elbow": {"effort": 1.0}})
    with pytest.raises(UnknownNameError, match="effort"):
        robots.from_urdf(IIWA, limit_overrides={"lbr_iiwa_joint_1": {"torque": 1.0}})
    with pytest.raises(InputError):
        robots.from_urdf(IIWA, limit_overrides={"lbr_iiwa_joint_1": {"effort": -1.0}})
    r = robots.from_urdf(IIWA, limit_overrides={"lbr_iiwa_joint_2": {"velocity": 1.5}})
    assert r.velocity_limits[1] == 1.5 and r.velocity_limits[0] == 10.0
