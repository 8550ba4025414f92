"""icub-contacts (Sec. V-D on the floating base) at smoke size: the JSON contract, the report, the figures, the
settings; one combination (green–ball) from three demonstrations per task, with and without the hand's contact."""

from __future__ import annotations

import json

import pytest

from comparisons.experiments.icub_contacts import COMBOS, KEYS, PAPER, SMOKE, combo_key
from comparisons.runner import plan_experiment, run_experiment
from wbc.errors import ConfigError, UnknownNameError

HEADLINE = ("left_error_cm", "right_error_cm", "fall_rate", "min_support_margin_cm", "hand_normal_force_n")


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    out = tmp_path_factory.mktemp("icub")
    run_experiment("icub-contacts", smoke=True, workers=1, out=out)
    return json.loads((out / "icub-contacts.json").read_text()), out


def test_the_json_has_the_documented_keys(smoke):
    data, _ = smoke
    figs = data["figures"]
    for part in (figs["cases"], figs["ablations"]["no_support"]):
        assert list(part) == ["green-ball"]
        for key in HEADLINE:
            d = part["green-ball"][key]
            assert set(d) >= {"mean", "ci95", "n"} and d["n"] == 1
    run = data["trials"][0]["cases"]["green-ball"]
    assert isinstance(run["ok"], bool) and isinstance(run["fell"], bool)
    # a run that fell or stopped is never ok
    assert not (run["fell"] and run["ok"])
    assert figs["overall"]["fall_rate"]["mean"] in (0.0, 1.0)


def test_the_heel_reaches_its_contact_and_pybullet_reports_the_touch(smoke):
    """With the hand's contact the heel touches the table (the touch switch fired) before the right hand
    starts, and ends within 3 cm of its contact point: the smoke run's own figure is 1.4 cm."""
    data, _ = smoke
    run = data["trials"][0]["cases"]["green-ball"]
    assert run["touch_s"] is not None and run["touch_s"] < 2.1
    assert run["left_error_cm"] < 3.0
    assert run["hand_normal_force_n"] > 0.0
    alone = data["trials"][0]["no_support"]["green-ball"]
    assert alone["touch_s"] is None and alone["hand_normal_force_n"] == 0.0


def test_report_and_figures(smoke):
    data, out = smoke
    md = (out / "icub-contacts.md").read_text()
    assert "Table II" in md and "2.47 ± 0.89" in md  # the paper's green–ball left figure beside ours
    assert "without the hand's contact" in md
    assert set(data["figures_files"]) == {"icub-contacts-com.png", "icub-contacts-end.png"}
    assert all((out / f).stat().st_size > 1000 for f in data["figures_files"])


def test_settings():
    assert len(COMBOS) == 9 and len(KEYS) == 9 and set(PAPER) == set(COMBOS)
    assert combo_key("red", "cake") == "red-cake"
    plan = plan_experiment("icub-contacts", smoke=True, overrides={"combos": ["blue-marker", "red-cake"]})
    assert plan.settings.chosen() == (("blue", "marker"), ("red", "cake"))
    with pytest.raises(UnknownNameError):
        plan_experiment("icub-contacts", smoke=True, overrides={"combos": ["purple-cake"]}).settings.chosen()
    with pytest.raises(ConfigError):
        plan_experiment("icub-contacts", overrides={"demos": 0})
    assert SMOKE.no_support and SMOKE.combos == ("green-ball",)
