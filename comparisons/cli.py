"""The ``wbc`` command line.

::

    wbc demo                          the solvers side by side on a small problem
    wbc bench solvers [--json FILE] [--quick]
"""

from __future__ import annotations

import argparse
import sys

from wbc.errors import WbcError


def _bench(args: argparse.Namespace) -> int:
    if args.what == "solvers":
        from wbc.bench import main as bench_solvers

        bench_solvers(args.json, quick=args.quick)
        return 0
    if args.what == "promp":
        from wbc.promp.bench import run_bench

        run_bench(args.json)
        return 0
    print(f"unknown benchmark {args.what!r}", file=sys.stderr)
    return 2


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="wbc", description="Probabilistic prioritization of movement primitives")
    sub = p.add_subparsers(dest="command", required=True)
    sub.add_parser("demo", help="the solver backends side by side on a small problem")
    b = sub.add_parser("bench", help="benchmarks (median µs, ratios to a peer measured in the same run)")
    b.add_argument("what", nargs="?", default="solvers", choices=["solvers", "promp"])
    b.add_argument("--json", metavar="FILE", help="write the figures as JSON")
    b.add_argument("--quick", action="store_true", help="fewer sizes, shorter timing")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.command == "demo":
            from .demo import main as demo

            return demo()
        if args.command == "bench":
            return _bench(args)
    except WbcError as e:
        print(f"wbc: error: {e}", file=sys.stderr)
        return 1
    return 2


if __name__ == "__main__":
    sys.exit(main())
