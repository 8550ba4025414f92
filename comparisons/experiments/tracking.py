"""``tracking`` (Sec. V-A, Fig. 2–3): a joint-space and a task-space ProMP combined on the 7-link planar arm.

Ten demonstrations (:mod:`comparisons.demos.planar_tracking`: IK tracking of a
teacher's reference, low end-effector variability at t = 0.33 s, loose around
0.66 s and at the end) train a joint-space ProMP (7 joints) and a task-space
ProMP (end-effector x–y).  The joint ProMP's controller is the prior, the
end-effector ProMP's controller the task (``FrameProMPTask``), combined by the
configured solver ("ours", Bayesian by default), with robust tracking
(Eq. 10–12) unless a case says "plain".

How the reproduced distribution is made: a rollout starts from a state drawn
from the joint ProMP's distribution at t = 0 (the controller's contract,
docs/promp.md: within 1 mrad of ``HOME_Q`` and a few cm/s of rest, about the
demonstrations' own noise) and at each control step commands a *sample* of the
combined Gaussian over q̈ (Eq. 6–8) instead of its mean — the stochastic
controllers' own noise Σ_u, nothing added.  ``trials`` such rollouts per case
give the reproduced end-effector mean and standard deviation over time,
compared with the demonstrations' (sample statistics of the ten
demonstrations, ddof = 1) and with the task-space ProMP's.  Why not start
every rollout at rest exactly at home: ten demonstrations give a weight
covariance whose demonstrated directions (nine) are all visible in the 14
numbers of the joint state at t = 0, so the exact gains build most of the
later spread by amplifying the tiny initial one, and Σ_u holds little; from
a single start the spread is under-reproduced (the ``reproduce_rest`` case
measures by how much).

Cases (sampled rollouts, one of each per trial, same seed across cases):

* ``reproduce``: the combination as learned (Fig. 3 row 1);
* ``reproduce_rest``: the same, every rollout started at rest exactly at home;
* ``reproduce_plain``: the same with the plain ProMP controllers (no Eq. 10–12);
* ``via_a``, ``via_b``: the end-effector ProMP conditioned at t = 0.66 s on
  one of the two via-points of the scenario (σ = ``via_std``), combined with
  the *unconditioned* joint prior — no IK anywhere (Fig. 2, Fig. 3 rows 2–3);
  ``via_a_plain``, ``via_b_plain`` the same with the plain controllers (robust
  tracking judges a state by the *conditioned* distribution, whose σ shrinks
  to ``via_std`` at 0.66 s, and hands it to the soft ``K^SC`` law);
* ``drift_robust``, ``drift_plain``: the start is pushed off the demonstrated
  distribution (the ``reproduce`` start with every joint offset by
  N(0, ``drift_std``²), the same for both), robust vs plain controllers
  (Fig. 3 row 4);
* ``reproduce_coarse`` (a cross-check): ``reproduce`` on the kinematic plant
  at ``coarse_dt`` — how much the reproduced spread depends on the control
  period.

One more trial (the last index) runs each case once with the *mean* command
(no sampling) from the joint ProMP's mean state at t = 0, for the figure like
Fig. 2 and for the backends side by side: the configured solver, ``strict``
(the task as a hard constraint, identity weighting) and ``damped`` (Σq = I,
Σx = λI) for each λ of ``lambdas`` — distance to the via-point at 0.66 s and
how far the joints stray from the demonstrated joint distribution (RMS over
time of the per-joint z-score under the joint ProMP).

Figures: ``tracking-distribution.png`` (like Fig. 3: x and y over time,
demonstrated ±2σ against reproduced ±2σ; rows reproduce, via a, via b,
drift robust vs plain), ``tracking-configurations.png`` (like Fig. 2),
``tracking-priority.png`` (tr Σx of the task against tr J Σq Jᵀ of the prior
over time, mean-command runs).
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
from wbc.linalg import psd_sqrt
from wbc.promp import ProMP
from wbc.solvers import make_solver

from ..demos import planar_tracking as scen
from ..experiment import Experiment, fmt_ms, mean_std, pyplot
from ..settings import PlantKind, Settings
from .common import Rollout, fit_promp, policy, reproduce, robot_limits, settings_key

MODEL_KEYS = ("demo_seed", "demos", "n_basis", "shrinkage")
SAMPLED = ("reproduce", "reproduce_rest", "reproduce_plain", "via_a", "via_b", "via_a_plain", "via_b_plain",
           "drift_robust", "drift_plain", "reproduce_coarse")
VIAS = tuple(scen.VIA_POINTS)
#: sampled case → the via-point it is conditioned on
CASE_VIA = {"via_a": "via_a", "via_b": "via_b", "via_a_plain": "via_a", "via_b_plain": "via_b"}
#: What the paper states (Sec. V-A, Fig. 2–3): qualitative only, no numbers.
PAPER = {
    "reproduce": "the reproduced distribution follows the demonstrated one accurately (Fig. 3 row 1)",
    "via": "the reproduction passes accurately through both via-points at t = 0.66 s, no IK (Fig. 2, Fig. 3 rows 2–3)",
    "drift": "the robust controller tracks better than the plain one of [2] (Fig. 3 row 4)",
}


@lru_cache(maxsize=4)
def _models(key: tuple) -> dict[str, Any]:
    """Demonstrations and both ProMPs, built once per process from the settings in ``key``."""
    s = dict(key)
    robot = robots.load("planar7")
    demos = scen.demos(robot, s["demos"], np.random.default_rng(s["demo_seed"]))
    return {"robot": robot, "demos": demos,
            "joint": fit_promp(demos.times, demos.channels["q"], s["n_basis"], s["shrinkage"], "blocks"),
            "ee": fit_promp(demos.times, demos.channels["ee"], s["n_basis"], s["shrinkage"], "blocks")}


@lru_cache(maxsize=8)
def _policies(key: tuple, dt: float, via: str | None, via_std: float, robust: bool) -> tuple[Any, Any]:
    m = _models(key)
    ee = m["ee"]
    if via is not None:
        ee = ee.condition(scen.VIA_TIME, scen.VIA_POINTS[via], via_std ** 2 * np.eye(2))
    return policy(m["joint"], dt, robust), policy(ee, dt, robust)


def initial_state(promp: ProMP, rng: np.random.Generator) -> np.ndarray:
    """A start ``y_0 = [q, q̇]`` drawn from the joint ProMP's distribution at t = 0 (the controller's contract)."""
    mean = promp.mean(0.0)
    return mean + psd_sqrt(promp.cov(0.0)) @ rng.standard_normal(mean.shape[0])


def demo_statistics(m: Mapping[str, Any], grid: np.ndarray) -> dict[str, np.ndarray]:
    """The demonstrated end-effector distribution on ``grid`` (s): sample mean and std (ddof 1), and the ProMP's."""
    X = np.array([np.array([np.interp(grid, t, x[:, j]) for j in range(2)]).T
                  for t, x in zip(m["demos"].times, m["demos"].channels["ee"])])
    ee = m["ee"]
    tt = np.clip(grid, 0.0, ee.duration)
    return {"mean": X.mean(0), "std": X.std(0, ddof=1), "promp_mean": ee.mean(tt)[:, :2],
            "promp_std": np.sqrt(np.einsum("tii->ti", ee.cov(tt))[:, :2])}


