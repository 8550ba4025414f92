"""Rule P4's sweeps (``wbc compare EXP --sensitivity``): each value is the run with that setting overridden, the
default is in the sweep, what cannot be set is refused before a trial runs, and the report's reading of each
figure follows its intervals."""

from __future__ import annotations

import json

import pytest

from comparisons import registry, runner
from comparisons.cli import main
from comparisons.runner import run_experiment
from comparisons.sensitivity import Headline, execute_sensitivity, headline_figures, judge, plan_sensitivity
from wbc.errors import ConfigError

TINY = {"sweepy": ("tests.comparisons.sweepy", "Sweepy"), "bad-sweep": ("tests.comparisons.sweepy", "BadSweep"),
        "unswept": ("tests.comparisons.sweepy", "Unswept")}


@pytest.fixture
def sweepy(monkeypatch):
    for name, where in TINY.items():
        monkeypatch.setitem(registry.EXPERIMENTS, name, where)
    return "sweepy"


def test_each_value_is_the_run_with_that_setting_and_the_default_is_swept_too(sweepy):
    plan = plan_sensitivity("sweepy", ["gain"], seeds=2)
    (sw,) = plan.sweeps
    assert sw.values == (0.5, 1.0, 2.0, 8.0) and sw.default == 1  # the default, 1.0, inserted in order
    r = execute_sensitivity(plan, workers=1, progress=False)
    entries = r["sensitivity"]["gain"]
    assert [e["value"] for e in entries] == [0.5, 1.0, 2.0, 8.0] and [e["default"] for e in entries] == [0, 1, 0, 0]
    for e in (entries[1], entries[3]):  # the default, and a value as --config would set it
        plain = run_experiment("sweepy", seeds=2, overrides={"gain": e["value"]}, workers=1, progress=False)
        assert e["figures"] == headline_figures(plain["figures"], plan.headline)
    f = entries[1]["figures"]
    assert set(f) == {"err", "pair/other_minus_ours", "success"}  # a table's path takes the figures in it
    assert f["err"]["n"] == 12 and f["pair/other_minus_ours"]["verdict"] == "larger"  # 2 seeds × 6 reproductions
    err = [e["figures"]["err"]["mean"] for e in entries]
    assert err == sorted(err) and err[3] == pytest.approx(0.8, abs=0.05)  # error = 0.1 gain
    claims = r["claims"]["gain"]
    assert claims["success"]["verdict"] == "holds at part of the range"  # 0.1·gain < 0.3 fails at gain 8
    assert claims["success"]["fails_at"] == [8.0]
    assert claims["pair/other_minus_ours"]["verdict"] == "holds across the range"  # shift 0.05 at every gain
    assert claims["err"]["verdict"] == "moves"


def test_a_value_of_none_and_the_paired_claim_only_at_the_chosen_value(sweepy, tmp_path):
    """shift 0 and None give a zero paired difference (its interval contains 0); 0.05, the default, a positive
    one: the claim 'larger' holds only at the chosen value; the figure and the tables are written."""
    r = execute_sensitivity(plan_sensitivity("sweepy", ["shift"]), out=tmp_path, workers=1, progress=False)
    j = r["claims"]["shift"]["pair/other_minus_ours"]
    assert [e["value"] for e in r["sensitivity"]["shift"]] == [0.0, 0.05, None]
    assert j["verdict"] == "holds only at the chosen value" and j["fails_at"] == [0.0, None]
    saved = json.loads((tmp_path / "sweepy.sensitivity.json").read_text())
    assert saved["sensitivity"] == json.loads(json.dumps(r["sensitivity"]))
    md = (tmp_path / "sweepy.sensitivity.md").read_text()
    assert "holds only at the chosen value" in md and "| **0.05** |" in md
    # None is named as the experiment says (Sweepy: the same method), in the table and the sentence
    assert "| same method |" in md and j["sentence"].endswith("not at 0, same method")
    assert (tmp_path / "sweepy-sensitivity-shift.png").stat().st_size > 1000
    assert not (tmp_path / "sweepy.sensitivity.incomplete.json").exists()


