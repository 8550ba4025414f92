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

The free choices follow the protocol (docs/protocol.md), ``protocol =
"protocol"`` (the default):

* **P1**, one rule for every primitive, prior or tracked alike: its basis
  count and Σ_w shrinkage (ρ, target) by held-out likelihood over its own
  training demonstrations (:mod:`comparisons.experiments.promp_choice`;
  leave-one-out up to 10, 5-fold above).  A primitive with fewer than 3
  demonstrations (the per-combination primitives at n = 1, 2) takes the
  setting P1 chose for the same primitive on the *validation* demonstration
  set, ``validation_demos`` = 10 per combination drawn from
  :func:`~comparisons.experiments.protocol.validation_sequence` of the
  trial's seed (never the trial's own draws).  The baseline's joint
  primitive and the joint prior of ``baseline_tasks`` are the same
  primitive (the same data), so they are one fit.
* **P2**, ``K^SC`` of Eq. 12 per method: the time constant ``fraction × T``
  with fraction ∈ ``p2_ksc`` = {0.05, 0.1, 0.2, 0.4}, or "off" (the plain
  ProMP controllers), chosen on the validation set: each method's
  primitives fitted on it (by P1) and reproduced for the nine combinations;
  the criterion is the experiment's figure (the negative squared end-point
  deviation, higher is better, compared at 1e-6 m²), then the tracking
  error (cm, at 1e-3 cm); a tie goes to "off" (fewer parts), then to the
  smaller fraction.

``protocol = "fixed"`` gives the choices of before the protocol: 10 basis
functions, Σ_w shrunk half-way to its diagonal (``shrinkage_prior`` = 0.5)
only for the joint ProMPs used as priors under tasks and not for the tracked
primitives (``shrinkage_primitive`` = ``shrinkage_task`` = 0; the
measurements behind that distinction: docs/experiments.md, "Why a setting is
what it is"), robust tracking with fraction 0.1.  A field given in
``[experiment]`` (``n_basis``, ``shrinkage``, ``shrinkage_target``,
``ksc_fraction``; ``robust = false`` for "off") holds that choice in either
mode.  With one demonstration ``ProMP.fit`` uses its prior for ``Σ_w``
(expected, silenced).
Reproduction: from rest at the start posture, the kinematic plant (exact
integration of the commanded q̈) at ``dt`` = 10 ms (a speed choice for
9 combinations × 3 methods × 5 sizes × 10 trials = 1350 rollouts).  Smoke size: one trial, 1 and 2
demonstrations, 20 ms, no ``baseline_tasks``.

Metric (Fig. 7): the negative squared deviation of each end-effector from its
true target at t = 1 s, averaged over both end-effectors and the nine
combinations, in m²; rule P3's headline figure over every (trial,
combination) with the hierarchical bootstrap interval over the trials
(the demonstration sets) and the combinations within them, and ours paired
with each baseline on the same trials and combinations.  ``model`` figures are the
same for the learned mean itself (joint ProMP mean through forward
kinematics, or the end-effector ProMP mean) — what a perfect reproduction
would score, i.e. the part of the error that is the data's.
"""

from __future__ import annotations

import math

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from functools import lru_cache
from pathlib import Path
from typing import Any, Literal

import numpy as np

import robots
from tasks import FrameProMPTask, JointProMPPrior
from wbc.config import SolverConfig
from wbc.controller import WholeBodyController
from wbc.solvers import make_solver

from ..demos import planar_two_arm as scen
from ..demos.format import DemoSet
from ..experiment import Experiment, fmt_ms, mean_std, pyplot
from wbc.promp.robust import RobustController

from ..settings import PlantKind, Settings, ShrinkageTarget
from . import promp_choice
from .common import headline, hierarchical_bootstrap, paired_difference, reproduce, robot_limits, robust_gains
from .protocol import P1_N_BASIS, P1_SHRINKAGE, P1_TARGETS, p2_choice, protocol_lines, validation_sequence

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


def _headline(groups: Sequence[Sequence[float]]) -> dict[str, Any]:
    """Rule P3's :func:`headline` of the pooled values of ``groups`` (one group per trial, a demonstration set);
    with several groups its interval is the :func:`hierarchical_bootstrap` over them (``"groups"`` their count),
    since the combinations of one trial share its demonstrations."""
    h = headline([v for g in groups for v in g])
    if len(groups) > 1:
        b = hierarchical_bootstrap(groups, rate=False)
        h["ci95"], h["groups"] = b["ci95"], b["groups"]
    return h


def _score_model(r: dict[str, Any], model_final: Mapping[str, np.ndarray], combo: tuple[str, str]) -> None:
    """The learned mean's own score, and how far the reproduction ended from it (RMS over both EEs, cm)."""
    r["model_neg_sq_dev"] = _neg_sq(model_final, combo)
    r["tracking_cm"] = 100 * float(np.sqrt(np.mean(
        [np.sum((np.asarray(r["final"][f]) - np.asarray(model_final[f])[:2]) ** 2) for f in EES])))


