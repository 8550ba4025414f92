"""The report: Table II beside the paper's, falls, support margins, hand forces, and the no-support ablation."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from wbc.config import SolverConfig

from ..protocol import protocol_lines
from .scenario import PAPER, ICubContactsSettings, combo_key


def _ms(d: Mapping[str, Any], digits: int = 2) -> str:
    if d.get("mean") is None:
        return "–"
    s = f"{d['mean']:.{digits}f}"
    if d.get("std") is not None and d.get("n", 0) > 1:
        s += f" ± {d['std']:.{digits}f}"
    return s


def _ci(d: Mapping[str, Any], digits: int = 2) -> str:
    if d.get("mean") is None:
        return "–"
    if d.get("ci95") is None:
        return f"{d['mean']:.{digits}f}"
    lo, hi = d["ci95"]
    return f"{d['mean']:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def _rate(d: Mapping[str, Any]) -> str:
    if not d.get("n"):
        return "–"
    lo, hi = d["ci95"]
    return f"{round(d['mean'] * d['n'])}/{d['n']} [{lo:.2f}, {hi:.2f}]"


def report(figures: Mapping[str, Any], settings: ICubContactsSettings, solver: SolverConfig) -> str:
    combos = settings.chosen()
    n = figures["overall"]["left_error_cm"]["n"] // max(1, len(combos))
    lines = [
        f"The floating-base iCub in pybullet at {1 / settings.dt:.0f} Hz under torque control, standing on both "
        f"feet; the left heel of the palm makes a supporting contact on the table (switched on by touch) while "
        f"the right hand reaches an object placed where no posture of the whole body keeps the centre of mass "
        f"over the feet. {settings.demos} single-arm demonstrations per task and trial, {n} trial(s) (fresh "
        f"demonstrations each); solver `{solver.name}`, two-stage contact forces, the headroom force objective"
        + (", the support-polygon limit (1 cm)" if settings.support_polygon else "") + ".",
        "",
        "## Table II: final errors (cm, mean ± SD over trials) beside the paper's",
        "",
        "| combination | left (ours) | left (paper) | right (ours) | right (paper) | fell | failed | "
        "min support margin (cm) | heel normal force (N) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for c in combos:
        k = combo_key(*c)
        r = figures["cases"][k]
        p = PAPER[c]
        lines.append(f"| {k} | {_ms(r['left_error_cm'])} | {p[0]:.2f} ± {p[1]:.2f} | {_ms(r['right_error_cm'])} | "
                     f"{p[2]:.2f} ± {p[3]:.2f} | {_rate(r['fall_rate'])} | {_rate(r['failure_rate'])} | "
                     f"{_ms(r['min_support_margin_cm'])} | {_ms(r['hand_normal_force_n'], 0)} |")
    o = figures["overall"]
    lines += ["", f"Over every run: left {_ci(o['left_error_cm'])} cm, right {_ci(o['right_error_cm'])} cm "
              f"(mean [95 % t interval]); falls {_rate(o['fall_rate'])}, failed runs {_rate(o['failure_rate'])} "
              f"(Wilson intervals); the heel touched at {_ci(o['touch_s'])} s."]
    if o["reasons"]:
        lines += ["", "Why runs failed: " + "; ".join(o["reasons"][:5])]
    if settings.no_support:
        a = figures["ablations"]["no_support_overall"]
        lines += ["", "## Ablation: the same reaches without the hand's contact", "",
                  "| combination | left | right | fell | failed | min support margin (cm) |", "|---|---|---|---|---|---|"]
        for c in combos:
            k = combo_key(*c)
            r = figures["ablations"]["no_support"][k]
            lines.append(f"| {k} | {_ms(r['left_error_cm'])} | {_ms(r['right_error_cm'])} | {_rate(r['fall_rate'])} | "
                         f"{_rate(r['failure_rate'])} | {_ms(r['min_support_margin_cm'])} |")
        lines += ["", f"Over every run without the contact: right {_ci(a['right_error_cm'])} cm, falls "
                  f"{_rate(a['fall_rate'])}, failed {_rate(a['failure_rate'])}."]
        if a["reasons"]:
            lines += ["", "Why: " + "; ".join(a["reasons"][:5])]
    lines += _paired_lines(figures)
    lines += _protocol_lines(figures, settings)
    lines += ["", "A fall: a link other than the feet touched the floor, or the controller found no contact forces "
              "that support the motion (the CoM beyond the support: the robot tips). A failed run: a fall, a broken "
              "joint, speed or torque limit (the loop's health check on the plant's state), or a stopped run. The "
              "support margin is the CoM's ground projection to the polygon of the active contacts (feet, and the "
              "heel once on the table), cm, > 0 inside."]
    return "\n".join(lines)


def _paired_lines(figures: Mapping[str, Any]) -> list[str]:
    """Rule P3: the no-support ablation against ours, run by run on the same demonstrations."""
    P = figures.get("paired")
    if not P:
        return []
    out = ["", "## Paired: without the hand's contact − with it (the same demonstrations and combinations)", "",
           "Mean difference [95 % hierarchical bootstrap interval over trials and their combinations], n runs, "
           "verdict (**larger** / **smaller** where the interval excludes zero, n.d. where it does not). "
           "`fell` and `failed` as 0/1 per run.", "",
           "| figure | no support − ours | n | verdict |", "|---|---|---|---|"]
    for m, d in P.items():
        v = d["verdict"]
        out.append(f"| {m} | {_ci(d, 3)} | {d['n']} | {v if v == 'not distinguishable' else f'**{v}**'} |")
    return out


def _protocol_lines(figures: Mapping[str, Any], s: ICubContactsSettings) -> list[str]:
    """The report's "Protocol" section: P1's settings over the trials per role, P2's K^SC."""
    P = figures.get("protocol")
    if not P:
        return []
    how = (f"Rule P1 for every primitive on its trial's training demonstrations (grid n_basis ∈ "
           f"{list(s.p1_n_basis)}, ρ ∈ {list(s.p1_shrinkage)}, targets {list(s.p1_targets)})"
           if s.protocol == "protocol" else "The settings of before the protocol, not chosen here")
    out = ["", "## Protocol (docs/protocol.md)", "",
           f"`protocol = \"{s.protocol}\"`. {how}: how often each setting was used over the fits, and the mean "
           "held-out log-likelihood of the chosen ones (nats per demonstration; – where nothing was "
           "cross-validated):", "",
           "| primitive | setting (n_basis, ρ, target): fits | mean held-out | rule |", "|---|---|---|---|"]
    names = {"left": "left heel (per contact)", "right": "right grasp frame (per object)",
             "joint": "joint prior (per combination)"}
    for role, t in P["p1"].items():
        sc = "–" if t["held_out_nats"] is None else f"{t['held_out_nats']:.1f}"
        out.append(f"| {names.get(role, role)} | " + "; ".join(f"{k}: {v}" for k, v in t["settings"].items())
                   + f" | {sc} | {'; '.join(t['rules'])} |")
    out += ["", f"K^SC (Eq. 12): time constant {P['ksc_fraction']} × each primitive's duration"
            + (" (\"off\": no robust tracking)" if P["ksc_fraction"] == "off" else "") + f"; {P['ksc_rule']}."]
    if P["p2"]:
        out += ["", "Rule P2 (scores: failed runs of the validation combinations, mean (left + right)/2 final "
                "error in cm):", ""] + protocol_lines([P["p2"]])
    return out
