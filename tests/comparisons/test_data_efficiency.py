"""The ``data-efficiency`` experiment at smoke size: structure, the qualitative claim, determinism."""

from __future__ import annotations

import json

import numpy as np
import pytest

from comparisons.runner import run_experiment


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    out = tmp_path_factory.mktemp("data_efficiency")
    res = run_experiment("data-efficiency", smoke=True, workers=1, out=out, progress=False)
    return res, out


def test_outputs(smoke):
    res, out = smoke
    data = json.loads((out / "data-efficiency.json").read_text())
    assert {"settings", "timing", "figures", "trials"} <= set(data)
    assert (out / "data-efficiency.md").read_text().startswith("# data-efficiency")
    for f in ("data-efficiency.png", "data-efficiency-configurations.png"):
        assert (out / f).stat().st_size > 0
    F = data["figures"]
    assert F["sizes"] == data["settings"]["demos"]
    assert {"ours", "baseline"} <= set(F["methods"])
    for n in map(str, F["sizes"]):
        for m in F["methods"]:
            row = F["by_size"][n][m]
            assert row["failed"] == 0
            assert row["neg_sq_dev"]["mean"] < 0 and np.isfinite(row["neg_sq_dev"]["mean"])
    assert len(data["trials"][0]["sizes"][str(F["sizes"][0])]["ours"]["per_combination"]) == 9


def test_claim(smoke):
    """Ours (3x the data per end-effector task) is at least as accurate as one primitive per combination,
    most clearly with one demonstration per combination; and the learned end-effector means are better."""
    F = smoke[0]["figures"]
    first = F["by_size"][str(F["sizes"][0])]
    assert first["ours"]["neg_sq_dev"]["mean"] > first["baseline"]["neg_sq_dev"]["mean"]
    assert F["ours_ge_baseline_on_average"]
    for n in map(str, F["sizes"]):
        assert F["by_size"][n]["ours"]["model_neg_sq_dev"]["mean"] > F["by_size"][n]["baseline"]["model_neg_sq_dev"]["mean"]
    # more demonstrations: the baseline's learned means get closer to the targets
    last = F["by_size"][str(F["sizes"][-1])]
    assert last["baseline"]["model_neg_sq_dev"]["mean"] > first["baseline"]["model_neg_sq_dev"]["mean"]


def test_same_seed_same_trials_in_parallel(smoke):
    """Trial 0 is the same whether run alone and serially or next to trial 1 in two processes."""
    two = run_experiment("data-efficiency", smoke=True, workers=2, trials=2, progress=False)
    assert json.dumps(two["trials"][0], sort_keys=True) == json.dumps(smoke[0]["trials"][0], sort_keys=True)


def test_demos_round_trip_and_reach(tmp_path):
    """The generator's demonstrations are a DemoSet that saves and loads exactly, start at home and end
    near their targets (the teacher's end-point error is σ = GOAL_STD per axis)."""
    import robots
    from comparisons.demos import planar_two_arm as scen
    from comparisons.demos.format import load_demos, save_demos

    robot = robots.load("planar_two_arm")
    d = scen.reaching_demos(robot, "high", "low", 2, np.random.default_rng(0), record_dt=0.02, sub_dt=0.02)
    save_demos(d, tmp_path / "d.npz")
    e = load_demos(tmp_path / "d.npz")
    assert e.meta == d.meta and set(e.channels) == {"q", "hip", "left_ee", "right_ee"}
    for ch in d.channels:
        for a, b in zip(d.channels[ch], e.channels[ch]):
            np.testing.assert_array_equal(a, b)
    for i in range(2):
        np.testing.assert_array_equal(d.channels["q"][i][0], scen.HOME_Q)
        assert np.linalg.norm(d.channels["left_ee"][i][-1] - scen.LEFT_TARGETS["high"]) < 6 * scen.GOAL_STD
        assert np.linalg.norm(d.channels["right_ee"][i][-1] - scen.RIGHT_TARGETS["low"]) < 6 * scen.GOAL_STD
        assert np.abs(d.channels["hip"][i] - scen.HIP).max() < 0.1
