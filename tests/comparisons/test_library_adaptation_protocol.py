"""library-adaptation under the protocol (its default): the validation data, P2's rules, the schedule baseline,
the report's Protocol section and rule P3's headline and paired figures.  One small run (3 demonstrations,
one-candidate grids, no collision baselines) carries the end-to-end checks; the rest needs no rollout."""

import json

import numpy as np
import pytest

from comparisons.demos import iiwa_library as scen
from comparisons.experiments import library_adaptation as la
from comparisons.experiments.common import is_headline
from comparisons.experiments.protocol import validation_demo_seed
from comparisons.runner import run_experiment, trial_seeds
from wbc.config import SolverConfig

#: The smallest run that still makes every P2 choice from validation reproductions.
SMALL = {"demos": 3, "dt": 0.01, "ksc_grid": [0.1], "lambdas": [1.0], "schedule_switches": [0.4], "schedule_ratios": [100.0],
         "baseline_collision": False}


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    out = tmp_path_factory.mktemp("la_protocol")
    result = run_experiment("library-adaptation", smoke=True, workers=1, out=out, overrides=SMALL)
    return result, json.loads((out / "library-adaptation.json").read_text()), (out / "library-adaptation.md").read_text()


def _goal(seed: int, obj: str) -> np.ndarray:
    return scen.sample_goal(obj, np.random.default_rng(seed))


def test_the_protocol_is_the_default_and_fixed_is_reachable():
    assert la.FULL.protocol == "protocol" and la.FULL.model_settings().promp_rule == "p1"
    fixed = la.FULL.replace({"protocol": "fixed"})
    assert fixed.model_settings().promp_rule == "fixed" and fixed.ablation("stiff_sc") and not la.FULL.ablation("blocks")


