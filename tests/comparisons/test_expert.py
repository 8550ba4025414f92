"""The ``expert`` experiment at smoke size: structure, the qualitative claim, determinism."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from comparisons.runner import run_experiment


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    out = tmp_path_factory.mktemp("expert")
    res = run_experiment("expert", smoke=True, workers=1, out=out, progress=False)
    return res, out


def test_outputs(smoke):
    res, out = smoke
    data = json.loads((out / "expert.json").read_text())
    assert {"settings", "timing", "figures", "trials"} <= set(data)
    assert (out / "expert.md").read_text().startswith("# expert")
    assert (out / "expert-planar.png").stat().st_size > 0 and (out / "expert-icub.png").stat().st_size > 0
    P = data["figures"]["planar"]
    assert set(P) == {"ours", "strict", "no_hip"}
    for case in P.values():
        assert case["failed"] == 0
        for k in ("hip_height_max_cm", "left_ee_err_cm", "right_ee_err_cm"):
            assert np.isfinite(case[k]["mean"])


def test_claim_planar(smoke):
    """Hip kept near 2.5 m and both end-effectors at the experts' targets; without the hip task it drops."""
    P = smoke[0]["figures"]["planar"]
    ours = P["ours"]
    assert ours["left_ee_err_cm"]["mean"] < 1.0 and ours["right_ee_err_cm"]["mean"] < 1.0
    assert ours["hip_height_max_cm"]["mean"] < 5.0
    assert P["no_hip"]["hip_height_max_cm"]["mean"] > 2 * ours["hip_height_max_cm"]["mean"]


def test_claim_icub(smoke):
    """Each hand precise at its own time; released (far from its target) at the other hand's time."""
    I = smoke[0]["figures"]["icub"]
    ours = I["ours"]
    assert ours["failed"] == 0
    for f in ("left_hand", "right_hand"):
        assert ours[f"{f}_err_cm"]["mean"] < 1.0
        assert ours[f"{f}_at_other_time_cm"]["mean"] > 3 * ours[f"{f}_err_cm"]["mean"]
    # the strict hierarchy ignores the time-varying covariance: the left hand is held after its time
    assert I["strict"]["left_hand_at_other_time_cm"]["mean"] < 0.5 * ours["left_hand_at_other_time_cm"]["mean"]


def test_same_seed_same_figures(smoke, tmp_path):
    again = run_experiment("expert", smoke=True, workers=1, progress=False)
    assert json.dumps(again["figures"], sort_keys=True) == json.dumps(smoke[0]["figures"], sort_keys=True)


def test_the_report_prints_the_protocol_and_the_paired_verdicts(smoke):
    res, out = smoke
    text = (out / "expert.md").read_text()
    assert "## Protocol (docs/protocol.md)" in text and "## Paired differences" in text
    P = res["figures"]["protocol"]
    (hip,) = P["planar"]["promp_settings"].values()
    assert hip["fits"] == 1 and hip["held_out_nats"] is not None and hip["rules"] == ["P1, leave-one-out over 4 candidates"]
    assert P["planar"]["posture_cov"] == [1.0] and P["icub"]["posture_cov"] == [1.0]
    h = res["figures"]["planar"]["ours"]["hip_height_max_cm"]
    assert {"mean", "ci95", "n", "samples"} <= set(h) and h["n"] == 1
    d = res["figures"]["paired"]["planar"]["ours_minus_no_hip"]["hip_height_max_cm"]
    assert d["mean"] == pytest.approx(h["mean"] - res["figures"]["planar"]["no_hip"]["hip_height_max_cm"]["mean"])


def test_p2_takes_the_width_with_the_lowest_validation_error_and_the_smaller_on_a_tie():
    from comparisons.experiments import expert as E

    s = E.SMOKE
    scores = {0.1: 5.0, 1.0: 2.0, 10.0: 2.0 + 0.4 * E.P2_RESOLUTION_CM, 100.0: float("inf")}
    w, rec = E.Expert._choose_width("s", None, replace(s, p2_posture=tuple(scores)), scores.__getitem__, "d")
    assert w == 1.0 and rec["chosen"] == 1.0 and rec["scores"] == list(scores.values())
    w, rec = E.Expert._choose_width("s", None, replace(s, p2_posture=(10.0, 100.0)), scores.__getitem__, "d")
    assert w == 10.0
    assert E.Expert._choose_width("s", 3.0, s, scores.__getitem__, "d") == (3.0, None)
    assert E.Expert._choose_width("s", None, replace(s, protocol="fixed"), scores.__getitem__, "d") == (1.0, None)


def test_p2_runs_on_validation_draws_and_its_choice_is_the_one_used():
    """The planar P2 at a tiny size (3 hip demonstrations, dt = 20 ms, one validation start, widths 0.1 and 100):
    its validation set has its own P1 record, and the width it chose is the one the trial's runs used; the trial's
    own figures do not depend on which widths were candidates when the chosen one is given outright."""
    from comparisons.experiments import expert as E
    from wbc.config import SolverConfig

    s = replace(E.SMOKE, hip_demos=3, dt=0.02, record_every=1, p2_posture=(0.1, 100.0), icub=False,
                p1_n_basis=(5,), p1_shrinkage=(0.0, 0.5))
    out = E.Expert()._planar(1, 5, np.random.default_rng(5), s, SolverConfig("bayes"))
    P = out["protocol"]
    (choice,) = P["p2"]
    assert choice["grid"] == [0.1, 100.0] and all(np.isfinite(x) for x in choice["scores"])
    assert P["posture_cov"] == choice["chosen"] == [0.1, 100.0][int(np.argmin(choice["scores"]))]
    assert set(P["promp_settings"]) == {"hip", "hip (validation set)"}
    given = E.Expert()._planar(1, 5, np.random.default_rng(5), replace(s, posture_cov=choice["chosen"]),
                               SolverConfig("bayes"))
    assert given["cases"] == out["cases"] and "p2" not in given["protocol"]
