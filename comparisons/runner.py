"""Run an experiment: seeded trials (serial, in processes or on Ray), then JSON, Markdown, PNG.

Same seed, same numbers: each trial gets its own seed from
``numpy.random.SeedSequence(seed).spawn``, trials are collected in index
order, and wall-clock figures go under the top-level ``timing`` key and the
settings under ``settings``, so that everything else in the JSON is
reproducible to the bit whatever ``--workers`` is and whichever executor
(``process`` or ``ray``, :mod:`comparisons.cluster`) runs the trials.
With ``seeds`` (:func:`plan_seeds`), N demonstration sets are run and their
figures combined into intervals (:mod:`comparisons.seeds`).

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

The preparation stage.  An experiment may declare work that all trials of a
plan share (:meth:`Experiment.prepare <comparisons.experiment.Experiment.prepare>`:
rule P1's cross-validation and rule P2's validation reproductions,
docs/protocol.md): a generator that yields batches of independent
:class:`~comparisons.experiment.Call` objects and returns a *context*.  Before any
trial, the runner drives the preparation of every plan of the run (one per
demonstration seed with ``--seeds``, one per value in a sensitivity sweep)
side by side: each round gathers the current batch of every plan, runs calls
that pickle alike once, and runs them all on the executor of the trials — in
this process, in the same pool of processes (kept for the whole run, so a
worker's caches outlive the stage), or as Ray tasks — under one BLAS thread,
as a trial runs.  Each plan's context then goes with each of its trials
(the last entry of its :data:`Job`).  The calls are pure functions of their
arguments, so the context, and with it the JSON, is the same whatever runs
them and in whichever order they finish.  While it runs,
``<name>.incomplete.json`` has ``"stage": "preparation"`` and the calls done
so far; a run stopped there says so in its ``status`` (``… during the
preparation stage, before any trial``).  ``timing`` gets the stage's wall
time (``prepare_s``) and its number of calls (``prepare_calls``).
"""

from __future__ import annotations

import json
import multiprocessing
import os
import pickle
import platform
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any, Literal

import numpy as np

from wbc.blas import blas_threads
from wbc.config import SolverConfig
from wbc.errors import ConfigError

from . import registry
from .experiment import Call, Experiment
from .outdir import prepare_file, prepare_out, write_atomic
from .peers import register_peers
from .settings import Settings

#: Where trials run: this process or a pool of processes (``process``), or Ray tasks (``ray``).
Executor = Literal["process", "ray"]
EXECUTORS: tuple[str, ...] = ("process", "ray")


class Interrupted(KeyboardInterrupt):
    """The run was asked to stop by a signal (``signame``: ``"SIGTERM"``); Ctrl-C stays a KeyboardInterrupt."""

    def __init__(self, signame: str):
        super().__init__(signame)
        self.signame = signame


#: The signals :func:`stop_on_sigterm`'s handler turned into :class:`Interrupted` in the innermost block that
#: is running (empty outside every block: a SIGTERM of an earlier block is not a later Ctrl-C's cause).
_SIGNALLED: list[str] = []


@contextmanager
def stop_on_sigterm() -> Iterator[None]:
    """Within the block, SIGTERM raises :class:`Interrupted` in the main thread (as Ctrl-C raises
    ``KeyboardInterrupt``), so that a run stops its workers and keeps its finished trials."""
    def handler(signum: int, frame: Any) -> None:
        _SIGNALLED.append(signal.Signals(signum).name)
        raise Interrupted(_SIGNALLED[-1])

    outer = _SIGNALLED[:]
    _SIGNALLED.clear()
    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
        _SIGNALLED[:] = outer


def as_signalled(e: BaseException) -> BaseException:
    """``e``, or :class:`Interrupted` for a plain ``KeyboardInterrupt`` raised in place of the one the SIGTERM
    handler raised: a wait inside Ray (``ray.wait``, ``ray.get``) that a signal handler interrupts raises a new
    ``KeyboardInterrupt()`` and drops the handler's exception, so a SIGTERM read as a Ctrl-C."""
    if type(e) is KeyboardInterrupt and _SIGNALLED:
        return Interrupted(_SIGNALLED[-1])
    return e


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