@pytest.mark.parametrize("demo_seed", [7, 0, 3])
def test_validation_draws_are_never_the_test_draws(demo_seed):
    """The validation goals and the validation demonstration seed come from their own stream: none equals a
    test goal of the run (seed = demo_seed, the worst case) nor the test demonstration seed."""
    s = la.FULL.replace({"demo_seed": demo_seed, "validation_goals": 5})
    val = la.validation_goals(s)
    for run_seed in {0, demo_seed}:
        seeds = trial_seeds(run_seed, la.LibraryAdaptation().n_trials(s))
        for i, seed in enumerate(seeds):
            obj = la.OBJECTS[i // s.trials]
            assert not any(np.allclose(g, _goal(seed, obj)) for g in val[obj])
    assert all(len(val[o]) == 5 for o in la.OBJECTS)
    assert validation_demo_seed(demo_seed, 0) != demo_seed
    assert not np.allclose(la.validation_goals(s)["peg"][0], la.validation_goals(s.replace({"demo_seed": demo_seed + 1}))["peg"][0])


def test_p2_criterion_and_its_tie_rules():
    """Highest avoidance first, then the lowest error; an exact tie goes to the first of the preference order
    (K^SC: "off"; λ: the larger)."""
    sc = {"avoidance": 1.0, "error_cm": 2.0}
    assert la._pick(["off", 0.1], [sc, dict(sc)], ["off", 0.1]) == "off"
    assert la._pick([0.1, 1.0], [sc, dict(sc)], [1.0, 0.1]) == 1.0
    assert la._pick([0.1, 1.0], [{"avoidance": 1.0, "error_cm": 9.0}, {"avoidance": 2 / 3, "error_cm": 0.1}], [1.0, 0.1]) == 0.1
    assert la._pick(["off", 0.1], [{"avoidance": 1.0, "error_cm": 3.0}, {"avoidance": 1.0, "error_cm": 2.9}], ["off", 0.1]) == 0.1


def test_schedule_weights_ramp_from_the_prior_to_the_task():
    T, r = 2.0, 1e4
    lam = [la.schedule_lambda(t, T, 0.4, r) for t in np.linspace(0.0, T, 201)]
    assert lam[0] == pytest.approx(r) and lam[-1] == pytest.approx(1 / r)
    assert la.schedule_lambda(0.4 * T, T, 0.4, r) == pytest.approx(1.0)
    assert la.schedule_lambda((0.4 - la.SCHEDULE_RAMP / 2) * T, T, 0.4, r) == pytest.approx(r)
    assert all(a >= b for a, b in zip(lam, lam[1:]))


def test_the_schedule_at_a_constant_weight_is_the_damped_baseline():
    """UnitPrior + ScheduledTask under ``bayes`` with λ(t) ≡ λ is damped least squares at λ: one controller step
    of each, the same commanded q̈ (to rounding)."""
    import robots
    from tasks import ExpertPDTask, PosturePrior
    from wbc.controller import WholeBodyController
    from wbc.solvers import make_solver

    robot = robots.load("kuka_iiwa")
    q = scen.HOME_Q + 0.1
    qd = 0.05 * np.ones(7)
    prior = PosturePrior(scen.HOME_Q, kp=10.0, cov=0.3)
    task = ExpertPDTask(robot, "ee", target=np.array([0.6, 0.1, 0.4]))
    for lam in (1e-2, 3.0):
        damped = WholeBodyController(robot, prior, [task], make_solver("damped", lam=lam), limits=None).step(q, qd, 0.3)
        sched = WholeBodyController(robot, la.UnitPrior(prior), [la.ScheduledTask(task, lambda t: lam)],
                                    make_solver("bayes"), limits=None).step(q, qd, 0.3)
        np.testing.assert_allclose(sched.qdd, damped.qdd, rtol=1e-9, atol=1e-9)


def test_a_fixed_value_overrides_its_rule_and_the_report_says_so():
    """Every P2 parameter fixed in [experiment]: no validation runs, and each record says where its value came
    from."""
    s = la.SMOKE.replace({"ksc_fraction": 0.2, "lam": 3.0, "schedule_switch": 0.5, "schedule_ratio": 100.0})
    ch = la.choices(s, SolverConfig("bayes"))
    assert (ch["ksc"], ch["lam"], ch["schedule"]) == (0.2, 3.0, (0.5, 100.0)) and ch["validation"] is None
    assert all("fixed in [experiment]" in r["rule"] for r in ch["p2"])
    off = la.choices(s.replace({"ksc_fraction": "off"}), SolverConfig("bayes"))
    assert off["ksc"] == "off" and la._gains("off", 2.0, True) is None and la._gains(0.1, 2.0, False) is None
    with pytest.raises(Exception, match="schedule_switch and schedule_ratio"):
        la.SMOKE.replace({"schedule_switch": 0.5})


def test_every_choice_is_made_on_validation_and_printed(small):
    result, data, report = small
    proto = data["figures"]["protocol"]
    assert proto["mode"] == "protocol"
    params = {r["parameter"]: r for r in proto["p2"]}
    assert set(params) == {"K^SC fraction of T", "λ (standard)", "schedule (switch/T, ratio)"}
    for r in params.values():
        assert "P2" in r["rule"] and "validation_sequence(7, 0)" in r["data"]
        assert len(r["scores"]) == len(r["grid"]) and all({"avoidance", "error_cm"} <= set(sc) for sc in r["scores"])
    assert params["K^SC fraction of T"]["grid"] == ["off", 0.1]
    assert proto["ksc_fraction"] == params["K^SC fraction of T"]["chosen"] and proto["lam"] == 1.0
    assert "## Protocol" in report and "| parameter | chosen | rule | validation data |" in report
    for r in params.values():
        chosen = tuple(r["chosen"]) if isinstance(r["chosen"], list) else r["chosen"]  # JSON keeps a tuple as a list
        assert f"| {r['parameter']} | {chosen} |" in report
    # P1 for every primitive of both demonstration sets; the validation set is not the test set
    assert all("leave-one-out" in c["rule"] for c in data["figures"]["promp_settings"].values())
    val = proto["validation"]
    assert val["demo_seed"] == validation_demo_seed(7, 0) and len(val["promp_settings"]) == 7
    test_goals = [t["goal"] for t in data["trials"]]
    assert not any(np.allclose(g, tg) for gs in val["goals"].values() for g in gs for tg in test_goals)
    # only the chosen λ runs on the test goals
    assert "standard_sweep" not in data["figures"]["bottle"] and data["figures"]["bottle"]["standard"]["lam"] == 1.0


def test_headline_paths_exist_and_the_baselines_are_paired(small):
    _, data, report = small
    figs = data["figures"]
    for path in la.LibraryAdaptation.headline:
        node = figs
        for part in path.split("/"):
            node = node[part]
        assert is_headline(node) or all(is_headline(v) for v in node.values()), path
    for o in la.OBJECTS:
        assert figs[o]["after"]["avoidance_rate"]["samples"] in ([0.0], [1.0])
    for case in ("standard", "schedule", "strict", "before"):
        for what in ("ee_error_cm", "avoidance"):
            d = figs["paired"][f"{case}_minus_after_{what}"]
            assert d["verdict"] in ("larger", "smaller", "not distinguishable") and d["n"] + d["dropped"] == 3
            assert len(d["samples"]) == d["n"]
    assert "not distinguishable" in report or "than ours" in report


def test_the_sensitivity_sweep_names_settings_fields_whose_values_are_accepted():
    s = la.FULL
    for field, values in la.LibraryAdaptation.sensitivity.items():
        for v in values:
            assert getattr(s.replace({field: v}), field) == v


def test_rules_p1_and_p2_run_once_in_the_preparation_stage_and_two_workers_give_the_serial_json(small):
    """The small run (serial) against the same on two worker processes: the preparation stage runs P1's two
    draws (test and validation sets) and 14 fits, then P2's K^SC reproductions (2 candidates × 3 goals) and λ's
    and the schedule's together (2 × 3), 28 calls once each; the JSON and the report (its Protocol section
    printing the same records) are identical, timing aside."""
    result, _, report = small
    par = run_experiment("library-adaptation", smoke=True, workers=2, overrides=SMALL, progress=False)
    assert result["timing"]["prepare_calls"] == par["timing"]["prepare_calls"] == 2 + 14 + 2 * 3 + 2 * 3
    drop = ("timing", "report", "figures_files")
    assert (json.dumps({k: v for k, v in par.items() if k not in drop}, sort_keys=True)
            == json.dumps({k: v for k, v in result.items() if k not in drop}, sort_keys=True))
    assert par["report"] == result["report"] and "## Protocol" in par["report"]
