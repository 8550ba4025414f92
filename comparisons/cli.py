"""The ``wbc`` command line.

::

    wbc compare EXPERIMENT [--solver NAME] [--config FILE] [--trials N] [--seed S] [--smoke]
                           [--out DIR] [--json FILE] [--workers N]
    wbc compare all [...]            every experiment
    wbc compare --list               the experiments
    wbc demo                         the solvers side by side on a small problem
    wbc bench [solvers|promp|control] [--json FILE] [--quick]
"""

from __future__ import annotations

import argparse
import sys

from wbc.blas import blas_threads
from wbc.errors import WbcError


def _bench(args: argparse.Namespace) -> int:
    if args.json is None:  # figures are always saved; --json picks where
        from pathlib import Path

        Path("results").mkdir(exist_ok=True)
        args.json = f"results/bench-{args.what}.json"
    if args.what == "solvers":
        from wbc.bench import main as bench_solvers

        bench_solvers(args.json, quick=args.quick)
        return 0
    if args.what == "promp":
        from wbc.promp.bench import run_bench

        run_bench(args.json)
        return 0
    if args.what == "control":
        from .bench_control import main as bench_control

        bench_control(args.json, quick=args.quick)
        return 0
    print(f"unknown benchmark {args.what!r}", file=sys.stderr)
    return 2


def _compare(args: argparse.Namespace) -> int:
    from wbc.config import load_config, solver_config

    from . import registry
    from .runner import run_experiment

    if args.list or args.experiment is None:
        for name in registry.available():
            exp = registry.get(name)
            print(f"{name:<20} Sec. {exp.section:<18} {exp.summary}")
        return 0
    names = registry.available() if args.experiment == "all" else [args.experiment]
    for name in names:
        registry.get(name)  # unknown names fail before anything runs
    solver = None
    overrides: dict = {}
    seed = args.seed
    if args.config:
        cfg = load_config(args.config, sections={"experiment": None})
        solver = cfg["solver"]
        overrides = dict(cfg.get("experiment", {}))
        if "seed" in overrides:
            seed = int(overrides.pop("seed")) if args.seed is None else seed
    if args.solver:
        solver = solver_config({"name": args.solver, **(solver.options if solver and solver.name == args.solver else {})})
    seed = 0 if seed is None else seed
    for name in names:
        exp = registry.get(name)
        known = exp.settings(args.smoke)
        bad = sorted(set(overrides) - set(known))
        if bad:
            from wbc.errors import ConfigError

            raise ConfigError(f"[experiment] unknown key {', '.join(map(repr, bad))} for {name!r}; "
                              f"valid keys: seed, {', '.join(sorted(known))}")
        out = args.out if args.out is not None else "results"
        json_path = args.json if len(names) == 1 else None
        r = run_experiment(name, solver=solver, overrides=overrides, trials=args.trials, seed=seed, smoke=args.smoke,
                           out=out, json_path=json_path, workers=args.workers)
        print(r["report"])
        print(f"\n[{name}: {r['timing']['wall_s']:.1f} s wall; results in {out}/]\n")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="wbc", description="Probabilistic prioritization of movement primitives")
    sub = p.add_subparsers(dest="command", required=True)
    c = sub.add_parser("compare", help="rerun the paper's experiments (Sec. V), every solver side by side")
    c.add_argument("experiment", nargs="?", help="an experiment name, or 'all'")
    c.add_argument("--list", action="store_true", help="list the experiments")
    c.add_argument("--solver", help="backend of the prioritized rows (bayes, qp, strict, damped, hqp)")
    c.add_argument("--config", metavar="FILE", help="TOML: [solver] and [experiment] (settings, seed)")
    c.add_argument("--trials", type=int)
    c.add_argument("--seed", type=int)
    c.add_argument("--smoke", action="store_true", help="a reduced size that runs in seconds")
    c.add_argument("--out", metavar="DIR", help="where the Markdown, JSON and PNG files go (default: results/)")
    c.add_argument("--json", metavar="FILE", help="also write the JSON here")
    c.add_argument("--workers", type=int, help="trials in parallel processes (default: all cores)")
    sub.add_parser("demo", help="the solver backends side by side on a small problem")
    b = sub.add_parser("bench", help="benchmarks (median µs, ratios to a peer measured in the same run)")
    b.add_argument("what", nargs="?", default="solvers", choices=["solvers", "promp", "control"])
    b.add_argument("--json", metavar="FILE", help="where to write the figures as JSON (default results/bench-WHAT.json)")
    b.add_argument("--quick", action="store_true", help="fewer sizes, shorter timing")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    with blas_threads(1):  # small matrices everywhere: see wbc.blas
        return _main(args)


def _main(args: argparse.Namespace) -> int:
    try:
        if args.command == "demo":
            from .demo import main as demo

            return demo()
        if args.command == "bench":
            return _bench(args)
        if args.command == "compare":
            return _compare(args)
    except WbcError as e:
        print(f"wbc: error: {e}", file=sys.stderr)
        return 1
    return 2


if __name__ == "__main__":
    sys.exit(main())
