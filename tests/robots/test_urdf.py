"""The pybullet-ready URDF copy: each rewrite leaves the physics unchanged."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest

from robots import urdf


def _tensor(inertial):
    t = inertial.find("inertia")
    v = {k: float(t.get(k)) for k in urdf._INERTIA_KEYS}
    I = np.zeros((3, 3))
    for k, (i, j) in urdf._INERTIA_KEYS.items():
        I[i, j] = I[j, i] = v[k]
    rpy = [float(x) for x in inertial.find("origin").get("rpy").split()]
    R = urdf._rpy_matrix(*rpy)
    return R @ I @ R.T  # in the link frame


def _inertial(rpy, I):
    el = ET.Element("inertial")
    ET.SubElement(el, "origin", xyz="0.1 0 0", rpy=" ".join(repr(float(v)) for v in rpy))
    ET.SubElement(el, "mass", value="1")
    keys = {k: repr(float(I[i, j])) for k, (i, j) in urdf._INERTIA_KEYS.items()}
    ET.SubElement(el, "inertia", **keys)
    return el


@pytest.mark.parametrize("seed", range(5))
def test_principal_and_unrotated_inertials_are_the_same_tensor(seed):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(3, 3))
    I = A @ A.T + 0.1 * np.eye(3)
    rpy = rng.uniform(-3, 3, 3)
    ref = _tensor(_inertial(rpy, I))
    for rewrite in (urdf._principal_inertial, urdf._unrotate_inertial):
        el = _inertial(rpy, I)
        rewrite(el)
        np.testing.assert_allclose(_tensor(el), ref, atol=1e-12)
    el = _inertial(rpy, I)
    urdf._principal_inertial(el)
    t = el.find("inertia")
    assert float(t.get("ixy")) == float(t.get("ixz")) == float(t.get("iyz")) == 0.0


@pytest.mark.parametrize("rpy", [(0.3, -1.2, 2.5), (0.0, np.pi / 2, 0.4), (1.0, -np.pi / 2, -2.0), (0, 0, 0)])
def test_rpy_round_trip(rpy):
    R = urdf._rpy_matrix(*rpy)
    np.testing.assert_allclose(urdf._rpy_matrix(*urdf._rpy_of(R)), R, atol=1e-12)


def test_massless_frames_are_pruned_and_meshes_resolved(tmp_path):
    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "a.stl").write_bytes(b"")
    text = """<robot name="r">
      <link name="base"><inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="1"/>
        <inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>
      <link name="arm"><inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="1"/>
        <inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>
        <collision><geometry><mesh filename="meshes/a.stl"/></geometry></collision>
        <collision><geometry><mesh filename="package://nowhere/b.stl"/></geometry></collision></link>
      <link name="sensor"/><link name="sensor_tip"/>
      <joint name="j" type="revolute"><parent link="base"/><child link="arm"/><axis xyz="0 0 2"/>
        <limit lower="-1" upper="1" effort="1" velocity="1"/><dynamics damping="0.7" friction="0.2"/></joint>
      <joint name="f" type="fixed"><parent link="arm"/><child link="sensor"/></joint>
      <joint name="g" type="fixed"><parent link="sensor"/><child link="sensor_tip"/></joint>
    </robot>"""
    src = tmp_path / "r.urdf"
    src.write_text(text)
    root = ET.parse(urdf.bullet_copy(src)).getroot()
    assert [l.get("name") for l in root.findall("link")] == ["base", "arm"]
    cols = root.findall("link/collision")
    assert len(cols) == 1 and cols[0].find("geometry/mesh").get("filename") == str(tmp_path / "meshes" / "a.stl")
    j = root.find("joint")
    assert j.find("axis").get("xyz") == "0.0 0.0 1.0"
    assert j.find("dynamics").get("damping") == "0" and j.find("dynamics").get("friction") == "0"