@dataclass(frozen=True)
class TrackingSettings(Settings):
    """``tracking``: ``trials`` sampled rollouts per case (plus one mean-command trial); ``demos``
    demonstrations (drawn with ``demo_seed``), ``n_basis`` basis functions, Σ_w shrunk by ``shrinkage``
    towards its per-dimension blocks; ``plant`` at ``dt`` s (``reproduce_coarse``: kinematic at
    ``coarse_dt`` s), robust tracking if ``robust``; ``via_std`` (m): the conditioning σ at the
    via-points; ``drift_std`` (rad): the start offset of the drift cases; a path point every ``record_dt``
    s; ``lambdas``: the damped backends of the mean-command trial."""

    demos: int = 10
    n_basis: int = 15
    shrinkage: float = 0.5
    robust: bool = True
    via_std: float = 1e-3
    drift_std: float = 0.03
    demo_seed: int = 7
    record_dt: float = 0.01
    coarse_dt: float = 0.005
    lambdas: tuple[float, ...] = (1e-2, 1.0)
    dt: float = 0.001
    plant: PlantKind = "bullet"

    positive = ("demos", "n_basis", "via_std", "record_dt", "coarse_dt", "lambdas", "dt")


FULL = TrackingSettings(trials=30)
SMOKE = replace(FULL, trials=6, dt=0.005, plant="kinematic", lambdas=(1e-2,))


