"""``data-efficiency`` (Sec. V-C, Fig. 6–7): one primitive per end-effector task instead of one per combination.

The 13-DoF two-arm planar robot: each end-effector reaches one of its three
targets — left (−4, 1), (−4, 4), (−2, 6), right mirrored — at t_end = 1 s,
the hip held at (0, 2.5); nine combinations
(:mod:`comparisons.demos.planar_two_arm`).  A trial draws ``max(demos)``
noisy demonstrations per combination; for each value ``n`` of the sweep the
first ``n`` of them (nested subsets) are the training data of

* ``baseline`` (the paper's): one joint-space ProMP per combination, from that
  combination's ``n`` demonstrations, reproduced by its own controller
  (the ProMP as the prior, no task, so no solver is involved: it runs through
  ``bayes``, which returns the prior unchanged, whatever ``--solver`` says);
* ``baseline_tasks`` (an extra control): per combination, the same machinery
  as ours — joint ProMP prior, hip and both end-effector ProMP tasks,
  combined by the configured solver — but every primitive learned from that
  combination's ``n`` demonstrations only.  It separates the effect of the
  data (what the paper claims) from that of the representation;
* ``ours``: one end-effector ProMP per (end-effector, target) task, learned
  from every demonstration in which that end-effector reaches that target
  (3n), a hip ProMP and a joint-space ProMP prior learned from all 9n
  demonstrations; for each combination, the prior and the tasks
  [hip, left, right] combined by the configured solver (the task order is
  the priority order of the ``strict``/``hqp`` backends).

All ProMPs: ``n_basis`` = 10 basis functions, robust tracking (Eq. 10–12)
with ``K^SC`` from the 1 s time scale.  ``Σ_w`` is shrunk half-way to its
diagonal (:func:`~comparisons.experiments.common.fit_promp`) only for the
joint ProMPs used as *priors* under tasks (ours, ``baseline_tasks``):
without it the 9n-demonstration prior of ours pins the arms against the tasks.
The primitives that are
*tracked* — the baseline's joint ProMP, the end-effector and hip ProMPs —
are the plain fit: with shrinkage the exact gains amplify the robot's small
start offset from the ProMP's mean state at t = 0 (the basis fit of
demonstrations that all start at rest at home: a few mrad, and a nonzero
mean velocity).  So every tracked primitive, the baseline's included, gets
its best setting (the measurements behind both choices: docs/experiments.md,
"Why a setting is what it is").  With one demonstration
``ProMP.fit`` uses its prior for ``Σ_w`` (expected, silenced).
Reproduction: from rest at the start posture, the kinematic plant (exact
integration of the commanded q̈) at ``dt`` = 10 ms (a speed choice for
9 combinations × 3 methods × 5 sizes × 10 trials = 1350 rollouts).  Smoke size: one trial, 1 and 2
demonstrations, 20 ms, no ``baseline_tasks``.

Metric (Fig. 7): the negative squared deviation of each end-effector from its
true target at t = 1 s, averaged over both end-effectors and the nine
combinations, in m²; mean ± std over the trials.  ``model`` figures are the
same for the learned mean itself (joint ProMP mean through forward
kinematics, or the end-effector ProMP mean) — what a perfect reproduction
would score, i.e. the part of the error that is the data's.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

import robots
from tasks import FrameProMPTask, JointProMPPrior
from wbc.config import SolverConfig
from wbc.controller import WholeBodyController
from wbc.solvers import make_solver

from ..demos import planar_two_arm as scen
from ..demos.format import DemoSet
from ..experiment import Experiment, fmt_ms, mean_std, pyplot
from ..settings import PlantKind, Settings
from .common import fit_promp, policy, reproduce, robot_limits

METHODS = ("ours", "baseline", "baseline_tasks")
LABELS = {"ours": "ours (one ProMP per end-effector task, prioritized)",
          "baseline": "baseline (one joint ProMP per combination)",
          "baseline_tasks": "per-combination tasks (same controller as ours, per-combination data)"}
EES = ("left_ee", "right_ee")


@lru_cache(maxsize=1)
def _robot() -> Any:
    return robots.load("planar_two_arm")


def _targets(combo: tuple[str, str]) -> dict[str, np.ndarray]:
    return {"left_ee": scen.LEFT_TARGETS[combo[0]], "right_ee": scen.RIGHT_TARGETS[combo[1]]}


def _merge(sets: Sequence[DemoSet], name: str) -> DemoSet:
    return DemoSet(name, [t for d in sets for t in d.times],
                   {ch: [a for d in sets for a in d.channels[ch]] for ch in sets[0].channels}, {})


def _neg_sq(final: Mapping[str, np.ndarray], combo: tuple[str, str]) -> float:
    tg = _targets(combo)
    return -float(np.mean([np.sum((np.asarray(final[f])[:2] - tg[f]) ** 2) for f in EES]))


def _score_model(r: dict[str, Any], model_final: Mapping[str, np.ndarray], combo: tuple[str, str]) -> None:
    """The learned mean's own score, and how far the reproduction ended from it (RMS over both EEs, cm)."""
    r["model_neg_sq_dev"] = _neg_sq(model_final, combo)
    r["tracking_cm"] = 100 * float(np.sqrt(np.mean(
        [np.sum((np.asarray(r["final"][f]) - np.asarray(model_final[f])[:2]) ** 2) for f in EES])))


