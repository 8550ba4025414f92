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


def test_the_report_prints_the_protocol_and_every_figure_is_p3s(smoke):
    """P1 per primitive (cross-validated where it has 3 demonstrations or more, the validation set's choice
    below), P3's headline figure over the trial's nine combinations, and the paired difference of ours and the
    baseline on the same combinations."""
    res, out = smoke
    text = (out / "data-efficiency.md").read_text()
    assert "## Protocol (docs/protocol.md)" in text and "## Paired differences" in text
    F = res["figures"]
    P1 = F["protocol"]["promp_settings"]
    assert P1["1"]["baseline/joint"]["fits"] == 9 and P1["1"]["baseline/joint"]["rules"] == [
        "P1 on the validation set (3 demonstrations): fewer than 3 here"]
    assert P1["1"]["ours/prior"]["rules"] == ["P1, leave-one-out over 4 candidates"]  # 9 demonstrations
    assert P1["validation"]["per-combination primitives"]["fits"] == 9
    assert F["protocol"]["ksc_fraction"] == {"ours": [0.1], "baseline": [0.1]} and F["protocol"]["p2"] == []
    for n in map(str, F["sizes"]):
        h = F["by_size"][n]["ours"]["neg_sq_dev"]
        assert h["n"] == len(h["samples"]) == 9
        d = F["paired"][n]["ours_minus_baseline"]
        assert d["mean"] == pytest.approx(h["mean"] - F["by_size"][n]["baseline"]["neg_sq_dev"]["mean"])


def test_p2_picks_the_best_validation_figure_then_the_tracking_error_and_off_on_a_tie():
    from comparisons.experiments.data_efficiency import OFF, P2_RESOLUTION, choose_ksc

    grid = [OFF, 0.05, 0.1]
    assert choose_ksc(grid, [{"neg_sq_dev": -0.02, "tracking_cm": 1.0}, {"neg_sq_dev": -0.01, "tracking_cm": 9.0},
                             {"neg_sq_dev": -0.03, "tracking_cm": 0.1}]) == 0.05
    tie = -0.01 + 0.3 * P2_RESOLUTION[0]
    assert choose_ksc(grid, [{"neg_sq_dev": -0.01, "tracking_cm": 2.0}, {"neg_sq_dev": tie, "tracking_cm": 1.0},
                             {"neg_sq_dev": -0.01, "tracking_cm": 1.0}]) == 0.05  # then the tracking error
    assert choose_ksc(grid, [{"neg_sq_dev": -0.01, "tracking_cm": 1.0}, {"neg_sq_dev": -0.01, "tracking_cm": 1.0},
                             {"neg_sq_dev": float("nan"), "tracking_cm": 0.0}]) == OFF  # a full tie: off


def test_p2_scores_every_candidate_on_the_validation_models_and_takes_the_rules_pick():
    """P2 for the baseline (the cheapest method: no task) on validation models of 2 demonstrations per
    combination, off or fraction 0.2: one score per candidate, each the mean over the nine combinations of
    what a reproduction with that K^SC gives, and the choice is :func:`choose_ksc`'s on those scores."""
    from dataclasses import replace

    from comparisons.demos import planar_two_arm as scen
    from comparisons.experiments import data_efficiency as D
    from wbc.config import SolverConfig

    s = replace(D.SMOKE, ksc_fraction=None, p2_ksc=(0.2,), n_basis=5, shrinkage=0.0, shrinkage_target="diagonal")
    robot = D._robot()
    rng = np.random.default_rng(3)
    e = D.DataEfficiency()
    models = {"baseline": {c: e._fit(scen.reaching_demos(robot, c[0], c[1], 2, rng, record_dt=s.record_dt,
                                                          sub_dt=s.ik_dt), "q", "primitive", s)
                           for c in scen.COMBINATIONS}}
    chosen, rec = e._ksc("baseline", s, lambda: models, SolverConfig("bayes"), "test")
    assert rec["grid"] == [D.OFF, 0.2] and rec["chosen"] == chosen == D.choose_ksc(rec["grid"], rec["scores"])
    c = scen.COMBINATIONS[4]
    one = e._run("baseline", models, c, 0.2, s, SolverConfig("bayes"))
    assert np.isfinite(rec["scores"][1]["neg_sq_dev"]) and one["neg_sq_dev"] <= 0
    assert e._ksc("baseline", replace(s, robust=False), lambda: models, SolverConfig("bayes"), "t") == (D.OFF, None)
    assert e._ksc("baseline", replace(s, protocol="fixed"), lambda: models, SolverConfig("bayes"), "t") == (0.1, None)