class Tracking(Experiment):
    name = "tracking"
    section = "Sec. V-A, Fig. 2–3"
    summary = "planar 7-link arm: joint + task-space ProMPs combined; reproduction, via-points at 0.66 s, robust vs plain"
    seeds_by = "demo_seed"

    def settings(self, smoke: bool) -> TrackingSettings:
        return SMOKE if smoke else FULL

    def n_trials(self, settings: TrackingSettings) -> int:
        return settings.trials + 1  # the last one: mean-command runs and the backends

    # ------------------------------------------------------------------ trial
    def _run(self, settings, solver, *, robust: bool, via: str | None, y0: np.ndarray, sample: bool,
             seed: int | None, dt: float | None = None, plant_kind: str | None = None, probe: Any = None) -> Rollout:
        m = _models(settings_key(settings, MODEL_KEYS))
        robot = m["robot"]
        dt = settings.dt if dt is None else dt
        kind = settings.plant if plant_kind is None else plant_kind
        jpol, epol = _policies(settings_key(settings, MODEL_KEYS), dt, via, settings.via_std, robust)
        ctrl = WholeBodyController(robot, JointProMPPrior(jpol, name="joint"),
                                   [FrameProMPTask(robot, "ee", epol, coords="xy", name="ee")], solver,
                                   sample=sample, rng=seed, limits=robot_limits(settings))
        nv = robot.nv
        return reproduce(ctrl, kind, dt, np.asarray(y0[:nv], dtype=float), m["ee"].duration, ["ee"],
                         qd0=np.asarray(y0[nv:], dtype=float), every=max(1, int(round(settings.record_dt / dt))),
                         probe=probe)

    def trial(self, index: int, seed: int, settings: TrackingSettings, solver: SolverConfig) -> dict[str, Any]:
        if index == settings.trials:
            return self._mean_trial(settings, solver)
        m = _models(settings_key(settings, MODEL_KEYS))
        rng = np.random.default_rng(seed)
        ctrl_seed = int(rng.integers(2**31))
        start = initial_state(m["joint"], rng)
        offset = settings.drift_std * rng.standard_normal(7)
        pushed = start + np.r_[offset, np.zeros(7)]
        rest = np.r_[scen.HOME_Q, np.zeros(7)]
        robust = settings.robust
        ours = solver.make()
        specs = {
            "reproduce": dict(robust=robust, via=None, y0=start),
            "reproduce_rest": dict(robust=robust, via=None, y0=rest),
            "reproduce_plain": dict(robust=False, via=None, y0=start),
            "via_a": dict(robust=robust, via="via_a", y0=start),
            "via_b": dict(robust=robust, via="via_b", y0=start),
            "via_a_plain": dict(robust=False, via="via_a", y0=start),
            "via_b_plain": dict(robust=False, via="via_b", y0=start),
            "drift_robust": dict(robust=True, via=None, y0=pushed),
            "drift_plain": dict(robust=False, via=None, y0=pushed),
            "reproduce_coarse": dict(robust=robust, via=None, y0=start, dt=settings.coarse_dt,
                                     plant_kind="kinematic"),
        }
        out: dict[str, Any] = {"kind": "sampled", "offset_rad": offset.tolist(), "cases": {}}
        for case, kw in specs.items():
            r = self._run(settings, ours, sample=True, seed=ctrl_seed, **kw)
            out["cases"][case] = {"ok": r.ok, "reason": r.reason, "t": r.t.tolist(), "ee": r.frames["ee"][:, :2].tolist()}
        return out

    def _mean_trial(self, settings: TrackingSettings, solver: SolverConfig) -> dict[str, Any]:
        m = _models(settings_key(settings, MODEL_KEYS))
        jp = m["joint"]
        robust = settings.robust
        backends = {"ours": solver.make(), "strict": make_solver("strict")}
        for lam in settings.lambdas:
            backends[f"damped λ={float(lam):g}"] = make_solver("damped", lam=float(lam))
        out: dict[str, Any] = {"kind": "mean", "runs": {}}
        for via in (None, *VIAS):
            case = via or "reproduce"
            out["runs"][case] = {}
            for bname, solv in backends.items():
                profile: dict[str, list[float]] = {"t": [], "task_var": [], "prior_var": []}

                def probe(t, step, profile=profile):
                    c = step.constraints[0]
                    profile["t"].append(t)
                    profile["task_var"].append(float(np.trace(c.cov)))
                    profile["prior_var"].append(float(np.trace(c.A @ step.prior.cov @ c.A.T)))

                r = self._run(settings, solv, robust=robust, via=via, y0=jp.mean(0.0), sample=False, seed=None,
                              probe=probe if bname == "ours" else None)
                tt = np.clip(r.t, 0.0, jp.duration)
                mu, sd = jp.mean(tt)[:, :7], np.sqrt(np.einsum("tii->ti", jp.cov(tt))[:, :7])
                z = (r.q - mu) / sd
                res: dict[str, Any] = {"ok": r.ok, "reason": r.reason, "joint_z_rms": float(np.sqrt(np.mean(z[1:] ** 2)))}
                if via is not None:
                    res["via_distance_cm"] = _via_distance(r.t, r.frames["ee"][:, :2], via)
                if bname == "ours":
                    res["t"] = r.t.tolist()
                    res["ee"] = r.frames["ee"][:, :2].tolist()
                    res["q"] = r.q.tolist()
                    res["profile"] = profile
                out["runs"][case][bname] = res
        return out

    # -------------------------------------------------------------- summaries
    def summarize(self, trials: Sequence[dict[str, Any]], settings: TrackingSettings) -> dict[str, Any]:
        m = _models(settings_key(settings, MODEL_KEYS))
        sampled = [t for t in trials if t["kind"] == "sampled"]
        mean_runs = next((t for t in trials if t["kind"] == "mean"), None)
        T = m["ee"].duration
        figs: dict[str, Any] = {"duration_s": T, "cases": {}}
        for case in SAMPLED:
            runs = [t["cases"][case] for t in sampled]
            good = [r for r in runs if r["ok"]]
            failed = len(runs) - len(good)
            if len(good) < 2:
                figs["cases"][case] = {"failed": failed, "n": len(good)}
                continue
            n = min(len(r["t"]) for r in good)
            grid = np.asarray(good[0]["t"][:n])
            E = np.array([np.asarray(r["ee"])[:n] for r in good])
            demo = demo_statistics(m, grid)
            figs["cases"][case] = {"failed": failed, "n": len(good),
                                   **_distribution_metrics(grid, E, demo, T, via=CASE_VIA.get(case))}
            if case in CASE_VIA:  # against the adapted (conditioned) task-space distribution as well
                mu_c, sd_c = _conditioned(m, CASE_VIA[case], settings.via_std, grid)
                w = grid >= 0.1 * T
                err = 100 * np.linalg.norm(E.mean(0) - mu_c, axis=1)
                figs["cases"][case]["vs_conditioned"] = {
                    "mean_error_cm": {"time_mean": float(err[w].mean()), "max": float(err[w].max())},
                    "std_ratio_median": np.median(E.std(0, ddof=1)[w] / sd_c[w], axis=0).tolist()}
        if mean_runs is not None:
            figs["backends"] = {case: {b: {k: v for k, v in res.items() if k not in ("t", "ee", "q", "profile")}
                                       for b, res in runs.items()} for case, runs in mean_runs["runs"].items()}
        # the model itself, against the demonstrations (what no controller can fix)
        grid = np.arange(0.0, T + 1e-9, settings.record_dt)
        demo = demo_statistics(m, grid)
        w = grid >= 0.1 * T
        figs["model"] = {
            "promp_mean_error_cm_max": float(100 * np.linalg.norm(demo["promp_mean"] - demo["mean"], axis=1).max()),
            "promp_std_ratio_median": float(np.median(demo["promp_std"][w] / demo["std"][w])),
            "demo_std_cm_at_0.33": (100 * demo["std"][_at(grid, 0.33)]).tolist(),
            "demo_std_cm_at_0.66": (100 * demo["std"][_at(grid, scen.VIA_TIME)]).tolist(),
            "demo_std_cm_max": (100 * demo["std"].max(axis=0)).tolist(),
        }
        return figs

    def report(self, figures: Mapping[str, Any], settings: TrackingSettings, solver: SolverConfig) -> str:
        c = figures["cases"]
        mod = figures["model"]
        L = ["# tracking (Sec. V-A, Fig. 2–3)", "",
             f"7-link planar arm, {settings.demos} demonstrations, {settings.trials} sampled rollouts per case, "
             f"plant `{settings.plant}` at dt = {settings.dt} s, {settings.n_basis} basis functions, "
             f"Σ_w shrunk {settings.shrinkage} towards its per-dimension blocks; solver of the prioritized rows "
             f"(\"ours\"): `{_solver_name(solver)}`. Rollouts start from a sample of the "
             "joint ProMP's state distribution at t = 0 and command a sample of the combined Gaussian at every step.", "",
             "The paper gives no numbers for this experiment, only figures; its claims are quoted beside ours.", "",
             "## The demonstrated distribution and the model", "",
             f"Demonstrated end-effector σ (x, y): at 0.33 s {_cm(mod['demo_std_cm_at_0.33'])} cm (the low-variability "
             f"point), at 0.66 s {_cm(mod['demo_std_cm_at_0.66'])} cm, largest {_cm(mod['demo_std_cm_max'])} cm. "
             f"Task-space ProMP against the demonstrations: mean within {mod['promp_mean_error_cm_max']:.2f} cm, "
             f"σ ratio (median over t ≥ 0.1 T) {mod['promp_std_ratio_median']:.2f}.", "",
             "## Reproduced vs demonstrated end-effector distribution (Fig. 3)", "",
             "Mean error = |reproduced mean − demonstrated mean|; z = the same per axis in demonstrated σ; σ ratio = "
             "reproduced σ / demonstrated σ per axis; time statistics over t ≥ 0.1 T (before, both σ are ~0).", "",
             "In the via-point rows the reference is still the *unconditioned* demonstrated distribution (the "
             "adaptation moves the mean on purpose); the via-point section compares them with the conditioned one.", "",
             "| case | rollouts (failed) | mean error cm, time-mean / max | max z | σ ratio x, y (median over t) "
             "| σ ratio x, y at 0.33 s | within 2σ band |", "|---|---|---|---|---|---|---|"]
        labels = {"reproduce": "reproduce (robust)", "reproduce_rest": "reproduce, every start at rest at home",
                  "reproduce_plain": "reproduce (plain)",
                  "via_a": "via-point a", "via_b": "via-point b", "via_a_plain": "via-point a (plain)",
                  "via_b_plain": "via-point b (plain)", "drift_robust": "drift, robust",
                  "drift_plain": "drift, plain", "reproduce_coarse": f"reproduce, kinematic dt = {settings.coarse_dt} s"}
        for case in SAMPLED:
            f = c.get(case, {})
            if "mean_error_cm" not in f:
                L.append(f"| {labels[case]} | {f.get('n', 0)} ({f.get('failed', '?')}) | – | – | – | – | – |")
                continue
            L.append(f"| {labels[case]} | {f['n']} ({f['failed']}) | {f['mean_error_cm']['time_mean']:.2f} / "
                     f"{f['mean_error_cm']['max']:.2f} | {f['mean_z_max']:.2f} | "
                     f"{f['std_ratio_median'][0]:.2f}, {f['std_ratio_median'][1]:.2f} | "
                     f"{f['std_ratio_at_0.33'][0]:.2f}, {f['std_ratio_at_0.33'][1]:.2f} | {f['frac_in_2sigma']:.2f} |")
        if "start_offset_cm" in c.get("drift_robust", {}):
            L += ["", f"Drift cases: every joint of the start offset by N(0, ({settings.drift_std} rad)²); the end "
                  f"effector starts {fmt_ms(c['drift_robust']['start_offset_cm'])} cm from the demonstrated start "
                  f"(the reproduce cases: {fmt_ms(c['reproduce']['start_offset_cm'], digits=3)} cm)."]
        L += ["", f"Paper: {PAPER['reproduce']}; {PAPER['drift']}.", "",
              "## Via-points at t = 0.66 s (Fig. 2, Fig. 3 rows 2–3)", "",
              "Via-points " + ", ".join(f"{v} = ({scen.VIA_POINTS[v][0]:.2f}, {scen.VIA_POINTS[v][1]:.2f}) m"
                                        for v in VIAS) +
              f", conditioning σ = {1000 * settings.via_std:.1f} mm; the joint prior is not conditioned. "
              "Goal: within 1 cm.", "",
              "| case | sampled mean: distance cm | sampled rollouts: distance cm | within 1 cm "
              "| vs the conditioned ProMP: mean error cm, time-mean / max | σ ratio x, y |",
              "|---|---|---|---|---|---|"]
        for v in CASE_VIA:
            f = c.get(v, {})
            if "via" in f:
                vc = f["vs_conditioned"]
                L.append(f"| {labels[v]} | {f['via']['mean_distance_cm']:.2f} | {fmt_ms(f['via']['distance_cm'])} | "
                         f"{f['via']['frac_within_1cm']:.2f} | {vc['mean_error_cm']['time_mean']:.2f} / "
                         f"{vc['mean_error_cm']['max']:.2f} | {vc['std_ratio_median'][0]:.2f}, "
                         f"{vc['std_ratio_median'][1]:.2f} |")
        if "backends" in figures:
            b = figures["backends"]
            names = list(b["reproduce"])
            L += ["", "Mean-command runs (no sampling), the backends side by side: distance to the via-point at "
                  "0.66 s (cm) / RMS joint z-score under the demonstrated joint distribution (how far the "
                  "posture strays from the demonstrations).", "",
                  "| backend | reproduce | " + " | ".join(VIAS) + " |", "|---|" + "---|" * (1 + len(VIAS))]
            for name in names:
                cells = [_backend_cell(b["reproduce"][name], None)] + [_backend_cell(b[v][name], v) for v in VIAS]
                L.append(f"| {name} | " + " | ".join(cells) + " |")
        L += ["", f"Paper: {PAPER['via']}.", "",
              "Reading the via-point rows: robust tracking (Eq. 11) judges the state by the likelihood under the "
              "*conditioned* task distribution, whose σ shrinks to the conditioning σ at 0.66 s; a sampled state "
              "approaching the via-point is then 'outside' (γ → 0), and the soft K^SC law of Eq. 12 replaces the "
              "exact gains just when they are needed. The plain rows show what the exact gains do there."]
        return "\n".join(L)

    def plots(self, figures, trials, settings, out: Path) -> list[str]:
        plt = pyplot()

        m = _models(settings_key(settings, MODEL_KEYS))
        sampled = [t for t in trials if t["kind"] == "sampled"]
        files = []
        rows = [("reproduce", None, "tab:orange"), ("via_a", None, "tab:green"), ("via_b", None, "tab:red"),
                ("drift_robust", "drift_plain", "tab:green")]
        fig, axes = plt.subplots(4, 2, figsize=(10, 11), sharex=True)
        for k, (case, other, col) in enumerate(rows):
            for j, ax in enumerate(axes[k]):
                for cc, cl in ((case, col), (other, "tab:gray")):
                    if cc is None:
                        continue
                    good = [t["cases"][cc] for t in sampled if t["cases"][cc]["ok"]]
                    if len(good) < 2:
                        continue
                    n = min(len(r["t"]) for r in good)
                    grid = np.asarray(good[0]["t"][:n])
                    E = np.array([np.asarray(r["ee"])[:n, j] for r in good])
                    if cc == case:
                        d = demo_statistics(m, grid)
                        ax.fill_between(grid, d["mean"][:, j] - 2 * d["std"][:, j], d["mean"][:, j] + 2 * d["std"][:, j],
                                        color="tab:blue", alpha=0.25, label="demonstrated ±2σ")
                        ax.plot(grid, d["mean"][:, j], color="tab:blue")
                    mu, sd = E.mean(0), E.std(0, ddof=1)
                    ax.fill_between(grid, mu - 2 * sd, mu + 2 * sd, color=cl, alpha=0.3, label=f"{cc} ±2σ")
                    ax.plot(grid, mu, color=cl)
                if case in VIAS:
                    ax.plot([scen.VIA_TIME], [scen.VIA_POINTS[case][j]], "ks", mfc="none", ms=9)
                    gg = np.linspace(0.0, m["ee"].duration, 101)
                    ax.plot(gg, _conditioned(m, case, settings.via_std, gg)[0][:, j], "k--", lw=0.8,
                            label="conditioned ProMP mean")
                if k == 0:
                    ax.axvline(0.33, color="k", lw=0.5, ls=":")
                ax.set_ylabel(f"{'xy'[j]} [m]")
                if k == 3:
                    ax.set_xlabel("t [s]")
            axes[k][0].legend(fontsize=7, loc="best")
        fig.suptitle("end-effector distribution: demonstrated (blue) vs reproduced")
        fig.tight_layout()
        fig.savefig(out / "tracking-distribution.png", dpi=90)
        plt.close(fig)
        files.append("tracking-distribution.png")
        mean_runs = next((t for t in trials if t["kind"] == "mean"), None)
        if mean_runs is not None:
            robot = m["robot"]
            fig, ax = plt.subplots(figsize=(7, 6))
            for case, col in (("reproduce", "k"), ("via_a", "tab:green"), ("via_b", "tab:red")):
                res = mean_runs["runs"][case]["ours"]
                t, q = np.asarray(res["t"]), np.asarray(res["q"])
                for tk in (0.0, 0.33, 0.66, 1.0):
                    i = _at(t, tk)
                    pts = np.array([robot.frame_position(q[i], f)[:2] for f in robot.frames if f != "link_1"])
                    ax.plot(pts[:, 0], pts[:, 1], "-o", color=col, alpha=0.35 if case != "reproduce" else 0.7, ms=2)
                ee = np.asarray(res["ee"])
                ax.plot(ee[:, 0], ee[:, 1], color=col, lw=1.5, label=case)
            for v, col in zip(VIAS, ("tab:green", "tab:red")):
                p = scen.VIA_POINTS[v]
                ax.add_patch(plt.Rectangle((p[0] - 0.1, p[1] - 0.1), 0.2, 0.2, fill=False, color=col))
            ax.set_aspect("equal")
            ax.set_xlabel("x [m]")
            ax.set_ylabel("y [m]")
            ax.set_title("mean reproductions at t = 0, 0.33, 0.66, 1 s (Fig. 2); boxes: 20 cm around the via-points",
                         fontsize=9)
            ax.legend()
            fig.tight_layout()
            fig.savefig(out / "tracking-configurations.png", dpi=90)
            plt.close(fig)
            files.append("tracking-configurations.png")
            fig, ax = plt.subplots(figsize=(6.5, 3.5))
            for case, ls in (("reproduce", "-"), ("via_a", "--")):
                p = mean_runs["runs"][case]["ours"]["profile"]
                ax.semilogy(p["t"], p["task_var"], ls, color="tab:orange", label=f"{case}: task, tr Σx")
                ax.semilogy(p["t"], p["prior_var"], ls, color="tab:blue", label=f"{case}: joint prior, tr J Σq Jᵀ")
            ax.axvline(0.33, color="k", lw=0.5, ls=":")
            ax.axvline(scen.VIA_TIME, color="k", lw=0.5, ls=":")
            ax.set_xlabel("t [s]")
            ax.set_ylabel("variance [(m/s²)²]")
            ax.set_title("priority profile (mean-command runs): the lower variance wins", fontsize=9)
            ax.legend(fontsize=7)
            fig.tight_layout()
            fig.savefig(out / "tracking-priority.png", dpi=90)
            plt.close(fig)
            files.append("tracking-priority.png")
        return files


