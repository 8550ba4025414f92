"""library-adaptation at smoke size: structure, the qualitative claim, reproducibility."""

import json

import pytest

from comparisons.runner import run_experiment

OBJECTS = ("bottle", "peg", "button")


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    out = tmp_path_factory.mktemp("la")
    return run_experiment("library-adaptation", smoke=True, workers=1, out=out), out


def test_json_has_the_documented_keys(smoke):
    result, out = smoke
    data = json.loads((out / "library-adaptation.json").read_text())
    assert set(data) >= {"figures", "settings", "timing", "trials"}
    for obj in OBJECTS:
        fig = data["figures"][obj]
        for case in ("before", "after", "standard", "strict"):
            assert 0.0 <= fig[case]["avoidance_rate"] <= 1.0
        for case in ("after", "standard", "strict"):
            assert set(fig[case]["ee_error_cm"]) >= {"mean", "std"}
    assert (out / "library-adaptation.md").read_text().startswith("# library-adaptation")
    assert (out / "library-adaptation-paths.png").stat().st_size > 1000


def test_adaptation_avoids_where_the_library_alone_collides(smoke):
    """The paper's claim (Table III): before adaptation the primitives hit the obstacle, after they do not."""
    figs = smoke[0]["figures"]
    before = sum(figs[o]["before"]["avoidance_rate"] for o in OBJECTS) / 3
    after = sum(figs[o]["after"]["avoidance_rate"] for o in OBJECTS) / 3
    assert before <= 0.34 and after >= 0.66
    for o in OBJECTS:
        assert figs[o]["after"]["ee_error_cm"]["mean"] < 2.0


def test_same_seed_same_numbers_serial_and_parallel(tmp_path):
    a = run_experiment("library-adaptation", smoke=True, workers=1, seed=3, overrides={"lambdas": [0.01]})
    b = run_experiment("library-adaptation", smoke=True, workers=2, seed=3, overrides={"lambdas": [0.01]})
    assert json.dumps(a["figures"], sort_keys=True) == json.dumps(b["figures"], sort_keys=True)
    assert a["settings"]["trial_seeds"] == b["settings"]["trial_seeds"]
