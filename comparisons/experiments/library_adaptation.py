"""``library-adaptation`` (Sec. V-E, Table III): adapt a primitive library to an obstacle.

The KUKA iiwa has three library primitives (bottle, peg, button), each an
end-effector ProMP conditioned on its goal (drawn from a 25 cm square) and a
joint-space ProMP; an obstacle the size of a cat's head sits where their
reproductions pass.  An avoidance primitive, demonstrated without the
objects, is combined with each library primitive.  Cases, ten reproductions
each (a new goal per reproduction):

* ``before``: the library primitive alone — its joint ProMP as the prior, its
  end-effector ProMP as the task, combined by the configured solver;
* ``after``: the avoidance ProMP as the prior, the end-effector ProMP as the
  task (the paper's adaptation);
* ``standard``: the same means with ``Σq = I``, ``Σx = λI`` (damped least
  squares); λ from the sweep ``lambdas``, the one with the smallest mean
  final Cartesian error reported (the paper's row), the whole sweep kept;
* ``strict``: the end-effector task as a hard constraint over the avoidance
  prior's mean (null-space projection, identity weighting);
* ``qp_collision``, ``hqp_collision`` (baselines, issue 13): the ``before``
  controller — the library primitive alone — solved by ``qp`` / ``hqp`` with
  every link of the arm kept off the sphere by a distance inequality
  (:class:`tasks.collision.CollisionLimits`, its default 2 cm safety distance,
  not tuned) beside the robot's limits: the standard approach that knows where
  the obstacle is, where ours only has an avoidance primitive;
* ``after_stiff_sc`` (an ablation): ``after`` with the robust-tracking gains
  ``K^SC = (100, 20)`` instead of the ones derived from the movement's time
  scale (:func:`~comparisons.experiments.common.robust_gains`: (25, 10) for
  2 s), to show how much the result depends on that open parameter of Eq. 12;
* ``after_other_shrinkage`` (an ablation): ``after`` with the weight
  covariances shrunk towards their per-dimension blocks instead of their
  diagonal (``ProMP.fit(shrinkage_target=...)``).  Ten demonstrations cannot
  estimate the 45–105-dimensional Σ_w, and how it is regularized decides
  when each task's Σ_u takes over; the experiment was designed with the
  diagonal target and reports the other.

Collision: the signed distance from every link to the obstacle (pybullet),
at every control step; a reproduction avoids the obstacle if it stays
positive.  End-effector error: distance to the goal at the end, cm.  The
scenario is fixed in :mod:`comparisons.demos.iiwa_library`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from functools import lru_cache
from pathlib import Path
from typing import Any, Literal

import numpy as np

import robots
from robots.collision import CollisionScene, Sphere
from tasks import FrameProMPTask, JointProMPPrior
from tasks.collision import CollisionLimits
from wbc.config import SolverConfig
from wbc.controller import WholeBodyController
from wbc.solvers import make_solver

from ..demos import iiwa_library as scen
from ..experiment import Experiment, fmt_ms, mean_std, pyplot
from ..settings import PlantKind, Settings, ShrinkageTarget
from .common import fit_promp, paired_difference, policy, reproduce, robot_limits, settings_key
from .protocol import choose_promp_settings

OBJECTS = ("bottle", "peg", "button")
PAPER = {
    "before": {"bottle": 0.0, "peg": 0.1, "button": 0.3},
    "after": {"bottle": 0.9, "peg": 1.0, "button": 1.0},
    "standard": {"bottle": 1.0, "peg": 1.0, "button": 1.0},
    "after_err": {"bottle": (0.48, 0.23), "peg": (0.67, 0.23), "button": (0.45, 0.51)},
    "standard_err": {"bottle": (12.83, 4.57), "peg": (3.21, 1.45), "button": (2.12, 1.53)},
}
MODEL_KEYS = ("demo_seed", "demos", "n_basis", "shrinkage", "shrinkage_target", "posture_ramp", "promp_rule")


@lru_cache(maxsize=4)
def _models(key: tuple) -> dict[str, Any]:
    """Demonstrations and ProMPs, built once per process from the settings in ``key``."""
    s = dict(key)
    robot = robots.load("kuka_iiwa")
    rng = np.random.default_rng(s["demo_seed"])
    out: dict[str, Any] = {"robot": robot, "library": {}, "chosen": {}}

    def fit(name: str, times: Sequence[np.ndarray], values: Sequence[np.ndarray]) -> Any:
        if s["promp_rule"] == "p1":  # docs/protocol.md, rule P1: on these training demonstrations only
            sel = choose_promp_settings(times, values)
            score = next(mean for cand, mean, _ in sel.scores if cand == sel.best)
            out["chosen"][name] = {**sel.best, "held_out_nats": score, "rule": sel.rule}
            b = sel.best
            return fit_promp(times, values, b["n_basis"], b["shrinkage"], b["shrinkage_target"])
        out["chosen"][name] = {"n_basis": s["n_basis"], "shrinkage": s["shrinkage"],
                               "shrinkage_target": s["shrinkage_target"], "rule": "fixed in the settings"}
        return fit_promp(times, values, s["n_basis"], s["shrinkage"], s["shrinkage_target"])

    for obj in OBJECTS:
        demos = scen.library_demos(robot, obj, s["demos"], rng, posture_ramp=s["posture_ramp"])
        out["library"][obj] = {"joint": fit(f"{obj}/joint", demos.times, demos.channels["q"]),
                               "ee": fit(f"{obj}/ee", demos.times, demos.channels["ee"])}
    av = scen.avoidance_demos(robot, s["demos"], rng, posture_ramp=s["posture_ramp"])
    out["avoid"] = fit("avoid/joint", av.times, av.channels["q"])
    return out


@dataclass(frozen=True)
class LibrarySettings(Settings):
    """``library-adaptation``: ``trials`` reproductions per primitive; ``demos`` demonstrations per primitive
    (drawn with ``demo_seed``), ``n_basis`` basis functions per dimension, Σ_w shrunk by ``shrinkage``
    towards ``shrinkage_target``; ``plant`` at ``dt`` s, robust tracking (Eq. 10–12) if ``robust``;
    ``lambdas``: the damped least-squares sweep; ``goal_std`` (m): the conditioning σ on the goal; a path
    point every ``record_every`` steps; ``posture_ramp``: see :mod:`comparisons.demos.iiwa_library`;
    ``ablation_*``: the two ablation cases; ``promp_rule``: ``"fixed"`` fits every primitive with ``n_basis``,
    ``shrinkage`` and ``shrinkage_target``, ``"p1"`` chooses them per primitive by rule P1 of docs/protocol.md
    (held-out likelihood over the training demonstrations; the blocks ablation is then skipped);
    ``baseline_collision``: the ``qp_collision`` and ``hqp_collision`` cases."""

    demos: int = 10
    n_basis: int = 15
    dt: float = 0.001
    plant: PlantKind = "bullet"
    robust: bool = True
    lambdas: tuple[float, ...] = (1e-3, 3e-3, 1e-2, 3e-2, 0.1, 0.3, 1.0, 3.0, 10.0, 30.0, 100.0)
    goal_std: float = 1e-3
    demo_seed: int = 7
    record_every: int = 20
    shrinkage: float = 0.5
    shrinkage_target: ShrinkageTarget = "diagonal"
    posture_ramp: bool = True
    ablation_stiff_sc: bool = True
    ablation_blocks: bool = True
    promp_rule: Literal["fixed", "p1"] = "fixed"
    baseline_collision: bool = True

    positive = ("demos", "n_basis", "dt", "lambdas", "goal_std", "record_every")


FULL = LibrarySettings(trials=10)
SMOKE = replace(FULL, trials=1, dt=0.005, plant="kinematic", lambdas=(1e-2, 1.0), record_every=10,
                ablation_stiff_sc=False, ablation_blocks=False)


class LibraryAdaptation(Experiment):
    name = "library-adaptation"
    section = "Sec. V-E, Table III"
    summary = "iiwa: adapt a 3-primitive library to an obstacle by prioritizing an avoidance primitive"
    seeds_by = "demo_seed"

    def settings(self, smoke: bool) -> LibrarySettings:
        return SMOKE if smoke else FULL

    def n_trials(self, settings: LibrarySettings) -> int:
        return len(OBJECTS) * settings.trials

    # ------------------------------------------------------------------ trial
    def trial(self, index: int, seed: int, settings: LibrarySettings, solver: SolverConfig) -> dict[str, Any]:
        obj = OBJECTS[index // settings.trials]
        m = _models(settings_key(settings, MODEL_KEYS))
        robot = m["robot"]
        rng = np.random.default_rng(seed)
        goal = scen.sample_goal(obj, rng)
        dt, robust = settings.dt, settings.robust
        ee_promp = m["library"][obj]["ee"]
        T = ee_promp.duration
        ee_cond = ee_promp.condition(T, goal, (settings.goal_std ** 2) * np.eye(3))
        ee_policy = policy(ee_cond, dt, robust)
        lib_prior = JointProMPPrior(policy(m["library"][obj]["joint"], dt, robust), name="library_joint")
        avoid_prior = JointProMPPrior(policy(m["avoid"], dt, robust), name="avoid_joint")
        ee_task = FrameProMPTask(robot, "ee", ee_policy, coords="xyz", name="ee")

        def run(prior, solv, probe=None, task=ee_task, limits=robot_limits(settings)):
            r = reproduce(WholeBodyController(robot, prior, [task], solv, limits=limits), settings.plant, dt, scen.HOME_Q, T,
                          ["ee"], every=settings.record_every,
                          obstacle=(scen.OBSTACLE_CENTER, scen.OBSTACLE_RADIUS), probe=probe)
            err = float(np.linalg.norm(r.frames["ee"][-1] - goal))
            return r, {"ok": r.ok, "reason": r.reason, "avoided": bool(r.ok and r.min_distance > 0.0),
                       "min_distance_cm": 100 * r.min_distance, "ee_error_cm": 100 * err}

        profile: dict[str, list[float]] = {"t": [], "task_var": [], "prior_var": []}

        def probe(t, step):
            c = step.constraints[0]
            profile["t"].append(t)
            profile["task_var"].append(float(np.trace(c.cov)))
            profile["prior_var"].append(float(np.trace(c.A @ step.prior.cov @ c.A.T)))

        ours = solver.make()
        cases: dict[str, Any] = {}
        r_before, cases["before"] = run(lib_prior, ours)
        r_after, cases["after"] = run(avoid_prior, ours, probe)
        _, cases["strict"] = run(avoid_prior, make_solver("strict"))
        if settings.ablation_stiff_sc:
            stiff = JointProMPPrior(policy(m["avoid"], dt, robust, (100.0, 20.0)), name="avoid_joint")
            ee_stiff = FrameProMPTask(robot, "ee", policy(ee_cond, dt, robust, (100.0, 20.0)), coords="xyz", name="ee")
            _, cases["after_stiff_sc"] = run(stiff, ours, task=ee_stiff)
        if settings.ablation_blocks and settings.promp_rule == "fixed":
            other = "blocks" if settings.shrinkage_target == "diagonal" else "diagonal"
            mb = _models(settings_key(replace(settings, shrinkage_target=other), MODEL_KEYS))
            eb = mb["library"][obj]["ee"]
            eb_task = FrameProMPTask(robot, "ee", policy(eb.condition(eb.duration, goal, (settings.goal_std ** 2) * np.eye(3)),
                                                         dt, robust), coords="xyz", name="ee")
            _, cases["after_other_shrinkage"] = run(JointProMPPrior(policy(mb["avoid"], dt, robust), name="avoid_joint"),
                                                    ours, task=eb_task)
        if settings.baseline_collision:  # the library primitive under a QP / HQP with every link kept off the sphere
            scene = CollisionScene(robot, [Sphere(scen.OBSTACLE_CENTER, scen.OBSTACLE_RADIUS)])
            lims = [x for x in (robot_limits(settings), CollisionLimits(scene)) if x is not None]
            for name in ("qp", "hqp"):
                _, cases[f"{name}_collision"] = run(lib_prior, make_solver(name), limits=lims)
        cases["standard"] = {}
        for lam in settings.lambdas:
            _, cases["standard"][repr(float(lam))] = run(avoid_prior, make_solver("damped", lam=float(lam)))
        out = {"object": obj, "goal": goal.tolist(), "cases": cases, "promp_settings": m["chosen"]}
        if index % settings.trials == 0:  # paths and the priority profile of the first reproduction
            out["paths"] = {"before": r_before.frames["ee"].tolist(), "after": r_after.frames["ee"].tolist()}
            out["profile"] = profile
        return out

    # -------------------------------------------------------------- summaries
    def summarize(self, trials: Sequence[dict[str, Any]], settings: LibrarySettings) -> dict[str, Any]:
        figs: dict[str, Any] = {}
        for obj in OBJECTS:
            ts = [t for t in trials if t["object"] == obj]
            if not ts:
                continue

            def row(cases: list[dict[str, Any]], with_error: bool = True) -> dict[str, Any]:
                r: dict[str, Any] = {"avoidance_rate": float(np.mean([c["avoided"] for c in cases])),
                                     "failed": int(sum(not c["ok"] for c in cases)),
                                     "min_distance_cm": mean_std([c["min_distance_cm"] for c in cases])}
                if with_error:
                    r["ee_error_cm"] = mean_std([c["ee_error_cm"] for c in cases])
                    r["within_1cm"] = int(sum(bool(c["ok"]) and c["ee_error_cm"] < 1.0 for c in cases))
                return r

            sweep = {lam: row([t["cases"]["standard"][lam] for t in ts]) for lam in ts[0]["cases"]["standard"]}
            best = min(sweep, key=lambda lam: sweep[lam]["ee_error_cm"]["mean"])
            avoiding = [lam for lam in sweep if sweep[lam]["avoidance_rate"] >= 1.0]
            best_avoiding = min(avoiding, key=lambda lam: sweep[lam]["ee_error_cm"]["mean"]) if avoiding else None
            figs[obj] = {
                "before": row([t["cases"]["before"] for t in ts], with_error=False),
                "after": row([t["cases"]["after"] for t in ts]),
                "standard": {**sweep[best], "lam": float(best)},
                "standard_avoiding": ({**sweep[best_avoiding], "lam": float(best_avoiding)} if best_avoiding is not None
                                      else {"avoidance_rate": 0.0, "lam": None}),
                "strict": row([t["cases"]["strict"] for t in ts]),
                **{k: row([t["cases"][k] for t in ts]) for k in ("after_stiff_sc", "after_other_shrinkage",
                                                                   "qp_collision", "hqp_collision")
                   if k in ts[0]["cases"]},
                "standard_sweep": {lam: v for lam, v in sweep.items()},
            }
            figs[obj]["before"]["ee_error_cm"] = mean_std([t["cases"]["before"]["ee_error_cm"] for t in ts])
        figs["paired"] = self._paired(trials)
        if trials and "promp_settings" in trials[0]:
            figs["promp_settings"] = trials[0]["promp_settings"]
        return figs

    def report(self, figures: Mapping[str, Any], settings: LibrarySettings, solver: SolverConfig) -> str:
        objs = [o for o in OBJECTS if o in figures]
        lines = ["# library-adaptation (Sec. V-E, Table III)", "",
                 f"KUKA iiwa, {settings.trials} reproductions per primitive, {settings.demos} demonstrations "
                 f"per primitive, plant `{settings.plant}` at dt = {settings.dt} s, robust tracking "
                 f"{'on' if settings.robust else 'off'}; before/after rows solved by "
                 f"`{solver.as_dict()}`.", "",
                 "## Obstacle avoidance rate (ours | paper)", "",
                 "| case | " + " | ".join(objs) + " |", "|---|" + "---|" * len(objs)]
        cases = [("before", "Before adaptation"), ("after", "After adaptation"),
                 ("standard", "Std. approaches (damped, best λ)"), ("strict", "Strict hierarchy"),
                 ("qp_collision", "QP, library primitive + distance inequality (baseline)"),
                 ("hqp_collision", "HQP, library primitive + distance inequality (baseline)"),
                 ("after_stiff_sc", "After, K^SC = (100, 20) (ablation)"),
                 ("after_other_shrinkage", "After, Σ_w shrunk to per-joint blocks (ablation)")]
        for case, label in cases:
            if case not in figures[objs[0]]:
                continue
            cells = []
            for o in objs:
                paper = PAPER.get(case, {}).get(o)
                cells.append(f"{figures[o][case]['avoidance_rate']:.1f}" + (f" | {paper:.1f}" if paper is not None else " | –"))
            lines.append(f"| {label} | " + " | ".join(c.replace(" | ", " (") + (")" if "(" not in c else ")") for c in cells) + " |")
        lines += self._protocol(figures.get("promp_settings"))
        paired = figures.get("paired") or {}
        if paired:
            lines += ["", "## Paired on the same goals: final error minus ours (`after`), cm", "",
                      "Rule P3 (docs/protocol.md): bootstrap over the reproductions of this run's one demonstration "
                      "set; a claim only where the interval excludes zero. Only the error is compared: `before` and "
                      "`strict` meet the obstacle (the avoidance table above).", "",
                      "| case | mean | 95 % interval | median | n (failed runs dropped) | verdict |",
                      "|---|---|---|---|---|---|"]
            for key, d in paired.items():
                ci = d["ci95"]
                lines.append(f"| {key.removesuffix('_minus_after_ee_error_cm')} | {d['mean']:+.2f} | "
                             f"[{ci[0]:+.2f}, {ci[1]:+.2f}] | {d['median']:+.2f} | {d['n']} ({d['dropped']}) | "
                             f"{d['verdict']} than ours |"
                             .replace("not distinguishable than ours", "not distinguishable from ours"))
        lines += ["", "## Final end-effector error, cm (mean ± std; paper in brackets)", "",
                  "| case | " + " | ".join(objs) + " |", "|---|" + "---|" * len(objs)]
        for case, label, pk in [("after", "After adaptation", "after_err"), ("standard", "Std. approaches", "standard_err"),
                                ("strict", "Strict hierarchy", None), ("before", "Before adaptation", None),
                                ("qp_collision", "QP + distance inequality", None),
                                ("hqp_collision", "HQP + distance inequality", None),
                                ("after_stiff_sc", "After, K^SC = (100, 20)", None),
                                ("after_other_shrinkage", "After, Σ_w shrunk to blocks", None)]:
            if case not in figures[objs[0]]:
                continue
            cells = []
            for o in objs:
                s = fmt_ms(figures[o][case]["ee_error_cm"])
                if pk:
                    pm, ps = PAPER[pk][o]
                    s += f" ({pm:.2f} ± {ps:.2f})"
                cells.append(s)
            lines.append(f"| {label} | " + " | ".join(cells) + " |")
        within = [c for c in ("after", "qp_collision", "hqp_collision", "strict", "standard")
                  if "within_1cm" in figures[objs[0]].get(c, {})]
        if within:
            lines += ["", "Reproductions that completed and ended within 1 cm of their goal: " + "; ".join(
                f"{c} " + "/".join(str(figures[o][c]["within_1cm"]) for o in objs) for c in within)
                + f" (of {settings.trials} per primitive)"]
        lines += ["", "λ of the standard row (smallest mean final error in the sweep): " +
                  ", ".join(f"{o}: {figures[o]['standard']['lam']:g}" for o in objs), "",
                  "The paper's standard row avoids the obstacle in every case, so its λ was presumably the best "
                  "among those that avoid; that row here (smallest mean final error among the λ with avoidance "
                  "rate 1.0): " + ", ".join(
                      f"{o}: λ = {figures[o]['standard_avoiding']['lam']:g}, "
                      f"{fmt_ms(figures[o]['standard_avoiding']['ee_error_cm'])} cm"
                      if figures[o]["standard_avoiding"]["lam"] is not None else f"{o}: no λ of the sweep avoids"
                      for o in objs), "",
                  "## The λ sweep (damped least squares): avoidance rate / error cm", "",
                  "| λ | " + " | ".join(objs) + " |", "|---|" + "---|" * len(objs)]
        for lam in figures[objs[0]]["standard_sweep"]:
            cells = [f"{figures[o]['standard_sweep'][lam]['avoidance_rate']:.1f} / "
                     f"{figures[o]['standard_sweep'][lam]['ee_error_cm']['mean']:.2f}" for o in objs]
            lines.append(f"| {float(lam):g} | " + " | ".join(cells) + " |")
        failed = {o: {c: r["failed"] for c, r in figures[o].items() if isinstance(r, dict) and "failed" in r}
                  for o in objs}
        if any(v for d in failed.values() for v in d.values()):
            lines += ["", f"Rollouts stopped by a fault (counted as not avoided): {failed}"]
        lines += ["", "## Against the paper", ""] + self._discussion(figures, objs)
        return "\n".join(lines)

    @staticmethod
    def _paired(trials: Sequence[dict[str, Any]]) -> dict[str, Any]:
        """Rule P3's paired comparisons of the final error (cm) against ``after``, over every reproduction of
        this run (one demonstration set: one group), the same goals in the same order."""
        out: dict[str, Any] = {}
        for case in ("qp_collision", "hqp_collision", "strict", "before"):
            if trials and case in trials[0]["cases"]:
                both = [t for t in trials if t["cases"][case]["ok"] and t["cases"]["after"]["ok"]]  # a failed run has no error to pair
                a = [[t["cases"][case]["ee_error_cm"] for t in both]]
                b = [[t["cases"]["after"]["ee_error_cm"] for t in both]]
                out[f"{case}_minus_after_ee_error_cm"] = {**paired_difference(a, b), "dropped": len(trials) - len(both)}
        return out

    @staticmethod
    def _protocol(chosen: Mapping[str, Any] | None) -> list[str]:
        """The ProMP settings each primitive was fitted with, and the rule that set them (docs/protocol.md)."""
        if not chosen:
            return []
        lines = ["", "## Protocol: each primitive's ProMP settings", "",
                 "| primitive | basis functions | shrinkage ρ | target | rule |", "|---|---|---|---|---|"]
        for name, c in chosen.items():
            rule = c["rule"] + (f"; held-out {c['held_out_nats']:.1f} nats" if "held_out_nats" in c else "")
            lines.append(f"| {name} | {c['n_basis']} | {c['shrinkage']:g} | {c['shrinkage_target']} | {rule} |")
        return lines

    @staticmethod
    def _discussion(figures: Mapping[str, Any], objs: Sequence[str]) -> list[str]:
        """What agrees with Table III and what does not, from the figures (nothing here is a constant)."""
        f = figures
        out = []
        after = [f[o]["after"]["avoidance_rate"] for o in objs]
        before = [f[o]["before"]["avoidance_rate"] for o in objs]
        err = [f[o]["after"]["ee_error_cm"]["mean"] for o in objs]
        paper_err = [PAPER["after_err"][o][0] for o in objs]
        out.append(f"* After adaptation the obstacle is avoided in {min(after):.0%}–{max(after):.0%} of the "
                   f"reproductions (paper 90–100 %) and the goal reached to {min(err):.2f}–{max(err):.2f} cm "
                   f"(paper {min(paper_err):.2f}–{max(paper_err):.2f} cm).")
        out.append(f"* Before adaptation {max(before):.0%} avoid at most (paper 0–30 %): the obstacle sits where the "
                   "library's mean path passes, so every reproduction of ours meets it (the paper's, we assume, was "
                   "placed by hand where real reproductions went).")
        std = [f[o]["standard"] for o in objs]
        if all(r["avoidance_rate"] < 1.0 for r in std):
            out.append("* The standard approaches with λ chosen for the smallest final error (the issue's definition) "
                       f"reach the goal to {min(r['ee_error_cm']['mean'] for r in std):.2f}–"
                       f"{max(r['ee_error_cm']['mean'] for r in std):.2f} cm but avoid the obstacle in "
                       f"{max(r['avoidance_rate'] for r in std):.0%} of the reproductions at most, where the paper's row "
                       "avoids in all: that row's λ was presumably chosen among those that avoid.")
        av = [f[o]["standard_avoiding"] for o in objs]
        if all(r["lam"] is not None for r in av):
            e = [r["ee_error_cm"]["mean"] for r in av]
            pe = [PAPER["standard_err"][o][0] for o in objs]
            out.append(f"* Among the λ that avoid, the best leaves {min(e):.1f}–{max(e):.1f} cm (paper "
                       f"{min(pe):.1f}–{max(pe):.1f} cm): no fixed λ both avoids and reaches, the paper's conclusion; "
                       "ours are larger, we believe because our obstacle lies on the mean path itself.")
        strict = [f[o]["strict"]["avoidance_rate"] for o in objs]
        out.append(f"* The strict hierarchy (end effector exact, the avoidance prior in its null space) avoids in "
                   f"{max(strict):.0%} at most: a 3-D task on a 7-DoF arm leaves the avoidance too little room.")
        if "after_stiff_sc" in f[objs[0]]:
            st = [f[o]["after_stiff_sc"]["avoidance_rate"] for o in objs]
            out.append(f"* Sensitivity to the open gains of Eq. 12: with K^SC = (100, 20) instead of (25, 10) the "
                       f"adapted primitives avoid in {min(st):.0%}–{max(st):.0%}: a stiff return to a task's "
                       "distribution fights the prioritization whenever the state leaves it on purpose.")
        if "after_other_shrinkage" in f[objs[0]]:
            sb = [f[o]["after_other_shrinkage"]["ee_error_cm"]["mean"] for o in objs]
            out.append(f"* Sensitivity to how Σ_w is regularized: shrunk to per-joint blocks instead of the diagonal, "
                       f"the final error grows to {min(sb):.1f}–{max(sb):.1f} cm (the task's Σ_u takes over later, "
                       "see the priority figure): ten demonstrations do not pin the 105-dimensional Σ_w down.")
        return out

    def plots(self, figures, trials, settings, out: Path) -> list[str]:
        plt = pyplot()

        files = []
        fig, axes = plt.subplots(1, 3, figsize=(13, 4))
        for ax, obj in zip(axes, OBJECTS):
            tr = next((t for t in trials if t["object"] == obj and "paths" in t), None)
            if tr is None:
                continue
            for case, col in [("before", "tab:gray"), ("after", "tab:blue")]:
                p = np.asarray(tr["paths"][case])
                ax.plot(p[:, 0], p[:, 2], color=col, label=case)
            circ = plt.Circle((scen.OBSTACLE_CENTER[0], scen.OBSTACLE_CENTER[2]), scen.OBSTACLE_RADIUS, color="tab:red", alpha=0.4)
            ax.add_patch(circ)
            ax.plot(tr["goal"][0], tr["goal"][2], "k*", ms=10)
            ax.set_title(obj)
            ax.set_xlabel("x [m]")
            ax.set_ylabel("z [m]")
            ax.set_aspect("equal")
            ax.legend()
        fig.tight_layout()
        fig.savefig(out / "library-adaptation-paths.png", dpi=100)
        plt.close(fig)
        files.append("library-adaptation-paths.png")
        tr = next((t for t in trials if "profile" in t), None)
        if tr is not None and tr["profile"]["t"]:
            fig, ax = plt.subplots(figsize=(6, 3.5))
            p = tr["profile"]
            ax.semilogy(p["t"], p["task_var"], label="end-effector task: tr Σx")
            ax.semilogy(p["t"], p["prior_var"], label="avoidance prior in task space: tr J Σq Jᵀ")
            ax.set_xlabel("t [s]")
            ax.set_ylabel("variance [(m/s²)²]")
            ax.set_title(f"priority profile ({tr['object']}): lower variance wins")
            ax.legend()
            fig.tight_layout()
            fig.savefig(out / "library-adaptation-priority.png", dpi=100)
            plt.close(fig)
            files.append("library-adaptation-priority.png")
        return files
