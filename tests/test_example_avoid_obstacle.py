"""examples/avoid_obstacle.py runs, and the constraint is what keeps the arm out of the sphere."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))

import avoid_obstacle  # noqa: E402


def test_the_avoid_obstacle_example_stops_at_the_safety_distance_and_goes_round():
    # without the rows the same task drives the flange through the sphere (tests/tasks/test_collision.py)
    avoided = avoid_obstacle.main(["--d-safe", "0.02"])
    assert avoided["ok"] and avoided["min_distance_cm"] > 1.9  # d_safe, 0.1 cm of linearisation slack
    assert avoided["final_error_cm"] < 2.0  # round the sphere to the target
