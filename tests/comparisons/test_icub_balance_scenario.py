"""The proposed Sec. V-D balance scenario (comparisons.demos.icub_balance_scenario): checks 1–4 of its docstring,
the right hand's grasp frame, rule 2's placement and the timing of the two arms."""

import itertools

import numpy as np
import pytest

from comparisons.demos import icub_balance_scenario as sc
from comparisons.demos import icub_balance_study as st


@pytest.fixture(scope="module")
def S():
    return st.Scene.load(heel=True)


@pytest.fixture(scope="module")
def heel_pairs(S):
    return st.heel_rows(S)


def test_the_grasp_frame_is_the_palm_centre(S):
    """right_grasp as the rule defines it from r_hand's collision hull; the whole hull on the hand's side of it."""
    from comparisons.demos import icub_palm as ip

    c, z = sc.grasp_point(S.robot)
    np.testing.assert_allclose(c, sc.GRASP_IN_HAND, atol=1e-4)
    np.testing.assert_allclose(z, sc.GRASP_Z_IN_HAND, atol=1e-4)
    R = sc.grasp_rotation()
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    v = ip.hand_hull(S.robot, sc.GRASP_LINK)
    assert ((v - c) @ R[:, 2]).min() > -1e-3  # nothing of the hand below the palm when it faces down
    q = sc.home(S.robot)
    for robot, qq in ((S.robot, q), (S.free, sc.free_posture(q))):  # both models carry the frame
        p = robot.frame_position(qq, "right_hand") + robot.frame_rotation(qq, "right_hand") @ sc.GRASP_IN_HAND
        np.testing.assert_allclose(robot.frame_position(qq, sc.GRASP_FRAME), p, atol=1e-9)


def test_objects_placed_by_rule_2(S):
    """Each object at the nearest grid point (from the table edge) that passes rule 2 with the grasp frame."""
    for name, p in sc.OBJECTS.items():
        found = st.object_point(S, name, sc.TABLE_Z, sc.TABLE_EDGE_X, sc.OUT_MARGIN)
        assert found is not None, name
        np.testing.assert_allclose(found, p, atol=1e-3)


def test_stance_and_world_frame(S):
    """Soles flat on z = 0 at the stance, ROOT_IN_WORLD as the model gives it, the home CoM inside the feet."""
    assert np.allclose(sc.root_in_world(S.robot), sc.ROOT_IN_WORLD, atol=1e-4)
    qf = sc.free_posture(sc.home(S.robot))
    for f in sc.SOLE_FRAMES:
        assert S.free.frame_position(qf, f)[2] == pytest.approx(0.0, abs=2e-4)
        assert S.free.frame_rotation(qf, f)[:, 2] @ [0, 0, 1] == pytest.approx(1.0, abs=1e-9)
    assert st.com_margin(S, sc.home(S.robot)) > 0.02
    f, _ = st.static_forces(S, sc.home(S.robot), hand=False)
    assert f is not None  # the robot stands at home on its feet alone


def test_single_reaches_leave_the_feet(S):
    """Checks 1–2: each object reachable by the grasp frame palm down (< 1 mm, < 1 mrad, joints ≥ JOINT_MARGIN
    inside), the right arm ≥ 1 cm from the table, the CoM ≥ OUT_MARGIN outside the feet's polygon, and no
    static forces on the soles alone."""
    for name, p in sc.OBJECTS.items():
        q, err = st.reach(S, {sc.GRASP_FRAME: p})
        assert err < 1e-3, name
        assert st.right_clearance(S, q) >= sc.TABLE_CLEARANCE, name
        assert st.joint_margin(S.robot, q) >= sc.JOINT_MARGIN, name
        assert st.com_margin(S, q) <= -sc.OUT_MARGIN, name
        f, _ = st.static_forces(S, q, hand=False)
        assert f is None, name


def test_single_contacts_reachable(S):
    for name, p in sc.CONTACTS.items():
        q, err = st.reach(S, {"left_hand": p})
        assert err < 1e-3 and st.joint_margin(S.robot, q) >= 0.0, name


@pytest.mark.xfail(strict=True, reason="measured: the single left reach (right arm at home) rolls the torso to its "
                   "0.52 rad limit for blue and red (margin 1 mrad), green 0.013 rad (0.021 before CONTACT_REACH 0.23); "
                   "the rule checks pairs only")
