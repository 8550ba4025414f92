"""Single-arm demonstrations of the balance scenario (comparisons/demos/icub_balance_demos.py).

Every left demonstration ends at rest with the heel of the palm flat on the table top at its contact, every
right one at its object, every one starts at rest at the scenario's home (knees bent) and keeps its joints in
their limits; a ProMP of five demonstrations per contact ends at the contact.  Coarse recording (20 ms) and
IK step (5 ms), as the experiment's smoke settings.
"""

from __future__ import annotations

import numpy as np
import pytest

from comparisons.demos import icub_balance_demos as bd
from comparisons.demos import icub_balance_scenario as sc
from comparisons.demos import icub_palm as ip
from comparisons.demos import icub_reaching as base
from comparisons.demos.ik import minimum_jerk
from comparisons.experiments.common import fit_promp
from wbc.errors import InputError, UnknownNameError

REC, SUB = 0.02, 0.005
N_LEFT = 5
TABLE_TOP_WORLD = float(sc.to_world(np.array([0.0, 0.0, sc.TABLE_Z]))[2])


@pytest.fixture(scope="module")
def robot():
    return ip.load_fixed()


@pytest.fixture(scope="module")
def left_sets(robot):
    return {c: bd.task_demos(robot, "left", c, N_LEFT, np.random.default_rng(10 + k), REC, SUB)
            for k, c in enumerate(sc.CONTACTS)}


@pytest.fixture(scope="module")
def right_sets(robot):
    return {o: bd.task_demos(robot, "right", o, 2, np.random.default_rng(20 + k), REC, SUB)
            for k, o in enumerate(sc.OBJECTS)}


@pytest.fixture(scope="module")
def clean_left(robot):
    """One demonstration per contact without measurement noise (speeds by finite differences)."""
    return {c: bd.demonstrate_left(robot, c, np.random.default_rng(30 + k), REC, SUB, noise=False)
            for k, c in enumerate(sc.CONTACTS)}


def _tilt_deg(n: np.ndarray) -> np.ndarray:
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(n, [0.0, 0.0, 1.0]), axis=-1), n[..., 2]))


def test_left_demos_end_with_the_heel_flat_on_the_table_at_their_contact(left_sets):
    for c, d in left_sets.items():
        assert set(d.channels) == {"q", "hand", "normal", "com"}
        for x, n, end in zip(d.channels["hand"], d.channels["normal"], d.meta["ends_world"]):
            assert abs(x[-1, 2] - TABLE_TOP_WORLD) < 2e-3, c  # world: the table top 0.414 m above the floor
            assert np.linalg.norm(x[-1, :2] - np.array(end)[:2]) < 2e-3, c  # the teacher's end on the table
            assert _tilt_deg(n[-1]) < 1.0, c
            assert end[2] == pytest.approx(TABLE_TOP_WORLD)  # no spread in height: the heel rests on the table
        spread = np.linalg.norm(np.array(d.meta["ends"])[:, :2] - sc.CONTACTS[c][:2], axis=1)
        assert spread.max() > 1e-3  # the teacher's end varies on the table plane


def test_left_demos_end_at_rest_and_approach_from_above(robot, clean_left):
    for c, (t, q, x, n, end) in clean_left.items():
        v = np.linalg.norm(np.diff(x, axis=0), axis=1) / np.diff(t)
        assert v[-1] < 0.01, c  # m/s
        assert v.max() > 0.1  # it did move
        assert x[:, 2].min() > sc.TABLE_Z - 1e-3  # never through the table (reference above it, tracking error)
        np.testing.assert_allclose(x[-1], end, atol=1e-3)
        assert _tilt_deg(n[-1]) < 0.1
        # the legs hold the stance throughout (they are out of the IK, their posture is the stance)
        legs = list(sc.stance_legs(robot))
        np.testing.assert_allclose(q[:, legs], np.broadcast_to(sc.home(robot)[legs], (len(t), len(legs))), atol=1e-9)
        # the FK of the recorded joints is the recorded hand
        np.testing.assert_allclose(robot.frame_position(q[-1], bd.HEEL), x[-1], atol=1e-12)


