"""``--seeds N`` and ``--executor ray``: seeds derived from the run's seed alone, seed 0 the run without
``--seeds``, intervals over the seeds, the same JSON whatever runs the trials."""

from __future__ import annotations

import json
import os
import signal
import threading
import math
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from comparisons import registry, runner, seeds
from comparisons.cli import main
from comparisons.runner import plan_seeds, run_experiment
from wbc.errors import ConfigError


@pytest.fixture
def seedy(monkeypatch):
    for name, cls in (("seedy", "Seedy"), ("seedy-trials", "SeedyTrials"), ("unseeded", "Unseeded")):
        monkeypatch.setitem(registry.EXPERIMENTS, name, ("tests.comparisons.seedy", cls))
    return "seedy"


def without_timing(result: dict) -> str:
    return json.dumps({k: v for k, v in result.items() if k not in ("timing", "report")}, sort_keys=True)


def test_seed_0_is_the_run_without_seeds_and_its_figures_are_the_experiments_own(seedy):
    plain = run_experiment("seedy", seed=3, workers=1)
    multi = run_experiment("seedy", seeds=3, seed=3, workers=1)
    s0 = multi["seeds"][0]
    assert s0["trials"] == plain["trials"] and s0["figures"] == plain["figures"]
    assert s0["demo_seed"] == 7 and s0["trial_seeds"] == plain["settings"]["trial_seeds"]
    per_seed = [s["figures"]["value"]["mean"] for s in multi["seeds"]]
    assert len(set(per_seed)) == 3  # three demonstration sets, three different figures
    assert multi["figures"]["value"]["mean"] == pytest.approx(np.mean(per_seed), rel=1e-15)
    assert multi["figures"]["value"]["reproductions"] == 3 * 4  # 3 trials + the extra one, per seed


def test_seeds_of_an_experiment_whose_trials_are_demonstration_sets_are_its_trials(seedy):
    by_trials = run_experiment("seedy-trials", trials=4, workers=1)
    by_seeds = run_experiment("seedy-trials", seeds=4, workers=1)
    assert [s["trials"][0] for s in by_seeds["seeds"]] == by_trials["trials"]
    assert by_seeds["pooled"] == by_trials["figures"]
    assert by_seeds["settings"]["seeds"] == {"n": 4, "by": "trials", "values": by_trials["settings"]["trial_seeds"]}
    with pytest.raises(ConfigError, match="'seedy-trials'.*--seeds or --trials"):
        plan_seeds("seedy-trials", 2, trials=3)


def test_the_seeds_are_a_prefix_distinct_and_drawn_apart_from_the_trial_seeds(seedy):
    five, three = plan_seeds("seedy", 5, seed=11), plan_seeds("seedy", 3, seed=11)
    assert five.groups[:3] == three.groups
    demo = [g.settings.demo_seed for g in five.groups]
    assert len(set(demo)) == 5 and demo[0] == 7
    trial = [s for g in five.groups for s in g.seeds]
    assert len(set(trial)) == len(trial)  # no seed reuses another's trial seeds
    assert plan_seeds("seedy", 3, seed=12).groups[1:] != three.groups[1:]  # they follow --seed


def test_the_json_of_a_seeds_run_is_the_same_with_one_worker_or_three(seedy):
    assert (without_timing(run_experiment("seedy", seeds=3, workers=1))
            == without_timing(run_experiment("seedy", seeds=3, workers=3)))


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-1e3, 1e3, allow_nan=False), min_size=2, max_size=8))
def test_a_figure_over_seeds_is_the_mean_with_the_student_t_interval(values):
    agg = seeds.aggregate([{"case": {"x": v, "s": {"mean": v, "std": 1.0, "n": 3}}} for v in values])
    for d in (agg["case"]["x"], agg["case"]["s"]):
        m = float(np.mean(values))
        sem = float(np.std(values, ddof=1)) / math.sqrt(len(values))
        assert d["n"] == len(values) and d["mean"] == pytest.approx(m, abs=1e-9)
        if sem == 0:
            assert d["ci95"][0] == pytest.approx(m) and d["ci95"][1] == pytest.approx(m)
        else:
            lo, hi = stats.t.interval(0.95, len(values) - 1, loc=m, scale=sem)
            assert d["ci95"] == pytest.approx([lo, hi], rel=1e-9, abs=1e-9)
    assert agg["case"]["s"]["reproductions"] == 3 * len(values)


def test_missing_and_non_finite_figures_are_not_counted_and_paths_are_left_per_seed():
    agg = seeds.aggregate([{"x": 1.0, "path": [[0, 1]] * 20, "tag": "a"},
                           {"x": float("nan"), "path": [[0, 2]] * 20, "tag": "a"},
                           {"path": [[0, 3]] * 20, "tag": "a"}, {"x": 3.0, "tag": "a"}])
    assert agg["x"]["n"] == 2 and agg["x"]["mean"] == 2.0 and "path" not in agg and agg["tag"] == "a"
    assert seeds.aggregate([{"x": 1.0}])["x"]["ci95"] is None  # one seed has no interval


