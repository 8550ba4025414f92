"""The ``wbc`` command line.

::

    wbc compare EXPERIMENT [--solver NAME] [--config FILE] [--trials N] [--seed S] [--smoke]
                           [--out DIR] [--json FILE] [--overwrite] [--workers N]
                           [--seeds N] [--executor process|ray] [--address ADDR] [--robot NAME]
                           [--sensitivity [FIELD ...]]     rule P4's sweeps instead of one run
    wbc compare all [...]            every experiment
    wbc compare --list               the experiments
    wbc compare EXPERIMENT --view    ... then trial 0's rollouts replayed in the browser (meshcat)
    wbc view RECORDING [...] [--robot NAME] [--html FILE] [--open] [--no-wait]
                                     a saved rollout replayed in the browser, with a time slider
    wbc demo                         the solvers side by side on a small problem
    wbc bench [solvers|promp|robots|control] [--json FILE] [--overwrite] [--quick]
    wbc fit FILE --out PRIMITIVE [--select | --n-basis N ...] ...    a ProMP from your demonstrations
    wbc show PRIMITIVE [--out PNG] [--demos FILE]                    its mean and ±2σ bands
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
from pathlib import Path
from typing import Any



def _bench(args: argparse.Namespace) -> int:
    from .bench import run
    from .outdir import new_run_dir

    name = f"bench-{args.what}"
    path = Path(args.json) if args.json is not None else new_run_dir(name) / f"{name}.json"  # checked by main
    run(args.what, path, quick=args.quick)  # figures are always saved; --json picks where
    return 0


def _experiment_table(path: str) -> tuple[Any, dict[str, Any], int | None]:
    """``[solver]`` and ``[experiment]`` of a config file; ``seed`` is taken out of the latter, type-checked."""
    from wbc.config import load_config
    from wbc.errors import ConfigError

    cfg = load_config(path, sections={"experiment": None})
    table = cfg.get("experiment", {})
    if not isinstance(table, dict):
        raise ConfigError(f"config file {path}: [experiment] must be a table")
    overrides = dict(table)
    seed = overrides.pop("seed", None)
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
        raise ConfigError(f"config file {path}: [experiment] seed must be an integer >= 0, got {seed!r}")
    return cfg["solver"], overrides, seed


def _compare(args: argparse.Namespace) -> int:
    from . import registry

    if args.list or args.experiment is None:
        for name in registry.available():
            exp = registry.get(name)
            print(f"{name:<20} {exp.section:<28} {exp.summary}")
        return 0
    from wbc.config import solver_config

    from .outdir import new_run_dir
    from .peers import register_peers
    from .runner import check_executor, execute, plan_experiment, plan_seeds

    out = Path(args.out) if args.out is not None else None  # checked and created by main
    json_path = Path(args.json) if args.json is not None else None
    register_peers()  # before a solver name is read
    names = registry.available() if args.experiment == "all" else [args.experiment]
    for name in names:
        registry.get(name)  # unknown names fail before anything runs
    solver, overrides, seed = None, {}, None
    if args.config:
        solver, overrides, seed = _experiment_table(args.config)
    if args.solver:
        solver = solver_config({"name": args.solver, **(solver.options if solver and solver.name == args.solver else {})})
    seed = args.seed if args.seed is not None else (seed if seed is not None else 0)  # --seed wins over the file
    if args.robot is not None:
        overrides = {**overrides, "robot": _check_robot(args.robot, names)}  # --robot wins over the file
    if args.seeds is not None:
        _check_seeds_robot(overrides.get("robot"))
    if args.sensitivity is not None:
        return _sensitivity(args, names, solver=solver, overrides=overrides, seed=seed, out=out, json_path=json_path)
    if args.seeds is None:
        plans = [plan_experiment(name, solver=solver, overrides=overrides, trials=args.trials, seed=seed,
                                 smoke=args.smoke) for name in names]  # every setting checked before the first trial
    else:
        plans = [plan_seeds(name, args.seeds, solver=solver, overrides=overrides, trials=args.trials, seed=seed,
                            smoke=args.smoke) for name in names]
    check_executor(args.executor, args.address)
    if out is None:
        out = new_run_dir(args.experiment)
    with _one_ray(args):  # 'all' on Ray: one Ray for every experiment, not one started and stopped per experiment
        for plan in plans:
            try:
                r = execute(plan, out=out, json_path=json_path, workers=args.workers, executor=args.executor,
                            address=args.address)
            except KeyboardInterrupt:
                print(f"wbc: {plan.name} stopped; its finished trials are in "
                      f"{out / (plan.name + '.incomplete.json')}", file=sys.stderr)
                raise
            print(r["report"])
            print(f"\n[{plan.name}: {r['timing']['wall_s']:.1f} s wall; results in {out}/]\n")
    if args.view:
        from .viewing import view_trial

        view_trial(plans[0], r["trials"][0], out, html=args.html, open=args.open)
    return 0


def _one_ray(args: argparse.Namespace) -> Any:
    """With ``--executor ray``, one Ray session for every run of the command (:func:`comparisons.cluster.session`:
    a local Ray of ``--workers`` CPUs, or the cluster at ``--address``); otherwise nothing."""
    from contextlib import nullcontext

    if args.executor != "ray":
        return nullcontext()
    from .cluster import session

    return session(args.workers or (os.cpu_count() or 1), args.address)


def _sensitivity(args: argparse.Namespace, names: list[str], *, solver: Any, overrides: dict[str, Any], seed: int,
                 out: Path | None, json_path: Path | None) -> int:
    """``--sensitivity [FIELD ...]``: rule P4's sweeps (:mod:`comparisons.sensitivity`), every one checked before
    the first trial; with ``all``, every experiment that declares a sweep (the others named and skipped)."""
    from wbc.errors import ConfigError

    from .outdir import new_run_dir
    from .runner import check_executor
    from .sensitivity import declared, execute_sensitivity, plan_sensitivity

    if args.experiment == "all":
        if args.sensitivity:
            raise ConfigError("--sensitivity FIELD names one experiment's settings: with 'all', give no field "
                              "(every declared sweep of every experiment runs)")
        skipped = [n for n in names if not declared(n)]
        names = [n for n in names if declared(n)]
        if skipped:
            print(f"wbc: no sensitivity sweep declared by: {', '.join(skipped)} (skipped)", file=sys.stderr)
        if not names:
            raise ConfigError("no experiment declares a sensitivity sweep")
    plans = [plan_sensitivity(n, args.sensitivity or None, solver=solver, overrides=overrides, trials=args.trials,
                              seed=seed, smoke=args.smoke, seeds=args.seeds) for n in names]
    check_executor(args.executor, args.address)
    if out is None:
        out = new_run_dir(f"{args.experiment}-sensitivity")
    with _one_ray(args):
        for plan in plans:
            r = execute_sensitivity(plan, out=out, json_path=json_path, workers=args.workers, executor=args.executor,
                                    address=args.address)
            print(r["report"])
            print(f"\n[{plan.name} sensitivity: {r['timing']['wall_s']:.1f} s wall; results in {out}/]\n")
    return 0


def _view(args: argparse.Namespace) -> int:
    from .viewing import view_files

    view_files(args.recordings, robot=args.robot, html=args.html, open=args.open, wait=not args.no_wait,
               zmq_url=args.zmq_url)
    return 0


def _check_robot(robot: str, names: list[str]) -> str:
    """``--robot``: every experiment in ``names`` takes ``robot`` (``ConfigError`` naming the one that does not
    and the robots it, or the experiments that take ``--robot``, support)."""
    from wbc.errors import ConfigError

    from . import registry

    for name in names:
        arms = registry.get(name).arms
        if not arms:
            takers = [f"{n} ({', '.join(registry.get(n).arms)})" for n in registry.available() if registry.get(n).arms]
            raise ConfigError(f"experiment {name!r} does not take --robot: it runs on its own robot only (its "
                              f"demonstrations and scenario are that robot's); --robot is taken by: "
                              f"{'; '.join(takers) or 'none'}")
        if robot not in arms:
            raise ConfigError(f"experiment {name!r} does not know robot {robot!r}; it takes --robot "
                              f"{', '.join(arms)}")
    return robot


def _check_seeds_robot(robot: Any) -> None:
    """``--seeds`` draws N demonstration sets: refused on an arm that has none (the N runs would be one run)."""
    from wbc.errors import ConfigError

    from .arms import ARMS

    if isinstance(robot, str) and robot in ARMS and not ARMS[robot].demonstrations:
        raise ConfigError(f"--seeds N runs N demonstration sets, and robot {robot!r} has no demonstrations (its "
                          "controllers do not learn): the N runs would be the same run; use --trials for more seeds "
                          "of the goal and the faults")


def _at_least(minimum: int) -> Any:
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer >= {minimum}, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be an integer >= {minimum}, got {value}")
        return value

    parse.__name__ = f"integer >= {minimum}"
    return parse


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="wbc", description="Probabilistic prioritization of movement primitives")
    sub = p.add_subparsers(dest="command", required=True)
    c = sub.add_parser("compare", help="rerun the paper's experiments (Sec. V), every solver side by side")
    c.add_argument("experiment", nargs="?", help="an experiment name, or 'all'")
    c.add_argument("--list", action="store_true", help="list the experiments")
    c.add_argument("--solver", help="backend of the prioritized rows (bayes, qp, strict, damped, hqp)")
    c.add_argument("--config", metavar="FILE", help="TOML: [solver] and [experiment] (settings, seed)")
    c.add_argument("--trials", type=_at_least(1), help="trials per experiment (>= 1; default: the experiment's)")
    c.add_argument("--seed", type=_at_least(0), help="the run's seed (>= 0; wins over [experiment] seed)")
    c.add_argument("--smoke", action="store_true", help="a reduced size that runs in seconds")
    c.add_argument("--out", metavar="DIR", help="where the Markdown, JSON and PNG files go; must be empty or new "
                   "(default: a new results/EXPERIMENT/<date-time>/, linked as results/EXPERIMENT/latest)")
    c.add_argument("--json", metavar="FILE", help="also write the JSON here (a new file)")
    c.add_argument("--overwrite", action="store_true", help="allow --out and --json to replace earlier results")
    c.add_argument("--workers", type=_at_least(1), help="trials in parallel processes (>= 1; default: all cores)")
    c.add_argument("--seeds", type=_at_least(1), help="N independent demonstration sets, figures as mean and 95 %% "
                   "interval over them (>= 1; docs/experiments.md, 'Seeds and clusters')")
    c.add_argument("--executor", choices=["process", "ray"], default="process",
                   help="where trials run: local processes (default) or Ray tasks (needs the ray extra)")
    c.add_argument("--address", metavar="ADDR", help="with --executor ray: join the Ray cluster at ADDR "
                   "(HOST:PORT or 'auto') instead of starting a local Ray")
    c.add_argument("--sensitivity", nargs="*", metavar="FIELD", help="rule P4: run the experiment once per "
                   "value of each FIELD (default: every sweep it declares), the others at the protocol's values, "
                   "and report its headline figures against each (docs/protocol.md, 'How P4 is run')")
    c.add_argument("--view", action="store_true", help="when done, rerun trial 0 in this process, save its "
                   "rollouts under OUT/rollouts/ and replay them in the browser (meshcat; docs/viewer.md)")
    c.add_argument("--html", metavar="FILE", help="with --view: also write the replay as a standalone HTML page")
    c.add_argument("--open", action="store_true", help="with --view: open the page in the default browser")
    c.add_argument("--robot", metavar="NAME", help="run on another arm (robustness: kuka_iiwa, ur5, panda; "
                   "docs/userdata.md); wins over [experiment] robot")
    v = sub.add_parser("view", help="replay saved rollouts in the browser (meshcat), with a time slider")
    v.add_argument("recordings", nargs="+", metavar="RECORDING",
                   help="wbc.recording files with channels t and q (or directories of them)")
    v.add_argument("--robot", help="the preset robot of recordings saved without a scene (robots.load name)")
    v.add_argument("--html", metavar="FILE", help="also write a standalone HTML page that replays without a server")
    v.add_argument("--open", action="store_true", help="open the page in the default browser")
    v.add_argument("--no-wait", action="store_true", help="return at once instead of serving until Ctrl-C")
    v.add_argument("--zmq-url", help="a running meshcat-server (tcp://127.0.0.1:6000) instead of a new one")
    d = sub.add_parser("diff", help="two runs' figures compared key by key, timing aside (files or directories "
                       "of result JSON); exit status 1 if they differ")
    d.add_argument("first", metavar="A")
    d.add_argument("second", metavar="B")
    d.add_argument("--ignore", action="append", metavar="KEY", help="a top-level key left out, in place of the "
                   "default (timing); repeat it for several")
    sub.add_parser("demo", help="the solver backends side by side on a small problem")
    b = sub.add_parser("bench", help="benchmarks (median µs, ratios to a peer measured in the same run)")
    b.add_argument("what", nargs="?", default="solvers", choices=["solvers", "promp", "robots", "control"])
    b.add_argument("--json", metavar="FILE", help="where to write the figures as JSON, a new file "
                   "(default: a new results/bench-WHAT/<date-time>/bench-WHAT.json)")
    b.add_argument("--overwrite", action="store_true", help="allow --json to replace an earlier file")
    b.add_argument("--quick", action="store_true", help="fewer sizes, shorter timing")
    from .userdata_cli import add_commands

    add_commands(sub)  # wbc fit, wbc show
    return p


def _output_problem(args: argparse.Namespace) -> str | None:
    """``--out`` and ``--json`` of ``wbc compare`` and ``wbc bench``, checked before anything else is imported."""
    from .outdir import file_problem, out_problem

    if args.command in ("fit", "show"):
        from .userdata_cli import output_problem

        return output_problem(args)
    if args.command == "bench" and args.json is not None:
        return file_problem(args.json, args.overwrite)
    if args.command != "compare" or args.list or args.experiment is None:
        return None
    if args.view and args.experiment == "all":
        return "--view replays one experiment's trial: give one experiment, not 'all'"
    if args.view and args.sensitivity is not None:
        return "--view replays trial 0 of a plain run: leave out --sensitivity"
    if args.view and args.seeds is not None:
        return "--view replays trial 0 of a plain run: leave out --seeds (then trial 0 is seed 0's)"
    if (args.html is not None or args.open) and not args.view:
        return "--html and --open go with --view"
    if args.json is not None and args.experiment == "all":
        return "--json names one file: give one experiment (with 'all', each JSON goes into --out)"
    if args.out is not None and (problem := out_problem(args.out, args.overwrite)):
        return problem
    if args.json is not None and (problem := file_problem(args.json, args.overwrite)):
        return problem
    return None


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    problem = _output_problem(args)  # an unwritable or occupied --out fails at once
    if problem is not None:
        print(f"wbc: error: {problem}", file=sys.stderr)
        return 1
    from wbc.blas import blas_threads

    from .runner import Interrupted, stop_on_sigterm

    try:
        with stop_on_sigterm(), blas_threads(1):  # small matrices everywhere: see wbc.blas
            return _main(args)
    except KeyboardInterrupt as e:  # Ctrl-C, or SIGTERM (Interrupted): the workers are stopped by now
        name = e.signame if isinstance(e, Interrupted) else "SIGINT"
        print(f"wbc: interrupted by {name}", file=sys.stderr)
        return 128 + int(getattr(signal, name))


def _main(args: argparse.Namespace) -> int:
    from wbc.errors import WbcError

    try:
        if args.command == "demo":
            from .demo import main as demo

            return demo()
        if args.command == "bench":
            return _bench(args)
        if args.command == "diff":
            from .resultdiff import IGNORED, compare

            same, text = compare(args.first, args.second, IGNORED if args.ignore is None else tuple(args.ignore))
            print(text)
            return 0 if same else 1
        if args.command == "compare":
            return _compare(args)
        if args.command in ("fit", "show"):
            from .userdata_cli import run_command

            return run_command(args)
        if args.command == "view":
            return _view(args)
    except WbcError as e:
        print(f"wbc: error: {e}", file=sys.stderr)
        return 1
    return 2


if __name__ == "__main__":
    sys.exit(main())
