"""The runner keeps what it computed: settings checked first, outputs checked first, atomic files, interruptions."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from comparisons import outdir, registry
from comparisons.runner import plan_experiment, run_experiment
from wbc.errors import ConfigError


@pytest.fixture
def sleepy(monkeypatch):
    monkeypatch.setitem(registry.EXPERIMENTS, "sleepy", ("tests.comparisons.sleepy", "Sleepy"))
    return "sleepy"


def test_a_finished_experiment_leaves_its_files_and_no_incomplete_marker(sleepy, tmp_path):
    r = run_experiment(sleepy, out=tmp_path / "out", workers=2)
    assert r["figures"] == {"sum": 3.0} and [t["index"] for t in r["trials"]] == [0, 1, 2]
    names = sorted(p.name for p in (tmp_path / "out").iterdir())
    assert names == ["sleepy.json", "sleepy.md"]  # no marker, no staging directory, no temporary file left
    assert json.loads((tmp_path / "out" / "sleepy.json").read_text())["figures"] == {"sum": 3.0}


def test_a_failing_trial_leaves_the_finished_ones_on_disk_marked_incomplete(sleepy, tmp_path):
    with pytest.raises(RuntimeError, match="trial 2 broke"):
        run_experiment(sleepy, overrides={"fail_at": 2}, out=tmp_path, workers=1)
    assert not (tmp_path / "sleepy.json").exists()
    marker = json.loads((tmp_path / "sleepy.incomplete.json").read_text())
    assert marker["incomplete"] is True and marker["status"] == "failed: RuntimeError: trial 2 broke"
    assert marker["trials_done"] == 2 and marker["trials_total"] == 3
    assert [t["index"] for t in marker["trials"].values()] == [0, 1]
    assert marker["settings"]["fail_at"] == 2


def test_an_occupied_out_is_refused_before_anything_runs_unless_overwrite(sleepy, tmp_path):
    (tmp_path / "notes.txt").write_text("earlier results")
    with pytest.raises(ConfigError, match="already holds files"):
        run_experiment(sleepy, out=tmp_path, overrides={"fail_at": 0})  # refused before trial 0 could fail
    run_experiment(sleepy, out=tmp_path, overwrite=True)
    assert (tmp_path / "notes.txt").read_text() == "earlier results" and (tmp_path / "sleepy.json").exists()
    (tmp_path / "r.json").write_text("{}")
    with pytest.raises(ConfigError, match="r.json exists"):
        run_experiment(sleepy, json_path=tmp_path / "r.json")


def test_a_new_run_directory_per_run_and_latest_links_the_newest(tmp_path):
    a = outdir.new_run_dir("tracking", root=tmp_path, now=0.0)
    b = outdir.new_run_dir("tracking", root=tmp_path, now=0.0)  # the same second: a new name all the same
    assert a != b and a.is_dir() and b.is_dir() and b.name == a.name + "-2"
    assert outdir.latest("tracking", root=tmp_path) == b.resolve()


@pytest.mark.parametrize(("overrides", "message"), [
    ({"trials": "three"}, "[experiment] trials must be an integer, got 'three'"),
    ({"delay": "fast"}, "[experiment] delay must be a number, got 'fast'"),
    ({"label": 3}, "[experiment] label must be a string, got 3"),
    ({"scale": [1.0, "x"]}, "[experiment] scale[1] must be a number, got 'x'"),
    ({"trials": 0}, "trials must be at least 1, got 0"),
    ({"trials": True}, "[experiment] trials must be an integer, got True"),
    ({"nope": 1}, "[experiment] unknown key 'nope' for 'sleepy'; valid keys: delay, fail_at, label, limits, scale, trials"),
])
def test_overrides_are_checked_by_field_type_with_the_key_named(sleepy, overrides, message):
    with pytest.raises(ConfigError) as e:
        plan_experiment(sleepy, overrides=overrides)
    assert message in str(e.value)


def test_overrides_are_converted_to_the_field_types(sleepy):
    plan = plan_experiment(sleepy, overrides={"delay": 1, "scale": [2, 3.5]})
    assert plan.settings.delay == 1.0 and isinstance(plan.settings.delay, float)
    assert plan.settings.scale == (2.0, 3.5)


def test_a_nested_record_and_an_optional_field_are_checked_too():
    """Settings.replace on a record with a nested frozen dataclass and an optional number (as a [experiment]
    table would give them)."""
    from dataclasses import dataclass

    from comparisons.settings import Settings

    @dataclass(frozen=True)
    class PriorStd:
        held: float = 0.1
        free: float = 100.0

    @dataclass(frozen=True)
    class Nested(Settings):
        prior_std: PriorStd = PriorStd()
        ablation_prior_free: float | None = 10.0
        positive = ("ablation_prior_free",)

    base = Nested(trials=1)
    s = base.replace({"prior_std": {"held": 0.2, "free": 50}, "ablation_prior_free": None})
    assert s.prior_std == PriorStd(0.2, 50.0) and s.ablation_prior_free is None
    assert s.as_dict()["prior_std"] == {"held": 0.2, "free": 50.0}
    with pytest.raises(ConfigError, match=r"prior_std must have the keys free, held; missing: free"):
        base.replace({"prior_std": {"held": 0.2}})
    with pytest.raises(ConfigError, match=r"prior_std.free must be a number, got 'x'"):
        base.replace({"prior_std": {"held": 0.2, "free": "x"}})
    with pytest.raises(ConfigError, match=r"ablation_prior_free must be a number \(or none\), got 'x'"):
        base.replace({"ablation_prior_free": "x"})
    with pytest.raises(ConfigError, match="ablation_prior_free must be positive, got -1.0"):
        base.replace({"ablation_prior_free": -1})


def test_the_json_settings_are_the_records_fields_and_the_smoke_record_differs_where_it_should():
    from comparisons.experiments import library_adaptation as la

    full, smoke = la.FULL.as_dict(), la.SMOKE.as_dict()
    assert set(full) == set(smoke) and full["lambdas"][0] == 1e-3 and smoke["lambdas"] == [0.01, 1.0]
    assert {k for k in full if full[k] != smoke[k]} == {"trials", "dt", "plant", "lambdas", "record_every",
                                                        "ablation_stiff_sc", "ablation_blocks", "ksc_grid",
                                                        "schedule_switches"}
    with pytest.raises(Exception):
        la.FULL.trials = 3  # frozen


@pytest.mark.parametrize(("kw", "message"), [
    ({"trials": -3}, "trials must be an integer >= 1, got -3"),
    ({"trials": 0}, "trials must be an integer >= 1, got 0"),
    ({"workers": 0}, "workers must be an integer >= 1, got 0"),
    ({"seed": -1}, "seed must be an integer >= 0, got -1"),
    ({"seed": "abc"}, "seed must be an integer >= 0, got 'abc'"),
])
def test_counts_below_their_minimum_are_refused(sleepy, kw, message):
    with pytest.raises(ConfigError, match=message):
        run_experiment(sleepy, **kw)


def _children(pid):
    path = Path(f"/proc/{pid}/task/{pid}/children")
    return [int(c) for c in path.read_text().split()] if path.exists() else []


def _alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    stat = Path(f"/proc/{pid}/stat")
    return not (stat.exists() and stat.read_text().split()[2] == "Z")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc for the worker processes")
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_stops_a_parallel_smoke_run_within_2_s_with_its_workers_and_keeps_the_finished_trials(tmp_path, sig,
                                                                                                       ctrl_c):
    out = tmp_path / "out"
    wbc = Path(sys.executable).with_name("wbc")
    proc = subprocess.Popen([str(wbc), "compare", "tracking", "--smoke", "--workers", "2", "--out", str(out)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    marker = out / "tracking.incomplete.json"
    try:
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline and proc.poll() is None:
            if marker.exists() and json.loads(marker.read_text())["trials_done"] >= 1:
                break
            time.sleep(0.1)
        assert proc.poll() is None, proc.stderr.read()
        workers = _children(proc.pid)
        assert len(workers) == 2
        t0 = time.monotonic()
        proc.send_signal(sig)
        proc.wait(timeout=10)
        took = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
    assert took < 2.0, took
    assert proc.returncode == 128 + sig
    time.sleep(0.2)
    assert not [w for w in workers if _alive(w)]
    data = json.loads(marker.read_text())
    assert data["incomplete"] is True and data["status"].startswith(f"interrupted by {sig.name}")
    assert data["trials_done"] >= 1 and len(data["trials"]) == data["trials_done"] < data["trials_total"]
    assert not (out / "tracking.json").exists()
    assert f"interrupted by {sig.name}" in proc.stderr.read()


def _sleep_forever():
    time.sleep(600)


def test_a_pool_whose_terminate_hangs_is_stopped_by_killing_its_workers():
    """CPython's ``Pool.terminate`` can wait for ever on a half-sent result; the runner's stop waits
    ``TERMINATE_WAIT_S`` for it, then kills the workers itself and returns."""
    import multiprocessing
    import threading

    from comparisons import runner

    procs = [multiprocessing.get_context().Process(target=_sleep_forever, daemon=True) for _ in range(2)]
    for p in procs:
        p.start()

    class Stuck:
        _pool = procs
        joined = False

        def terminate(self):
            threading.Event().wait()

        def join(self):
            Stuck.joined = True

    t0 = time.monotonic()
    runner._terminate(Stuck())
    assert time.monotonic() - t0 < runner.TERMINATE_WAIT_S + 2.0
    assert all(not p.is_alive() for p in procs) and not Stuck.joined

    class Fine:
        _pool = []
        calls = []

        def terminate(self):
            Fine.calls.append("terminate")

        def join(self):
            Fine.calls.append("join")

    runner._terminate(Fine())
    assert Fine.calls == ["terminate", "join"]


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_while_the_pool_starts_stops_the_workers_already_forked(monkeypatch, sig, ctrl_c):
    """A Ctrl-C (or SIGTERM) that lands while ``Pool()`` forks its workers raised before the pool was the
    runner's, and the forked workers outlived the run (seen on a loaded machine in
    ``test_ctrl_c_in_the_stage_stops_its_workers_within_2_s``).  Here the signal is sent right after the
    workers are forked, inside ``Pool()``: it still stops the run, and no worker is left."""
    import multiprocessing
    import multiprocessing.pool

    from comparisons import runner

    original = multiprocessing.pool.Pool._repopulate_pool

    def forked_then_signalled(self):
        out = original(self)
        os.kill(os.getpid(), sig)
        time.sleep(0.2)  # the handler runs here, inside Pool(), as a signal during the forks would
        return out

    monkeypatch.setattr(multiprocessing.pool.Pool, "_repopulate_pool", forked_then_signalled)
    expected = KeyboardInterrupt if sig == signal.SIGINT else runner.Interrupted
    with runner.stop_on_sigterm():
        with pytest.raises(expected):
            with runner._Workers(2) as pool:
                list(pool.map(abs, [-1, -2, -3]))
    assert not multiprocessing.active_children()


def test_a_sigterm_of_an_earlier_block_is_not_a_later_ctrl_c():
    """The SIGTERM a ``stop_on_sigterm`` block saw tells a plain KeyboardInterrupt (what a wait inside Ray raises
    in place of the handler's :class:`~comparisons.runner.Interrupted`) from a Ctrl-C — in that block only: after
    it, and in a block inside it, a KeyboardInterrupt is a Ctrl-C again, and the outer block keeps its record."""
    from comparisons import runner

    with runner.stop_on_sigterm():
        with pytest.raises(runner.Interrupted):
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(1.0)
        assert runner.as_signalled(KeyboardInterrupt()).signame == "SIGTERM"
        with runner.stop_on_sigterm():
            plain = KeyboardInterrupt()
            assert runner.as_signalled(plain) is plain
        assert isinstance(runner.as_signalled(KeyboardInterrupt()), runner.Interrupted)
    plain = KeyboardInterrupt()
    assert runner.as_signalled(plain) is plain