def _mean_ci(d: Mapping[str, Any], signed: bool = False) -> str:
    """``mean [lo, hi]`` at 4 decimals (m²)."""
    f = "+.4f" if signed else ".4f"
    if d["mean"] is None:
        return "–"
    ci = "" if d["ci95"] is None else f" [{d['ci95'][0]:{f}}, {d['ci95'][1]:{f}}]"
    return f"{d['mean']:{f}}{ci}"


@dataclass(frozen=True)
class DataEfficiencySettings(Settings):
    """``data-efficiency``: ``trials`` independent demonstration draws; ``demos``: the sweep of
    demonstrations per combination; ``protocol``: ``"protocol"`` sets what is not given (None) by rule P1
    (grid ``p1_n_basis`` × ``p1_shrinkage`` × ``p1_targets``) and P2 (``K^SC`` fraction among ``p2_ksc`` and
    off), on ``validation_demos`` validation demonstrations per combination; ``"fixed"``: 10 basis functions,
    Σ_w shrinkage ``shrinkage_prior`` (joint priors), ``shrinkage_primitive`` (the baseline's primitives),
    ``shrinkage_task`` (the task ProMPs) towards the diagonal, fraction 0.1.  ``n_basis``, ``shrinkage``,
    ``shrinkage_target``, ``ksc_fraction`` hold that choice where given; ``robust = false``: no robust
    tracking (K^SC off).  ``plant`` at ``dt`` s; demonstrations recorded every ``record_dt`` s from an IK loop
    at ``ik_dt`` s; ``task_baseline``: run ``baseline_tasks``."""

    protocol: Literal["protocol", "fixed"] = "protocol"
    n_basis: int | None = None
    shrinkage: float | None = None
    shrinkage_target: ShrinkageTarget | None = None
    ksc_fraction: float | None = None
    shrinkage_prior: float = 0.5
    shrinkage_primitive: float = 0.0
    shrinkage_task: float = 0.0
    p1_n_basis: tuple[int, ...] = P1_N_BASIS
    p1_shrinkage: tuple[float, ...] = P1_SHRINKAGE
    p1_targets: tuple[ShrinkageTarget, ...] = P1_TARGETS
    p2_ksc: tuple[float, ...] = (0.05, 0.1, 0.2, 0.4)
    validation_demos: int = 10
    robust: bool = True
    plant: PlantKind = "kinematic"
    record_dt: float = 0.01
    ik_dt: float = 0.01
    task_baseline: bool = True
    demos: tuple[int, ...] = (1, 2, 3, 5, 10)
    dt: float = 0.01

    positive = ("n_basis", "ksc_fraction", "p1_n_basis", "p2_ksc", "validation_demos", "record_dt", "ik_dt",
                "demos", "dt")


FULL = DataEfficiencySettings(trials=10)
#: Smoke: P1 over 4 candidates instead of 45, 3 validation demonstrations per combination (for the n < 3
#: fallback), K^SC given (fraction 0.1: no P2 runs; tests/comparisons/test_data_efficiency.py runs P2 itself).
SMOKE = replace(FULL, trials=1, demos=(1, 2), dt=0.02, record_dt=0.02, ik_dt=0.02, task_baseline=False,
                p1_n_basis=(5, 10), p1_shrinkage=(0.0, 0.5), p1_targets=("diagonal",), validation_demos=3,
                ksc_fraction=0.1)