def test_single_contacts_with_joint_margin(S):
    for name, p in sc.CONTACTS.items():
        q, _ = st.reach(S, {"left_hand": p})
        assert st.joint_margin(S.robot, q) >= sc.JOINT_MARGIN, name


def test_pairs_supported_by_the_heel(heel_pairs):
    """Checks 1 and 3 (second version): all nine pairs reached with the left heel and the right palm flat; soles
    + heel (SurfaceContact) hold the posture within the torque limits (the "torques" force objective), the CoM
    ≥ IN_MARGIN inside soles + heel, the right arm clear of the table."""
    assert len(heel_pairs) == 9
    for p in heel_pairs:
        assert st.heel_ok(p), p
        assert p.hand_force > 0, p


def test_static_forces_balance_gravity(S):
    """The forces returned balance the weight: the normal forces sum to m g (no acceleration)."""
    q, _ = st.reach(S, {"left_hand": sc.CONTACTS["green"], sc.GRASP_FRAME: sc.OBJECTS["cake"]})
    f, s = st.static_forces(S, q, hand=True)
    assert sum(s.normal_forces(f).values()) == pytest.approx(S.free.total_mass * 9.81, rel=1e-6)


def test_layout(S):
    """Check 4: objects and contacts distinct, objects above the table top, inside its footprint."""
    for group in (sc.OBJECTS, sc.CONTACTS):
        for a, b in itertools.combinations(group.values(), 2):
            assert np.linalg.norm(a - b) >= 0.07
    depth, width = sc.TABLE_SIZE
    assert sc.TABLE_EDGE_X == pytest.approx(st.table_edge(S), abs=1e-3)
    for p in [*sc.OBJECTS.values(), *sc.CONTACTS.values()]:
        assert sc.TABLE_EDGE_X - depth <= p[0] <= sc.TABLE_EDGE_X and abs(p[1]) <= width / 2
    for name, p in sc.OBJECTS.items():
        assert p[2] == pytest.approx(sc.TABLE_Z + sc.GRASP_HEIGHT[name])
    assert all(p[2] == sc.TABLE_Z for p in sc.CONTACTS.values())
    # the table stands clear of the feet: its near edge ahead of the toes
    toes = st.base.support_polygon(S.robot, sc.home(S.robot))[:, 0].min()
    assert sc.TABLE_EDGE_X < toes - 0.02


def test_straight_legs_cannot_leave_the_feet(S):
    """Why the stance: with straight legs the CoM cannot pass the toes by reaching forward (torso + right arm)."""
    lim = st.reach_limit(S.at(0.0), "right", angles=(180,))
    assert lim[180] < 0.0


def test_the_robot_at_home_clears_the_table():
    """Rule 1's clearance, in pybullet: every link at home ≥ TABLE_CLEARANCE from the table (measured 1.4 cm)."""
    import robots
    from robots.plant import Floor

    fixed = robots.load("icub")
    free = sc.load_free()
    with robots.BulletPlant(free, dt=1e-3, floor=Floor(friction=sc.SOLE_MU)) as plant:
        centre, size, height = sc.table_in_world()
        table = plant.add_table(centre, size, height, friction=sc.HAND_MU)
        plant.reset(plant.place_on_floor(sc.free_posture(sc.home(fixed)), clearance=0.0))
        d = plant.link_distances(table, max_distance=0.3)
    assert min(d.values()) >= sc.TABLE_CLEARANCE, sorted(d.items(), key=lambda kv: kv[1])[:3]


def test_the_left_heel_touches_before_the_com_leaves(S):
    """The timing rule (RIGHT_DELAY): along fixed-seed demonstrations the CoM leaves the feet only after the left
    heel has touched, and from the touch on it stays inside the polygon of feet + heel (pair IK along the path)."""
    for c, o, seed in (("blue", "marker", 0), ("red", "cake", 1)):
        tm = st.pair_timing(S, c, o, seed, every=10)
        assert tm.worst_ik < 1e-3, tm
        assert tm.leave is not None and tm.leave > tm.touch, tm
        assert tm.min_margin_after_touch > 0.0, tm
