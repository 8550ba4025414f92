"""Run an experiment: seeded trials (serial or in processes), then JSON, Markdown, PNG.

Same seed, same numbers: each trial gets its own seed from
``numpy.random.SeedSequence(seed).spawn``, trials are collected in index
order, and wall-clock figures go under the top-level ``timing`` key and the
settings under ``settings``, so that everything else in the JSON is
reproducible to the bit whatever ``--workers`` is.
"""

from __future__ import annotations

import json
import os
import platform
import sys
import time
from collections.abc import Mapping
from concurrent.futures import ProcessPoolExecutor
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from wbc.blas import blas_threads
from wbc.config import SolverConfig

from . import registry
from .experiment import Experiment


def trial_seeds(seed: int, n: int) -> list[int]:
    return [int(s.generate_state(1)[0]) for s in np.random.SeedSequence(seed).spawn(n)]


def _run_trial(args: tuple[str, int, int, dict[str, Any], dict[str, Any]]) -> tuple[int, dict[str, Any], float]:
    name, index, seed, settings, solver = args
    exp = registry.get(name)
    t0 = time.perf_counter()
    with blas_threads(1):  # small matrices: a second BLAS thread only spin-waits (wbc.blas)
        out = exp.trial(index, seed, settings, SolverConfig(solver["name"], {k: v for k, v in solver.items() if k != "name"}))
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


def run_experiment(name: str, *, solver: SolverConfig | None = None, overrides: Mapping[str, Any] | None = None,
                   trials: int | None = None, seed: int = 0, smoke: bool = False, out: str | Path | None = None,
                   json_path: str | Path | None = None, workers: int | None = None,
                   progress: bool | None = None) -> dict[str, Any]:
    """Run ``name``; returns the result dict written to JSON."""
    exp: Experiment = registry.get(name)
    settings = exp.settings(smoke)
    for k, v in (overrides or {}).items():
        settings[k] = v
    if trials is not None:
        settings["trials"] = int(trials)
    solver = solver or exp.default_solver
    n = exp.n_trials(settings)
    seeds = trial_seeds(seed, n)
    workers = os.cpu_count() or 1 if workers is None else max(1, int(workers))
    t0 = time.perf_counter()
    jobs = [(name, i, seeds[i], settings, solver.as_dict()) for i in range(n)]
    bar = Progress(n, name, progress)
    results: list[dict[str, Any] | None] = [None] * n
    trial_time = [0.0] * n
    if workers <= 1 or n <= 1:
        for job in jobs:
            i, r, dt = _run_trial(job)
            results[i], trial_time[i] = r, dt
            bar.update()
    else:
        with ProcessPoolExecutor(max_workers=min(workers, n)) as pool:
            for i, r, dt in pool.map(_run_trial, jobs):
                results[i], trial_time[i] = r, dt
                bar.update()
    trials_out = [r for r in results if r is not None]
    figures = exp.summarize(trials_out, settings)
    wall = time.perf_counter() - t0
    result = {
        "experiment": name,
        "section": exp.section,
        "figures": figures,
        "trials": trials_out,
        "settings": {**settings, "solver": solver.as_dict(), "seed": seed, "trial_seeds": seeds, "smoke": smoke,
                     "versions": versions()},
        "timing": {"wall_s": wall, "trial_s": trial_time, "workers": workers},
    }
    report = exp.report(figures, {**settings, "solver": solver.as_dict()})
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        files = exp.plots(figures, trials_out, settings, out)
        result["figures_files"] = files
        (out / f"{name}.md").write_text(report + "\n")
        (out / f"{name}.json").write_text(json.dumps(result, indent=2, default=_jsonable))
    if json_path is not None:
        Path(json_path).parent.mkdir(parents=True, exist_ok=True)
        Path(json_path).write_text(json.dumps(result, indent=2, default=_jsonable))
    result["report"] = report
    return result


def _jsonable(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, np.bool_):
        return bool(x)
    raise TypeError(f"not JSON-serialisable: {type(x).__name__}")
