"""The report: tables of the figures beside the paper's, and the conclusions drawn from them by stated rules.

Every conclusion the reading states is a field or property of
:class:`Findings`, computed from the figures by :func:`findings` with the
thresholds named here, so that each rule is tested on its own
(``tests/comparisons/test_icub_contacts_report.py``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from wbc.config import SolverConfig

from ...experiment import fmt_ms
from .scenario import COMBOS, CONTACTS, KEYS, OBJECTS, PAPER, SIDES, ICubContactsSettings, combo_key

#: A difference of final errors or deviations below this (cm) is read as none: "as well as alone",
#: "nothing to arbitrate", "the order changes nothing".
NEGLIGIBLE_CM = 0.1


def _side_mean(c: Mapping[str, Any], case: str, side: str, measure: str = "error_cm") -> float:
    """The mean over the nine combinations of ``case``'s mean ``side`` measure, cm."""
    return float(np.mean([c[k][case][f"{side}_{measure}"]["mean"] for k in KEYS]))


@dataclass(frozen=True)
class Findings:
    """What the figures say, by rule.  Errors and margins in cm, averaged over the nine combinations and
    both hands unless said otherwise; a case's figures are None when the run did not have it."""

    error_cm: float                  # ours (posture prior), both hands
    paper_error_cm: float            # the paper's Table II, both hands
    promp_offset_cm: float           # each ProMP's mean end point from its target, over the six tasks
    tracking_cm: float               # the reproductions' final distance to their ProMP's mean end
    combining_cost_cm: float | None  # largest |deviation combined − deviation alone| over combinations and hands
    strict_diff_cm: float | None     # largest |error strict − error ours| over combinations and hands
    tight_error_cm: float | None     # the tight_prior ablation
    joint: tuple[float, float] | None            # joint ProMP prior, left first: (left, right)
    joint_worst_left: str | None                 # the combination with the largest left error under it
    joint_right_first: tuple[float, float] | None
    joint_posterior: tuple[float, float] | None
    com_outside_rate: float
    worst_margin: tuple[str, float]  # the combination with the smallest CoM margin over the movement, and it
    demo_min_margin_cm: float        # the smallest margin of any single-arm demonstration
    contact_margin_cm: tuple[float, float]  # final margin with the contact point: (smallest, largest)

    @property
    def error_ratio(self) -> tuple[float, Literal["smaller", "larger"]]:
        """How many times smaller (or larger) our average error is than the paper's."""
        if self.error_cm <= self.paper_error_cm:
            return self.paper_error_cm / max(self.error_cm, 1e-9), "smaller"
        return self.error_cm / self.paper_error_cm, "larger"

    @property
    def combining_is_free(self) -> bool | None:
        """Every combination reproduces both primitives as well as each alone (within NEGLIGIBLE_CM)."""
        return None if self.combining_cost_cm is None else self.combining_cost_cm < NEGLIGIBLE_CM

    @property
    def strict_agrees(self) -> bool | None:
        """The strict hierarchy ends where ours does (within NEGLIGIBLE_CM): nothing to arbitrate."""
        return None if self.strict_diff_cm is None else self.strict_diff_cm < NEGLIGIBLE_CM

    @property
    def order_matters(self) -> bool | None:
        """Putting the right task first moves either hand's mean error by more than NEGLIGIBLE_CM."""
        if self.joint is None or self.joint_right_first is None:
            return None
        (jl, jr), (rl, rr) = self.joint, self.joint_right_first
        return max(abs(jl - rl), abs(jr - rr)) > NEGLIGIBLE_CM

    @property
    def first_in_cascade(self) -> Literal["worse", "better"] | None:
        """Whether the task put first came out worse for both hands (left first: left error above its
        right-first value, and right first: right error above its left-first value), better for both, or
        neither."""
        if self.joint is None or self.joint_right_first is None:
            return None
        (jl, jr), (rl, rr) = self.joint, self.joint_right_first
        if jl > rl and rr > jr:
            return "worse"
        if jl < rl and rr < jr:
            return "better"
        return None

    @property
    def com_left_polygon(self) -> bool:
        return self.com_outside_rate > 0

    @property
    def bends_further_than_demonstrated(self) -> bool:
        """An unseen combination brought the CoM closer to the polygon's edge than any demonstration."""
        return self.worst_margin[1] < self.demo_min_margin_cm


