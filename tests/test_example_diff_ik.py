"""The differential-IK example runs, and its circle lags by what the first-order scheme predicts."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))

import diff_ik  # noqa: E402


@pytest.mark.parametrize("dt", [0.01, 0.005])
def test_the_circle_lags_by_the_targets_curvature_over_the_gain(dt):
    """On the circle (radius 0.12 m, period 2 s, α = 0.2) the steady tip error is ``r ω² dt² / (2α)``:
    0.296 mm at dt = 0.01 s, 0.074 mm at 0.005 s (measured 0.304 mm at 0.01 s; tolerance ±10 %)."""
    out = diff_ik.main(["--dt", str(dt), "--duration", "2.5"])
    predicted_mm = 1000 * 0.12 * (2 * np.pi / 2.0) ** 2 * dt ** 2 / (2 * 0.2)
    assert out["ok"] == 1.0
    assert out["start_error_cm"] > 10
    assert out["tracking_error_max_mm"] == pytest.approx(predicted_mm, rel=0.1)
    assert out["worst_position_excess_rad"] == 0.0 and out["worst_speed_ratio"] <= 1.0