def test_every_demo_starts_at_rest_at_home_and_stays_inside_the_joint_limits(robot, left_sets, right_sets, clean_left):
    home = sc.home(robot)
    lo, hi = robot.position_limits
    for d in [*left_sets.values(), *right_sets.values()]:
        for t, q, x in zip(d.times, d.channels["q"], d.channels["hand"]):
            np.testing.assert_array_equal(q[0], home)
            assert t[0] == 0.0
            assert (q >= lo).all() and (q <= hi).all()
            frame = d.meta["frame"]
            np.testing.assert_allclose(x[0], sc.to_world(robot.frame_position(home, frame)), atol=1e-12)
    for t, q, x, n, _ in clean_left.values():
        assert (q >= lo + bd.TRACK_MARGIN - 1e-9).all() and (q <= hi - bd.TRACK_MARGIN + 1e-9).all()
        qd0 = np.abs(q[1] - q[0]).max() / (t[1] - t[0])
        assert qd0 < 0.05  # rad/s over the first 20 ms: starts at rest (posture ramp, minimum-jerk reference)
        assert np.linalg.norm(x[1] - x[0]) / (t[1] - t[0]) < 0.01


def test_right_demos_reach_their_object(robot, right_sets):
    for o, d in right_sets.items():
        assert set(d.channels) == {"q", "hand", "normal", "com"}
        assert d.meta["frame"] == "right_hand"
        for x, end in zip(d.channels["hand"], d.meta["ends_world"]):
            assert np.linalg.norm(x[-1] - np.array(end)) < 0.01, o  # measured < 2 mm (0.5 mm noise)
        ends = np.array(d.meta["ends"])
        assert np.linalg.norm(ends - sc.OBJECTS[o], axis=1).max() < 0.05  # the teacher's spread, 1 cm per axis


def test_right_demos_palm_down_on_the_common_timeline(robot):
    """The grasp frame palm down (its z within 1° of +z at the end) and the arm at rest for ``start`` s
    before it moves and until ``horizon`` after; the very first sample is home, exactly."""
    start, horizon = 0.4, 3.0
    d = bd.task_demos(robot, "right", "ball", 2, np.random.default_rng(40), REC, SUB, frame=sc.GRASP_FRAME,
                      palm_down=True, start=start, horizon=horizon)
    assert d.meta["palm_down"] and d.meta["start"] == start
    x0 = sc.to_world(robot.frame_position(sc.home(robot), sc.GRASP_FRAME))
    for t, q, x, n, end in zip(d.times, d.channels["q"], d.channels["hand"], d.channels["normal"],
                               d.meta["ends_world"]):
        assert t[-1] == pytest.approx(horizon) and np.allclose(np.diff(t), REC)
        assert len(q) == len(x) == len(n) == len(t)
        np.testing.assert_allclose(q[0], sc.home(robot), atol=0)
        rest = t < start - 1e-9
        assert np.abs(x[rest] - x0).max() < 5 * base.NOISE_X  # at rest, with measurement noise only
        assert _tilt_deg(n[-1]) < 1.0
        assert np.linalg.norm(x[-1] - np.array(end)) < 0.01
        np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-12)
    # the same draw without the timeline: the movement itself is unchanged, shifted by start
    e = bd.task_demos(robot, "right", "ball", 2, np.random.default_rng(40), REC, SUB, frame=sc.GRASP_FRAME,
                      palm_down=True, noise=False)
    f = bd.task_demos(robot, "right", "ball", 2, np.random.default_rng(40), REC, SUB, frame=sc.GRASP_FRAME,
                      palm_down=True, noise=False, start=start, horizon=horizon)
    k = round(start / REC)
    np.testing.assert_allclose(f.channels["hand"][0][k:k + len(e.times[0])], e.channels["hand"][0], atol=1e-12)
    with pytest.raises(InputError, match="start"):
        bd.task_demos(robot, "right", "ball", 1, np.random.default_rng(0), REC, SUB, start=-0.1)


