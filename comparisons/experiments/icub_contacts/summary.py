"""The summary of the trials: mean ± std per combination and case (the figures of the JSON)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ...experiment import mean_std
from .scenario import COMBOS, CONTACTS, OBJECTS, ICubContactsSettings, combo_key

#: The cases of a combination, in the order of the JSON.
CASES = ("ours", "joint_prior", "joint_prior_right_first", "joint_prior_posterior", "strict", "tight_prior")


def summarize(trials: Sequence[dict[str, Any]], settings: ICubContactsSettings) -> dict[str, Any]:
    """Per combination and case: mean ± std over the trials of every measure; the cases alone; the
    demonstrations; the prior-to-task variance ratio of the first trial's profiles; the overall figures."""
    figs: dict[str, Any] = {"combos": {}, "alone": {}, "demos": {}}
    for contact, obj in COMBOS:
        key = combo_key(contact, obj)
        row: dict[str, Any] = {}
        for case in CASES:
            rs = [t["combos"][key][case] for t in trials if case in t["combos"][key]]
            if not rs:
                continue
            row[case] = {
                "left_error_cm": mean_std([r["left_error_cm"] for r in rs]),
                "right_error_cm": mean_std([r["right_error_cm"] for r in rs]),
                "left_deviation_cm": mean_std([r["left_deviation_cm"] for r in rs]),
                "right_deviation_cm": mean_std([r["right_deviation_cm"] for r in rs]),
                "com_margin_min_cm": mean_std([r["com_margin_min_cm"] for r in rs]),
                "com_margin_end_cm": mean_std([r["com_margin_end_cm"] for r in rs]),
                "com_margin_end_with_contact_cm": mean_std([r["com_margin_end_with_contact_cm"] for r in rs]),
                "com_outside_rate": float(np.mean([r["com_outside"] for r in rs])),
                "failed": int(sum(not r["ok"] for r in rs)),
            }
        figs["combos"][key] = row
    for name in CONTACTS + OBJECTS:
        rs = [t["alone"][name] for t in trials if name in t["alone"]]
        side = "left" if name in CONTACTS else "right"
        if rs:
            figs["alone"][name] = {"error_cm": mean_std([r[f"{side}_error_cm"] for r in rs]),
                                   "deviation_cm": mean_std([r[f"{side}_deviation_cm"] for r in rs]),
                                   "com_margin_min_cm": mean_std([r["com_margin_min_cm"] for r in rs]),
                                   "failed": int(sum(not r["ok"] for r in rs))}
        figs["demos"][name] = {k: mean_std([t["demos"][name][k] for t in trials])
                               for k in ("end_error_cm", "promp_end_error_cm", "com_margin_min_cm")}
    first = next((t for t in trials if "profiles" in t), None)
    if first is not None:  # median over the movement of (prior variance at the hand) / (task variance)
        figs["prior_to_task_variance"] = {
            case: {side: float(np.median(np.asarray(p[f"prior_{side}"]) / np.asarray(p[side])))
                   for side in ("left", "right")}
            for case, p in first["profiles"].items() if p["t"]}
    ours = [figs["combos"][combo_key(*c)]["ours"] for c in COMBOS]
    figs["overall"] = {
        "left_error_cm": mean_std([t["combos"][combo_key(*c)]["ours"]["left_error_cm"] for t in trials for c in COMBOS]),
        "right_error_cm": mean_std([t["combos"][combo_key(*c)]["ours"]["right_error_cm"] for t in trials for c in COMBOS]),
        "failed": int(sum(r["failed"] for r in ours)),
        "com_outside_rate": float(np.mean([r["com_outside_rate"] for r in ours])),
    }
    return figs