@dataclass(frozen=True)
class SeedsPlan:
    """A run with ``--seeds n``: ``n`` independent demonstration sets (:mod:`comparisons.seeds`).

    ``by`` is the setting that ``--seeds`` drives (:attr:`Experiment.seeds_by`): with ``"trials"`` one group,
    the plan of ``n`` trials (a trial is a demonstration set); with a demonstration-seed field, ``n`` groups,
    the plan of seed ``k`` with that field set to its value and its own trial seeds.
    """

    name: str
    by: str
    n: int
    groups: tuple[Plan, ...]

    @property
    def experiment(self) -> Experiment:
        return registry.get(self.name)


def plan_seeds(name: str, seeds: int, *, solver: SolverConfig | None = None,
               overrides: Mapping[str, Any] | None = None, trials: int | None = None, seed: int = 0,
               smoke: bool = False) -> SeedsPlan:
    """Check a run of ``name`` on ``seeds`` demonstration sets before it starts (``ConfigError`` naming what is
    wrong, or the experiment that cannot take ``--seeds``)."""
    from . import seeds as sd

    n = _count(seeds, "seeds", 1)
    exp = registry.get(name)
    by = exp.seeds_by
    if by is None:
        raise ConfigError(f"experiment {name!r} cannot take --seeds: {exp.seeds_refusal or 'it has no demonstration seed'}")
    if by == "trials":
        if trials is not None or (overrides and "trials" in overrides):
            raise ConfigError(f"experiment {name!r}: every trial draws its own demonstration set, so --seeds N is "
                              f"its number of trials; give --seeds or --trials ([experiment] trials), not both")
        plan = plan_experiment(name, solver=solver, overrides=overrides, trials=n, seed=seed, smoke=smoke)
        if len(plan.seeds) != plan.settings.trials:
            raise ConfigError(f"experiment {name!r} runs {len(plan.seeds)} trials for trials = "
                              f"{plan.settings.trials}: its trials are not demonstration sets one to one")
        return SeedsPlan(name, by, n, (plan,))
    base = plan_experiment(name, solver=solver, overrides=overrides, trials=trials, seed=seed, smoke=smoke)
    if by not in {f for f in base.settings.as_dict()}:
        raise ConfigError(f"experiment {name!r}: its demonstration seed {by!r} is not one of its settings")
    values = sd.demo_seeds(base.seed, n, getattr(base.settings, by))
    groups = [base]
    for k in range(1, n):
        settings = base.settings.replace({by: values[k]}, "--seeds", experiment=name)
        groups.append(Plan(name, settings, base.solver, base.seed, smoke,
                           tuple(sd.group_trial_seeds(base.seed, k, exp.n_trials(settings)))))
    return SeedsPlan(name, by, n, tuple(groups))


def check_executor(executor: str, address: str | None) -> tuple[Executor, str | None]:
    """``(executor, address)`` checked: a known executor, an address only with Ray (``ConfigError``)."""
    if executor not in EXECUTORS:
        raise ConfigError(f"unknown executor {executor!r}; valid: {', '.join(EXECUTORS)}")
    if address is not None and executor != "ray":
        raise ConfigError("--address names a Ray cluster: it needs --executor ray")
    return executor, address  # type: ignore[return-value]


def _worker_init() -> None:
    """In each worker process: Ctrl-C is the parent's to handle, SIGTERM ends the worker, peers are known."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    register_peers()


#: One trial to run: ``(key, experiment name, index, seed, settings, solver, (module, class), context)``; the key
#: is the trial's index, ``(seed number, index)`` in a run with ``--seeds``, with the value's number in front in a
#: sensitivity sweep (:mod:`comparisons.sensitivity`); the registry entry ``(module, class)`` lets a worker that
#: did not inherit this process's registry (a Ray worker) find the same class; the context is what the plan's
#: preparation returned (None: the experiment has none, or it has not run yet).
Job = tuple[Any, str, int, int, Settings, SolverConfig, tuple[str, str], Any]


def _load(where: tuple[str, str]) -> Experiment:
    """The experiment class at ``(module, class)``, instantiated."""
    from importlib import import_module

    module, cls = where
    return getattr(import_module(module), cls)()


def _run_trial(job: Job) -> tuple[Any, dict[str, Any], float]:
    """``(key, trial, seconds)`` of one job; the same function in this process, a pool's worker or a Ray task."""
    key, name, index, seed, settings, solver, where, context = job
    exp = _load(where)
    t0 = time.perf_counter()
    with blas_threads(1):  # small matrices: a second BLAS thread only spin-waits (wbc.blas)
        if context is None:
            out = exp.trial(index, seed, settings, solver)
        else:
            out = exp.trial(index, seed, settings, solver, context=context)
    return key, out, time.perf_counter() - t0