def test_a_promp_of_five_demos_ends_at_the_contact(left_sets):
    for c, d in left_sets.items():
        p = fit_promp(d.times, d.channels["hand"], n_basis=10)
        end = p.mean(p.duration)[:3]
        assert np.linalg.norm(end - sc.to_world(sc.CONTACTS[c])) < 0.02, c
        pn = fit_promp(d.times, d.channels["normal"], n_basis=10)
        nz = pn.mean(pn.duration)[:3]
        assert _tilt_deg(nz / np.linalg.norm(nz)) < 2.0


def test_the_com_channel_is_the_free_base_models_in_the_world(robot, left_sets):
    free = ip.load_free(robot)
    d = left_sets["green"]
    q = d.channels["q"][0]
    for k in (0, len(q) // 2, len(q) - 1):
        np.testing.assert_allclose(d.channels["com"][0][k], free.com_position(sc.free_posture(q[k])), atol=1e-9)
    np.testing.assert_allclose(d.meta["target_world"], sc.to_world(sc.CONTACTS["green"]))


def test_track_flat_ramped_without_ramp_or_limits_is_track_flat(robot):
    """With the posture at the start (q_posture None) and no joint reaching its bound the two trackers agree."""
    home = sc.home(robot)
    joints = [*base.torso_joints(robot), *base.arm_joints(robot, "left")]
    x0 = robot.frame_position(home, bd.HEEL)

    def ref(t: float) -> np.ndarray:
        return x0 + np.array([-0.03, 0.0, -0.04]) * float(minimum_jerk(t / 0.4))

    up = robot.frame_rotation(home, bd.HEEL)[:, 2] + np.array([0.0, 0.0, 0.3])  # a small turn only
    up /= np.linalg.norm(up)
    a = ip.track_flat(robot, bd.HEEL, home, 0.4, ref, joints, up=up, record_dt=0.02, sub_dt=0.005)
    b = bd.track_flat_ramped(robot, bd.HEEL, home, 0.4, ref, joints, up=up, record_dt=0.02, sub_dt=0.005)
    lo, hi = robot.position_limits
    assert (np.minimum(b[1] - lo, hi - b[1]) > 2e-3).all()  # no bound reached
    np.testing.assert_allclose(b[1], a[1], atol=1e-9)
    np.testing.assert_allclose(b[2], a[2], atol=1e-9)
    tilt_b = np.arctan2(np.linalg.norm(np.cross(b[3], up), axis=1), b[3] @ up)
    np.testing.assert_allclose(tilt_b, a[3], atol=1e-9)


def test_bad_inputs_are_named_errors(robot):
    rng = np.random.default_rng(0)
    with pytest.raises(UnknownNameError):
        bd.demonstrate_left(robot, "purple", rng)
    with pytest.raises(UnknownNameError):
        bd.demonstrate_right(robot, "cup", rng)
    with pytest.raises(UnknownNameError):
        bd.task_demos(robot, "middle", "blue", 1, rng)
    with pytest.raises(InputError):
        bd.task_demos(robot, "left", "blue", 0, rng)
    with pytest.raises(UnknownNameError):
        bd.demonstrate_right(robot, "ball", rng, frame="right_grasp_nowhere")
    # a contact above the hand cannot be approached from above
    high = robot.frame_position(sc.home(robot), bd.HEEL) + np.array([0.0, 0.0, 0.2])
    with pytest.raises(InputError, match="from above"):
        bd.demonstrate_left(robot, "high", rng, targets={"high": high})


def test_a_robot_without_the_heel_frame_is_named(robot):
    import robots

    with pytest.raises(UnknownNameError):
        bd.demonstrate_left(robots.load("icub"), "blue", np.random.default_rng(0))
