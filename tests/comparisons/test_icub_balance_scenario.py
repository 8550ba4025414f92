"""The proposed Sec. V-D balance scenario (comparisons.demos.icub_balance_scenario): checks 1–4 of its docstring."""

import itertools

import numpy as np
import pytest

from comparisons.demos import icub_balance_scenario as sc
from comparisons.demos import icub_balance_study as st


@pytest.fixture(scope="module")
def S():
    return st.Scene.load()


@pytest.fixture(scope="module")
def pairs(S):
    return st.pair_rows(S)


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
    """Checks 1–2: each object reachable (< 1 mm, joints ≥ JOINT_MARGIN inside), the CoM ≥ OUT_MARGIN outside
    the feet's polygon, and no static forces on the soles alone."""
    for name, p in sc.OBJECTS.items():
        q, err = st.reach(S, {"right_hand": p})
        assert err < 1e-3, name
        assert st.joint_margin(S.robot, q) >= sc.JOINT_MARGIN, name
        assert st.com_margin(S, q) <= -sc.OUT_MARGIN, name
        f, _ = st.static_forces(S, q, hand=False)
        assert f is None, name


def test_single_contacts_reachable(S):
    for name, p in sc.CONTACTS.items():
        q, err = st.reach(S, {"left_hand": p})
        assert err < 1e-3 and st.joint_margin(S.robot, q) >= 0.0, name


@pytest.mark.xfail(strict=True, reason="measured: the single left reach (right arm at home) rolls the torso to its "
                   "0.52 rad limit for blue and red (margin 1 mrad), green 0.021 rad; the rule checked pairs only")
def test_single_contacts_with_joint_margin(S):
    for name, p in sc.CONTACTS.items():
        q, _ = st.reach(S, {"left_hand": p})
        assert st.joint_margin(S.robot, q) >= sc.JOINT_MARGIN, name


def test_pairs_supported_by_the_hand(pairs):
    """Checks 1 and 3: all nine pairs reachable; soles + palm (μ = 0.5, +z) hold the posture statically."""
    assert len(pairs) == 9
    for p in pairs:
        assert p.ik_error < 1e-3 and p.joint_margin >= sc.JOINT_MARGIN, p
        assert p.margin_feet < 0 < sc.IN_MARGIN <= p.margin_hand, p
        assert p.hand_force is not None and p.hand_force > 0, p
        assert 0 < p.least_hand_force <= p.hand_force + 1e-6, p


def test_static_forces_balance_gravity(S):
    """The forces returned balance the weight: the normal forces sum to m g (no acceleration)."""
    q, _ = st.reach(S, {"left_hand": sc.CONTACTS["green"], "right_hand": sc.OBJECTS["cake"]})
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
