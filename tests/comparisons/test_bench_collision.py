"""comparisons.bench.collision: the 10-pair scene builds every row, and the figures are per-call µs."""

import math

from comparisons.bench.collision import collision_figures


def test_the_collision_figures_time_ten_active_rows():
    f = collision_figures(n_states=3, min_calls=3)
    assert f["pairs"] == 10 and f["rows_min"] == 10  # every pair inside the zone: every row is built and timed
    for key in ("distances_us", "limits_us", "step_us", "step_without_us"):
        assert math.isfinite(f[key]) and f[key] > 0
    assert f["limits_us"] >= 0.5 * f["distances_us"]  # the rows are built from the distances (medians: noisy)
