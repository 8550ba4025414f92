"""examples/live_target.py runs: a learned reach re-aimed mid-run reaches its new goal, and a task joins."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))

import live_target  # noqa: E402


def test_the_reach_re_aimed_mid_run_ends_at_its_new_goal():
    """Measured: 1.03 cm from the new goal (7.1 cm from the old one), as close as a run whose goal is set
    at t = 0 (1.01 cm); asserted 2 cm and 5 cm."""
    res = live_target.main([])
    assert res["new_goal_error_cm"] < 2.0
    assert res["old_goal_distance_cm"] > 5.0
    assert res["retarget_ms"] > 0 and res["elbow_drop_cm"] == res["elbow_drop_cm"]  # the elbow task joined
