"""Run an experiment: seeded trials (serial or in processes), then JSON, Markdown, PNG.

Same seed, same numbers: each trial gets its own seed from
``numpy.random.SeedSequence(seed).spawn``, trials are collected in index
order, and wall-clock figures go under the top-level ``timing`` key and the
settings under ``settings``, so that everything else in the JSON is
reproducible to the bit whatever ``--workers`` is.

A run keeps what it computed (docs/experiments.md, "Where results go"):

* everything is checked before the first trial — the settings and their
  overrides (:class:`~comparisons.settings.Settings`), ``trials``, ``seed``,
  ``workers``, and the output directory (:mod:`comparisons.outdir`);
* while an experiment runs, ``<out>/<name>.incomplete.json`` holds the
  trials finished so far (rewritten atomically after each one, with its
  ``status``); when the experiment finishes, its PNG, Markdown and JSON files
  are written atomically (the JSON last) and that file is removed;
* an interruption (Ctrl-C; SIGTERM once :func:`stop_on_sigterm` is in
  force, as the command line does) or a failing trial stops the worker
  processes at once and leaves ``<name>.incomplete.json`` with the finished
  trials and why the run stopped; the exception is raised again.
"""

from __future__ import annotations

import json
import multiprocessing
import os
import platform
import signal
import sys
import time
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from wbc.blas import blas_threads
from wbc.config import SolverConfig
from wbc.errors import ConfigError

from . import registry
from .experiment import Experiment
from .outdir import prepare_file, prepare_out, write_atomic
from .peers import register_peers
from .settings import Settings


class Interrupted(KeyboardInterrupt):
    """The run was asked to stop by a signal (``signame``: ``"SIGTERM"``); Ctrl-C stays a KeyboardInterrupt."""

    def __init__(self, signame: str):
        super().__init__(signame)
        self.signame = signame


@contextmanager
def stop_on_sigterm() -> Iterator[None]:
    """Within the block, SIGTERM raises :class:`Interrupted` in the main thread (as Ctrl-C raises
    ``KeyboardInterrupt``), so that a run stops its workers and keeps its finished trials."""
    def handler(signum: int, frame: Any) -> None:
        raise Interrupted(signal.Signals(signum).name)

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def trial_seeds(seed: int, n: int) -> list[int]:
    return [int(s.generate_state(1)[0]) for s in np.random.SeedSequence(seed).spawn(n)]


def _count(value: Any, what: str, minimum: int) -> int:
    """``value`` as an integer ≥ ``minimum``, or ``ConfigError`` naming ``what``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ConfigError(f"{what} must be an integer >= {minimum}, got {value!r}")
    return int(value)


@dataclass(frozen=True)
class Plan:
    """One experiment, checked and ready to run: its settings, solver, seed and trial seeds."""

    name: str
    settings: Settings
    solver: SolverConfig
    seed: int
    smoke: bool
    seeds: tuple[int, ...]

    @property
    def experiment(self) -> Experiment:
        return registry.get(self.name)


def plan_experiment(name: str, *, solver: SolverConfig | None = None, overrides: Mapping[str, Any] | None = None,
                    trials: int | None = None, seed: int = 0, smoke: bool = False) -> Plan:
    """Check everything about a run of ``name`` before it starts (``ConfigError`` naming what is wrong)."""
    register_peers()
    exp = registry.get(name)
    settings = exp.settings(smoke).replace(overrides, "[experiment]", experiment=name)
    if trials is not None:
        settings = settings.replace({"trials": _count(trials, "trials", 1)}, "--trials")
    seed = _count(seed, "seed", 0)
    solver = solver or exp.default_solver
    solver.make()  # an unknown backend or a bad option fails here, not in a worker
    return Plan(name, settings, solver, seed, smoke, tuple(trial_seeds(seed, exp.n_trials(settings))))


def _worker_init() -> None:
    """In each worker process: Ctrl-C is the parent's to handle, SIGTERM ends the worker, peers are known."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    register_peers()


def _run_trial(args: tuple[str, int, int, Settings, SolverConfig]) -> tuple[int, dict[str, Any], float]:
    name, index, seed, settings, solver = args
    exp = registry.get(name)
    t0 = time.perf_counter()
    with blas_threads(1):  # small matrices: a second BLAS thread only spin-waits (wbc.blas)
        out = exp.trial(index, seed, settings, solver)
    return index, out, time.perf_counter() - t0


class Progress:
    """A one-line progress bar on stderr (silent when not a terminal unless forced)."""

    def __init__(self, total: int, label: str, enabled: bool | None = None):
        self.total, self.label, self.done = total, label, 0
        self.enabled = sys.stderr.isatty() if enabled is None else enabled
        self.t0 = time.perf_counter()

    def update(self, k: int = 1) -> None:
        self.done += k
        if self.enabled:
            frac = self.done / max(self.total, 1)
            bar = "#" * int(30 * frac)
            el = time.perf_counter() - self.t0
            sys.stderr.write(f"\r{self.label:<20} [{bar:<30}] {self.done}/{self.total} {el:6.1f} s")
            sys.stderr.flush()
            if self.done >= self.total:
                sys.stderr.write("\n")


def versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for pkg in ("numpy", "scipy", "pin", "pybullet", "qpsolvers", "daqp", "proxsuite", "placo", "probprio-wbc"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            pass
    return out


def _settings_json(plan: Plan) -> dict[str, Any]:
    return {**plan.settings.as_dict(), "solver": plan.solver.as_dict(), "seed": plan.seed,
            "trial_seeds": list(plan.seeds), "smoke": plan.smoke, "versions": versions()}


def _dumps(x: Any, indent: int | None = 2) -> str:
    return json.dumps(x, indent=indent, default=_jsonable)


def _trials(plan: Plan, workers: int) -> Iterator[tuple[int, dict[str, Any], float]]:
    """``(index, trial, seconds)`` as the trials finish: in this process, or in a pool that is terminated
    (its workers killed) however the caller stops iterating — done, interrupted, or failed."""
    jobs = [(plan.name, i, s, plan.settings, plan.solver) for i, s in enumerate(plan.seeds)]
    if workers <= 1 or len(jobs) <= 1:
        for job in jobs:
            yield _run_trial(job)
        return
    pool = multiprocessing.get_context().Pool(min(workers, len(jobs)), initializer=_worker_init)
    try:
        yield from pool.imap_unordered(_run_trial, jobs)
    finally:
        pool.terminate()
        pool.join()


def _stopped(e: BaseException) -> str:
    if isinstance(e, Interrupted):
        return f"interrupted by {e.signame}"
    if isinstance(e, KeyboardInterrupt):
        return "interrupted by SIGINT (Ctrl-C)"
    return f"failed: {type(e).__name__}: {e}"


def execute(plan: Plan, *, out: Path | None = None, json_path: Path | None = None, workers: int | None = None,
            progress: bool | None = None) -> dict[str, Any]:
    """Run a checked plan (see the module docstring for what is written when); returns the result dict."""
    exp = plan.experiment
    workers = (os.cpu_count() or 1) if workers is None else _count(workers, "workers", 1)
    n = len(plan.seeds)
    settings_json = _settings_json(plan)
    partial = out / f"{plan.name}.incomplete.json" if out is not None else None
    done: dict[int, dict[str, Any]] = {}
    trial_time = [0.0] * n

    def save_progress(status: str) -> None:
        if partial is not None:
            write_atomic(partial, _dumps({"experiment": plan.name, "incomplete": True, "status": status,
                                          "trials_done": len(done), "trials_total": n, "settings": settings_json,
                                          "trials": {str(i): done[i] for i in sorted(done)}}, indent=None))

    t0 = time.perf_counter()
    bar = Progress(n, plan.name, progress)
    save_progress("running")
    running = _trials(plan, workers)
    try:
        for i, r, dt in running:
            done[i], trial_time[i] = r, dt
            bar.update()
            save_progress("running")
    except BaseException as e:
        running.close()  # the workers first: a stop takes effect at once
        save_progress(_stopped(e))
        raise
    trials_out = [done[i] for i in range(n)]
    figures = exp.summarize(trials_out, plan.settings)
    wall = time.perf_counter() - t0
    result: dict[str, Any] = {
        "experiment": plan.name,
        "section": exp.section,
        "figures": figures,
        "trials": trials_out,
        "settings": settings_json,
        "timing": {"wall_s": wall, "trial_s": trial_time, "workers": workers},
    }
    report = exp.report(figures, plan.settings, plan.solver)
    title, _, rest = report.partition("\n")
    report = f"{title}\n\n{exp.limits_statement(plan.settings)}\n{rest}"
    if out is not None:
        _write_results(exp, plan, result, report, out)
        partial.unlink()
    if json_path is not None:
        write_atomic(json_path, _dumps(result))
    result["report"] = report
    return result


def _write_results(exp: Experiment, plan: Plan, result: dict[str, Any], report: str, out: Path) -> None:
    """PNG figures, the Markdown report, then the JSON, each renamed into ``out`` once complete."""
    staging = out / f".{plan.name}.staging-{os.getpid()}"
    staging.mkdir(exist_ok=True)
    try:
        files = exp.plots(result["figures"], result["trials"], plan.settings, staging)
        for f in files:
            os.replace(staging / f, out / f)
    finally:
        for leftover in staging.iterdir():
            leftover.unlink()
        staging.rmdir()
    result["figures_files"] = files
    write_atomic(out / f"{plan.name}.md", report + "\n")
    write_atomic(out / f"{plan.name}.json", _dumps(result))


def run_experiment(name: str, *, solver: SolverConfig | None = None, overrides: Mapping[str, Any] | None = None,
                   trials: int | None = None, seed: int = 0, smoke: bool = False, out: str | Path | None = None,
                   json_path: str | Path | None = None, workers: int | None = None,
                   progress: bool | None = None, overwrite: bool = False) -> dict[str, Any]:
    """Run ``name``; returns the result dict written to JSON.

    Everything is checked before the first trial (:func:`plan_experiment`); ``out``
    must be absent or empty and ``json_path`` absent, unless ``overwrite``
    (:mod:`comparisons.outdir`).
    """
    plan = plan_experiment(name, solver=solver, overrides=overrides, trials=trials, seed=seed, smoke=smoke)
    if workers is not None:
        _count(workers, "workers", 1)
    out_dir = prepare_out(out, overwrite) if out is not None else None
    json_file = prepare_file(json_path, overwrite) if json_path is not None else None
    return execute(plan, out=out_dir, json_path=json_file, workers=workers, progress=progress)


def _jsonable(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, np.bool_):
        return bool(x)
    raise TypeError(f"not JSON-serialisable: {type(x).__name__}")
