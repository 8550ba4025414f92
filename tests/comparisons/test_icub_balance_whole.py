"""The whole-body IK of the balance scenario (comparisons/demos/icub_balance_whole.py): the soles stay where they
stand, the hands reach their targets, the CoM is held where asked, the hierarchy does not trade level 1 for the
CoM, and with its legs the iCub reaches a contact it could not reach balanced with its legs held."""

from __future__ import annotations

import numpy as np
import pytest

from comparisons.demos import icub_balance_demos as bd
from comparisons.demos import icub_balance_scenario as sc
from comparisons.demos import icub_balance_whole as wb
from comparisons.demos import icub_palm as ip


@pytest.fixture(scope="module")
def models():
    fixed = ip.load_fixed()
    return fixed, ip.load_free(fixed)


def test_hierarchy_rate_keeps_the_first_level_exact_whatever_the_second_asks():
    rng = np.random.default_rng(0)
    for _ in range(20):
        n = 12
        A1, b1 = rng.standard_normal((4, n)), rng.standard_normal(4)
        A2, b2 = rng.standard_normal((10, n)), rng.standard_normal(10)  # 4 + 10 > 12: level 2 cannot be met
        movable = np.ones(n, bool)
        qd = wb.hierarchy_rate([(A1, b1), (A2, b2)], np.zeros(n), movable, np.zeros(n - 6), -np.ones(n - 6),
                               np.ones(n - 6))
        np.testing.assert_allclose(A1 @ qd, b1, atol=1e-5)  # damped (λ² = 1e-6): to the damping's size
        # level 2 is met as well as level 1 allows: its residual is the least in level 1's null space
        N = np.eye(n) - np.linalg.pinv(A1) @ A1
        best = np.linalg.lstsq(A2 @ N, b2 - A2 @ np.linalg.pinv(A1) @ b1, rcond=None)[0]
        opt = np.linalg.norm(A2 @ (np.linalg.pinv(A1) @ b1 + N @ best) - b2)
        assert np.linalg.norm(A2 @ qd - b2) <= opt + 1e-4


def test_a_joint_on_its_bound_is_held():
    n = 8
    A, b = np.hstack([np.zeros((2, 6)), np.eye(2)]), np.array([1.0, -1.0])  # the two joints (columns 6, 7)
    qd = wb.hierarchy_rate([(A, b)], np.zeros(n), np.ones(n, bool), np.array([1.0, 0.0]), np.array([-1.0, -1.0]),
                           np.array([1.0, 1.0]))
    assert qd[6] == 0.0 and qd[7] == pytest.approx(-1.0, abs=1e-5)  # joint 0 at its upper bound, asked outwards


def test_the_heel_reaches_green_flat_with_the_com_held_at_home(models):
    fixed, free = models
    q0 = sc.free_posture(sc.home(fixed))
    target = sc.to_world(sc.CONTACTS["green"])
    r = wb.balanced_reach(free, q0, {bd.HEEL: target}, (bd.HEEL,))
    assert r.error < 1e-6
    np.testing.assert_allclose(free.frame_position(r.q, bd.HEEL), target, atol=1e-6)
    assert free.frame_rotation(r.q, bd.HEEL)[2, 2] > np.cos(1e-5)  # flat
    for f in sc.SOLE_FRAMES:  # the soles where they stood
        np.testing.assert_allclose(free.frame_position(r.q, f), free.frame_position(q0, f), atol=1e-6)
        np.testing.assert_allclose(free.frame_rotation(r.q, f), free.frame_rotation(q0, f), atol=1e-6)
    np.testing.assert_allclose(r.com, free.com_position(q0)[:2], atol=1e-5)
    lo, hi = free.position_limits
    assert (r.q[7:] >= lo[6:] + sc.JOINT_MARGIN).all() and (r.q[7:] <= hi[6:] - sc.JOINT_MARGIN).all()
    # with the legs held at the stance (the demonstrations' IK) the same contact puts the CoM outside the feet
    q_legs, err, _ = ip.reach_flat(fixed, {bd.HEEL: sc.CONTACTS["green"]}, bd.HEEL, q0=sc.home(fixed))
    assert err < 1e-5
    q_legs = sc.free_posture(sc.with_stance(fixed, q_legs))
    from wbc.support import polygon_margin

    assert polygon_margin(wb.feet_polygon(free, q0), free.com_position(q_legs)) < -0.01
    assert r.margin > 0.02


def test_a_whole_body_left_demonstration_keeps_the_soles_and_the_com_and_ends_flat(models):
    """The whole-body teacher (legs moving, CoM held): the soles do not move (< 1 mm), the CoM stays where it
    was at home (< 5 mm) — inside the feet, where the legs-held teacher's leaves them — and the heel ends
    flat on the table at its drawn end point."""
    fixed, free = models
    q0 = sc.free_posture(sc.home(fixed))
    d = bd.task_demos(fixed, "left", "green", 1, np.random.default_rng(3), 0.02, 0.005, whole_body=free,
                      noise=False)
    assert d.meta["whole_body"] and set(d.channels) == {"q", "hand", "normal", "com", "base"}
    q = np.hstack([d.channels["base"][0], d.channels["q"][0]])
    for f in sc.SOLE_FRAMES:
        p0 = free.frame_position(q0, f)
        assert max(np.linalg.norm(free.frame_position(qk, f) - p0) for qk in q[::10]) < 1e-3
    c0 = free.com_position(q0)[:2]
    assert np.abs(d.channels["com"][0][:, :2] - c0).max() < 5e-3
    x, n = d.channels["hand"][0], d.channels["normal"][0]
    assert np.linalg.norm(x[-1] - np.array(d.meta["ends_world"][0])) < 2e-3
    assert n[-1][2] > np.cos(np.radians(1.0))
    legs = [i for i, name in enumerate(free.joint_names[6:]) if name.startswith(bd.LEG_PREFIXES)]
    assert np.abs(d.channels["q"][0][:, legs] - sc.home(fixed)[legs]).max() > 0.02  # the legs did move


def test_the_placed_ball_cannot_be_reached_balanced(models):
    """Rule 2, third version, at the ball's recorded place: the grasp frame reaches it palm down with the whole
    body, and even the most balanced posture has the CoM ≥ OUT_MARGIN outside the feet."""
    fixed, free = models
    q0 = sc.free_posture(sc.home(fixed))
    r = wb.best_margin(free, q0, {sc.GRASP_FRAME: wb.OBJECTS_WORLD["ball"]}, (sc.GRASP_FRAME,), q_home=q0, steps=6)  # as the rule
    assert r.error < 1e-5
    assert r.margin <= -sc.OUT_MARGIN
