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
