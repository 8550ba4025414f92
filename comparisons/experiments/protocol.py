"""The evaluation protocol's rules as code (docs/protocol.md): what an experiment calls to make a free choice.

Only the rules live here; the experiments decide where to apply them.  P1 (the
ProMP's basis and regularisation by held-out likelihood) is
:func:`choose_promp_settings`.  P2's data, the validation stream, is
:func:`validation_sequence` (its demonstration seed and goal draws), and a
P2 choice is recorded by :func:`p2_choice` in the one shape every report prints
(:func:`protocol_lines`).
"""

from __future__ import annotations

import hashlib
import json
from collections import OrderedDict
from collections.abc import Sequence
from itertools import product
from typing import Any

import numpy as np

from wbc.promp.selection import Selection, cross_validate

#: Rule P1's grid (docs/protocol.md), simple settings first (a tie goes to the earlier).
P1_N_BASIS = (5, 10, 15, 20, 25)
P1_SHRINKAGE = (0.0, 0.25, 0.5, 0.75, 0.9)
P1_TARGETS = ("diagonal", "blocks")


#: The first word of the validation stream's spawn key (docs/protocol.md, "The three kinds of data"): no trial
#: seed (``spawn_key=(i,)``) and no ``--seeds`` branch (``comparisons.seeds.SEEDS_BRANCH``) uses it.
VALIDATION = 0x7A11D


def validation_sequence(seed: int, k: int = 0) -> np.random.SeedSequence:
    """The validation stream of demonstration seed ``k`` of a run with base seed ``seed``:
    ``SeedSequence(seed, spawn_key=(VALIDATION, k))``.  Draw from it the validation demonstration set and the
    validation goals/starts/faults (e.g. ``rng = np.random.default_rng(validation_sequence(seed, k))``, or
    ``.spawn(2)`` for the two); it is disjoint from every test draw of the run."""
    if int(k) < 0:
        raise ValueError(f"validation_sequence: the seed index k must be >= 0, got {k}")
    return np.random.SeedSequence(int(seed), spawn_key=(VALIDATION, int(k)))


def validation_demo_seed(seed: int, k: int = 0) -> int:
    """A 32-bit demonstration seed for the validation demonstration set of seed ``k`` (first word of
    :func:`validation_sequence`'s first child)."""
    return int(validation_sequence(seed, k).spawn(1)[0].generate_state(1)[0])


def validation_draws(seed: int, k: int = 0) -> np.random.Generator:
    """The generator of the validation goals / starts / perturbations of seed ``k``: the second child of
    :func:`validation_sequence` (the first is :func:`validation_demo_seed`'s)."""
    return np.random.default_rng(validation_sequence(seed, k).spawn(2)[1])


def p2_choice(parameter: str, grid: Sequence[Any], scores: Sequence[Any], chosen: Any, rule: str,
              data: str) -> dict[str, Any]:
    """One P2 choice as every report prints it and the JSON keeps it: ``{"parameter", "grid", "scores",
    "chosen", "rule", "data"}``.  ``scores[i]`` is what the validation reproductions gave candidate
    ``grid[i]`` (a number or a small dict of numbers); ``data`` says which validation set (e.g. "10 goals
    from validation_sequence(7, 0)").  ``chosen`` must be one of ``grid``."""
    grid = list(grid)
    if len(scores) != len(grid):
        raise ValueError(f"p2_choice({parameter!r}): {len(scores)} scores for {len(grid)} candidates")
    if chosen not in grid:
        raise ValueError(f"p2_choice({parameter!r}): the chosen value {chosen!r} is not in the grid {grid}")
    return {"parameter": parameter, "grid": grid, "scores": list(scores), "chosen": chosen, "rule": rule,
            "data": data}


def protocol_lines(choices: Sequence[dict[str, Any]]) -> list[str]:
    """Markdown lines of a report's "Protocol" section for :func:`p2_choice` records."""
    lines = ["| parameter | chosen | rule | validation data | candidates: score |", "|---|---|---|---|---|"]
    for c in choices:
        cand = "; ".join(f"{g}: {_fmt(s)}" for g, s in zip(c["grid"], c["scores"]))
        lines.append(f"| {c['parameter']} | {c['chosen']} | {c['rule']} | {c['data']} | {cand} |")
    return lines


def _fmt(score: Any) -> str:
    if isinstance(score, dict):
        return ", ".join(f"{k} {_fmt(v)}" for k, v in score.items())
    if isinstance(score, float):
        return f"{score:.3g}"
    return str(score)