#: ``protocol = "fixed"``: the basis count and target of before the protocol (ρ by kind: the settings' fields).
FIXED_N_BASIS = 10
FIXED_FRACTION = 0.1
#: P2's resolution: scores closer than this are a tie (m², then cm).
P2_RESOLUTION = (1e-6, 1e-3)
OFF = "off"


class Primitive:
    """A fitted ProMP, how its setting was chosen, and its discrete controller (built once, wrapped per K^SC)."""

    def __init__(self, promp: Any, record: dict[str, Any], dt: float):
        self.promp, self.record, self.dt = promp, record, dt
        self._ctrl: Any = None

    def policy(self, fraction: float | str) -> Any:
        """The ProMP's controller, plain (``"off"``) or with robust tracking, ``K^SC`` of time constant
        ``fraction × duration`` (:func:`~comparisons.experiments.common.robust_gains`, Eq. 12)."""
        if self._ctrl is None:
            self._ctrl = self.promp.controller(self.dt)
        if fraction == OFF:
            return self._ctrl
        return RobustController(self._ctrl, K_sc=robust_gains(self.promp.duration, float(fraction)))


def choose_ksc(grid: Sequence[float | str], scores: Sequence[Mapping[str, float]]) -> float | str:
    """Rule P2's pick among ``grid`` ("off" first, then the fractions ascending): the highest ``neg_sq_dev``,
    then the lowest ``tracking_cm``, at :data:`P2_RESOLUTION`; a tie goes to the earlier candidate."""
    def key(i: int) -> tuple:
        sc = scores[i]
        neg = sc["neg_sq_dev"] if np.isfinite(sc["neg_sq_dev"]) else -np.inf
        trk = sc["tracking_cm"] if np.isfinite(sc["tracking_cm"]) else np.inf
        return (round(neg / P2_RESOLUTION[0]) if np.isfinite(neg) else -np.inf,
                -round(trk / P2_RESOLUTION[1]) if np.isfinite(trk) else -np.inf, -i)
    return grid[max(range(len(grid)), key=key)]


