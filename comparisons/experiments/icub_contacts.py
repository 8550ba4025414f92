"""``icub-contacts`` (Sec. V-D, Table II): a supporting contact with the left hand while the right hand reaches.

The iCub (32 joints, hip fixed at the origin) makes a supporting contact with
its left palm at one of three places on a table (blue, green, red) while its
right hand reaches one of three objects (marker, ball, cake).  Every task is
demonstrated **with one arm at a time**, 10 demonstrations per task
(:mod:`comparisons.demos.icub_reaching` fixes and documents the scenario);
no combination of the two arms is ever demonstrated.  From the demonstrations
of each task a 3-D ProMP over that hand's position is learned; each of the
nine combinations (left task i, right task j) is reproduced by prioritizing
the two hand ProMPs (left contact first) over a joint-space prior, with the
configured solver.

Joint-space prior: a posture prior (:class:`tasks.PosturePrior`), PD towards
the home posture (``prior_kp`` = 10, critically damped) with a diagonal
covariance: legs and neck *held* (σ = ``prior_std.held`` = 0.1 rad/s²),
torso and arms *free* (σ = ``prior_std.free`` = 100 rad/s², about ten
times the largest joint accelerations the demonstrations use: RMS 1–7
rad/s², 99th percentile 10–17 rad/s² on the torso and arm joints, measured
on noise-free demonstrations).  It is set by hand, not learned: the
single-arm demonstrations hold no information on how the two arms share the
torso.  What the paper learns — the time-varying relative accuracy of the
two hand tasks — comes from the hand ProMPs (their Σ_u).  History, for
honesty: the first setting was σ_free = 10 rad/s²; a first run left the
hands 1.5–5 cm off their own primitives, which we traced to the prior's PD
pull towards home leaking into the tasks (by Σx (Σx + JΣqJᵀ)⁻¹; the exact
ProMP gains do not pull a state back while it stays inside the cm-wide
demonstrated distribution, so the leak accumulates).  σ_free was then set
from the demonstrated accelerations as above, and σ_free = 10 is kept as
the ablation ``tight_prior`` (``ablation_prior_free``).  The paper's kind
of prior, a joint ProMP learned from the demonstrations, is the case
``joint_prior`` below.  Both hand controllers use robust tracking (Eq.
10–12, ``K^SC`` from the 2 s time scale).  Hand ProMPs: 20 basis functions
over the 2 s (the demonstrations' wobble has 0.1 s features; with 12 basis
functions the diagonal shrinkage of ``fit_promp`` (ρ = 0.5) inflated the
mid-movement standard deviation of the ProMP from the demonstrated 3 cm to
10 cm, with 20 it stays at 3 cm; shrinkage towards the per-dimension blocks,
``shrinkage_target = "blocks"``, keeps it exactly and is the alternative),
retimed to the nominal 2 s so that both hands end together.

A trial is one reproduction of all nine combinations with its own, freshly
drawn demonstration set (so the ± over trials is the spread over what the
teacher happened to show; the kinematic plant itself is deterministic).
Cases per trial:

* ``ours``: both hand tasks, the configured solver (default ``bayes``);
* ``strict``: the same task means as hard constraints, left over right
  (null-space projection, identity weighting) — the standard alternative;
* ``alone``: each hand task alone over the prior (the other arm held by the
  prior only), to show what combining costs;
* ``tight_prior``: ``ours`` with σ_free = 10 rad/s² (an ablation, above);
* ``joint_prior``: ``ours`` with the paper's kind of joint-space prior instead
  of the posture prior: one joint ProMP over all 32 joints fitted to every
  single-arm demonstration (60; ``joint_n_basis`` basis functions, the same
  shrinkage), robust tracking.  Its mean moves each arm half-way (half the
  demonstrations move it, half hold it at rest); the report gives its
  variance at the hands against the hand tasks' (measured);
* ``joint_prior_right_first``: the same with the right task first in the
  cascade, to show what the order does in the recursive update (Eq. 7–9 with
  the marginal covariance of Eq. 8);
* ``joint_prior_posterior``: the joint ProMP prior with ``bayes`` and the
  posterior covariance (single-step conditioning, order-invariant).

Errors: distance of each hand at the end of the reproduction to its target
(the contact location, the object), cm — Table II; also to the end of its
ProMP's mean (what the controller was asked to do).  Balance: the centre of
mass projected on the ground against the support polygon of the two soles
(signed distance, positive inside), over the whole movement and at the end,
and at the end with the left hand's contact point added to the polygon.  The
contact is **kinematic only**: the root is fixed, no contact force is
simulated, so "would enlarge the support" is geometry, not a balance
simulation.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

import robots
from tasks import FrameProMPTask, JointProMPPrior, PosturePrior
from wbc.blas import blas_threads
from wbc.config import SolverConfig
from wbc.controller import WholeBodyController
from wbc.solvers import make_solver

from ..demos import icub_reaching as scen
from ..experiment import Experiment, fmt_ms, mean_std, pyplot
from ..settings import PlantKind, Settings, ShrinkageTarget
from .common import fit_promp, policy, reproduce

CONTACTS = tuple(scen.CONTACTS)   # blue, green, red
OBJECTS = tuple(scen.OBJECTS)     # marker, ball, cake
COMBOS = tuple((c, o) for c in CONTACTS for o in OBJECTS)
#: Table II of the paper: (left mean, left std, right mean, right std), cm
PAPER = {
    ("blue", "marker"): (2.38, 0.91, 3.09, 1.22), ("blue", "ball"): (2.34, 0.96, 3.18, 1.10),
    ("blue", "cake"): (2.05, 0.71, 3.56, 1.45), ("green", "marker"): (2.21, 0.64, 1.70, 0.81),
    ("green", "ball"): (2.47, 0.89, 2.28, 1.26), ("green", "cake"): (2.97, 0.84, 3.85, 1.02),
    ("red", "marker"): (3.67, 0.76, 2.89, 1.66), ("red", "ball"): (2.82, 0.75, 2.43, 1.13),
    ("red", "cake"): (3.31, 1.26, 4.23, 1.62),
}


def combo_key(contact: str, obj: str) -> str:
    return f"{contact}-{obj}"


@lru_cache(maxsize=1)
def _robot() -> Any:
    return robots.load("icub")


def _prior(robot: Any, settings: ICubContactsSettings, free: float | None = None) -> PosturePrior:
    held = float(settings.prior_std.held)
    free = float(settings.prior_std.free) if free is None else float(free)
    std = np.full(robot.nv, held)
    std[scen.torso_joints(robot) + scen.arm_joints(robot, "left") + scen.arm_joints(robot, "right")] = free
    return PosturePrior(scen.home_posture(robot), kp=settings.prior_kp, cov=np.diag(std**2), name="posture")


@dataclass(frozen=True)
class PriorStd:
    """The posture prior's standard deviations, rad/s²: legs and neck ``held``, torso and arms ``free``."""

    held: float = 0.1
    free: float = 100.0


