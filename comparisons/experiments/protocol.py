"""The evaluation protocol's rules as code (docs/protocol.md): what an experiment calls to make a free choice.

Only the rules live here; the experiments decide where to apply them.  P1 (the
ProMP's basis and regularisation by held-out likelihood) is
:func:`choose_promp_settings`.
"""

from __future__ import annotations

from collections.abc import Sequence
from itertools import product
from typing import Any

import numpy as np

from wbc.promp.selection import Selection, cross_validate

#: Rule P1's grid (docs/protocol.md), simple settings first (a tie goes to the earlier).
P1_N_BASIS = (5, 10, 15, 20, 25)
P1_SHRINKAGE = (0.0, 0.25, 0.5, 0.75, 0.9)
P1_TARGETS = ("diagonal", "blocks")


def p1_grid(n_basis: Sequence[int] = P1_N_BASIS, shrinkage: Sequence[float] = P1_SHRINKAGE,
            targets: Sequence[str] = P1_TARGETS) -> list[dict[str, Any]]:
    """Rule P1's candidates as ``ProMP.fit`` keywords; ρ = 0 appears once (its target does not matter)."""
    out: list[dict[str, Any]] = []
    for n, rho, tgt in product(n_basis, shrinkage, targets):
        if rho == 0.0 and tgt != targets[0]:
            continue
        out.append({"n_basis": int(n), "shrinkage": float(rho), "shrinkage_target": tgt})
    return out


def choose_promp_settings(times: Sequence[np.ndarray], demos: Sequence[np.ndarray],
                          candidates: Sequence[dict[str, Any]] | None = None) -> Selection:
    """Rule P1: leave-one-out for N ≤ 10 demonstrations, 5-fold above; the grid of :func:`p1_grid` by default."""
    N = len(demos)
    return cross_validate(times, demos, p1_grid() if candidates is None else candidates,
                          folds=None if N <= 10 else 5)


def _library_adaptation_sets(demo_seed: int = 7, demos: int = 10) -> dict[str, tuple[list, list]]:
    """library-adaptation's training demonstrations, drawn as the experiment draws them (same seed, same order)."""
    import robots
    from comparisons.demos import iiwa_library as scen

    robot = robots.load("kuka_iiwa")
    rng = np.random.default_rng(demo_seed)
    sets: dict[str, tuple[list, list]] = {}
    for obj in ("bottle", "peg", "button"):
        d = scen.library_demos(robot, obj, demos, rng)
        sets[f"{obj}/joint"] = (d.times, d.channels["q"])
        sets[f"{obj}/ee"] = (d.times, d.channels["ee"])
    av = scen.avoidance_demos(robot, demos, rng)
    sets["avoid/joint"] = (av.times, av.channels["q"])
    return sets


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m comparisons.experiments.protocol``: what rule P1 chooses for library-adaptation's primitives
    (training demonstrations only), beside the setting its figures use today (15, 0.5, diagonal)."""
    from wbc.blas import blas_threads

    with blas_threads(1):
        for name, (t, y) in _library_adaptation_sets().items():
            sel = choose_promp_settings(t, y)
            rows = {(r["n_basis"], r["shrinkage"], r["shrinkage_target"]): r for r in sel.table()}
            b = rows[(sel.best["n_basis"], sel.best["shrinkage"], sel.best["shrinkage_target"])]
            today = rows[(15, 0.5, "diagonal")]
            print(f"{name}: P1 chose {sel.best} ({b['mean']:.1f} ± {b['sem']:.1f} nats); "
                  f"today's (15, 0.5, diagonal) {today['mean']:.1f} ± {today['sem']:.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