@dataclass(frozen=True)
class DataEfficiencySettings(Settings):
    """``data-efficiency``: ``trials`` independent demonstration draws; ``demos``: the sweep of
    demonstrations per combination; ``n_basis`` basis functions; Σ_w shrinkage of the joint priors
    (``shrinkage_prior``), the baseline's primitives (``shrinkage_primitive``) and the task ProMPs
    (``shrinkage_task``); ``plant`` at ``dt`` s, robust tracking if ``robust``; demonstrations recorded
    every ``record_dt`` s from an IK loop at ``ik_dt`` s; ``task_baseline``: run ``baseline_tasks``."""

    n_basis: int = 10
    shrinkage_prior: float = 0.5
    shrinkage_primitive: float = 0.0
    shrinkage_task: float = 0.0
    robust: bool = True
    plant: PlantKind = "kinematic"
    record_dt: float = 0.01
    ik_dt: float = 0.01
    task_baseline: bool = True
    demos: tuple[int, ...] = (1, 2, 3, 5, 10)
    dt: float = 0.01

    positive = ("n_basis", "record_dt", "ik_dt", "demos", "dt")


FULL = DataEfficiencySettings(trials=10)
SMOKE = replace(FULL, trials=1, demos=(1, 2), dt=0.02, record_dt=0.02, ik_dt=0.02, task_baseline=False)


