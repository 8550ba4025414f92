"""The ``expert`` experiment at smoke size: structure, the qualitative claim, determinism."""

from __future__ import annotations

import json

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