def test_what_cannot_be_set_is_refused_before_any_trial_runs(sweepy, monkeypatch, tmp_path, capsys):
    def no_trial(job):
        raise AssertionError("a trial ran")

    monkeypatch.setattr(runner, "_run_trial", no_trial)
    with pytest.raises(ConfigError, match="'unswept' declares no sensitivity sweep.*that do: .*sweepy"):
        plan_sensitivity("unswept")
    with pytest.raises(ConfigError, match="'sweepy' has no sensitivity sweep of 'tolerance'; its sweeps: gain, shift"):
        plan_sensitivity("sweepy", ["tolerance"])
    with pytest.raises(ConfigError, match=r"'bad-sweep', sensitivity sweep of gain = -1.0: .*gain must be positive"):
        plan_sensitivity("bad-sweep")
    with pytest.raises(ConfigError, match="--config sets it too"):
        plan_sensitivity("sweepy", ["gain"], overrides={"gain": 3.0})
    with pytest.raises(ConfigError, match="'demo_seed' is what --seeds drives|no sensitivity sweep of 'demo_seed'"):
        plan_sensitivity("sweepy", ["demo_seed"], seeds=2)
    assert main(["compare", "sweepy", "--sensitivity", "nope", "--out", str(tmp_path / "o")]) == 1
    assert "no sensitivity sweep of 'nope'" in capsys.readouterr().err
    assert main(["compare", "all", "--sensitivity", "gain", "--out", str(tmp_path / "o2")]) == 1
    assert "with 'all', give no field" in capsys.readouterr().err
    with pytest.raises(ConfigError, match="not 'PATH', 'PATH > X'"):
        Headline.parse("err >> 3", "x")


def test_the_reading_of_a_sweep_follows_the_intervals():
    v = [1, 2, 3, 4]
    f = [{"ci95": c} for c in ([0.6, 0.9], [0.7, 1.0], [0.4, 0.8], [0.55, 0.7])]
    assert judge(v, f, 1, op=">", threshold=0.5)["verdict"] == "holds at part of the range"
    assert judge(v, f, 1, op=">", threshold=0.3)["verdict"] == "holds across the range"
    only = judge(v, f, 1, op=">", threshold=0.65)
    assert only["verdict"] == "holds only at the chosen value" and only["fails_at"] == [1, 3, 4]
    assert judge(v, f, 2, op=">", threshold=0.5)["verdict"] == "not at the chosen value"
    assert judge(v, f, 0, op="<", threshold=1.0)["holds_at"] == [1, 3, 4]
    assert judge(v, f, 0)["verdict"] == "stable"  # every interval overlaps [0.6, 0.9]
    moved = judge(v, f, 3)  # against [0.55, 0.7]: none lies wholly outside
    assert moved["verdict"] == "stable"
    g = [{"ci95": c} for c in ([0.1, 0.2], [0.3, 0.4], [0.5, 0.6], None)]
    m = judge(v, g, 1)
    assert m["verdict"] == "moves" and m["fails_at"] == [3, 1] and "no interval at 4" in m["sentence"]
    paired = [{"ci95": c} for c in ([-0.1, 0.2], [-0.3, -0.1], [0.1, 0.3], [-0.2, -0.05])]
    assert judge(v, paired, 1, paired=True)["claim"] == "< 0"
    assert judge(v, paired, 1, paired=True)["holds_at"] == [2, 4]
    none = judge(v, paired, 0, paired=True)
    assert none["verdict"] == "no claim" and "< 0 at 2" in none["sentence"] and "> 0 at 3" in none["sentence"]


def test_every_sweep_the_suite_declares_plans_at_both_sizes():
    """Each experiment's ``sensitivity`` names its settings and values they take, and its ``headline`` parses;
    checked without running a trial (human-demos is the first to declare one)."""
    planned = []
    for name in registry.available():
        exp = registry.get(name)
        if not (exp.sensitivity or exp.headline):
            continue
        for smoke in (True, False):
            plan = plan_sensitivity(name, smoke=smoke)
            assert [sw.field for sw in plan.sweeps] == list(exp.sensitivity)
            for sw in plan.sweeps:
                assert sw.values[sw.default] == getattr(exp.settings(smoke), sw.field)
                declared = exp.sensitivity[sw.field]
                assert len(sw.values) == len(declared) + (getattr(exp.settings(smoke), sw.field) not in declared)
                assert len(set(map(repr, sw.values))) == len(sw.values)
        planned.append(name)
    assert "human-demos" in planned


def test_a_value_none_is_named_by_what_it_means():
    """A setting left None is chosen by its rule in every experiment's sweep but where the experiment says
    otherwise: human-demos' ksc_fraction None is the plain controller (the reports said "off (None)" for all)."""
    from comparisons.sensitivity import NONE_LABEL, none_label

    assert none_label(registry.get("icub-contacts"), "n_basis") == NONE_LABEL == "rule's choice"
    assert none_label(registry.get("library-adaptation"), "ksc_fraction") == "rule's choice"
    assert none_label(registry.get("human-demos"), "ksc_fraction") == "off"
    v = (0.5, None)
    figs = [{"ci95": [0.1, 0.2]}, {"ci95": [-0.1, 0.2]}]
    assert judge(v, figs, 0, paired=True)["sentence"].endswith("not at rule's choice")
    assert judge(v, figs, 0, paired=True, none_label="off")["sentence"].endswith("not at off")