def _run_call(item: tuple[Any, Call]) -> tuple[Any, Any, float]:
    """``(key, result, seconds)`` of one preparation call, under one BLAS thread as a trial runs (so that its
    numbers are a trial's, wherever it runs)."""
    key, call = item
    t0 = time.perf_counter()
    with blas_threads(1):
        out = call()
    return key, out, time.perf_counter() - t0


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


def _seeds_settings_json(plan: SeedsPlan) -> dict[str, Any]:
    """Seed 0's settings (the run's own), and what ``--seeds`` varied: ``seeds = {n, by, values}``."""
    out = _settings_json(plan.groups[0])
    if plan.by == "trials":
        out["seeds"] = {"n": plan.n, "by": "trials", "values": list(plan.groups[0].seeds)}
    else:
        del out["trial_seeds"]  # each seed's are in its entry
        out["seeds"] = {"n": plan.n, "by": plan.by, "values": [getattr(p.settings, plan.by) for p in plan.groups]}
    return out


def _dumps(x: Any, indent: int | None = 2) -> str:
    return json.dumps(x, indent=indent, default=_jsonable)


def _jobs(plan: Plan, group: int | None = None) -> list[Job]:
    """The plan's trials as jobs (no context yet), keyed by index (or by ``(group, index)``)."""
    where = registry.EXPERIMENTS[plan.name]
    return [(i if group is None else (group, i), plan.name, i, s, plan.settings, plan.solver, where, None)
            for i, s in enumerate(plan.seeds)]


def plan_groups(plan: Plan | SeedsPlan) -> list[tuple[Plan, list[Job]]]:
    """Each plan of a run with its trials as jobs: one, or one per seed with ``--seeds`` (keyed as
    :func:`plan_jobs` keys them); the runner prepares each plan and gives its context to its jobs."""
    if isinstance(plan, SeedsPlan):
        return [(p, _jobs(p, g)) for g, p in enumerate(plan.groups)]
    return [(plan, _jobs(plan))]


def plan_jobs(plan: Plan | SeedsPlan) -> list[Job]:
    """Every trial of a plan as a job: keyed by index, or by ``(seed number, index)`` with ``--seeds``."""
    return [job for _, jobs in plan_groups(plan) for job in jobs]


def plan_settings_json(plan: Plan | SeedsPlan) -> dict[str, Any]:
    """The ``settings`` entry of a plan's JSON."""
    return _seeds_settings_json(plan) if isinstance(plan, SeedsPlan) else _settings_json(plan)


#: s: how long :func:`_terminate` waits for ``Pool.terminate`` before it kills the workers itself
TERMINATE_WAIT_S = 1.0


def _terminate(pool: Any) -> None:
    """``pool.terminate()`` and ``join()``, bounded: CPython's ``Pool.terminate`` joins its result-handler thread,
    which waits for ever on a message that a worker killed mid-write left half-sent (seen once in the test suite:
    a stage call had failed and the pool was stopped with its other call running).  After
    :data:`TERMINATE_WAIT_S` the workers are killed and the handler threads, daemons, are left behind."""
    workers = list(getattr(pool, "_pool", ()))
    stopper = threading.Thread(target=pool.terminate, name="pool-terminate", daemon=True)
    stopper.start()
    stopper.join(TERMINATE_WAIT_S)
    if not stopper.is_alive():
        pool.join()
        return
    for p in workers:
        if p.exitcode is None:
            p.kill()
    for p in workers:
        p.join(TERMINATE_WAIT_S)


