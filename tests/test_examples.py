"""The documented examples run."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))

import custom_task  # noqa: E402


def test_custom_task_example_trades_the_two_tasks_by_accuracy():
    loose = custom_task.main(["--duration", "1.5", "--elbow-sigma", "1"])
    precise = custom_task.main(["--duration", "1.5", "--elbow-sigma", "1e-4"])
    assert loose["reach_error_cm"] < 0.5
    assert precise["elbow_drop_cm"] < loose["elbow_drop_cm"]
    assert precise["reach_error_cm"] > loose["reach_error_cm"]


def test_reach_pose_example_turns_the_tool_half_a_turn_and_reaches():
    """From 180° away (the log at π) the pose task converges; measured at 1.5 s: 0.04 cm and 0.3° (bayes)."""
    import reach_pose

    res = reach_pose.main(["--duration", "1.5"])
    assert abs(res["start_angle_deg"] - 180.0) < 1e-3
    assert res["position_error_cm"] < 0.2 and res["angle_error_deg"] < 1.0


def test_dual_arm_example_holds_one_hand_in_the_others_frame_while_that_one_reaches():
    """Kinematic plant, 1 s (the example's default is pybullet, 2 s: 0.001 cm and 0.022 cm measured).
    Measured here: the hold from 5.0 cm to 0.066 cm, the reach 0.108 cm from its point."""
    import dual_arm_hold

    res = dual_arm_hold.main(["--duration", "1.0", "--plant", "kinematic"])
    assert abs(res["hold_start_cm"] - 5.0) < 1e-6
    assert res["hold_position_cm"] < 0.3 and res["hold_angle_deg"] < 0.5 and res["reach_cm"] < 0.5