def findings(figures: Mapping[str, Any]) -> Findings:
    """The :class:`Findings` of a summary (:func:`~comparisons.experiments.icub_contacts.summary.summarize`)."""
    c, d, a, ov = figures["combos"], figures["demos"], figures["alone"], figures["overall"]
    cases = c[KEYS[0]]
    paper = float(np.mean([v[0] for v in PAPER.values()] + [v[2] for v in PAPER.values()]))

    def pair(case: str) -> tuple[float, float] | None:
        return (_side_mean(c, case, "left"), _side_mean(c, case, "right")) if case in cases else None

    cost = (max(abs(c[combo_key(*x)]["ours"][f"{s}_deviation_cm"]["mean"] - a[n]["deviation_cm"]["mean"])
                for x in COMBOS for s, n in zip(SIDES, x)) if a else None)
    strict = (max(abs(c[k]["strict"][f"{s}_error_cm"]["mean"] - c[k]["ours"][f"{s}_error_cm"]["mean"])
                  for k in KEYS for s in SIDES) if "strict" in cases else None)
    tight = (float(np.mean([c[k]["tight_prior"][f"{s}_error_cm"]["mean"] for k in KEYS for s in SIDES]))
             if "tight_prior" in cases else None)
    margins = {k: c[k]["ours"]["com_margin_min_cm"]["mean"] for k in KEYS}
    worst = min(margins, key=margins.get)
    with_contact = [c[k]["ours"]["com_margin_end_with_contact_cm"]["mean"] for k in KEYS]
    return Findings(
        error_cm=0.5 * (ov["left_error_cm"]["mean"] + ov["right_error_cm"]["mean"]),
        paper_error_cm=paper,
        promp_offset_cm=float(np.mean([d[n]["promp_end_error_cm"]["mean"] for n in CONTACTS + OBJECTS])),
        tracking_cm=float(np.mean([c[k]["ours"][f"{s}_deviation_cm"]["mean"] for k in KEYS for s in SIDES])),
        combining_cost_cm=cost, strict_diff_cm=strict, tight_error_cm=tight,
        joint=pair("joint_prior"),
        joint_worst_left=(max(KEYS, key=lambda k: c[k]["joint_prior"]["left_error_cm"]["mean"])
                          if "joint_prior" in cases else None),
        joint_right_first=pair("joint_prior_right_first") if "joint_prior" in cases else None,
        joint_posterior=pair("joint_prior_posterior") if "joint_prior_right_first" in cases else None,
        com_outside_rate=ov["com_outside_rate"],
        worst_margin=(worst, margins[worst]),
        demo_min_margin_cm=min(d[n]["com_margin_min_cm"]["mean"] for n in CONTACTS + OBJECTS),
        contact_margin_cm=(min(with_contact), max(with_contact)),
    )