def test_an_experiment_that_cannot_take_seeds_and_an_address_without_ray_are_refused(seedy, capsys):
    with pytest.raises(ConfigError, match="'unseeded' cannot take --seeds: its demonstrations are fixed files"):
        plan_seeds("unseeded", 2)
    with pytest.raises(ConfigError, match="--address .* needs --executor ray"):
        run_experiment("seedy", address="127.0.0.1:6379")
    with pytest.raises(SystemExit):
        main(["compare", "seedy", "--seeds", "0"])
    assert "--seeds: must be an integer >= 1, got 0" in capsys.readouterr().err


def test_the_command_line_runs_seeds_and_writes_the_intervals(seedy, tmp_path, capsys):
    assert main(["compare", "seedy", "--seeds", "2", "--workers", "1", "--out", str(tmp_path)]) == 0
    out = json.loads((tmp_path / "seedy.json").read_text())
    assert set(out["figures"]["value"]) >= {"mean", "ci95", "n"} and out["figures"]["value"]["n"] == 2
    assert "2 demonstration seeds" in (tmp_path / "seedy.md").read_text()


def test_a_missing_ray_is_a_clear_error(monkeypatch):
    from comparisons.cluster import import_ray

    monkeypatch.setitem(sys.modules, "ray", None)  # import ray now raises ImportError
    with pytest.raises(ConfigError, match=r"needs the ray package.*pip install -e \"\.\[ray\]\""):
        import_ray()


def test_a_local_ray_gives_the_json_of_the_process_pool_to_the_bit(monkeypatch, tmp_path):
    """data-efficiency at smoke size with one demonstration count and a 40 ms period for the demonstrations'
    IK and the reproductions (the cheapest experiment: 3 s a trial here against 6.5 s at the smoke size's
    20 ms, with sane figures, ours −0.0097 m² against the smoke size's −0.0074), two demonstration seeds:
    once in a pool of two processes, once as tasks of a local Ray of two CPUs.  Then, on the same Ray (one
    ``cluster.session``, as ``wbc compare all --executor ray`` holds one), the command line's
    ``wbc compare all --seeds 2`` and ``wbc compare all --sensitivity --seeds 2`` over the tiny experiments
    (tests/comparisons/seedy.py, sweepy.py, and prepy.py with its preparation stage, whose calls then run as
    Ray tasks): every JSON file equals the process pool's, timing aside."""
    ray = pytest.importorskip("ray")
    from comparisons.cluster import session

    coarse = {"demos": [1], "dt": 0.04, "record_dt": 0.04, "ik_dt": 0.04}
    kw = dict(seeds=2, smoke=True, overrides=coarse, workers=2, progress=False)
    pool = run_experiment("data-efficiency", **kw)
    tiny = {"seedy": ("tests.comparisons.seedy", "Seedy"), "seedy-trials": ("tests.comparisons.seedy", "SeedyTrials"),
            "sweepy": ("tests.comparisons.sweepy", "Sweepy"), "prepy": ("tests.comparisons.prepy", "Prepy")}
    commands = {"all": ["compare", "all", "--seeds", "2", "--workers", "2"],
                "sweeps": ["compare", "all", "--sensitivity", "--seeds", "2", "--workers", "2"]}

    def run_all(executor: str) -> dict[str, str]:
        with monkeypatch.context() as m:
            m.setattr(registry, "EXPERIMENTS", tiny)
            for what, argv in commands.items():
                assert main([*argv, "--executor", executor, "--out", str(tmp_path / f"{what}-{executor}")]) == 0
        files = sorted(tmp_path.glob(f"*-{executor}/*.json"))
        return {f"{f.parent.name.rsplit('-', 1)[0]}/{f.name}": without_timing(json.loads(f.read_text()))
                for f in files}

    by_pool = run_all("process")
    with runner.stop_on_sigterm():
        ours = signal.getsignal(signal.SIGTERM)
        with session(2):
            assert signal.getsignal(signal.SIGTERM) is ours  # ray.init's own handler did not replace it
            on_ray = run_all("ray")
            de_ray = run_experiment("data-efficiency", executor="ray", **kw)
            # a SIGTERM during a Ray run stops it as it stops a pool's: the marker says so, the trials done kept
            monkeypatch.setitem(registry.EXPERIMENTS, "sleepy", ("tests.comparisons.sleepy", "Sleepy"))
            timer = threading.Timer(3.0, os.kill, (os.getpid(), signal.SIGTERM))
            timer.start()
            try:
                with pytest.raises(runner.Interrupted):
                    run_experiment("sleepy", overrides={"delay": 1.0, "trials": 8}, executor="ray", workers=2,
                                   out=tmp_path / "stopped", progress=False)
            finally:
                timer.cancel()
            marker = json.loads((tmp_path / "stopped" / "sleepy.incomplete.json").read_text())
            assert marker["status"].startswith("interrupted by SIGTERM") and 1 <= marker["trials_done"] < 8
            assert ray.is_initialized()  # the runs used the session's Ray and left it running
    assert not ray.is_initialized()  # the session's Ray is shut down
    assert de_ray["timing"]["executor"] == "ray"
    assert without_timing(de_ray) == without_timing(pool)
    assert pool["seeds"][0]["figures"] != pool["seeds"][1]["figures"]
    assert set(by_pool) == {"all/seedy.json", "all/seedy-trials.json", "all/sweepy.json", "all/prepy.json",
                            "sweeps/sweepy.sensitivity.json", "sweeps/prepy.sensitivity.json"}
    assert on_ray == by_pool
    assert json.loads(on_ray["sweeps/sweepy.sensitivity.json"])["sensitivity"]["gain"][1]["default"]