def _conditioned(m: Mapping[str, Any], via: str, via_std: float, grid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean and σ of the task-space ProMP conditioned on ``via`` (the adapted distribution), on ``grid``."""
    p = m["ee"].condition(scen.VIA_TIME, scen.VIA_POINTS[via], via_std ** 2 * np.eye(2))
    tt = np.clip(grid, 0.0, p.duration)
    return p.mean(tt)[:, :2], np.sqrt(np.einsum("tii->ti", p.cov(tt))[:, :2])


def _solver_name(solver: SolverConfig) -> str:
    sv = solver.as_dict()
    opts = ", ".join(f"{k}={v}" for k, v in sv.items() if k != "name")
    return sv["name"] + (f" ({opts})" if opts else "")


def _at(grid: np.ndarray, t: float) -> int:
    return int(np.argmin(np.abs(np.asarray(grid) - t)))


def _cm(v: Sequence[float]) -> str:
    return f"({v[0]:.1f}, {v[1]:.1f})"


def _via_distance(t: np.ndarray, ee: np.ndarray, via: str) -> float:
    return float(100 * np.linalg.norm(ee[_at(t, scen.VIA_TIME)] - scen.VIA_POINTS[via]))


def _backend_cell(res: Mapping[str, Any], via: str | None) -> str:
    if not res["ok"]:
        return "failed"
    z = f"{res['joint_z_rms']:.2f}"
    return z if via is None else f"{res['via_distance_cm']:.2f} / {z}"


def _distribution_metrics(grid: np.ndarray, E: np.ndarray, demo: Mapping[str, np.ndarray], T: float,
                          via: str | None) -> dict[str, Any]:
    """Reproduced (rollouts ``E`` (n, T, 2)) vs demonstrated distribution on ``grid``."""
    mu, sd = E.mean(0), E.std(0, ddof=1)
    w = grid >= 0.1 * T
    err = 100 * np.linalg.norm(mu - demo["mean"], axis=1)
    z = np.abs(mu - demo["mean"]) / demo["std"]
    ratio = sd / demo["std"]
    inside = np.all(np.abs(E - demo["mean"]) <= 2 * demo["std"], axis=2)[:, w]
    i33 = _at(grid, 0.33)
    out: dict[str, Any] = {
        "mean_error_cm": {"time_mean": float(err[w].mean()), "max": float(err[w].max()), "final": float(err[-1])},
        "mean_z_max": float(z[w].max()),
        "std_ratio_median": np.median(ratio[w], axis=0).tolist(),
        "std_ratio_at_0.33": ratio[i33].tolist(),
        "frac_in_2sigma": float(inside.mean()),
        "start_offset_cm": mean_std(100 * np.linalg.norm(E[:, 0] - demo["mean"][0], axis=1)),
        "std_cm_at_0.33": (100 * sd[i33]).tolist(),
        "series": {"t": grid.tolist(), "mean": mu.tolist(), "std": sd.tolist()},
    }
    if via is not None:
        i = _at(grid, scen.VIA_TIME)
        d = 100 * np.linalg.norm(E[:, i] - scen.VIA_POINTS[via], axis=1)
        out["via"] = {"mean_distance_cm": float(100 * np.linalg.norm(mu[i] - scen.VIA_POINTS[via])),
                      "distance_cm": mean_std(d), "frac_within_1cm": float(np.mean(d < 1.0))}
    return out
