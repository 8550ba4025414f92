"""``wbc fit`` and ``wbc show``: the command-line side of :mod:`comparisons.userdata` (imported lazily,
so that ``wbc --help`` does not load numpy).

::

    wbc fit FILE --out PRIMITIVE [--select | --n-basis N --shrinkage RHO --shrinkage-target T] [--width W] [--ridge R]
            [--prior-scale S] [--prior-strength K]
            [--channel NAME] [--dims a,b,c] [--overwrite]
    wbc show PRIMITIVE [--out PNG] [--demos FILE [--channel NAME]] [--overwrite]
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any


def add_commands(sub: Any) -> None:
    """``wbc fit`` and ``wbc show`` on the ``wbc`` parser's subparsers (see :mod:`comparisons.cli`)."""
    from .cli import _at_least

    from .userdata import FitOptions

    defaults = FitOptions()
    f = sub.add_parser("fit", help="learn a ProMP from your demonstrations (.csv or .npz; docs/userdata.md)",
                       description="Learn a ProMP (Eq. 1) from a file of demonstrations: a CSV with a header "
                                   "demo,t,<dimension names> (one row per sample) or a probprio-demos .npz.")
    f.add_argument("file", metavar="FILE", help="the demonstrations: .csv or .npz")
    f.add_argument("--out", metavar="PRIMITIVE", required=True, help="where to write the ProMP (.npz, a new file)")
    f.add_argument("--overwrite", action="store_true", help="allow --out to replace an existing file")
    f.add_argument("--select", action="store_true",
                   help="choose --n-basis, --shrinkage and --shrinkage-target by held-out likelihood (rule P1 of "
                        "docs/protocol.md; about 10 s for 10 demonstrations of 3 dimensions)")
    f.add_argument("--n-basis", type=_at_least(2), help=f"basis functions per dimension (default {defaults.n_basis})")
    f.add_argument("--width", type=float, default=defaults.width, help="basis width in centre spacings (default 1)")
    f.add_argument("--ridge", type=float, default=defaults.ridge,
                   help=f"per-demonstration least-squares regularisation (default {defaults.ridge:g})")
    f.add_argument("--shrinkage", type=float,
                   help=f"ρ in [0, 1] of Σ_w towards --shrinkage-target (default {defaults.shrinkage})")
    f.add_argument("--shrinkage-target", choices=("blocks", "diagonal"),
                   help="each dimension's own block of Σ_w (default), or its diagonal")
    f.add_argument("--prior-scale", type=float, default=defaults.prior_scale,
                   help=f"prior σ of Σ_w per dimension, times the dimension's std (default {defaults.prior_scale})")
    f.add_argument("--prior-strength", type=float, default=defaults.prior_strength,
                   help=f"the prior's weight in pseudo-demonstrations (default {defaults.prior_strength:g})")
    f.add_argument("--channel", help="the .npz file's channel to learn (default: its only one)")
    f.add_argument("--dims", help="comma-separated dimension (column) names to learn, in order (default: all)")
    s = sub.add_parser("show", help="plot a ProMP's mean and ±2σ band per dimension (PNG, headless)")
    s.add_argument("primitive", metavar="PRIMITIVE", help="a ProMP file written by wbc fit (or ProMP.save)")
    s.add_argument("--out", metavar="PNG", help="the figure (default: PRIMITIVE with .png; a new file)")
    s.add_argument("--overwrite", action="store_true", help="allow --out to replace an existing file")
    s.add_argument("--demos", metavar="FILE", help="draw these demonstrations (.csv or .npz) over the bands")
    s.add_argument("--channel", help="the --demos .npz file's channel (default: its only one)")


def output_problem(args: Any) -> str | None:
    """What is wrong with the output file of ``wbc fit`` / ``wbc show`` (checked before anything runs), or None."""
    from .outdir import file_problem

    return file_problem(show_path(args) if args.command == "show" else args.out, args.overwrite, "--out")


def show_path(args: Any) -> Path:
    return Path(args.out) if args.out is not None else Path(args.primitive).with_suffix(".png")


def run_command(args: Any) -> int:
    """Run ``wbc fit`` or ``wbc show`` (errors of :mod:`wbc.errors` are reported by the caller)."""
    from wbc.promp import ProMP

    from wbc.errors import ConfigError

    from .userdata import (FitOptions, fit_movement, load_demo_file, movement, plot_promp, quiet_prior_warning,
                           select_options, summary)

    if args.command == "fit":
        chosen = {"n_basis": args.n_basis, "shrinkage": args.shrinkage, "shrinkage_target": args.shrinkage_target}
        given = [f"--{k.replace('_', '-')}" for k, v in chosen.items() if v is not None]
        if args.select and given:
            raise ConfigError(f"--select chooses --n-basis, --shrinkage and --shrinkage-target; drop {', '.join(given)}")
        d = FitOptions()
        options = FitOptions(d.n_basis if args.n_basis is None else args.n_basis, args.width, args.ridge,
                             args.prior_scale, args.prior_strength,
                             d.shrinkage if args.shrinkage is None else args.shrinkage,
                             args.shrinkage_target or d.shrinkage_target)
        dims = [d.strip() for d in args.dims.split(",")] if args.dims else None
        m = movement(load_demo_file(args.file), args.channel, dims)
        selection = None
        if args.select:
            options, selection = select_options(m, options)
            print(f"chosen by rule P1 (docs/protocol.md): n_basis {options.n_basis}, shrinkage {options.shrinkage} "
                  f"towards {options.shrinkage_target}; {selection.rule}")
        p, notes = quiet_prior_warning(fit_movement, m, options)
        if selection is not None:
            p.info["selection"] = {"rule": selection.rule, "best": selection.best,
                                   "mean_heldout_loglik": max(sc for _, sc, _ in selection.scores)}
        for note in notes:
            print(f"wbc: note: {note}", file=sys.stderr)
        p.save(args.out)
        print(summary(p))
        print(f"wrote {args.out}")
        return 0
    if args.command == "show":
        p = ProMP.load(args.primitive)
        demos = None
        if args.demos:
            demos = movement(load_demo_file(args.demos), args.channel, dims=list(p.dim_names) if _named(p) else None)
        out = plot_promp(p, show_path(args), demos=demos)
        print(summary(p))
        print(f"wrote {out}")
        return 0
    return 2


def _named(p: Any) -> bool:
    return "dim_names" in p.info