@dataclass(frozen=True)
class ICubContactsSettings(Settings):
    """``icub-contacts``: ``trials`` reproductions of the nine combinations, each from ``demos`` freshly drawn
    single-arm demonstrations per task (recorded every ``record_dt`` s from an IK loop at ``ik_dt`` s);
    hand ProMPs with ``n_basis`` basis functions, the joint ProMP prior with ``joint_n_basis``, Σ_w shrunk
    by ``shrinkage`` towards ``shrinkage_target``; ``plant`` at ``dt`` s, robust tracking if ``robust``,
    a path point every ``record_every`` steps; posture prior PD ``prior_kp`` (1/s²) with ``prior_std``;
    the cases ``strict``, ``alone``, ``joint_prior`` and the order ones if their flag is set;
    ``ablation_prior_free`` (rad/s², None: off): σ_free of the ``tight_prior`` case."""

    plant: PlantKind = "kinematic"
    robust: bool = True
    shrinkage: float = 0.5
    shrinkage_target: ShrinkageTarget = "diagonal"
    prior_kp: float = 10.0
    prior_std: PriorStd = PriorStd()
    strict_case: bool = True
    alone_case: bool = True
    ablation_prior_free: float | None = 10.0
    joint_prior_case: bool = True
    order_case: bool = True
    demos: int = 10
    n_basis: int = 20
    joint_n_basis: int = 20
    dt: float = 0.005
    record_dt: float = 0.01
    ik_dt: float = 0.002
    record_every: int = 10

    positive = ("ablation_prior_free", "demos", "n_basis", "joint_n_basis", "dt", "record_dt", "ik_dt",
                "record_every")