def test_every_experiment_plans_its_seeds_on_the_setting_it_names():
    for name in registry.available():
        plan = plan_seeds(name, 3, smoke=True)
        exp = registry.get(name)
        assert plan.by == exp.seeds_by
        if plan.by == "trials":
            assert len(plan.groups) == 1 and len(plan.groups[0].seeds) == 3
        else:
            values = [getattr(g.settings, plan.by) for g in plan.groups]
            assert len(set(values)) == 3 and values[0] == getattr(exp.settings(True), plan.by)
            assert all(g.settings.replace({plan.by: values[0]}) == plan.groups[0].settings for g in plan.groups)


def test_a_headline_figure_over_seeds_is_rule_p3s_hierarchical_bootstrap_of_every_reproduction():
    """A figure made by ``common.headline`` keeps its reproductions; across seeds it is pooled over all of them
    with the hierarchical bootstrap (not the t interval over seed means), and a seed without it is a gap."""
    from comparisons.experiments.common import headline, hierarchical_bootstrap

    rng = np.random.default_rng(3)
    groups = [list(rng.normal(loc=m, size=6)) for m in (0.0, 1.0, 5.0)]
    per_seed = [{"err": headline(g)} for g in groups] + [{}]
    agg = seeds.aggregate(per_seed)["err"]
    want = hierarchical_bootstrap(groups)
    assert agg["mean"] == pytest.approx(float(np.mean(np.concatenate(groups))), abs=1e-12)
    assert agg["ci95"] == want["ci95"] and agg["n"] == 18 and agg["groups"] == 3
    assert agg["per_seed"][:3] == pytest.approx([float(np.mean(g)) for g in groups]) and agg["per_seed"][3] is None
    # the seeds are the independent units: the pooled interval is wider than the bootstrap of 18 pooled values
    flat = hierarchical_bootstrap([list(np.concatenate(groups))])["ci95"]
    assert agg["ci95"][1] - agg["ci95"][0] > 2 * (flat[1] - flat[0])
    assert any(path == "err" and "bootstrap, 3 seeds" in row for path, row in
               zip([p for p, _ in seeds.flatten({"err": agg})], seeds.table({"err": agg})[2:]))


def test_a_headline_keeps_non_finite_reproductions_as_gaps_and_a_rate_refuses_other_values():
    from comparisons.experiments.common import headline

    h = headline([1.0, float("nan"), 3.0])
    assert h["samples"] == [1.0, None, 3.0] and h["n"] == 2 and h["mean"] == 2.0
    r = headline([1, 1, 1], rate=True)
    assert r["mean"] == 1.0 and r["ci95"][1] == 1.0 and r["ci95"][0] < 1.0  # Wilson, not [1, 1]
    with pytest.raises(ValueError, match=r"lies in \[0, 1\], got \[1.5\]"):
        headline([0.5, 1.5], rate=True)
    json.dumps(h)  # the JSON holds it as it is


def test_a_paired_difference_over_seeds_is_pooled_by_the_bootstrap_of_its_differences_with_its_verdict():
    """Each seed's ``paired_difference`` keeps its differences; across seeds they are pooled as a headline
    figure is (seeds, then reproductions), and the verdict is read again from the pooled interval."""
    from comparisons.experiments.common import hierarchical_bootstrap, paired_difference

    rng = np.random.default_rng(5)
    base = [list(rng.normal(size=5)) for _ in range(4)]
    other = [[x + 0.3 + 0.05 * rng.normal() for x in g] for g in base]
    per_seed = [{"d": paired_difference([o], [b])} for o, b in zip(other, base)]
    agg = seeds.aggregate(per_seed)["d"]
    diffs = [[o - b for o, b in zip(og, bg)] for og, bg in zip(other, base)]
    assert agg["ci95"] == hierarchical_bootstrap(diffs)["ci95"] and agg["n"] == 20 and agg["groups"] == 4
    assert agg["verdict"] == "larger" and agg["median"] == pytest.approx(float(np.median(np.concatenate(diffs))))
    assert seeds.aggregate([{"d": paired_difference([b], [b])} for b in base])["d"]["verdict"] == "not distinguishable"
