"""The recommended way for the iCub's left hand to lean on the table: the heel of the palm flat, as a
SurfaceContact (comparisons/demos/icub_palm.py).

Geometry (the patch lies on the hand's collision hull, the wrist pitch axis projects inside its face), the
IK variant (heel flat at the contact, < 1 mm, < 1 mrad, joints 0.03 rad inside their limits), the statics
(supporting_forces within the iCub's torque limits for every reached pair, where the scenario's point
contact at l_hand needs up to 1.24× the limits) and one pybullet hold (the table touches the hand on that
face only and the robot stands with its torques saturated at the limits).
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from comparisons.demos import icub_balance_scenario as sc
from comparisons.demos import icub_palm as ip
from wbc.contacts import SurfaceContact
from wbc.errors import UnknownNameError

#: The scenario this study measured (icub_balance_scenario before the grasp study re-placed the table, the
#: contacts and the objects for the right hand's grasp frame: table top 0.04 m higher, contacts 3 cm nearer,
#: objects for the wrist frame ``right_hand``). The study's figures are those of this scenario; the re-placed
#: one is checked with the heel by tests/comparisons/test_icub_balance_scenario.py.
STUDIED = {
    "TABLE_Z": -0.20, "TABLE_EDGE_X": -0.071, "CONTACT_REACH": 0.20,
    "CONTACTS": {"blue": np.array([-0.171, -0.125, -0.20]), "green": np.array([-0.271, -0.075, -0.20]),
                 "red": np.array([-0.221, -0.175, -0.20])},
    "OBJECTS": {"marker": np.array([-0.411, 0.16, -0.08]), "ball": np.array([-0.311, 0.25, -0.16]),
                "cake": np.array([-0.341, 0.08, -0.17])},
}


@pytest.fixture(scope="module", autouse=True)
def studied_scenario():
    """The scenario module's constants as this study measured them, for this module's tests."""
    with pytest.MonkeyPatch.context() as mp:
        for key, value in STUDIED.items():
            mp.setattr(sc, key, value)
        yield


PAIRS = list(itertools.product(STUDIED["CONTACTS"], STUDIED["OBJECTS"]))
#: the one pair whose heel-flat posture needs a joint closer than JOINT_MARGIN to its limit (measured: reached
#: with 1 mrad of margin, 8 mm / 2.3 mrad short with 0.03 rad)
UNREACHED = ("blue", "marker")


@pytest.fixture(scope="module")
def scene():
    return ip.load_scene()


@pytest.fixture(scope="module")
def heel(scene):
    return ip.palm_patches(scene.robot)["heel"]


@pytest.fixture(scope="module")
def postures(scene):
    """The heel-flat postures of the pairs but UNREACHED (whose failing search alone takes ~10 s)."""
    return {(c, o): ip.pair_posture(scene, "heel", sc.CONTACTS[c], sc.OBJECTS[o]) for c, o in PAIRS
            if (c, o) != UNREACHED}


# ---------------------------------------------------------------------------------------- geometry
def test_the_heel_patch_is_a_face_of_the_hull_on_the_palm_side(scene, heel):
    v = ip.hand_hull(scene.robot)
    R, c = heel.frame_R, heel.centre
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    height = (v - c) @ R[:, 2]  # along the normal into the hand: the whole hull on one side, some on the plane
    assert height.min() > -ip.FACE_TOL and (np.abs(height) < ip.FACE_TOL).sum() >= 3
    assert R[:, 2] @ np.array([0.0, 1.0, 0.0]) >= 0.95  # the palm side (-y of l_hand), within 18 deg
    # the rectangle inside the face's polygon (its corners in the polygon's hull)
    poly = heel.polygon[ConvexHull(heel.polygon).vertices]
    corners = ((heel.corners() - c) @ R[:, :2])
    hull = ConvexHull(np.vstack([poly, corners]))
    assert ConvexHull(poly).volume == pytest.approx(hull.volume, rel=1e-6)
    assert heel.length * heel.width > 2e-4  # m², measured 3.18 x 0.93 cm


def test_a_force_normal_to_the_heel_face_can_pass_through_the_wrist_pitch_axis(scene, heel):
    """The rule that picked the face: the pitch lever changes sign across it (at the neutral posture)."""
    faces = ip.hull_faces(ip.hand_hull(scene.robot))
    face = min(faces, key=lambda f: np.linalg.norm(f.n + heel.frame_R[:, 2]))
    lev = ip.wrist_levers(scene.robot, scene.robot.neutral(), face.points, face.n)
    assert lev["l_wrist_pitch"].min() < 0 < lev["l_wrist_pitch"].max()
    # the lever is the finite-difference moment: τ_j = u_j · ((p − a_j) × f) from the pinocchio kinematics
    q = scene.robot.neutral()
    ix = scene.robot.joint_names.index("l_wrist_pitch")
    p = face.points[0]
    eps = 1e-6
    dq = np.zeros(scene.robot.nv)
    dq[ix] = eps
    R0, o0 = scene.robot.frame_rotation(q, "l_hand"), scene.robot.frame_position(q, "l_hand")
    R1, o1 = scene.robot.frame_rotation(q + dq, "l_hand"), scene.robot.frame_position(q + dq, "l_hand")
    v = ((o1 + R1 @ p) - (o0 + R0 @ p)) / eps  # the point's velocity per unit joint speed
    assert v @ (-R0 @ face.n) == pytest.approx(lev["l_wrist_pitch"][0], abs=1e-6)


def test_bad_names_are_named_errors(scene):
    with pytest.raises(UnknownNameError):
        ip.hand_contact(scene, "elbow")
    with pytest.raises(UnknownNameError):
        ip._collision_mesh(scene.robot.urdf_path, "no_such_link")


# ---------------------------------------------------------------------------------------- IK
def test_the_ik_puts_the_heel_flat_at_every_contact_but_one_pair(scene, postures):
    lo, hi = scene.robot.position_limits
    assert len(postures) == 8
    for pair, (q, err, tilt) in postures.items():
        z = scene.robot.frame_rotation(q, "left_palm_heel")[:, 2]
        assert err < 1e-3 and tilt < 1e-3, pair
        assert np.arccos(min(1.0, z[2])) < 1e-3
        np.testing.assert_allclose(scene.robot.frame_position(q, "left_palm_heel"), sc.CONTACTS[pair[0]], atol=1e-3)
        np.testing.assert_allclose(scene.robot.frame_position(q, "right_hand"), sc.OBJECTS[pair[1]], atol=1e-3)
        assert min((q - lo).min(), (hi - q).min()) >= sc.JOINT_MARGIN - 1e-9, pair


# ---------------------------------------------------------------------------------------- statics
def test_the_heel_holds_every_reached_pair_within_the_torque_limits(scene, postures):
    scales = []
    for (c, o), (q, err, tilt) in postures.items():
        r = ip.statics(scene, "heel", sc.CONTACTS[c], sc.OBJECTS[o], (c, o), q=q)
        assert not r.feet_alone  # the scenario's point: the soles alone cannot hold it
        assert r.supported_in_limits, (c, o)
        scales.append(r.torque_scale)
        # the forces that supporting_forces returned balance the base and keep every joint within its limit
        s, M, h = ip.contact_stack(scene, q, "heel", True)
        from wbc.contact_forces import supporting_forces

        f = supporting_forces(np.zeros(scene.free.nv), M, h, s)
        np.testing.assert_allclose(s.J[:, :6].T @ f, h[:6], atol=1e-6 * np.abs(h[:6]).max())
        tau = ip.joint_torques(scene, q, s, h, f)
        assert (np.abs(tau) <= s.tau_max * (1 + 1e-6) + 1e-9).all()
        assert (s.C @ f <= s.d + 1e-6).all()
        assert isinstance(s.contacts[-1], SurfaceContact)
    assert max(scales) < 0.5  # measured 0.21 ... 0.26: every joint keeps 3/4 of its torque


def test_the_point_contact_at_l_hand_needs_more_than_the_limits(scene):
    """The problem as found: with the table's edge 3 cm ahead of the toes 7 of 9 pairs needed more than the limits;
    at the scenario's 5 cm (contacts 2 cm further out, a longer lever) 3 of 9 do, and every pair needs more
    than 0.9 of them (measured: 0.91–1.19)."""
    scales = []
    for c, o in PAIRS:
        q, err, _ = ip.pair_posture(scene, "point", sc.CONTACTS[c], sc.OBJECTS[o])
        assert err < 1e-3
        scales.append(ip.torque_scale(scene, q, "point")[0])
    assert min(scales) > 0.9 and sum(s > 1 for s in scales) >= 3


# ---------------------------------------------------------------------------------------- pybullet
def test_in_pybullet_the_table_touches_the_heel_face_and_the_robot_stands_at_saturated_torques(scene, heel, postures):
    q, _, _ = postures[("green", "cake")]
    shift, d0 = ip.leg_clear_shift(scene)
    assert d0 > 0 and shift == 0  # the scenario's table (edge 5 cm ahead of the toes) clears the knees
    ff = ip.static_feedforward(scene, q, "heel")
    h = ip.bullet_hold(scene, q, "heel", feedforward=ff, clip=True, edge_shift=shift)
    assert set(h.touches) == {"l_hand"}
    t = h.touches["l_hand"]
    # every contact point on the heel face's plane (bullet's ~1 mm margin)
    assert np.abs((t.points - heel.centre) @ heel.frame_R[:, 2]).max() < 2e-3
    assert h.hand_force > 20.0  # N, it carries weight (the least it must: ~31 N)
    assert abs(h.hand_force + h.feet_force - h.weight) < 0.02 * h.weight
    assert h.joint_drift < 0.05 and h.hand_slip < 2e-3
    assert all(v <= 1.0 + 1e-9 for v in h.wrist_ratio.values())