class DataEfficiency(Experiment):
    name = "data-efficiency"
    section = "Sec. V-C, Fig. 6–7"
    summary = "two-arm planar robot: per-end-effector primitives (prioritized) vs one primitive per task combination"
    seeds_by = "trials"
    #: Rule P3/P4: the negative squared deviation of every method at every size (``headline`` figures) and the
    #: paired differences the claims rest on.
    headline = ("by_size", "paired")
    #: Rule P4: K^SC (fraction 0.02–1, and off through ``robust``) and the P1 choices over wide ranges.
    sensitivity = {"ksc_fraction": (0.02, 0.05, 0.1, 0.2, 0.4, 0.7, 1.0), "robust": (False,),
                   "n_basis": (5, 10, 15, 20, 25, 30, 40), "shrinkage": (0.0, 0.25, 0.5, 0.75, 0.9, 0.95),
                   "shrinkage_target": ("diagonal", "blocks")}

    def settings(self, smoke: bool) -> DataEfficiencySettings:
        return SMOKE if smoke else FULL

    # ------------------------------------------------------------------ trial
    @staticmethod
    def _fit(d: DemoSet, ch: str, kind: str, s: DataEfficiencySettings,
             fallback: Callable[[], dict[str, Any]] | None = None) -> Primitive:
        """Channel ``ch`` of ``d`` as a :class:`Primitive`; ``kind`` ("prior", "primitive", "task") matters only
        under ``protocol = "fixed"`` (its ρ); ``fallback()``: P1's record on the validation set (n < 3)."""
        fixed = {"n_basis": FIXED_N_BASIS, "shrinkage": getattr(s, f"shrinkage_{kind}"), "shrinkage_target": "diagonal"}
        needs = s.protocol == "protocol" and len(d.times) < 3 and fallback is not None
        rec = promp_choice.choose(d.times, d.channels[ch], protocol=s.protocol,
                                  given={k: getattr(s, k) for k in promp_choice.KEYS}, fixed=fixed,
                                  grid={"n_basis": s.p1_n_basis, "shrinkage": s.p1_shrinkage, "targets": s.p1_targets},
                                  fallback=fallback() if needs else None, name=f"{d.name}/{ch}")
        return Primitive(promp_choice.fit(d.times, d.channels[ch], rec), rec, s.dt)

    def _models(self, train: Mapping[tuple[str, str], DemoSet], s: DataEfficiencySettings, methods: Sequence[str],
                fallback: Callable[[tuple[str, str], str], dict[str, Any]] | None) -> dict[str, Any]:
        """Every method's primitives from ``train`` (per combination): ``ours`` (prior and hip from all
        demonstrations, one end-effector primitive per (end effector, target) from every demonstration of it),
        ``baseline`` (a joint primitive per combination), ``baseline_tasks`` (per combination: its joint prior,
        the baseline's primitive under the protocol, and hip and end-effector primitives)."""
        everything = _merge(list(train.values()), "all")
        ours = {"prior": self._fit(everything, "q", "prior", s), "hip": self._fit(everything, "hip", "task", s),
                "ee": {}}
        for f, names, side in (("left_ee", scen.LEFT_TARGETS, 0), ("right_ee", scen.RIGHT_TARGETS, 1)):
            for tname in names:
                d = _merge([train[c] for c in scen.COMBINATIONS if c[side] == tname], f"{f}:{tname}")
                ours["ee"][(f, tname)] = self._fit(d, f, "task", s)
        out: dict[str, Any] = {"ours": ours, "baseline": {}}
        for c in scen.COMBINATIONS:
            fb = (lambda ch, c=c: (lambda: fallback(c, ch))) if fallback is not None else (lambda ch: None)
            out["baseline"][c] = self._fit(train[c], "q", "primitive", s, fb("q"))
        if "baseline_tasks" in methods:
            out["baseline_tasks"] = {}
            for c in scen.COMBINATIONS:
                fb = (lambda ch, c=c: (lambda: fallback(c, ch))) if fallback is not None else (lambda ch: None)
                parts = {ch: self._fit(train[c], ch, "task", s, fb(ch)) for ch in ("hip", *EES)}
                parts["prior"] = (out["baseline"][c] if s.protocol == "protocol"
                                  else self._fit(train[c], "q", "prior", s, fb("q")))
                out["baseline_tasks"][c] = parts
        return out

    @staticmethod
    def _records(models: Mapping[str, Any]) -> dict[str, list[dict[str, Any]]]:
        """The P1 records by primitive role (for the report's tally)."""
        out: dict[str, list[dict[str, Any]]] = {"ours/prior": [models["ours"]["prior"].record],
                                                "ours/hip": [models["ours"]["hip"].record],
                                                "ours/end effector": [p.record for p in models["ours"]["ee"].values()],
                                                "baseline/joint": [p.record for p in models["baseline"].values()]}
        if "baseline_tasks" in models:
            for part in ("hip", *EES):
                out.setdefault("baseline_tasks/hip" if part == "hip" else "baseline_tasks/end effector", []).extend(
                    m[part].record for m in models["baseline_tasks"].values())
            if any(m["prior"] is not models["baseline"][c] for c, m in models["baseline_tasks"].items()):
                out["baseline_tasks/prior"] = [m["prior"].record for m in models["baseline_tasks"].values()]
        return out

    def _run(self, method: str, models: Mapping[str, Any], combo: tuple[str, str], fraction: float | str,
             s: DataEfficiencySettings, solver: SolverConfig) -> dict[str, Any]:
        """One reproduction of ``method`` for ``combo`` with K^SC ``fraction`` (or "off"), scored (Fig. 7)."""
        robot = _robot()
        T = scen.REACH_DURATION
        if method == "ours":
            m = models["ours"]
            left, right = m["ee"][("left_ee", combo[0])], m["ee"][("right_ee", combo[1])]
            prior = JointProMPPrior(m["prior"].policy(fraction), name="joint")
            tasks = [FrameProMPTask(robot, "hip", m["hip"].policy(fraction), coords="xy", name="hip"),
                     FrameProMPTask(robot, "left_ee", left.policy(fraction), coords="xy", name="left_ee"),
                     FrameProMPTask(robot, "right_ee", right.policy(fraction), coords="xy", name="right_ee")]
            model_final = {"left_ee": left.promp.mean(T), "right_ee": right.promp.mean(T)}
            solv = solver.make()
        elif method == "baseline":
            jp = models["baseline"][combo]
            # no task: the command is the ProMP controller's own (the prior's mean), whatever the backend;
            # "bayes" returns it as is (the qp backend needs Σq⁻¹, singular for a few-demonstration ProMP)
            prior, tasks, solv = JointProMPPrior(jp.policy(fraction), name="joint"), [], make_solver("bayes")
            qT = jp.promp.mean(T)[: robot.nv]
            model_final = {f: robot.frame_position(qT, f) for f in EES}
        else:
            m = models["baseline_tasks"][combo]
            prior = JointProMPPrior(m["prior"].policy(fraction), name="joint")
            tasks = [FrameProMPTask(robot, ch, m[ch].policy(fraction), coords="xy", name=ch) for ch in ("hip", *EES)]
            model_final = {f: m[f].promp.mean(T) for f in EES}
            solv = solver.make()
        ctrl = WholeBodyController(robot, prior, tasks, solv, limits=robot_limits(s))
        r = reproduce(ctrl, s.plant, s.dt, scen.HOME_Q, T, list(EES), every=max(1, int(round(s.record_dt / s.dt))))
        final = {f: r.frames[f][-1] for f in EES}
        out = {"ok": r.ok, "reason": r.reason, "neg_sq_dev": _neg_sq(final, combo),
               "final": {f: final[f][:2].tolist() for f in EES}, "q_final": r.q[-1].tolist()}
        _score_model(out, model_final, combo)
        return out

    def _ksc(self, method: str, s: DataEfficiencySettings, validation: Callable[[], dict[str, Any]],
             solver: SolverConfig, data: str) -> tuple[float | str, dict[str, Any] | None]:
        """Rule P2 for ``method``'s K^SC: given (``ksc_fraction``, or ``robust = false``), fixed, or chosen on the
        validation models (:func:`choose_ksc`) with its :func:`p2_choice` record."""
        if not s.robust:
            return OFF, None
        if s.ksc_fraction is not None:
            return float(s.ksc_fraction), None
        if s.protocol == "fixed":
            return FIXED_FRACTION, None
        grid: list[float | str] = [OFF, *sorted(float(f) for f in s.p2_ksc)]
        models = validation()
        scores = []
        for cand in grid:
            runs = [self._run(method, models, c, cand, s, solver) for c in scen.COMBINATIONS]
            # a candidate whose validation run faulted (limit broken, diverged) ranks last: its last state is no score
            scores.append({"neg_sq_dev": (float(np.mean([r["neg_sq_dev"] for r in runs]))
                                          if all(r["ok"] for r in runs) else -math.inf),
                           "tracking_cm": float(np.mean([r["tracking_cm"] for r in runs])),
                           "failed": int(sum(not r["ok"] for r in runs))})
        best = choose_ksc(grid, scores)
        rule = ("highest mean negative squared deviation on the validation set (m², at 1e-6), then the lowest "
                "tracking error (cm, at 1e-3); a tie goes to off, then to the smaller fraction")
        return best, p2_choice(f"K^SC fraction ({method})", grid, scores, best, rule, data)

    def trial(self, index: int, seed: int, settings: DataEfficiencySettings, solver: SolverConfig) -> dict[str, Any]:
        """One demonstration draw (from ``seed``) and its sweep; the validation set (P1 below 3 demonstrations,
        P2) from ``validation_sequence(seed, 0)``, drawn only if a rule needs it."""
        s = settings
        robot = _robot()
        rng = np.random.default_rng(seed)
        sizes = [int(n) for n in s.demos]
        pool = {c: scen.reaching_demos(robot, c[0], c[1], max(sizes), rng, record_dt=s.record_dt,
                                       sub_dt=s.ik_dt) for c in scen.COMBINATIONS}
        methods = [m for m in METHODS if m != "baseline_tasks" or s.task_baseline]
        cache: dict[str, Any] = {}
        vdata = f"{s.validation_demos} demonstrations per combination from validation_sequence(trial seed, 0)"

        def vpool() -> dict[tuple[str, str], DemoSet]:
            if "pool" not in cache:
                vrng = np.random.default_rng(validation_sequence(seed, 0))
                cache["pool"] = {c: scen.reaching_demos(robot, c[0], c[1], s.validation_demos, vrng,
                                                        record_dt=s.record_dt, sub_dt=s.ik_dt)
                                 for c in scen.COMBINATIONS}
            return cache["pool"]

        def vmodels() -> dict[str, Any]:
            if "models" not in cache:
                cache["models"] = self._models(vpool(), s, methods, None)
            return cache["models"]

        def fallback(c: tuple[str, str], ch: str) -> dict[str, Any]:
            """P1's record for channel ``ch`` of combination ``c`` on the validation set (from the validation
            models where P2 built them, else fitted alone)."""
            if "models" in cache:
                v = cache["models"]
                if ch == "q":
                    return v["baseline"][c].record
                if "baseline_tasks" in v:
                    return v["baseline_tasks"][c][ch].record
            key = f"fallback {'-'.join(c)} {ch}"
            if key not in cache:
                cache[key] = self._fit(vpool()[c], ch, "primitive" if ch == "q" else "task", s).record
            return cache[key]

        ksc, p2 = {}, []
        for m in methods:
            ksc[m], choice = self._ksc(m, s, vmodels, solver, vdata)
            if choice is not None:
                p2.append(choice)
        out: dict[str, Any] = {"sizes": {}, "protocol": {"ksc_fraction": ksc, "p2": p2, "promp_settings": {}}}
        if "models" in cache:
            out["protocol"]["promp_settings"]["validation"] = self._records(cache["models"])
        for n in sizes:
            train = {c: pool[c].subset(list(range(n))) for c in scen.COMBINATIONS}
            models = self._models(train, s, methods, fallback)
            out["protocol"]["promp_settings"][str(n)] = self._records(models)
            res = {m: {"-".join(c): self._run(m, models, c, ksc[m], s, solver) for c in scen.COMBINATIONS}
                   for m in methods}
            out["sizes"][str(n)] = {
                m: {"neg_sq_dev": float(np.mean([v["neg_sq_dev"] for v in res[m].values()])),
                    "model_neg_sq_dev": float(np.mean([v["model_neg_sq_dev"] for v in res[m].values()])),
                    "tracking_cm": float(np.mean([v["tracking_cm"] for v in res[m].values()])),
                    "failed": int(sum(not v["ok"] for v in res[m].values())),
                    "per_combination": {k: v["neg_sq_dev"] for k, v in res[m].items()},
                    **({"final": {k: v["final"] for k, v in res[m].items()},
                        "q_final": {k: v["q_final"] for k, v in res[m].items()}} if index == 0 else {})}
                for m in methods}
        alone = [v for k, v in cache.items() if k.startswith("fallback ")]
        if alone:
            out["protocol"]["promp_settings"]["validation"] = {"per-combination primitives": alone}
        return out

    # -------------------------------------------------------------- summaries
    def summarize(self, trials: Sequence[dict[str, Any]], settings: DataEfficiencySettings) -> dict[str, Any]:
        """Rule P3: ``by_size[n][method]["neg_sq_dev"]`` is a headline figure over every (trial, combination), its
        interval the hierarchical bootstrap over the trials and their combinations; ``paired[n]``: ours minus each
        baseline on the same trials and combinations; ``protocol``: P1's choices tallied by role, P2's records."""
        sizes = [str(int(n)) for n in settings.demos]
        methods = list(trials[0]["sizes"][sizes[0]]) if trials else []
        figs: dict[str, Any] = {"sizes": [int(n) for n in sizes], "methods": methods, "by_size": {}, "paired": {}}

        def groups(n: str, m: str) -> list[list[float]]:
            return [[t["sizes"][n][m]["per_combination"]["-".join(c)] for c in scen.COMBINATIONS] for t in trials]

        for n in sizes:
            row: dict[str, Any] = {}
            for m in methods:
                row[m] = {"neg_sq_dev": _headline(groups(n, m)),
                          "model_neg_sq_dev": mean_std([t["sizes"][n][m]["model_neg_sq_dev"] for t in trials]),
                          "tracking_cm": mean_std([t["sizes"][n][m]["tracking_cm"] for t in trials]),
                          "failed": int(sum(t["sizes"][n][m]["failed"] for t in trials))}
            for m in methods:
                if m != "ours":
                    wins = [t["sizes"][n]["ours"]["neg_sq_dev"] >= t["sizes"][n][m]["neg_sq_dev"] for t in trials]
                    row[f"ours_ge_{m}_fraction"] = float(np.mean(wins))
                    figs["paired"].setdefault(n, {})[f"ours_minus_{m}"] = paired_difference(groups(n, "ours"),
                                                                                           groups(n, m))
            figs["by_size"][n] = row
        if "baseline" in methods:
            gaps = [figs["by_size"][n]["ours"]["neg_sq_dev"]["mean"] - figs["by_size"][n]["baseline"]["neg_sq_dev"]["mean"]
                    for n in sizes]
            figs["gap_ours_minus_baseline"] = dict(zip(sizes, gaps))
            figs["ours_ge_baseline_on_average"] = bool(np.mean(gaps) >= 0)
        figs["protocol"] = self._protocol_figures(trials, methods)
        return figs

    @staticmethod
    def _protocol_figures(trials: Sequence[dict[str, Any]], methods: Sequence[str]) -> dict[str, Any]:
        """P1's choices over the trials by size and role (:func:`promp_choice.tally`), P2's records and the
        K^SC each method ran with in each trial."""
        if not trials or "protocol" not in trials[0]:
            return {}
        p1: dict[str, dict[str, Any]] = {}
        for label in trials[0]["protocol"]["promp_settings"]:
            roles: dict[str, list[dict[str, Any]]] = {}
            for t in trials:
                for role, recs in t["protocol"]["promp_settings"].get(label, {}).items():
                    roles.setdefault(role, []).extend(recs)
            p1[label] = {role: promp_choice.tally(recs) for role, recs in roles.items()}
        return {"promp_settings": p1, "p2": [c for t in trials for c in t["protocol"]["p2"]],
                "ksc_fraction": {m: [t["protocol"]["ksc_fraction"][m] for t in trials] for m in methods}}

    def report(self, figures: Mapping[str, Any], settings: DataEfficiencySettings, solver: SolverConfig) -> str:
        s = settings
        methods = figures["methods"]
        lines = ["# data-efficiency (Sec. V-C, Fig. 6-7)", "",
                 f"Two-arm planar robot, 9 target combinations, {s.trials} trials (independent demonstration "
                 f"draws) per size; `protocol = \"{s.protocol}\"` (each primitive's ProMP setting and each method's "
                 f"K^SC: \"Protocol\" below), plant `{s.plant}` at dt = {s.dt} s; "
                 f"teacher's end-point error σ = {scen.GOAL_STD} m per axis.", "",
                 "Negative squared end-point deviation at t = 1 s, averaged over both end-effectors and the nine "
                 "combinations (m², closer to 0 is better; mean [95 % interval, rule P3: hierarchical bootstrap over "
                 "the trials and their combinations]). The paper gives this only as a "
                 "plot (Fig. 7): ours above the baseline, the gap largest with few demonstrations.", "",
                 "| demos per combination | " + " | ".join(LABELS[m] for m in methods) + " | ours ≥ baseline (trials) |",
                 "|---|" + "---|" * len(methods) + "---|"]
        for n in map(str, figures["sizes"]):
            row = figures["by_size"][n]
            cells = [_mean_ci(row[m]["neg_sq_dev"]) for m in methods]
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
        lines += self._paired_lines(figures) + self._protocol_lines(figures, s)
        return "\n".join(lines)

    @staticmethod
    def _paired_lines(figures: Mapping[str, Any]) -> list[str]:
        """Rule P3's verdicts: ours minus each baseline at each size, the same trials and combinations."""
        paired = figures.get("paired") or {}
        if not paired:
            return []
        out = ["", "## Paired differences (rule P3: the same trials and combinations)", "",
               "Ours minus the other method (m², > 0: ours closer to the targets), mean [95 % hierarchical bootstrap "
               "interval]; a claim only where the interval excludes zero.", "",
               "| demos per combination | comparison | difference | median | verdict |", "|---|---|---|---|---|"]
        for n, per in paired.items():
            for name, d in per.items():
                verdict = {"larger": "ours better", "smaller": "ours worse"}.get(d["verdict"], d["verdict"])
                if d["n"] < 2:
                    verdict = "fewer than 2 reproductions: no claim"
                out.append(f"| {n} | {name.replace('_minus_', ' − ')} | {_mean_ci(d, signed=True)} | "
                           f"{d['median']:+.4f} | {verdict} |")
        return out

    @staticmethod
    def _protocol_lines(figures: Mapping[str, Any], s: DataEfficiencySettings) -> list[str]:
        """The report's "Protocol" section: P1's settings by size and role, P2's K^SC per method and trial."""
        P = figures.get("protocol") or {}
        if not P:
            return []
        out = ["", "## Protocol (docs/protocol.md)", "",
               f"`protocol = \"{s.protocol}\"`. Rule P1 on each primitive's own training demonstrations (grid n_basis "
               f"∈ {list(s.p1_n_basis)}, ρ ∈ {list(s.p1_shrinkage)}, targets {list(s.p1_targets)}); below 3 "
               f"demonstrations the setting P1 chose on the validation set ({s.validation_demos} per combination). "
               "How often each setting (n_basis, ρ, target) was chosen over the trials' fits, and the mean held-out "
               "log-likelihood of the chosen ones (nats per demonstration):", "",
               "| training set | primitive | fits | settings chosen: count | mean held-out | rule |",
               "|---|---|---|---|---|---|"]
        for label, roles in P["promp_settings"].items():
            for role, t in roles.items():
                sc = "–" if t["held_out_nats"] is None else f"{t['held_out_nats']:.1f}"
                out.append(f"| {label if label == 'validation' else f'n = {label}'} | {role} | {t['fits']} | "
                           + "; ".join(f"{k}: {v}" for k, v in t["settings"].items())
                           + f" | {sc} | {'; '.join(t['rules'])} |")
        out += ["", "K^SC per method and trial (fraction of T, or off): " + "; ".join(
            f"{m}: {', '.join(str(v) for v in vals)}" for m, vals in P["ksc_fraction"].items()) + "."]
        if P["p2"]:
            out += ["", "Rule P2 for K^SC, one row per method and trial (validation scores):", ""] + protocol_lines(P["p2"])
        else:
            out += ["", "K^SC was not chosen by P2 in this run (given in [experiment], or `protocol = \"fixed\"`)."]
        return out

    def plots(self, figures, trials, settings, out: Path) -> list[str]:
        plt = pyplot()

        files: list[str] = []
        sizes = figures["sizes"]
        fig, ax = plt.subplots(figsize=(6.5, 4))
        for m, col in (("ours", "tab:blue"), ("baseline", "tab:red"), ("baseline_tasks", "tab:gray")):
            if m not in figures["methods"]:
                continue
            mu = np.array([figures["by_size"][str(n)][m]["neg_sq_dev"]["mean"] for n in sizes])
            ci = np.array([figures["by_size"][str(n)][m]["neg_sq_dev"]["ci95"] or [np.nan, np.nan] for n in sizes],
                          dtype=float)
            ax.plot(sizes, mu, "-o", color=col, label=m)
            ax.fill_between(sizes, ci[:, 0], ci[:, 1], color=col, alpha=0.15)
        ax.set_xlabel("demonstrations per task combination")
        ax.set_ylabel("negative squared deviation [m²]")
        ax.set_title("end-point accuracy at t = 1 s (mean, 95 % interval)")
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