class DataEfficiency(Experiment):
    name = "data-efficiency"
    section = "Sec. V-C, Fig. 6–7"
    summary = "two-arm planar robot: per-end-effector primitives (prioritized) vs one primitive per task combination"
    seeds_by = "trials"

    def settings(self, smoke: bool) -> DataEfficiencySettings:
        return SMOKE if smoke else FULL

    # ------------------------------------------------------------------ trial
    def trial(self, index: int, seed: int, settings: DataEfficiencySettings, solver: SolverConfig) -> dict[str, Any]:
        s = settings
        robot = _robot()
        rng = np.random.default_rng(seed)
        sizes = [int(n) for n in s.demos]
        pool = {c: scen.reaching_demos(robot, c[0], c[1], max(sizes), rng, record_dt=s.record_dt,
                                       sub_dt=s.ik_dt) for c in scen.COMBINATIONS}
        dt, robust, nb = s.dt, s.robust, s.n_basis
        rho = {k: getattr(s, f"shrinkage_{k}") for k in ("prior", "primitive", "task")}
        T = scen.REACH_DURATION
        methods = [m for m in METHODS if m != "baseline_tasks" or s.task_baseline]
        out: dict[str, Any] = {"sizes": {}}

        def fit(d: DemoSet, ch: str, kind: str = "task"):
            return fit_promp(d.times, d.channels[ch], nb, rho[kind])

        def run(prior, tasks, combo, solv=None) -> dict[str, Any]:
            ctrl = WholeBodyController(robot, prior, tasks, solver.make() if solv is None else solv,
                                       limits=robot_limits(s))
            r = reproduce(ctrl, s.plant, dt, scen.HOME_Q, T, list(EES),
                          every=max(1, int(round(s.record_dt / dt))))
            final = {f: r.frames[f][-1] for f in EES}
            return {"ok": r.ok, "reason": r.reason, "neg_sq_dev": _neg_sq(final, combo),
                    "final": {f: final[f][:2].tolist() for f in EES}, "q_final": r.q[-1].tolist()}

        for n in sizes:
            train = {c: pool[c].subset(list(range(n))) for c in scen.COMBINATIONS}
            res: dict[str, dict[str, Any]] = {m: {} for m in methods}
            # ours: per end-effector task from all demonstrations of that task; prior and hip from all
            everything = _merge(list(train.values()), "all")
            prior_all = JointProMPPrior(policy(fit(everything, "q", "prior"), dt, robust), name="joint")
            hip_all = FrameProMPTask(robot, "hip", policy(fit(everything, "hip"), dt, robust), coords="xy", name="hip")
            ee_promps = {}
            for f, names, side in (("left_ee", scen.LEFT_TARGETS, 0), ("right_ee", scen.RIGHT_TARGETS, 1)):
                for tname in names:
                    ee_promps[(f, tname)] = fit(_merge([train[c] for c in scen.COMBINATIONS if c[side] == tname], tname), f)
            ee_tasks = {k: FrameProMPTask(robot, k[0], policy(p, dt, robust), coords="xy", name=k[0])
                        for k, p in ee_promps.items()}
            for c in scen.COMBINATIONS:
                r = run(prior_all, [hip_all, ee_tasks[("left_ee", c[0])], ee_tasks[("right_ee", c[1])]], c)
                _score_model(r, {"left_ee": ee_promps[("left_ee", c[0])].mean(T),
                                 "right_ee": ee_promps[("right_ee", c[1])].mean(T)}, c)
                res["ours"]["-".join(c)] = r
                # the baselines: everything from this combination's n demonstrations
                jp = fit(train[c], "q", "primitive")
                # no task: the command is the ProMP controller's own (the prior's mean), whatever the backend;
                # "bayes" returns it as is (the qp backend needs Σq⁻¹, singular for a few-demonstration ProMP)
                r = run(JointProMPPrior(policy(jp, dt, robust), name="joint"), [], c, make_solver("bayes"))
                qT = jp.mean(T)[: robot.nv]
                _score_model(r, {f: robot.frame_position(qT, f) for f in EES}, c)
                res["baseline"]["-".join(c)] = r
                if "baseline_tasks" in res:
                    pl, pr, ph = fit(train[c], "left_ee"), fit(train[c], "right_ee"), fit(train[c], "hip")
                    tasks = [FrameProMPTask(robot, "hip", policy(ph, dt, robust), coords="xy", name="hip"),
                             FrameProMPTask(robot, "left_ee", policy(pl, dt, robust), coords="xy", name="left_ee"),
                             FrameProMPTask(robot, "right_ee", policy(pr, dt, robust), coords="xy", name="right_ee")]
                    prior_c = JointProMPPrior(policy(fit(train[c], "q", "prior"), dt, robust), name="joint")
                    r = run(prior_c, tasks, c)
                    _score_model(r, {"left_ee": pl.mean(T), "right_ee": pr.mean(T)}, c)
                    res["baseline_tasks"]["-".join(c)] = r
            out["sizes"][str(n)] = {
                m: {"neg_sq_dev": float(np.mean([v["neg_sq_dev"] for v in res[m].values()])),
                    "model_neg_sq_dev": float(np.mean([v["model_neg_sq_dev"] for v in res[m].values()])),
                    "tracking_cm": float(np.mean([v["tracking_cm"] for v in res[m].values()])),
                    "failed": int(sum(not v["ok"] for v in res[m].values())),
                    "per_combination": {k: v["neg_sq_dev"] for k, v in res[m].items()},
                    **({"final": {k: v["final"] for k, v in res[m].items()},
                        "q_final": {k: v["q_final"] for k, v in res[m].items()}} if index == 0 else {})}
                for m in methods}
        return out

    # -------------------------------------------------------------- summaries
    def summarize(self, trials: Sequence[dict[str, Any]], settings: DataEfficiencySettings) -> dict[str, Any]:
        sizes = [str(int(n)) for n in settings.demos]
        methods = list(trials[0]["sizes"][sizes[0]]) if trials else []
        figs: dict[str, Any] = {"sizes": [int(n) for n in sizes], "methods": methods, "by_size": {}}
        for n in sizes:
            row: dict[str, Any] = {}
            for m in methods:
                vals = [t["sizes"][n][m]["neg_sq_dev"] for t in trials]
                row[m] = {"neg_sq_dev": mean_std(vals),
                          "model_neg_sq_dev": mean_std([t["sizes"][n][m]["model_neg_sq_dev"] for t in trials]),
                          "tracking_cm": mean_std([t["sizes"][n][m]["tracking_cm"] for t in trials]),
                          "failed": int(sum(t["sizes"][n][m]["failed"] for t in trials))}
            for m in methods:
                if m != "ours":
                    wins = [t["sizes"][n]["ours"]["neg_sq_dev"] >= t["sizes"][n][m]["neg_sq_dev"] for t in trials]
                    row[f"ours_ge_{m}_fraction"] = float(np.mean(wins))
            figs["by_size"][n] = row
        if "baseline" in methods:
            gaps = [figs["by_size"][n]["ours"]["neg_sq_dev"]["mean"] - figs["by_size"][n]["baseline"]["neg_sq_dev"]["mean"]
                    for n in sizes]
            figs["gap_ours_minus_baseline"] = dict(zip(sizes, gaps))
            figs["ours_ge_baseline_on_average"] = bool(np.mean(gaps) >= 0)
        return figs

    def report(self, figures: Mapping[str, Any], settings: DataEfficiencySettings, solver: SolverConfig) -> str:
        s = settings
        methods = figures["methods"]
        lines = ["# data-efficiency (Sec. V-C, Fig. 6-7)", "",
                 f"Two-arm planar robot, 9 target combinations, {s.trials} trials (independent demonstration "
                 f"draws) per size; {s.n_basis} basis functions, Σ_w shrinkage {s.shrinkage_prior} (joint priors) / "
                 f"{s.shrinkage_primitive} (the baseline's joint primitives) / {s.shrinkage_task} (task ProMPs), "
                 f"plant "
                 f"`{s.plant}` at dt = {s.dt} s, robust tracking {'on' if s.robust else 'off'}; "
                 f"teacher's end-point error σ = {scen.GOAL_STD} m per axis.", "",
                 "Negative squared end-point deviation at t = 1 s, averaged over both end-effectors and the nine "
                 "combinations (m², mean ± std over trials; closer to 0 is better). The paper gives this only as a "
                 "plot (Fig. 7): ours above the baseline, the gap largest with few demonstrations.", "",
                 "| demos per combination | " + " | ".join(LABELS[m] for m in methods) + " | ours ≥ baseline (trials) |",
                 "|---|" + "---|" * len(methods) + "---|"]
        for n in map(str, figures["sizes"]):
            row = figures["by_size"][n]
            cells = [f"{row[m]['neg_sq_dev']['mean']:.4f} ± {row[m]['neg_sq_dev']['std']:.4f}" for m in methods]
            frac = row.get("ours_ge_baseline_fraction")
            lines.append(f"| {n} | " + " | ".join(cells) + f" | {'–' if frac is None else f'{frac:.0%}'} |")
        lines += ["", "The learned means alone (what a perfect reproduction would score; the data's share):", "",
                  "| demos per combination | " + " | ".join(methods) + " |", "|---|" + "---|" * len(methods)]
        for n in map(str, figures["sizes"]):
            row = figures["by_size"][n]
            lines.append(f"| {n} | " + " | ".join(
                f"{row[m]['model_neg_sq_dev']['mean']:.4f} ± {row[m]['model_neg_sq_dev']['std']:.4f}" for m in methods) + " |")
        lines += ["", "How far each reproduction ended from its own learned mean (RMS over both end-effectors, cm; "
                  "the controller's share):", "",
                  "| demos per combination | " + " | ".join(methods) + " |", "|---|" + "---|" * len(methods)]
        for n in map(str, figures["sizes"]):
            row = figures["by_size"][n]
            lines.append(f"| {n} | " + " | ".join(fmt_ms(row[m]["tracking_cm"]) for m in methods) + " |")
        failed = {n: {m: figures["by_size"][n][m]["failed"] for m in methods} for n in map(str, figures["sizes"])}
        if any(v for d in failed.values() for v in d.values()):
            lines += ["", f"Rollouts stopped by a fault (their last state scored): {failed}"]
        if "gap_ours_minus_baseline" in figures:
            gaps = figures["gap_ours_minus_baseline"]
            lines += ["", "Ours minus baseline (m², > 0: ours better): " + ", ".join(
                f"{n}: {g:+.4f}" for n, g in gaps.items()) +
                f". Ours ≥ baseline on average: {'yes' if figures['ours_ge_baseline_on_average'] else 'no'}."]
            worse = [n for n, g in gaps.items() if g < 0]
            if worse:
                last = figures["by_size"][str(figures["sizes"][-1])]
                bt = (f" (the per-combination-tasks control, the same controller with per-combination data and "
                      f"prior: {last['baseline_tasks']['tracking_cm']['mean']:.1f} cm)" if "baseline_tasks" in last else "")
                lines += ["", f"Where the baseline is better ({', '.join(worse)} demonstrations per combination) ours' "
                          "learned means are still closer to the targets (second table); what it loses is the "
                          f"reproduction (third table): with {figures['sizes'][-1]} demonstrations the prioritized "
                          f"combination ends {last['ours']['tracking_cm']['mean']:.1f} cm from the learned end-effector "
                          f"means{bt}, the baseline's single joint primitive "
                          f"{last['baseline']['tracking_cm']['mean']:.2f} cm from its own, and that floor does not "
                          "shrink with the data. What we believe causes it, not measured by this run: the end-effector "
                          "ProMP controllers amplify the small mismatch between the robot's start and their mean state "
                          "at t = 0, and the joint prior pulls against the tasks (docs/experiments.md, data-efficiency, "
                          "gives the one-off checks behind this belief; no code of this run reproduces them). "
                          "The paper reports "
                          "ours outperforming the baseline (Fig. 7) and mentions "
                          "no crossover."]
        return "\n".join(lines)

    def plots(self, figures, trials, settings, out: Path) -> list[str]:
        plt = pyplot()

        files: list[str] = []
        sizes = figures["sizes"]
        fig, ax = plt.subplots(figsize=(6.5, 4))
        for m, col in (("ours", "tab:blue"), ("baseline", "tab:red"), ("baseline_tasks", "tab:gray")):
            if m not in figures["methods"]:
                continue
            mu = np.array([figures["by_size"][str(n)][m]["neg_sq_dev"]["mean"] for n in sizes])
            sd = np.array([figures["by_size"][str(n)][m]["neg_sq_dev"]["std"] for n in sizes])
            ax.plot(sizes, mu, "-o", color=col, label=m)
            ax.fill_between(sizes, mu - sd, mu + sd, color=col, alpha=0.15)
        ax.set_xlabel("demonstrations per task combination")
        ax.set_ylabel("negative squared deviation [m²]")
        ax.set_title("end-point accuracy at t = 1 s (mean ± std over trials)")
        ax.legend()
        fig.tight_layout()
        fig.savefig(out / "data-efficiency.png", dpi=100)
        plt.close(fig)
        files.append("data-efficiency.png")
        tr = trials[0] if trials else None
        if tr is not None and "q_final" in tr["sizes"][str(sizes[-1])]["ours"]:
            robot = _robot()
            chains = (("torso_1", "torso_2", "torso_3", "hip"),
                      ("hip", "left_2", "left_3", "left_4", "left_5", "left_ee"),
                      ("hip", "right_2", "right_3", "right_4", "right_5", "right_ee"))
            fig, axes = plt.subplots(3, 3, figsize=(10, 9), sharex=True, sharey=True)
            qf = tr["sizes"][str(sizes[-1])]["ours"]["q_final"]
            for ax, c in zip(axes.ravel(), scen.COMBINATIONS):
                q = np.asarray(qf["-".join(c)])
                for chain in chains:
                    xy = np.array([robot.frame_position(q, f)[:2] for f in chain])
                    ax.plot(xy[:, 0], xy[:, 1], "-o", color="tab:blue", ms=2)
                for f, tg in _targets(c).items():
                    ax.plot(*tg, "rs", ms=8, mfc="none")
                ax.set_title(f"{c[0]} / {c[1]}", fontsize=9)
                ax.set_aspect("equal")
            for ax in axes[-1]:
                ax.set_xlabel("x-axis [m]")
            for ax in axes[:, 0]:
                ax.set_ylabel("y-axis [m]")
            fig.suptitle(f"final configurations, ours, {sizes[-1]} demos per combination (trial 0)")
            fig.tight_layout()
            fig.savefig(out / "data-efficiency-configurations.png", dpi=90)
            plt.close(fig)
            files.append("data-efficiency-configurations.png")
        return files
