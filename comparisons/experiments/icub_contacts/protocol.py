"""Rules P1 and P2 in icub-contacts (docs/protocol.md, "icub-contacts under the protocol").

* **P1**, in every trial, for each primitive on its own training demonstrations: the left heel's ProMP of each
  contact, the right grasp frame's of each object (over its own movement), the joint-space prior of each
  combination (both tasks' demonstrations); :func:`comparisons.experiments.promp_choice.choose` over the grid
  ``p1_n_basis`` × ``p1_shrinkage`` × ``p1_targets`` (leave-one-out for 10 demonstrations, 5-fold for the
  prior's 20).
* **P2**, once per run, the K^SC of Eq. 12 (one time constant, ``fraction`` × each primitive's duration, for the
  three primitives, as before the protocol): the candidates ``"off"`` and ``p2_ksc``; the validation set one
  demonstration set drawn from ``validation_sequence(validation_seed, k)`` (task ``k`` of :data:`TASKS`: each
  task its own stream), ``demos`` per task, its primitives fitted by P1 as a trial fits them; reproduced with
  the hand's contact for each of ``validation_combos``; the criterion the fewest failed runs, then the lowest
  mean of the hands' final errors ``(left + right) / 2`` rounded to :data:`RESOLUTION_CM`; a tie goes to the
  earlier
  candidate ("off", then the smaller fraction).

``protocol = "fixed"``: the choices of before the protocol (:data:`comparisons.demos.icub_balance_loop.
FIXED_SETTINGS`, K^SC fraction 0.1).  A field given in ``[experiment]`` (``n_basis``, ``shrinkage``,
``shrinkage_target`` for all three primitives, ``ksc_fraction``) holds that choice, the others by the rules.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from wbc.config import SolverConfig

from ...demos import icub_balance_loop as loop
from ...experiment import Call, Preparation
from .. import promp_choice
from ..protocol import p2_choice, validation_sequence
from .scenario import CONTACTS, OBJECTS, ICubContactsSettings, combo_key, objects_root

OFF = loop.OFF
#: The six tasks in a fixed order: task ``k`` draws its validation demonstrations from stream ``k``.
TASKS = tuple([("left", c) for c in CONTACTS] + [("right", o) for o in OBJECTS])
#: P2's resolution, cm: mean errors are compared after rounding to it (equal rounded values are a tie).
RESOLUTION_CM = 1e-3


def given(s: ICubContactsSettings) -> dict[str, Any]:
    """The ProMP settings fields given in ``[experiment]`` (None: not given)."""
    return {"n_basis": s.n_basis, "shrinkage": s.shrinkage, "shrinkage_target": s.shrinkage_target}


def p1_record(s: ICubContactsSettings, role: str, times: Sequence[np.ndarray], values: Sequence[np.ndarray],
              name: str) -> dict[str, Any]:
    """Rule P1's record for one primitive (``role``: left, right, joint) from its training data."""
    return promp_choice.choose(times, values, protocol=s.protocol, given=given(s), fixed=loop.FIXED_SETTINGS[role],
                               grid={"n_basis": s.p1_n_basis, "shrinkage": s.p1_shrinkage,
                                     "targets": s.p1_targets}, name=name)


def hands(s: ICubContactsSettings, demos: Mapping[tuple[str, str], Any], fraction: float | str
          ) -> tuple[dict[tuple[str, str], Any], dict[str, dict[str, Any]]]:
    """Each demonstrated hand task's controller and its P1 record (key ``"left/green"``)."""
    ctrls: dict[tuple[str, str], Any] = {}
    records: dict[str, dict[str, Any]] = {}
    for (side, name), d in demos.items():
        if d is None:
            continue
        data = loop.primitive_data(side, dl=d, dr=d)
        rec = p1_record(s, side, *data, name=f"the {side} hand's primitive ({name})")
        records[f"{side}/{name}"] = rec
        ctrls[(side, name)] = loop.controller(side, *data, rec["setting"], fraction)
    return ctrls, records


def learned(s: ICubContactsSettings, fixed: Any, free: Any, dl: Any, dr: Any, left: Any, right: Any,
            fraction: float | str, key: str) -> tuple[loop.Learned, dict[str, Any]]:
    """A combination's controllers (the hands' given) with its joint prior chosen by P1, and that record."""
    rec = p1_record(s, "joint", *loop.primitive_data("joint", dl, dr), name=f"the joint prior ({key})")
    return loop.learn_from(fixed, free, dl, dr, left, right, rec["setting"], fraction), rec


# ------------------------------------------------------------------------------------------------ rule P2
def validation_demos(s: ICubContactsSettings, k: int) -> Any:
    """Task ``k`` of :data:`TASKS`: its ``demos`` validation demonstrations (a :class:`Call` of the stage)."""
    from .trial import models

    fixed, free = models()
    side, name = TASKS[k]
    rng = np.random.default_rng(validation_sequence(s.validation_seed, k))
    return loop.demonstrate(fixed, free, side, name, s.demos, rng, s.record_dt, s.ik_dt, objects=objects_root())


