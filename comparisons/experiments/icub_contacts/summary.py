"""The summary of the trials: per combination, each headline figure as mean, std, 95 % interval and count."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..common import paired_difference, t_interval, wilson
from . import protocol as pr
from .scenario import ICubContactsSettings, combo_key

#: the figures of a run that are summarised as a mean with its t interval
MEASURES = ("left_error_cm", "right_error_cm", "min_support_margin_cm", "hand_normal_force_n")
#: rule P3's paired comparison of ours against the no-support ablation (the same demonstrations, the same
#: combinations): these figures of a run, ``fell`` as 0/1
PAIRED = ("right_error_cm", "left_error_cm", "fell", "failed")


def interval(values: Sequence[float]) -> dict[str, Any]:
    """``{"mean", "std", "ci95", "n"}``: the mean, the SD over the values and the 95 % Student-t interval of
    the mean (None for fewer than two values)."""
    d = t_interval(values)
    a = np.asarray([v for v in values if v is not None and np.isfinite(v)], dtype=float)
    d["std"] = float(a.std()) if a.size else None
    return d


def rate(flags: Sequence[bool]) -> dict[str, Any]:
    """``{"mean", "ci95", "n"}`` of a proportion, the 95 % Wilson interval."""
    n, k = len(flags), int(sum(bool(f) for f in flags))
    return {"mean": k / n if n else None, "ci95": wilson(k, n), "n": n}


def summarize_runs(runs: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """One combination's runs over the trials: the measures, ``fall_rate`` and ``failure_rate`` (a fall, a
    broken limit or a stopped run: ``not ok``)."""
    row: dict[str, Any] = {m: interval([r[m] for r in runs]) for m in MEASURES}
    row["fall_rate"] = rate([r["fell"] for r in runs])
    row["failure_rate"] = rate([not r["ok"] for r in runs])
    row["touch_s"] = interval([r["touch_s"] for r in runs if r["touch_s"] is not None])
    row["reasons"] = sorted({r["reason"] for r in runs if not r["ok"]})
    return row


def _value(run: dict[str, Any], measure: str) -> float:
    if measure == "failed":
        return float(not run["ok"])
    return float(run[measure])


def paired(trials: Sequence[dict[str, Any]], keys: Sequence[str]) -> dict[str, Any]:
    """Rule P3: ``no_support − ours`` per figure of :data:`PAIRED`, run by run (trial = demonstration set, the
    bootstrap's group; its combinations the reproductions): :func:`~comparisons.experiments.common.
    paired_difference`, with its verdict."""
    return {m: paired_difference([[_value(t["no_support"][k], m) for k in keys] for t in trials],
                                 [[_value(t["cases"][k], m) for k in keys] for t in trials],
                                 rate=m in ("fell", "failed")) for m in PAIRED}


def summarize(trials: Sequence[dict[str, Any]], settings: ICubContactsSettings) -> dict[str, Any]:
    keys = [combo_key(*c) for c in settings.chosen()]
    figs: dict[str, Any] = {"cases": {}, "ablations": {"no_support": {}}}
    for k in keys:
        figs["cases"][k] = summarize_runs([t["cases"][k] for t in trials])
        if settings.no_support:
            figs["ablations"]["no_support"][k] = summarize_runs([t["no_support"][k] for t in trials])
    every = [t["cases"][k] for t in trials for k in keys]
    figs["overall"] = summarize_runs(every)
    if settings.no_support:
        figs["ablations"]["no_support_overall"] = summarize_runs([t["no_support"][k] for t in trials for k in keys])
        figs["paired"] = paired(trials, keys)
    p2 = next((t["protocol"]["p2"] for t in trials if t["protocol"]["p2"]), None)  # kept by the trial of index 0
    figs["protocol"] = {"ksc_fraction": trials[0]["protocol"]["ksc_fraction"],
                        "ksc_rule": trials[0]["protocol"]["ksc_rule"], "p2": p2, "p1": pr.tallies(trials)}
    names = sorted({n for t in trials for n in t["demos"]})
    figs["demos"] = {n: interval([m for t in trials for m in t["demos"].get(n, [])]) for n in names}
    return figs
