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


@pytest.fixture(scope="module")
def fixed_smoke(tmp_path_factory):
    """The smoke run at the choices of before the protocol (45 basis functions over the timeline), ours only."""
    out = tmp_path_factory.mktemp("icub_fixed")
    run_experiment("icub-contacts", smoke=True, workers=1, out=out,
                   overrides={"protocol": "fixed", "no_support": False})
    return json.loads((out / "icub-contacts.json").read_text())


def test_the_heel_reaches_its_contact_and_pybullet_reports_the_touch(smoke, fixed_smoke):
    """At the fixed choices, with the hand's contact the heel touches the table (the touch switch fired) before
    the right hand starts, and ends within 3 cm of its contact point: the smoke run's own figure is 1.4 cm.
    (Under the protocol, P1's choice from three demonstrations on the smoke grid, 20 basis functions, leaves
    the heel 7.7 cm short of the table: not asserted, the smoke size is no figure.)  Without the contact no
    touch switches it on."""
    run = fixed_smoke["trials"][0]["cases"]["green-ball"]
    assert fixed_smoke["figures"]["protocol"]["p1"]["left"]["settings"] == {"45, 0.5, diagonal": 1}
    assert run["touch_s"] is not None and run["touch_s"] < 2.1
    assert run["left_error_cm"] < 3.0
    assert run["hand_normal_force_n"] > 0.0
    alone = smoke[0]["trials"][0]["no_support"]["green-ball"]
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


# ------------------------------------------------------------------------------------- the protocol (P1, P2, P3)
def _run(ok=True, left=1.0, right=2.0, fell=False):
    return {"ok": ok, "fell": fell, "left_error_cm": left, "right_error_cm": right}


def test_p2_prefers_fewer_failures_then_the_smaller_error_and_ties_go_to_the_earlier_candidate():
    from comparisons.experiments.icub_contacts.protocol import choose_ksc, score

    grid = ["off", 0.05, 0.1, 0.2]
    runs = {"off": [_run(ok=False, left=0.1, right=0.1), _run()], 0.05: [_run(left=3.0), _run(left=3.0)],
            0.1: [_run(left=2.0), _run(left=2.0)], 0.2: [_run(left=2.0004), _run(left=2.0)]}
    scores = [score(runs[g]) for g in grid]
    assert scores[0] == {"failed": 1.0, "error_cm": pytest.approx((0.1 + 1.5) / 2)}
    assert choose_ksc(grid, scores) == 0.1  # "off" failed once; 0.2 ties 0.1 at 1e-3 cm: the earlier wins
    assert choose_ksc(grid, [score(runs[0.2])] * 4) == "off"
    inf = [score([_run(left=float("nan"))]), score([_run(left=5.0)])]
    assert choose_ksc(["off", 0.1], inf) == 0.1


def test_p2_runs_once_in_the_stage_on_every_candidate_and_validation_combination():
    """The preparation asks for the validation demonstrations of the tasks the validation combinations use
    (each from its own stream), then one run per candidate and combination; the context is P2's pick, and its
    record keeps every score."""
    from comparisons.experiments.icub_contacts import protocol as pr

    s = plan_experiment("icub-contacts", overrides={"validation_combos": ["green-ball", "red-ball"],
                                                    "p2_ksc": [0.2, 0.1]}).settings
    assert pr.p2_needed(s)
    stage = pr.context(s, plan_experiment("icub-contacts").solver)
    demos = next(stage)
    assert [c.fn for c in demos] == [pr.validation_demos] * 3
    assert [pr.TASKS[c.args[1]] for c in demos] == [("left", "green"), ("left", "red"), ("right", "ball")]
    runs = stage.send(["L-green", "L-red", "R-ball"])
    assert [c.fn for c in runs] == [pr.validation_run] * 6
    assert [(c.args[2], c.args[3], c.args[6]) for c in runs] == [
        ("green", "ball", "off"), ("red", "ball", "off"), ("green", "ball", 0.1), ("red", "ball", 0.1),
        ("green", "ball", 0.2), ("red", "ball", 0.2)]
    assert [c.args[4:6] for c in runs[:2]] == [("L-green", "R-ball"), ("L-red", "R-ball")]
    figures = [_run(ok=False), _run(), _run(left=4.0), _run(left=4.0), _run(left=3.0), _run(left=3.0)]
    with pytest.raises(StopIteration) as done:
        stage.send(figures)
    ctx = done.value.value
    assert ctx["ksc"] == 0.2 and ctx["p2"]["chosen"] == 0.2 and ctx["p2"]["grid"] == ["off", 0.1, 0.2]
    assert ctx["p2"]["scores"][2] == {"failed": 0.0, "error_cm": 2.5}
    assert set(ctx["p2"]["runs"]["0.1"]) == {"green-ball", "red-ball"}