class _Workers:
    """Where a run's preparation calls and trials run, for the whole run: this process (``workers = 1``, or a
    batch of one item), one pool of ``workers`` processes started at the first batch that needs it, or Ray
    tasks (:mod:`comparisons.cluster`; a local Ray started for the run unless one is running).  :meth:`close`
    kills the pool's workers (cancels Ray's pending tasks as their iterator closes); a context manager."""

    def __init__(self, workers: int, executor: Executor = "process", address: str | None = None):
        self.workers, self.executor, self.address = workers, executor, address
        self._pool: Any = None
        self._ray: Any = None
        self._running: Any = None

    def __enter__(self) -> "_Workers":
        if self.executor == "ray":
            from .cluster import session

            self._ray = session(self.workers, self.address)
            self._ray.__enter__()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def map(self, fn: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[Any]:
        """``fn(item)`` of every item, yielded as they finish (in order when run here)."""
        self._running = self._map(fn, items)
        return self._running

    def _map(self, fn: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[Any]:
        if self.executor == "ray":
            from .cluster import ray_trials

            yield from ray_trials(fn, items, self.workers, self.address)
            return
        if self.workers <= 1 or len(items) <= 1:
            for item in items:
                yield fn(item)
            return
        if self._pool is None:
            self._start_pool()
        yield from self._pool.imap_unordered(fn, items)

    def _start_pool(self) -> None:
        """The pool of ``workers`` processes, started with SIGINT and SIGTERM held until it is this object's and
        then acted on as they would have been.  A Ctrl-C while the workers were being forked raised inside
        ``Pool()``, before the assignment, and :meth:`close` (which knows only an assigned pool) left the
        workers already started running: seen in the test suite on a loaded machine, the run's workers still
        alive after it stopped.  (Held in the main thread only, where Python runs its signal handlers.)"""
        ctx = multiprocessing.get_context()
        if threading.current_thread() is not threading.main_thread():
            self._pool = ctx.Pool(self.workers, initializer=_worker_init)
            return
        held: list[int] = []
        previous = {sig: signal.signal(sig, lambda signum, frame: held.append(signum))
                    for sig in (signal.SIGINT, signal.SIGTERM)}
        try:
            self._pool = ctx.Pool(self.workers, initializer=_worker_init)
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)
        if held:  # now the pool is ours: what the signal would have done, with close() able to stop it
            sig, handler = held[0], previous[held[0]]
            if callable(handler):
                handler(sig, None)
            elif handler == signal.SIG_DFL:
                os.kill(os.getpid(), sig)

    def close(self) -> None:
        """Stop at once: the running iterator closed (Ray's pending tasks cancelled), the pool's workers killed,
        the run's own Ray shut down."""
        running, self._running = self._running, None
        if running is not None:
            running.close()
        pool, self._pool = self._pool, None
        if pool is not None:
            _terminate(pool)
        ray, self._ray = self._ray, None
        if ray is not None:
            ray.__exit__(None, None, None)


def prepare_plans(plans: Sequence[Plan], pool: _Workers,
                  on_round: Callable[[int, int, int], None] | None = None) -> list[Any]:
    """The context of every plan (None where its experiment has no preparation), all plans' preparations driven
    side by side on ``pool`` (the module docstring's preparation stage).  ``on_round(done, total, rounds)``
    after every finished call and at the start of every round: calls done and submitted so far, rounds begun."""
    contexts: list[Any] = [None] * len(plans)
    stages: dict[int, Any] = {}
    batches: dict[int, list[Call]] = {}

    def advance(i: int, results: list[Any] | None) -> None:
        try:
            batch = next(stages[i]) if results is None else stages[i].send(results)
        except StopIteration as finished:
            del stages[i]
            batches.pop(i, None)
            contexts[i] = finished.value
            return
        batch = list(batch)
        for c in batch:
            if not isinstance(c, Call):
                raise TypeError(f"experiment {plans[i].name!r}: its preparation yielded {c!r}, not a Call")
        batches[i] = batch

    for i, p in enumerate(plans):
        stage = p.experiment.prepare(p.settings, p.solver)
        if stage is not None:
            stages[i] = stage
            with blas_threads(1):
                advance(i, None)
    done = total = rounds = 0
    while batches:
        rounds += 1
        unique: dict[bytes, int] = {}  # the pickle of a call -> its item: alike calls run once
        items: list[tuple[int, Call]] = []
        where: dict[int, list[int]] = {}
        for i, batch in batches.items():
            where[i] = []
            for call in batch:
                blob = pickle.dumps((call.fn, call.args))
                if blob not in unique:
                    unique[blob] = len(items)
                    items.append((len(items), call))
                where[i].append(unique[blob])
        total += len(items)
        if on_round is not None:
            on_round(done, total, rounds)
        results: dict[int, Any] = {}
        for k, value, _ in pool.map(_run_call, items):
            results[k] = value
            done += 1
            if on_round is not None:
                on_round(done, total, rounds)
        with blas_threads(1):  # the preparation's own arithmetic as a trial's
            for i in list(batches):
                advance(i, [results[k] for k in where[i]])
    return contexts


def _stopped(e: BaseException) -> str:
    if isinstance(e, Interrupted):
        return f"interrupted by {e.signame}"
    if isinstance(e, KeyboardInterrupt):
        return "interrupted by SIGINT (Ctrl-C)"
    return f"failed: {type(e).__name__}: {e}"


def _run_jobs(name: str, groups: Sequence[tuple[Plan | None, Sequence[Job]]], *, workers: int, executor: Executor,
              address: str | None, partial: Path | None, settings_json: dict[str, Any], progress: bool | None
              ) -> tuple[dict[Any, dict[str, Any]], dict[Any, float], dict[str, Any]]:
    """Every job's trial and seconds by key, and the preparation's timing: each group's plan prepared first
    (:func:`prepare_plans`; None: no preparation), its context given to the group's jobs, then every job run,
    all on one pool.  ``partial`` (if given) is rewritten after each finished call and trial, and with why the
    run stopped if it does (the exception is raised again)."""
    done: dict[Any, dict[str, Any]] = {}
    seconds: dict[Any, float] = {}
    jobs = [job for _, js in groups for job in js]
    n = len(jobs)
    order = {job[0]: i for i, job in enumerate(jobs)}
    stage: dict[str, Any] = {"stage": "trials"}

    def save_progress(status: str) -> None:
        if partial is not None:
            keys = sorted(done, key=order.__getitem__)
            write_atomic(partial, _dumps({"experiment": name, "incomplete": True, "status": status, **stage,
                                          "trials_done": len(done), "trials_total": n, "settings": settings_json,
                                          "trials": {_key_text(k): done[k] for k in keys}}, indent=None))

    plans = [p for p, _ in groups if p is not None and type(p.experiment).prepare is not Experiment.prepare]
    timing: dict[str, Any] = {"prepare_s": 0.0, "prepare_calls": 0}
    # as many processes as there are trials (a preparation's batches may be wider: then all the workers)
    with _Workers(workers if plans else min(workers, max(n, 1)), executor, address) as pool:
        try:
            if plans:
                stage = {"stage": "preparation", "preparation": {"calls_done": 0, "calls_total": 0, "rounds": 0}}
                prep_bar = Progress(0, f"{name} (prepare)", progress)

                def on_round(k: int, total: int, rounds: int) -> None:
                    if k > stage["preparation"]["calls_done"]:
                        prep_bar.update(k - stage["preparation"]["calls_done"])
                    stage["preparation"] = {"calls_done": k, "calls_total": total, "rounds": rounds}
                    prep_bar.total = total
                    save_progress("running")

                save_progress("running")
                t0 = time.perf_counter()
                contexts = dict(zip(map(id, plans), prepare_plans(plans, pool, on_round)))
                timing = {"prepare_s": time.perf_counter() - t0, "prepare_calls": stage["preparation"]["calls_done"]}
                jobs = [(*job[:7], contexts[id(p)]) if p is not None and id(p) in contexts else job
                        for p, js in groups for job in js]
                stage = {"stage": "trials"}
            bar = Progress(n, name, progress)
            save_progress("running")
            for key, r, dt in pool.map(_run_trial, jobs):
                done[key], seconds[key] = r, dt
                bar.update()
                save_progress("running")
        except BaseException as e:
            pool.close()  # the workers first: a stop takes effect at once
            where = (" during the preparation stage, before any trial" if stage["stage"] == "preparation" else "")
            stop = as_signalled(e)
            save_progress(_stopped(stop) + where)
            if stop is e:
                raise
            raise stop from None
    return done, seconds, timing


def _key_text(key: Any) -> str:
    return "/".join(map(str, key)) if isinstance(key, tuple) else str(key)


def _with_limits(exp: Experiment, settings: Settings, report: str) -> str:
    title, _, rest = report.partition("\n")
    return f"{title}\n\n{exp.limits_statement(settings)}\n{rest}"


def execute(plan: Plan | SeedsPlan, *, out: Path | None = None, json_path: Path | None = None,
            workers: int | None = None, progress: bool | None = None, executor: Executor = "process",
            address: str | None = None) -> dict[str, Any]:
    """Run a checked plan (see the module docstring for what is written when); returns the result dict.

    ``executor``: ``"process"`` (this process, or a pool of ``workers`` processes) or ``"ray"`` (Ray tasks on
    a local Ray of ``workers`` CPUs, or on the cluster at ``address``: :mod:`comparisons.cluster`); the
    JSON is the same to the bit whichever runs the trials, timing aside.
    """
    workers = (os.cpu_count() or 1) if workers is None else _count(workers, "workers", 1)
    executor, address = check_executor(executor, address)
    partial = out / f"{plan.name}.incomplete.json" if out is not None else None
    t0 = time.perf_counter()
    done, seconds, prep = _run_jobs(plan.name, plan_groups(plan), workers=workers, executor=executor,
                                    address=address, partial=partial, settings_json=plan_settings_json(plan),
                                    progress=progress)
    with blas_threads(1):  # a summary that fits a model fits it as a trial does (wbc.blas), whoever calls
        result, report, plots, trial_time = assemble(plan, done, seconds)
    result["timing"] = _timing(time.perf_counter() - t0, trial_time, workers, executor, address, prep)
    if out is not None:
        _write_results(plan.experiment, plan.name, _first(plan).settings, result, report, out, plots=plots)
        partial.unlink()
    if json_path is not None:
        write_atomic(json_path, _dumps(result))
    result["report"] = report
    return result


def _first(plan: Plan | SeedsPlan) -> Plan:
    return plan.groups[0] if isinstance(plan, SeedsPlan) else plan


def assemble(plan: Plan | SeedsPlan, done: Mapping[Any, dict[str, Any]], seconds: Mapping[Any, float]
             ) -> tuple[dict[str, Any], str, tuple[Any, Any, Settings] | None, list[Any]]:
    """A plan's result from its finished trials (keyed as :func:`plan_jobs` keys them): ``(result, report,
    plots, trial seconds)``; ``result["timing"]`` is left None for the caller, ``plots`` is what
    :meth:`Experiment.plots` draws (None: the result's own figures and trials)."""
    exp = plan.experiment
    if isinstance(plan, SeedsPlan):
        return _assemble_seeds(plan, exp, done, seconds)
    n = len(plan.seeds)
    trials_out = [done[i] for i in range(n)]
    trial_time = [seconds[i] for i in range(n)]
    figures = exp.summarize(trials_out, plan.settings)
    result: dict[str, Any] = {
        "experiment": plan.name,
        "section": exp.section,
        "figures": figures,
        "trials": trials_out,
        "settings": _settings_json(plan),
        "timing": None,
    }
    report = _with_limits(exp, plan.settings, exp.report(figures, plan.settings, plan.solver))
    return result, report, None, trial_time


def _timing(wall: float, trial_time: list[Any], workers: int, executor: Executor, address: str | None,
            prepare: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The run's wall-clock figures and where it ran (the one part of the JSON that differs run to run);
    ``prepare``: the preparation stage's ``prepare_s`` (wall, s) and ``prepare_calls``."""
    timing: dict[str, Any] = {"wall_s": wall, **(prepare or {}), "trial_s": trial_time, "workers": workers}
    if executor != "process":
        timing["executor"] = executor
        timing["address"] = address
    return timing


def _assemble_seeds(plan: SeedsPlan, exp: Experiment, done: Mapping[Any, dict[str, Any]],
                    seconds: Mapping[Any, float]) -> tuple[dict[str, Any], str, tuple[Any, Any, Settings], list[Any]]:
    """Each seed's figures and their aggregate (:func:`assemble` of a run with ``--seeds``)."""
    from . import seeds as sd

    groups = [[done[(g, i)] for i in range(len(p.seeds))] for g, p in enumerate(plan.groups)]
    trial_time = [[seconds[(g, i)] for i in range(len(p.seeds))] for g, p in enumerate(plan.groups)]
    entries: list[dict[str, Any]] = []
    if plan.by == "trials":  # one group; a trial is a demonstration set
        (p,) = plan.groups
        for k, (s, t) in enumerate(zip(p.seeds, groups[0])):
            entries.append({"seed": k, "trial_seed": s, "figures": exp.summarize([t], p.settings), "trials": [t]})
        pooled = exp.summarize(groups[0], p.settings)
        shown, shown_trials, shown_settings = pooled, groups[0], p.settings
        which = f"The experiment's own report of all {plan.n} demonstration sets together"
    else:
        for k, (p, ts) in enumerate(zip(plan.groups, groups)):
            entries.append({"seed": k, plan.by: getattr(p.settings, plan.by), "trial_seeds": list(p.seeds),
                            "figures": exp.summarize(ts, p.settings), "trials": ts})
        pooled = None
        p0 = plan.groups[0]
        shown, shown_trials, shown_settings = entries[0]["figures"], groups[0], p0.settings
        which = (f"The experiment's own report of seed 0 ({plan.by} = {getattr(p0.settings, plan.by)}, the "
                 "run without --seeds)")
    figures = sd.aggregate([e["figures"] for e in entries])
    result: dict[str, Any] = {
        "experiment": plan.name,
        "section": exp.section,
        "figures": figures,
        "seeds": entries,
        **({"pooled": pooled} if pooled is not None else {}),
        "settings": _seeds_settings_json(plan),
        "timing": None,
    }
    own = exp.report(shown, shown_settings, plan.groups[0].solver)
    report = "\n".join([
        f"# {plan.name} ({exp.section}): {plan.n} demonstration seeds", "",
        exp.limits_statement(plan.groups[0].settings), "",
        sd.describe(plan.by, plan.n, plan.groups[0].seed), "",
        *sd.table(figures), "",
        f"## {which}", "",
        "\n".join("#" + line if line.startswith("#") else line for line in own.splitlines())])
    return result, report, (shown, shown_trials, shown_settings), trial_time


def _write_results(exp: Experiment, name: str, settings: Settings, result: dict[str, Any], report: str, out: Path,
                   plots: tuple[Any, Any, Settings] | None = None) -> None:
    """PNG figures (of ``plots`` = (figures, trials, settings), default the result's), the Markdown report,
    then the JSON, each renamed into ``out`` once complete."""
    staging = out / f".{name}.staging-{os.getpid()}"
    staging.mkdir(exist_ok=True)
    figures, trials, plot_settings = plots if plots is not None else (result["figures"], result["trials"], settings)
    try:
        files = exp.plots(figures, trials, plot_settings, staging)
        for f in files:
            os.replace(staging / f, out / f)
    finally:
        for leftover in staging.iterdir():
            leftover.unlink()
        staging.rmdir()
    result["figures_files"] = files
    write_atomic(out / f"{name}.md", report + "\n")
    write_atomic(out / f"{name}.json", _dumps(result))


def run_experiment(name: str, *, solver: SolverConfig | None = None, overrides: Mapping[str, Any] | None = None,
                   trials: int | None = None, seed: int = 0, smoke: bool = False, out: str | Path | None = None,
                   json_path: str | Path | None = None, workers: int | None = None,
                   progress: bool | None = None, overwrite: bool = False, seeds: int | None = None,
                   executor: Executor = "process", address: str | None = None) -> dict[str, Any]:
    """Run ``name``; returns the result dict written to JSON.

    Everything is checked before the first trial (:func:`plan_experiment`, or :func:`plan_seeds` with
    ``seeds``); ``out`` must be absent or empty and ``json_path`` absent, unless ``overwrite``
    (:mod:`comparisons.outdir`).  ``executor``, ``address``: see :func:`execute`.
    """
    plan: Plan | SeedsPlan
    if seeds is None:
        plan = plan_experiment(name, solver=solver, overrides=overrides, trials=trials, seed=seed, smoke=smoke)
    else:
        plan = plan_seeds(name, seeds, solver=solver, overrides=overrides, trials=trials, seed=seed, smoke=smoke)
    if workers is not None:
        _count(workers, "workers", 1)
    check_executor(executor, address)
    out_dir = prepare_out(out, overwrite) if out is not None else None
    json_file = prepare_file(json_path, overwrite) if json_path is not None else None
    return execute(plan, out=out_dir, json_path=json_file, workers=workers, progress=progress, executor=executor,
                   address=address)


def _jsonable(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, np.bool_):
        return bool(x)
    raise TypeError(f"not JSON-serialisable: {type(x).__name__}")
