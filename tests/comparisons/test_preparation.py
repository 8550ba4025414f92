"""The runner's preparation stage (``Experiment.prepare``, comparisons/runner.py): once per plan, its batches run
where the trials run, its context handed to every trial, the JSON the same as when every trial makes its own;
what a run stopped in the stage leaves.  On the tiny experiment tests/comparisons/prepy.py (no rollout)."""

import json
import multiprocessing
import os
import signal
import threading
import time

import pytest

from comparisons import registry
from comparisons.experiment import Experiment
from comparisons.runner import _Workers, plan_experiment, prepare_plans, run_experiment
from comparisons.sensitivity import execute_sensitivity, plan_sensitivity
from tests.comparisons.prepy import Prepy


@pytest.fixture
def prepy(monkeypatch):
    monkeypatch.setitem(registry.EXPERIMENTS, "prepy", ("tests.comparisons.prepy", "Prepy"))
    return "prepy"


def without_timing(r):
    return json.dumps({k: v for k, v in r.items() if k not in ("timing", "report")}, sort_keys=True)


def _runs(monkeypatch, staged: bool, **kw):
    """The plain run, ``--seeds 2`` and the sweep of ``gain``; ``staged`` False: the experiment without its
    preparation (every trial makes its context itself, as a trial called directly does)."""
    with monkeypatch.context() as m:
        if not staged:
            m.setattr(Prepy, "prepare", Experiment.prepare)
        plain = run_experiment("prepy", progress=False, **kw)
        seeds = run_experiment("prepy", seeds=2, progress=False, **kw)
        sweep = execute_sensitivity(plan_sensitivity("prepy", ["gain"]), progress=False, **kw)
    return plain, seeds, sweep


@pytest.mark.parametrize("workers", [1, 2])
def test_the_stage_runs_once_per_plan_and_gives_the_json_of_trials_that_prepare_themselves(prepy, monkeypatch,
                                                                                            workers):
    plain, seeds, sweep = _runs(monkeypatch, True, workers=workers)
    ref = _runs(monkeypatch, False, workers=1)
    assert [without_timing(r) for r in (plain, seeds, sweep)] == [without_timing(r) for r in ref]
    assert ref[0]["timing"]["prepare_calls"] == 0
    # 3 draws + 3 candidates per plan; with --seeds 2 two sets; the sweep's three values (0.5, the default 1.0,
    # 2.0) share their draws, which run once, and score their candidates each
    assert plain["timing"]["prepare_calls"] == 6 and seeds["timing"]["prepare_calls"] == 12
    assert sweep["timing"]["prepare_calls"] == 3 + 3 * 3
    assert [t["choice"] for t in plain["trials"]] == [plain["figures"]["choice"]] * 3
    assert seeds["seeds"][0]["figures"] != seeds["seeds"][1]["figures"]


def test_a_batch_runs_in_parallel_on_the_pool(prepy):
    plan = plan_experiment("prepy", overrides={"sleep": 0.3})
    with _Workers(2) as pool:
        (context,) = prepare_plans([plan], pool)
    assert len(context["pids"]) == 2 and os.getpid() not in context["pids"]
    with _Workers(1) as here:
        assert prepare_plans([plan_experiment("prepy")], here)[0]["pids"] == [os.getpid()]


def test_a_failing_call_stops_the_run_in_the_stage_and_the_incomplete_file_says_so(prepy, tmp_path):
    with pytest.raises(RuntimeError, match="failed on purpose"):
        run_experiment("prepy", overrides={"fail": "call"}, workers=2, out=tmp_path, progress=False)
    data = json.loads((tmp_path / "prepy.incomplete.json").read_text())
    assert data["status"] == ("failed: RuntimeError: prepy: a preparation call failed on purpose during the "
                              "preparation stage, before any trial")
    assert data["stage"] == "preparation" and data["trials_done"] == 0 and data["trials"] == {}
    assert data["preparation"]["calls_done"] == 3 and data["preparation"]["rounds"] == 2
    assert not (tmp_path / "prepy.json").exists()


def test_ctrl_c_in_the_stage_stops_its_workers_within_2_s(prepy, tmp_path, ctrl_c):
    timer = threading.Timer(1.0, os.kill, (os.getpid(), signal.SIGINT))
    timer.start()
    t0 = time.monotonic()
    try:
        with pytest.raises(KeyboardInterrupt):
            run_experiment("prepy", overrides={"sleep": 30.0}, workers=2, out=tmp_path, progress=False)
    finally:
        timer.cancel()
    assert time.monotonic() - t0 < 3.0
    assert not multiprocessing.active_children()
    data = json.loads((tmp_path / "prepy.incomplete.json").read_text())
    assert data["status"] == "interrupted by SIGINT (Ctrl-C) during the preparation stage, before any trial"
    assert data["stage"] == "preparation" and data["preparation"]["calls_done"] == 0