def test_without_p2_the_context_is_the_given_or_the_fixed_fraction():
    from comparisons.demos.icub_balance_loop import FIXED_KSC, FIXED_SETTINGS
    from comparisons.experiments.icub_contacts import protocol as pr

    fixed = plan_experiment("icub-contacts", overrides={"protocol": "fixed"}).settings
    assert pr.context(fixed, None) is None
    assert pr.fixed_choice(fixed)["ksc"] == FIXED_KSC
    given = plan_experiment("icub-contacts", overrides={"ksc_fraction": "off"}).settings
    assert pr.context(given, None) is None and pr.fixed_choice(given)["ksc"] == "off"
    rec = pr.p1_record(fixed, "right", [], [], "right")
    assert rec["setting"] == FIXED_SETTINGS["right"] and rec["rule"].startswith("fixed")
    with pytest.raises(ConfigError, match="unknown validation combination 'green-cup'"):
        plan_experiment("icub-contacts", overrides={"validation_combos": ["green-cup"]})


def test_paired_is_no_support_minus_ours_run_by_run_with_trials_as_groups():
    from comparisons.experiments.icub_contacts.summary import paired

    trials = [{"cases": {"a": _run(right=1.0), "b": _run(right=2.0)},
               "no_support": {"a": _run(right=11.0, fell=True, ok=False), "b": _run(right=12.0)}},
              {"cases": {"a": _run(right=3.0), "b": _run(right=1.0)},
               "no_support": {"a": _run(right=13.0), "b": _run(right=11.0, ok=False, fell=True)}}]
    P = paired(trials, ["a", "b"])
    assert P["right_error_cm"]["samples"] == [10.0, 10.0, 10.0, 10.0]
    assert P["right_error_cm"]["groups"] == 2 and P["right_error_cm"]["n"] == 4
    assert P["fell"]["samples"] == [1.0, 0.0, 0.0, 1.0] and P["failed"]["samples"] == [1.0, 0.0, 0.0, 1.0]


@pytest.mark.parametrize("overrides, match", [
    ({"ksc_fraction": -0.1}, "ksc_fraction must be a positive"), ({"ksc_fraction": 0.0}, "ksc_fraction"),
    ({"shrinkage": 1.5}, r"shrinkage must lie in \[0, 1\]"), ({"p1_shrinkage": [-0.5]}, "p1_shrinkage"),
    ({"n_basis": 1}, "at least 2"), ({"validation_seed": -1}, "validation_seed"),
    ({"validation_combos": ["green-ball", "green-ball"]}, "distinct"),
    ({"demos": 2}, "fewer than 3"),
])
def test_bad_protocol_settings_are_refused_naming_the_field(overrides, match):
    with pytest.raises(ConfigError, match=match):
        plan_experiment("icub-contacts", overrides=overrides)
    # two demonstrations are fine when nothing is cross-validated
    plan_experiment("icub-contacts", overrides={"demos": 2, "protocol": "fixed"})
