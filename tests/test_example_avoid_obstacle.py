"""examples/avoid_obstacle.py runs, and the constraint is what keeps the arm out of the sphere."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))

import avoid_obstacle  # noqa: E402


def test_the_avoid_obstacle_example_stops_at_the_safety_distance_and_goes_round():
    through = avoid_obstacle.main(["--no-avoidance", "--duration", "1.0"])
    avoided = avoid_obstacle.main(["--d-safe", "0.02"])
    assert through["min_distance_cm"] < 0.0  # the task alone drives the flange through the sphere
    assert avoided["ok"] and avoided["min_distance_cm"] > 1.9  # d_safe, 0.1 cm of linearisation slack
    assert avoided["final_error_cm"] < 2.0  # round the sphere to the target