def report(figures: Mapping[str, Any], settings: ICubContactsSettings, solver: SolverConfig) -> str:
    """The Markdown report: Table II beside the paper's, the other cases, where the error comes from, the
    CoM against the support polygon, and the reading (:func:`reading`)."""
    c = figures["combos"]
    lines = ["# icub-contacts (Sec. V-D, Table II)", "",
             f"iCub (32 joints, hip fixed), {settings.demos} single-arm demonstrations per task, "
             f"{settings.trials} reproductions per combination (each with a freshly drawn demonstration set), "
             f"plant `{settings.plant}` at dt = {settings.dt} s, robust tracking "
             f"{'on' if settings.robust else 'off'}, {settings.n_basis} basis functions (shrinkage "
             f"{settings.shrinkage} towards the {settings.shrinkage_target}), posture prior "
             f"(legs/neck σ = {settings.prior_std.held}, torso/arms σ = {settings.prior_std.free} "
             "rad/s²).  None of the nine combinations was demonstrated: every demonstration moves one arm.", "",
             "## Final task errors, cm (mean ± std) — Table II", "",
             "Error = distance of the hand at the end to the contact location / the object.  *Posture prior* "
             "is the main row (chosen before measuring); *joint ProMP prior* is the paper's kind of joint-space "
             "prior, learned from all single-arm demonstrations.", ""]
    jp = "joint_prior" in c[combo_key(*COMBOS[0])]
    lines += ["| combination | paper: left | paper: right | posture prior: left | posture prior: right |"
              + (" joint ProMP prior: left | joint ProMP prior: right |" if jp else ""),
              "|---|---|---|---|---|" + ("---|---|" if jp else "")]
    for contact, obj in COMBOS:
        k = combo_key(contact, obj)
        pl, pls, pr, prs = PAPER[(contact, obj)]
        o = c[k]["ours"]
        row = (f"| {contact.capitalize()} — {obj.capitalize()} | {pl:.2f} ± {pls:.2f} | {pr:.2f} ± {prs:.2f} | "
               f"{fmt_ms(o['left_error_cm'])} | {fmt_ms(o['right_error_cm'])} |")
        if jp:
            row += f" {fmt_ms(c[k]['joint_prior']['left_error_cm'])} | {fmt_ms(c[k]['joint_prior']['right_error_cm'])} |"
        lines.append(row)
    others = [(case, label) for case, label in
              (("joint_prior_right_first", "joint ProMP prior, right task first in the cascade"),
               ("joint_prior_posterior", "joint ProMP prior, bayes with the posterior covariance"),
               ("strict", "strict hierarchy (left over right)"),
               ("tight_prior", f"ours, prior σ_free = {settings.ablation_prior_free} rad/s² (ablation)"))
              if case in c[combo_key(*COMBOS[0])]]
    if others:
        lines += ["", "Other cases, final errors left / right, cm:", "",
                  "| combination | " + " | ".join(label for _, label in others) + " |",
                  "|---|" + "---|" * len(others)]
        for contact, obj in COMBOS:
            k = combo_key(contact, obj)
            lines.append(f"| {contact} — {obj} | " + " | ".join(
                f"{fmt_ms(c[k][case]['left_error_cm'])} / {fmt_ms(c[k][case]['right_error_cm'])}"
                for case, _ in others) + " |")
    ov = figures["overall"]
    lines += ["", f"All nine: left {fmt_ms(ov['left_error_cm'])} cm, right {fmt_ms(ov['right_error_cm'])} cm "
              f"(paper: left 2.05–3.67, right 1.70–4.23 cm).  Rollouts stopped by a fault: {ov['failed']}.", "",
              "## Where the error comes from, cm", "",
              "| task | demos' end to target | ProMP mean end to target | alone: to target | alone: to ProMP end |",
              "|---|---|---|---|---|"]
    for name in CONTACTS + OBJECTS:
        d = figures["demos"][name]
        a = figures["alone"].get(name)
        lines.append(f"| {name} | {fmt_ms(d['end_error_cm'])} | {fmt_ms(d['promp_end_error_cm'])} | "
                     + (f"{fmt_ms(a['error_cm'])} | {fmt_ms(a['deviation_cm'], digits=3)} |" if a else "– | – |"))
    lines += ["", "Combined reproductions, distance to the ProMP's own mean end point (cm): " + ", ".join(
        f"{k}: {c[k]['ours']['left_deviation_cm']['mean']:.3f} / {c[k]['ours']['right_deviation_cm']['mean']:.3f}"
        for k in (combo_key(*x) for x in COMBOS)), "",
              "## Centre of mass against the support polygon of the feet, cm (positive = inside)", "",
              "Feet: the soles' collision boxes (0.16 × 0.072 m each), convex hull on the ground.  "
              "*With contact*: the left hand's final position added to the polygon — geometry only, "
              "the contact carries no force in this simulation (root fixed).", "",
              "| combination | min over the movement | at the end | at the end, with contact | CoM left the feet's polygon |",
              "|---|---|---|---|---|"]
    for contact, obj in COMBOS:
        o = c[combo_key(contact, obj)]["ours"]
        lines.append(f"| {contact} — {obj} | {fmt_ms(o['com_margin_min_cm'])} | {fmt_ms(o['com_margin_end_cm'])} | "
                     f"{fmt_ms(o['com_margin_end_with_contact_cm'])} | {o['com_outside_rate']:.1f} |")
    lines += ["", "Single-arm demonstrations, smallest CoM margin (cm): " + ", ".join(
        f"{n}: {fmt_ms(figures['demos'][n]['com_margin_min_cm'])}" for n in CONTACTS + OBJECTS)]
    lines += ["", "## Reading", ""] + reading(figures, settings)
    return "\n".join(lines)