def validation_run(s: ICubContactsSettings, solver: SolverConfig, contact: str, obj: str, dl: Any, dr: Any,
                   fraction: float | str) -> dict[str, Any]:
    """One validation reproduction of ``contact``–``obj`` with the hand's contact and K^SC ``fraction``, its
    primitives fitted by P1 on the validation demonstrations (a :class:`Call` of the stage)."""
    from wbc.blas import blas_threads

    from .trial import models, run_figures

    with blas_threads(1):
        fixed, free = models()
        ctrls, _ = hands(s, {("left", contact): dl, ("right", obj): dr}, fraction)
        lrn, _ = learned(s, fixed, free, dl, dr, ctrls[("left", contact)], ctrls[("right", obj)], fraction,
                         combo_key(contact, obj))
        out = loop.reproduce(fixed, free, lrn, support=True, polygon=s.support_polygon, solver=solver.make(),
                             dt=s.dt, limits=s.limits)
    return run_figures(out)


def score(runs: Sequence[Mapping[str, Any]]) -> dict[str, float]:
    """A candidate's validation score: ``failed`` runs (not ok), and ``error_cm`` the mean over the runs of
    ``(left + right) / 2`` final errors (cm)."""
    err = [0.5 * (r["left_error_cm"] + r["right_error_cm"]) for r in runs]
    return {"failed": float(sum(not r["ok"] for r in runs)),
            "error_cm": float(np.mean(err)) if all(np.isfinite(err)) else float("inf")}


def choose_ksc(grid: Sequence[float | str], scores: Sequence[Mapping[str, float]]) -> float | str:
    """P2's pick: the fewest failed runs, then the lowest ``error_cm`` rounded to :data:`RESOLUTION_CM`; a tie
    goes to the earlier candidate of ``grid``."""
    def key(i: int) -> tuple:
        e = scores[i]["error_cm"]
        return (scores[i]["failed"], round(e / RESOLUTION_CM) if np.isfinite(e) else np.inf, i)
    return grid[min(range(len(grid)), key=key)]


def ksc_grid(s: ICubContactsSettings) -> list[float | str]:
    """P2's candidates: "off", then ``p2_ksc`` ascending."""
    return [OFF, *sorted(float(f) for f in s.p2_ksc)]


def p2_needed(s: ICubContactsSettings) -> bool:
    """Whether P2 runs: the protocol's rule, and K^SC not given."""
    return s.protocol == "protocol" and s.ksc_fraction is None


def fixed_choice(s: ICubContactsSettings) -> dict[str, Any]:
    """The context without P2: K^SC given (``ksc_fraction``) or the fixed fraction."""
    if s.ksc_fraction is not None:
        ksc = s.ksc_fraction if s.ksc_fraction == OFF else float(s.ksc_fraction)
        return {"ksc": ksc, "p2": None, "rule": "set in [experiment]"}
    return {"ksc": loop.FIXED_KSC, "p2": None, "rule": 'fixed (protocol = "fixed")'}


def prepare(s: ICubContactsSettings, solver: SolverConfig) -> Preparation:
    """Rule P2 once per run: the validation demonstrations (one call per task the validation combinations use),
    then one reproduction per combination and candidate; the context ``{"ksc", "p2", "rule"}``."""
    combos = [tuple(k.split("-")) for k in s.validation_combos]
    need = sorted({TASKS.index(("left", c)) for c, _ in combos} | {TASKS.index(("right", o)) for _, o in combos})
    sets = yield [Call(validation_demos, (s, k)) for k in need]
    demos = dict(zip((TASKS[k] for k in need), sets))
    grid = ksc_grid(s)
    calls = [Call(validation_run, (s, solver, c, o, demos[("left", c)], demos[("right", o)], f))
             for f in grid for c, o in combos]
    runs = yield calls
    n = len(combos)
    per = [runs[i * n:(i + 1) * n] for i in range(len(grid))]
    scores = [score(r) for r in per]
    chosen = choose_ksc(grid, scores)
    record = p2_choice(
        "K^SC time constant (fraction of each primitive's duration)", grid, scores, chosen,
        "fewest failed runs, then the lowest mean (left + right)/2 final error at 1e-3 cm; a tie goes to off, "
        "then the smaller fraction",
        f"{s.demos} validation demonstrations per task from validation_sequence({s.validation_seed}, k), "
        f"reproduced with the hand's contact: {', '.join(s.validation_combos)}")
    record["runs"] = {str(g): {k: r for k, r in zip(s.validation_combos, rs)} for g, rs in zip(grid, per)}
    return {"ksc": chosen, "p2": record, "rule": "P2 on the validation set"}


def context(s: ICubContactsSettings, solver: SolverConfig) -> Preparation | None:
    """The experiment's preparation: :func:`prepare` where P2 runs, else None (the trial takes
    :func:`fixed_choice`)."""
    return prepare(s, solver) if p2_needed(s) else None


def tallies(trials: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """P1's records over the trials, per role (left, right, joint): :func:`promp_choice.tally`."""
    by: dict[str, list[Mapping[str, Any]]] = {"left": [], "right": [], "joint": []}
    for t in trials:
        for key, rec in t["protocol"]["p1"].items():
            by[key.split("/")[0]].append(rec)
    return {role: promp_choice.tally(recs) for role, recs in by.items() if recs}