def p1_grid(n_basis: Sequence[int] = P1_N_BASIS, shrinkage: Sequence[float] = P1_SHRINKAGE,
            targets: Sequence[str] = P1_TARGETS) -> list[dict[str, Any]]:
    """Rule P1's candidates as ``ProMP.fit`` keywords; ρ = 0 appears once (its target does not matter)."""
    out: list[dict[str, Any]] = []
    for n, rho, tgt in product(n_basis, shrinkage, targets):
        if rho == 0.0 and tgt != targets[0]:
            continue
        out.append({"n_basis": int(n), "shrinkage": float(rho), "shrinkage_target": tgt})
    return out


#: Rule P1's held-out scores computed in this process, by demonstration set (a digest of its times and values)
#: and candidate, the :data:`P1_MEMO_SETS` most recent sets.
_P1_SCORES: OrderedDict[bytes, dict[str, tuple[dict[str, Any], float, np.ndarray]]] = OrderedDict()
P1_MEMO_SETS = 1024


def choose_promp_settings(times: Sequence[np.ndarray], demos: Sequence[np.ndarray],
                          candidates: Sequence[dict[str, Any]] | None = None) -> Selection:
    """Rule P1: leave-one-out for N ≤ 10 demonstrations, 5-fold above; the grid of :func:`p1_grid` by default.

    A candidate's held-out scores depend only on the demonstrations, the folds and the candidate itself, not on
    the other candidates it is cross-validated with (``tests/comparisons/test_protocol.py`` holds that to the
    bit).  So they are kept per process: a set asked for again — by a sensitivity sweep (rule P4), which
    reruns an experiment's trials with one choice held and P1 over the remaining candidates of the same
    sets, or by a second trial of the same seed in the same worker — gets the stored scores of its candidates
    if all of them are stored, the same numbers as cross-validating them again.
    """
    N = len(demos)
    cands = [dict(c) for c in (p1_grid() if candidates is None else candidates)]
    folds = None if N <= 10 else 5
    if not cands or len(times) != N:  # cross_validate names what is wrong
        return cross_validate(times, demos, cands, folds=folds)
    key = _digest(times, demos, folds)
    names = [_name(c) for c in cands]
    stored = _P1_SCORES.get(key)
    if stored is not None and all(n in stored for n in names):
        _P1_SCORES.move_to_end(key)
        return Selection.of([(dict(c), stored[n][1], stored[n][2].copy()) for c, n in zip(cands, names)],
                            N if folds is None else folds, N)
    sel = cross_validate(times, demos, cands, folds=folds)
    entry = _P1_SCORES.setdefault(key, {})
    for n, (c, mean, per) in zip(names, sel.scores):
        entry[n] = (dict(c), mean, per.copy())
    _P1_SCORES.move_to_end(key)
    while len(_P1_SCORES) > P1_MEMO_SETS:
        _P1_SCORES.popitem(last=False)
    return sel


def _name(candidate: dict[str, Any]) -> str:
    """A candidate's identity in the memo: its keywords, the target left out where ρ = 0 (no shrinkage: the target
    does not enter Σ_w, as :func:`p1_grid` says)."""
    c = dict(candidate)
    if not c.get("shrinkage", 0.0):
        c.pop("shrinkage_target", None)
    return json.dumps(c, sort_keys=True, default=repr)


def _digest(times: Sequence[np.ndarray], demos: Sequence[np.ndarray], folds: int | None) -> bytes:
    """A digest of a demonstration set's times and values (as float64, with their shapes) and its folds."""
    h = hashlib.blake2b(repr(folds).encode(), digest_size=20)
    for t, y in zip(times, demos):
        for a in (t, y):
            a = np.ascontiguousarray(np.asarray(a, dtype=float))
            h.update(repr(a.shape).encode())
            h.update(a.tobytes())
    return h.digest()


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
    (training demonstrations only), beside the setting its figures use today (15, 0.5, diagonal), and the CPU
    time of each choice (BLAS at 1 thread; each set cross-validated afresh)."""
    import time

    from wbc.blas import blas_threads

    with blas_threads(1):
        for name, (t, y) in _library_adaptation_sets().items():
            _P1_SCORES.clear()
            start = time.process_time()
            sel = choose_promp_settings(t, y)
            cpu = time.process_time() - start
            rows = {(r["n_basis"], r["shrinkage"], r["shrinkage_target"]): r for r in sel.table()}
            b = rows[(sel.best["n_basis"], sel.best["shrinkage"], sel.best["shrinkage_target"])]
            today = rows[(15, 0.5, "diagonal")]
            print(f"{name}: P1 chose {sel.best} ({b['mean']:.1f} ± {b['sem']:.1f} nats); "
                  f"today's (15, 0.5, diagonal) {today['mean']:.1f} ± {today['sem']:.1f}; {cpu:.3f} s CPU")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