def reading(figures: Mapping[str, Any], settings: ICubContactsSettings) -> list[str]:
    """What the figures say, against the paper: one bullet per finding (numbers from this run)."""
    f = findings(figures)
    c = figures["combos"]
    ratio, direction = f.error_ratio
    out = [f"- Errors: {f.error_cm:.2f} cm on average against the paper's {f.paper_error_cm:.2f} cm "
           f"({ratio:.1f}× {direction}).  Their parts: the offset of each ProMP's mean end "
           f"point from the target ({f.promp_offset_cm:.2f} cm on average: the mean of the teacher's {settings.demos} "
           "end points, σ = 1 cm per axis, 2 mm in height at the contacts), plus the tracking deviation from that "
           f"mean end ({f.tracking_cm:.2f} cm).  The "
           "kinematic plant tracks the commanded accelerations exactly and the target positions are known "
           "exactly; the paper's robot adds joint-tracking, calibration and contact compliance errors and "
           "kinesthetic demonstrations, which we do not model — we take that to be most of the gap."]
    if f.combining_is_free is True:
        out.append(f"- Combining: every combination reproduces both single-arm primitives as well as each "
                   f"alone (largest change of the deviation from the primitive's mean end: {f.combining_cost_cm:.3f} "
                   "cm), although none was demonstrated: the two hand tasks share only the torso, and the 17 "
                   "torso and arm joints leave room for both, so they never compete here and the task "
                   "priorities hardly matter.")
    elif f.combining_is_free is False:
        out.append(f"- Combining costs up to {f.combining_cost_cm:.2f} cm of deviation from a primitive's mean end "
                   "against the same primitive reproduced alone: the two hand tasks compete for the torso.")
    if f.strict_agrees is not None:
        out.append(f"- The strict hierarchy (left over right): largest difference to ours {f.strict_diff_cm:.2f} cm"
                   + (" — with compatible tasks it has nothing to arbitrate." if f.strict_agrees else "."))
    if f.tight_error_cm is not None:
        out.append(f"- With a prior that competes (σ_free = {settings.ablation_prior_free} rad/s² "
                   f"instead of {settings.prior_std.free}) the mean error is {f.tight_error_cm:.2f} cm against "
                   f"{f.error_cm:.2f}: the prior's PD pull towards home leaks into the hand tasks, and the exact ProMP "
                   "gains do not correct a state that stays inside the demonstrated distribution.")

    def ratio_of(case: str) -> str:
        r = figures.get("prior_to_task_variance", {}).get(case)
        return f"{r['left']:.3g}× / {r['right']:.3g}× (left / right)" if r else "(not recorded)"

    if f.joint is not None:
        jl, jr = f.joint
        worst_j = f.joint_worst_left
        out.append(f"- With the joint ProMP prior learned from the single-arm demonstrations (the paper's kind "
                   f"of prior) the errors are left {jl:.2f}, right {jr:.2f} cm on average (worst left: "
                   f"{worst_j}, {c[worst_j]['joint_prior']['left_error_cm']['mean']:.2f} cm), against "
                   f"{_side_mean(c, 'ours', 'left'):.2f} / {_side_mean(c, 'ours', 'right'):.2f} with the posture "
                   "prior.  That prior has never seen both arms move: its mean moves each arm half-way, and its "
                   "variance mapped to the hands is " + ratio_of("joint_prior") + " the hand tasks' (" +
                   ratio_of("ours") + " for the posture prior; median over the movement, "
                   f"{KEYS[-1]}, first trial), so it pulls an unseen combination back towards "
                   f"the demonstrated joint motions.  That is {0.5 * (jl + jr) / f.paper_error_cm:.1f}× the paper's "
                   "average error; whether its robot's errors had this cause we cannot tell (the paper does not say "
                   "which joint prior it used here).")
        if f.joint_right_first is not None:
            rl, rr = f.joint_right_first
            out.append(f"- Order of the cascade (joint ProMP prior): left first {jl:.2f} / {jr:.2f} cm, right "
                       f"first {rl:.2f} / {rr:.2f} cm (left / right).  With the marginal covariance of Eq. 8 "
                       "the updated prior keeps each task's own Σx along its directions, so a task added later "
                       "can still move an earlier one through the shared torso"
                       + (f": here the task put first came out {f.first_in_cascade}." if f.first_in_cascade else ".")
                       + "  The paper says the order does not change the controller (except for the "
                       "incompatibility check); with Eq. 8 "
                       + ("it does here." if f.order_matters else
                          f"the change here is below {NEGLIGIBLE_CM:g} cm."))
            if f.joint_posterior is not None:
                pl_, pr_ = f.joint_posterior
                out.append(f"- The single-step posterior (bayes, covariance = posterior; order-invariant) with "
                           f"the joint ProMP prior: {pl_:.2f} / {pr_:.2f} cm (left / right).")
    worst, margin = f.worst_margin
    lo, hi = f.contact_margin_cm
    out.append(f"- Balance: the CoM {'left' if f.com_left_polygon else 'never left'} the feet's "
               f"polygon (rate {f.com_outside_rate:.2f}); its smallest margin was {margin:.2f} cm "
               f"({worst}); the single-arm demonstrations' smallest was {f.demo_min_margin_cm:.2f} cm"
               + (" — the unseen combinations bend the torso further than any demonstration.  "
                  if f.bends_further_than_demonstrated else ".  ")
               + "The paper says reaching can take the CoM out of the polygon; with these objects and the hip "
               + ("held in place it does " if f.com_left_polygon else "held in place it does not ")
               + "(a standing robot would also shift its pelvis).  Adding the left hand's contact point to the "
               f"polygon raises the final margin to {lo:.1f}–{hi:.1f} cm — geometry only: "
               "no contact force is simulated, the root is fixed.")
    return out