FULL = ICubContactsSettings(trials=10)
SMOKE = replace(FULL, trials=1, demos=5, joint_n_basis=8, dt=0.01, record_dt=0.02, ik_dt=0.005, record_every=5,
                order_case=False)


class ICubContacts(Experiment):
    name = "icub-contacts"
    section = "V-D, Table II"
    summary = "iCub: left-hand supporting contact + right-hand reach, nine combinations from single-arm demos"

    def settings(self, smoke: bool) -> ICubContactsSettings:
        return SMOKE if smoke else FULL

    # ------------------------------------------------------------------ trial
    def trial(self, index: int, seed: int, settings: ICubContactsSettings, solver: SolverConfig) -> dict[str, Any]:
        # Single-threaded BLAS whatever the process inherited: the 64×64 and 640×640 products of the joint
        # ProMP are several times slower with OpenBLAS's second thread spin-waiting on a loaded 2-core machine.
        with blas_threads(1):
            return self._trial(index, seed, settings, solver)

    def _trial(self, index: int, seed: int, settings: ICubContactsSettings, solver: SolverConfig) -> dict[str, Any]:
        robot = _robot()
        rng = np.random.default_rng(seed)
        dt, robust = settings.dt, settings.robust
        T = scen.DURATION
        home = scen.home_posture(robot)
        feet = scen.support_polygon(robot, home)  # the hip is fixed: the soles do not move

        promps, demo_stats, joint_t, joint_q = {}, {}, [], []
        for side, names in (("left", CONTACTS), ("right", OBJECTS)):
            for name in names:
                d = scen.task_demos(robot, side, name, settings.demos, rng, settings.record_dt,
                                    settings.ik_dt)
                p = fit_promp(d.times, d.channels["hand"], settings.n_basis, settings.shrinkage,
                              settings.shrinkage_target)
                p = p.retimed(T)  # both hands on the nominal 2 s
                promps[name] = p
                joint_t += d.times
                joint_q += d.channels["q"]
                target = scen.task_target(side, name)
                demo_stats[name] = {
                    "end_error_cm": float(100 * np.mean([np.linalg.norm(x[-1] - target) for x in d.channels["hand"]])),
                    "promp_end_error_cm": float(100 * np.linalg.norm(p.mean(T)[:3] - target)),
                    "com_margin_min_cm": float(100 * min(min(scen.polygon_margin(feet, c) for c in cs)
                                                         for cs in d.channels["com"])),
                }

        prior = _prior(robot, settings)
        tight = _prior(robot, settings, settings.ablation_prior_free or None)
        ours = solver.make()
        posterior = make_solver("bayes", covariance="posterior")

        # the controllers are stateless tables (robust tracking too): built once per task, shared by the cases
        policies = {name: policy(p, dt, robust) for name, p in promps.items()}

        joint_prior = None
        if settings.joint_prior_case:
            # the paper's joint-space prior: one joint ProMP over all 32 joints from every single-arm demonstration
            jp = fit_promp(joint_t, joint_q, settings.joint_n_basis, settings.shrinkage,
                           settings.shrinkage_target).retimed(T)
            joint_prior = JointProMPPrior(policy(jp, dt, robust), name="joint_promp")

        def task(side: str, name: str) -> FrameProMPTask:
            return FrameProMPTask(robot, scen.HAND[side], policies[name], coords="xyz", name=side)

        def run(names: Mapping[str, str], solv: Any, probe=None, prior=prior,
                order: tuple[str, str] = ("left", "right")) -> tuple[Any, dict[str, Any]]:
            """Reproduce the tasks ``names`` (side → task) with ``solv``, highest priority first by ``order``."""
            tasks = [task(side, names[side]) for side in order if side in names]
            r = reproduce(WholeBodyController(robot, prior, tasks, solv), settings.plant, dt, home, T,
                          ["left_hand", "right_hand"], every=settings.record_every, probe=probe)
            com = np.array([robot.com_position(q) for q in r.q])
            margins = [scen.polygon_margin(feet, c) for c in com]
            out: dict[str, Any] = {"ok": r.ok, "reason": r.reason,
                                   "com_margin_min_cm": 100 * float(min(margins)),
                                   "com_margin_end_cm": 100 * float(margins[-1]),
                                   "com_outside": bool(min(margins) < 0.0),
                                   "torso_end": r.q[-1][scen.torso_joints(robot)].tolist()}
            for side, name in names.items():
                x_end = r.frames[scen.HAND[side]][-1]
                out[f"{side}_error_cm"] = 100 * float(np.linalg.norm(x_end - scen.task_target(side, name)))
                out[f"{side}_deviation_cm"] = 100 * float(np.linalg.norm(x_end - promps[name].mean(T)[:3]))
            if "left" in names:
                supp = scen.support_polygon(robot, home, [r.frames["left_hand"][-1]])
                out["com_margin_end_with_contact_cm"] = 100 * float(scen.polygon_margin(supp, com[-1]))
            return r, out

        combos: dict[str, Any] = {}
        paths: dict[str, Any] = {}
        profiles: dict[str, dict[str, list[float]]] = {}

        def probe_into(case: str):
            """A probe recording the priority profile (task vs prior variance at each hand) under ``case``."""
            profile = profiles[case] = {"t": [], "left": [], "right": [], "prior_left": [], "prior_right": [],
                                        "incompatible": []}

            def probe(t, step):
                profile["t"].append(t)
                for c in step.constraints:
                    profile[c.name].append(float(np.trace(c.cov)))
                    profile[f"prior_{c.name}"].append(float(np.trace(c.A @ step.prior.cov @ c.A.T)))
                profile["incompatible"].append(int(sum(d.incompatible for d in step.result.diagnostics)))

            return probe

        for k, (contact, obj) in enumerate(COMBOS):
            names = {"left": contact, "right": obj}
            key = combo_key(contact, obj)
            first = index == 0 and k == len(COMBOS) - 1  # profile of red-cake in the first trial
            r, res = run(names, ours, probe_into("ours") if first else None)
            entry = {"ours": res}
            if settings.strict_case:
                entry["strict"] = run(names, make_solver("strict"))[1]
            if settings.ablation_prior_free is not None:
                entry["tight_prior"] = run(names, ours, prior=tight)[1]
            if joint_prior is not None:
                entry["joint_prior"] = run(names, ours, probe_into("joint_prior") if first else None,
                                           prior=joint_prior)[1]
                if settings.order_case:
                    entry["joint_prior_right_first"] = run(names, ours, prior=joint_prior, order=("right", "left"))[1]
                    # the single-step posterior (Sec. III-C): order-invariant by construction
                    entry["joint_prior_posterior"] = run(names, posterior, prior=joint_prior)[1]
            combos[key] = entry
            if index == 0:
                paths[key] = {"com": [robot.com_position(q)[:2].tolist() for q in r.q],
                              "left": r.frames["left_hand"].tolist(), "right": r.frames["right_hand"].tolist()}
        alone: dict[str, Any] = {}
        if settings.alone_case:
            for side, names in (("left", CONTACTS), ("right", OBJECTS)):
                for name in names:
                    alone[name] = run({side: name}, ours)[1]
        out: dict[str, Any] = {"combos": combos, "alone": alone, "demos": demo_stats}
        if index == 0:
            out["paths"] = paths
            out["profiles"] = profiles
        return out

    # -------------------------------------------------------------- summaries
    def summarize(self, trials: Sequence[dict[str, Any]], settings: ICubContactsSettings) -> dict[str, Any]:
        figs: dict[str, Any] = {"combos": {}, "alone": {}, "demos": {}}
        for contact, obj in COMBOS:
            key = combo_key(contact, obj)
            row: dict[str, Any] = {}
            for case in ("ours", "joint_prior", "joint_prior_right_first", "joint_prior_posterior", "strict",
                         "tight_prior"):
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

    def report(self, figures: Mapping[str, Any], settings: ICubContactsSettings, solver: SolverConfig) -> str:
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
        lines += ["", "## Reading", ""] + self._reading(figures, settings)
        return "\n".join(lines)

    @staticmethod
    def _reading(figures: Mapping[str, Any], settings: ICubContactsSettings) -> list[str]:
        """What the figures say, against the paper (numbers from this run)."""
        c, d, a = figures["combos"], figures["demos"], figures["alone"]
        ov = figures["overall"]
        paper = float(np.mean([v[0] for v in PAPER.values()] + [v[2] for v in PAPER.values()]))
        ours = 0.5 * (ov["left_error_cm"]["mean"] + ov["right_error_cm"]["mean"])
        bias = float(np.mean([d[n]["promp_end_error_cm"]["mean"] for n in CONTACTS + OBJECTS]))
        dev = float(np.mean([c[combo_key(*x)]["ours"][f"{s}_deviation_cm"]["mean"] for x in COMBOS
                             for s in ("left", "right")]))
        out = [f"- Errors: {ours:.2f} cm on average against the paper's {paper:.2f} cm "
               f"({paper / max(ours, 1e-9):.1f}× smaller).  Their parts: the offset of each ProMP's mean end "
               f"point from the target ({bias:.2f} cm on average: the mean of the teacher's {settings.demos} end points, "
               "σ = 1 cm per axis, 2 mm in height at the contacts), plus the tracking deviation from that mean "
               f"end ({dev:.2f} cm).  The "
               "kinematic plant tracks the commanded accelerations exactly and the target positions are known "
               "exactly; the paper's robot adds joint-tracking, calibration and contact compliance errors and "
               "kinesthetic demonstrations, which we do not model — we take that to be most of the gap."]
        if a:
            cost = max(abs(c[combo_key(*x)]["ours"][f"{s}_deviation_cm"]["mean"] - a[n]["deviation_cm"]["mean"])
                       for x in COMBOS for s, n in zip(("left", "right"), x))
            if cost < 0.1:
                out.append(f"- Combining: every combination reproduces both single-arm primitives as well as each "
                           f"alone (largest change of the deviation from the primitive's mean end: {cost:.3f} cm), "
                           "although none was demonstrated: the two hand tasks share only the torso, and the 17 "
                           "torso and arm joints leave room for both, so they never compete here and the task "
                           "priorities hardly matter.")
            else:
                out.append(f"- Combining costs up to {cost:.2f} cm of deviation from a primitive's mean end against "
                           "the same primitive reproduced alone: the two hand tasks compete for the torso.")
        if "strict" in c[combo_key(*COMBOS[0])]:
            diff = max(abs(c[combo_key(*x)]["strict"][f"{s}_error_cm"]["mean"] - c[combo_key(*x)]["ours"][f"{s}_error_cm"]["mean"])
                       for x in COMBOS for s in ("left", "right"))
            out.append(f"- The strict hierarchy (left over right): largest difference to ours {diff:.2f} cm"
                       + (" — with compatible tasks it has nothing to arbitrate." if diff < 0.1 else "."))
        if "tight_prior" in c[combo_key(*COMBOS[0])]:
            tl = float(np.mean([c[combo_key(*x)]["tight_prior"][f"{s}_error_cm"]["mean"] for x in COMBOS
                                for s in ("left", "right")]))
            out.append(f"- With a prior that competes (σ_free = {settings.ablation_prior_free} rad/s² "
                       f"instead of {settings.prior_std.free}) the mean error is {tl:.2f} cm against {ours:.2f}: "
                       "the prior's PD pull towards home leaks into the hand tasks, and the exact ProMP gains do not "
                       "correct a state that stays inside the demonstrated distribution.")
        def ratio(case: str) -> str:
            r = figures.get("prior_to_task_variance", {}).get(case)
            return f"{r['left']:.3g}× / {r['right']:.3g}× (left / right)" if r else "(not recorded)"

        def side_mean(case: str, side: str) -> float:
            return float(np.mean([c[combo_key(*x)][case][f"{side}_error_cm"]["mean"] for x in COMBOS]))

        if "joint_prior" in c[combo_key(*COMBOS[0])]:
            jl, jr = side_mean("joint_prior", "left"), side_mean("joint_prior", "right")
            worst_j = max((combo_key(*x) for x in COMBOS), key=lambda k: c[k]["joint_prior"]["left_error_cm"]["mean"])
            out.append(f"- With the joint ProMP prior learned from the single-arm demonstrations (the paper's kind "
                       f"of prior) the errors are left {jl:.2f}, right {jr:.2f} cm on average (worst left: "
                       f"{worst_j}, {c[worst_j]['joint_prior']['left_error_cm']['mean']:.2f} cm), against "
                       f"{side_mean('ours', 'left'):.2f} / {side_mean('ours', 'right'):.2f} with the posture prior.  "
                       "That prior has never seen both arms move: its mean moves each arm half-way, and its "
                       "variance mapped to the hands is " + ratio("joint_prior") + " the hand tasks' (" +
                       ratio("ours") + " for the posture prior; median over the movement, "
                       f"{combo_key(*COMBOS[-1])}, first trial), so it pulls an unseen combination back towards "
                       f"the demonstrated joint motions.  That is {0.5 * (jl + jr) / paper:.1f}× the paper's average error; whether "
                       "its robot's errors had this cause we cannot tell (the paper does not say which joint prior "
                       "it used here).")
            if "joint_prior_right_first" in c[combo_key(*COMBOS[0])]:
                rl, rr = side_mean("joint_prior_right_first", "left"), side_mean("joint_prior_right_first", "right")
                out.append(f"- Order of the cascade (joint ProMP prior): left first {jl:.2f} / {jr:.2f} cm, right "
                           f"first {rl:.2f} / {rr:.2f} cm (left / right).  With the marginal covariance of Eq. 8 "
                           "the updated prior keeps each task's own Σx along its directions, so a task added later "
                           "can still move an earlier one through the shared torso"
                           + (": here the task put first came out worse." if (jl > rl) == (jr < rr) else ".")
                           + "  The paper says the order does not change the controller (except for the "
                           "incompatibility check); with Eq. 8 "
                           + ("it does here." if max(abs(jl - rl), abs(jr - rr)) > 0.1 else
                              "the change here is below 0.1 cm."))
                if "joint_prior_posterior" in c[combo_key(*COMBOS[0])]:
                    pl_, pr_ = side_mean("joint_prior_posterior", "left"), side_mean("joint_prior_posterior", "right")
                    out.append(f"- The single-step posterior (bayes, covariance = posterior; order-invariant) with "
                               f"the joint ProMP prior: {pl_:.2f} / {pr_:.2f} cm (left / right).")
        margins = {combo_key(*x): c[combo_key(*x)]["ours"]["com_margin_min_cm"]["mean"] for x in COMBOS}
        worst = min(margins, key=margins.get)
        demo_min = min(d[n]["com_margin_min_cm"]["mean"] for n in CONTACTS + OBJECTS)
        with_c = [c[k]["ours"]["com_margin_end_with_contact_cm"]["mean"] for k in margins]
        out.append(f"- Balance: the CoM {'left' if ov['com_outside_rate'] > 0 else 'never left'} the feet's "
                   f"polygon (rate {ov['com_outside_rate']:.2f}); its smallest margin was {margins[worst]:.2f} cm "
                   f"({worst}); the single-arm demonstrations' smallest was {demo_min:.2f} cm"
                   + (" — the unseen combinations bend the torso further than any demonstration.  "
                      if margins[worst] < demo_min else ".  ")
                   + "The paper says reaching can take the CoM out of the polygon; with these objects and the hip "
                   + ("held in place it does not " if ov["com_outside_rate"] == 0 else "held in place it does ")
                   + "(a standing robot would also shift its pelvis).  Adding the left hand's contact point to the "
                   f"polygon raises the final margin to {min(with_c):.1f}–{max(with_c):.1f} cm — geometry only: "
                   "no contact force is simulated, the root is fixed.")
        return out

    def plots(self, figures, trials, settings, out: Path) -> list[str]:
        plt = pyplot()

        files = []
        keys = [combo_key(*x) for x in COMBOS]
        x = np.arange(len(keys))
        cases = [(case, label, col) for case, label, col in
                 (("ours", "posture prior", "tab:blue"), ("joint_prior", "joint ProMP prior", "tab:purple"))
                 if case in figures["combos"][keys[0]]]
        w = 0.8 / len(cases)
        fig, axes = plt.subplots(1, 2, figsize=(14, 4), sharey=True)
        for j, (ax, side) in enumerate(zip(axes, ("left", "right"))):
            for i, (case, label, col) in enumerate(cases):
                m = [figures["combos"][k][case][f"{side}_error_cm"]["mean"] for k in keys]
                s = [figures["combos"][k][case][f"{side}_error_cm"]["std"] for k in keys]
                ax.bar(x + (i - (len(cases) - 1) / 2) * w, m, w, yerr=s, color=col, label=label, capsize=2)
            pm = [PAPER[c][2 * j] for c in COMBOS]
            ps = [PAPER[c][2 * j + 1] for c in COMBOS]
            ax.errorbar(x, pm, yerr=ps, fmt="k_", ms=16, mew=2, capsize=3, label="paper (Table II)")
            ax.set_xticks(x, [k.replace("-", "\n") for k in keys])
            ax.set_title(f"{side} task ({'supporting contact' if side == 'left' else 'reaching'})")
            ax.legend(fontsize=8)
        axes[0].set_ylabel("final task error [cm]")
        fig.suptitle("icub-contacts: all nine combinations from single-arm demonstrations (mean ± std)")
        fig.tight_layout()
        fig.savefig(out / "icub-contacts-errors.png", dpi=100)
        plt.close(fig)
        files.append("icub-contacts-errors.png")

        tr = next((t for t in trials if "paths" in t), None)
        if tr is not None:
            robot = _robot()
            home = scen.home_posture(robot)
            feet = scen.support_polygon(robot, home)
            fig, ax = plt.subplots(figsize=(6, 6))
            poly = np.vstack([feet, feet[:1]])
            ax.plot(-poly[:, 0], -poly[:, 1], "k-", label="feet support polygon")
            cols = {"blue": "tab:blue", "green": "tab:green", "red": "tab:red"}
            for contact in CONTACTS:
                p = scen.CONTACTS[contact]
                ax.plot(-p[0], -p[1], "s", color=cols[contact], ms=9)
                supp = scen.support_polygon(robot, home, [p])
                sp = np.vstack([supp, supp[:1]])
                ax.plot(-sp[:, 0], -sp[:, 1], "--", color=cols[contact], lw=0.8)
            for obj, mk in zip(OBJECTS, ("^", "o", "*")):
                p = scen.OBJECTS[obj]
                ax.plot(-p[0], -p[1], mk, color="k", ms=9, label=obj)
            for contact, obj in COMBOS:
                com = np.asarray(tr["paths"][combo_key(contact, obj)]["com"])
                ax.plot(-com[:, 0], -com[:, 1], color=cols[contact], lw=1)
                ax.plot(-com[-1, 0], -com[-1, 1], ".", color=cols[contact])
            ax.set_xlabel("forward [m] (−x of root_link)")
            ax.set_ylabel("left [m] (−y)")
            ax.set_aspect("equal")
            ax.set_title("CoM ground projection (9 combinations), feet polygon,\ncontacts (squares; dashed: polygon with the contact)")
            ax.legend(fontsize=8, loc="lower left")
            fig.tight_layout()
            fig.savefig(out / "icub-contacts-com.png", dpi=100)
            plt.close(fig)
            files.append("icub-contacts-com.png")
            profs = [(case, label, tr["profiles"][case]) for case, label in
                     (("ours", "posture prior"), ("joint_prior", "joint ProMP prior"))
                     if case in tr.get("profiles", {}) and tr["profiles"][case]["t"]]
            if profs:
                fig, axes = plt.subplots(1, len(profs), figsize=(6 * len(profs), 3.5), sharey=True, squeeze=False)
                for ax, (case, label, p) in zip(axes[0], profs):
                    ax.semilogy(p["t"], p["left"], color="tab:blue", label="left contact: tr Σx")
                    ax.semilogy(p["t"], p["right"], color="tab:orange", label="right reach: tr Σx")
                    ax.semilogy(p["t"], p["prior_left"], ":", color="tab:blue", label="prior at left hand: tr J Σq Jᵀ")
                    ax.semilogy(p["t"], p["prior_right"], ":", color="tab:orange", label="prior at right hand")
                    ax.set_xlabel("t [s]")
                    ax.set_title(f"{label}: priority profile ({combo_key(*COMBOS[-1])}, first trial)", fontsize=10)
                    ax.legend(fontsize=8)
                axes[0][0].set_ylabel("variance [(m/s²)²]")
                fig.tight_layout()
                fig.savefig(out / "icub-contacts-priority.png", dpi=100)
                plt.close(fig)
                files.append("icub-contacts-priority.png")
        return files
