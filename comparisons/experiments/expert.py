"""``expert`` (Sec. V-B, Fig. 4–5): prioritize hand-written controllers together with a learned one.

**Planar, 13 DoF** (Fig. 5).  The two-arm planar robot tracks a *learned*
hip movement — a ProMP over the hip's (x, y) fitted to demonstrations in
which the hip sways sideways at the constant height of 2.5 m
(:mod:`comparisons.demos.planar_two_arm`) — while two *expert* PD
attractors with high gains (``kp`` = 100 1/s², ``kd`` = 20 1/s) and low
variance (``Σ = 1e-3 I`` (m/s²)², the paper's "Σu = 10^3" read as 10⁻³)
pull the end-effectors to (−2, 6) m and (2, 6) m
(:class:`tasks.ExpertPDTask`, with the feed-forward of its law:
``ExpertPDTask(target_acceleration=...)``).  The expert's set-point moves from the
end-effector's start to its target on a minimum-jerk path in
``approach_time`` = 1 s and then stays (the attractor itself is the
paper's; the moving set-point only avoids a 500 m/s² step at t = 0 from
5 m away).  The joint-space prior is a posture attractor towards the start
posture (``PosturePrior``, kp = 10, Σ = I): it holds what no task asks for.
Cases (each trial runs all three from the same demonstrations and start):

* ``ours``: hip ProMP task (robust tracking, Eq. 10–12) + both experts,
  combined by the configured solver;
* ``strict``: the same tasks as a strict null-space hierarchy
  (hip > left > right, identity weighting): the expert-knowledge
  alternative that ignores the variances;
* ``no_hip``: the experts alone over the posture prior — what the hip does
  when its learned task is left out.

The protocol (docs/protocol.md) sets the free choices, ``protocol =
"protocol"`` (the default):

* **P1**: the hip ProMP's basis count and Σ_w shrinkage by held-out
  likelihood over its training demonstrations
  (:mod:`comparisons.experiments.promp_choice`);
* **P2**: the posture prior's width ``Σ = s I`` (kp unchanged), s ∈ {0.1, 1,
  10, 100}, for the planar robot and for the iCub separately, on validation
  draws from :func:`~comparisons.experiments.protocol.validation_sequence`
  of the trial's seed (never the trial's own draws): for the planar robot a
  validation set of hip demonstrations (its ProMP by P1 on them) and
  ``validation_starts`` = 3 start postures; for the iCub 3 target draws.
  Criterion: the mean over the validation draws of the worst task error of
  ``ours`` (planar: the hip's max height error and both end-effector
  errors; iCub: each hand's error at its own time), in cm, compared at
  1e-3 cm (a tie goes to the smaller s); a failed run scores ∞.

``protocol = "fixed"`` gives the choices of before the protocol: the hip
ProMP's plain fit (15 basis functions, ``Σ_w`` not shrunk: with shrinkage
the exact gains amplified the start's small offset from the ProMP's mean
state, docs/experiments.md, "Why a setting is what it is") and ``s = 1`` for
both robots.  A field given in ``[experiment]`` (``n_basis``,
``shrinkage``, ``shrinkage_target``, ``posture_cov``, ``icub_posture_cov``)
holds that choice in either mode.

Metrics: the hip's height error |y_hip − 2.5| (max over the movement and
RMS), its sideways deviation from the ProMP's mean, and both end-effector
errors at the end (t = 2 s); rule P3's headline figures over the trials
(:func:`~comparisons.experiments.common.headline`), and ``ours`` paired with
``strict`` and ``no_hip`` trial by trial
(:func:`~comparisons.experiments.common.paired_difference`).  Each trial draws new hip demonstrations (so a
new hip ProMP) and a start posture perturbed by N(0, ``q0_std``²) per joint.

**iCub** (Fig. 4; :mod:`comparisons.demos.icub_expert`).  Root fixed (the
hip stays fixed), posture prior towards the start, two expert PD attractors
on ``left_hand``/``right_hand`` (x, y, z) with a *time-varying* covariance:
each set-point moves to its target on a minimum-jerk path over the
``icub_approach`` = 0.8 s before the hand's own time t_i (1.0 s left, 2.0 s
right), and ``Σ_i(t) = (σ²_precise + σ²_loose (1 − a(t))) I`` with
``a = 1`` on that approach window and Gaussian shoulders of ``icub_width``
= 0.3 s outside it — precise (1e-3) while the hand approaches and at t_i,
loose (10) elsewhere, so the posture prior wins away from the hand's time
and the two hands are never precise at once.  Cases: ``ours`` (the
configured solver) and ``strict`` (the same tasks as a hard hierarchy,
left > right, which cannot use the covariances).  Reported: each hand's error at its own time, and (to show the
priority really is time-varying) its distance from the target at the other
hand's time.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from functools import lru_cache
from pathlib import Path
from typing import Any, Literal

import numpy as np

import robots
from tasks import ExpertPDTask, FrameProMPTask, PosturePrior
from wbc.config import SolverConfig
from wbc.controller import WholeBodyController
from wbc.solvers import make_solver

from ..demos import icub_expert as icub_scene
from ..demos import planar_two_arm as scen
from ..demos.ik import minimum_jerk
from ..experiment import Experiment, fmt_ms, mean_std, pyplot
from ..settings import PlantKind, Settings, ShrinkageTarget
from . import promp_choice
from .common import headline, paired_difference, policy, reproduce, robot_limits
from .protocol import P1_N_BASIS, P1_SHRINKAGE, P1_TARGETS, p2_choice, protocol_lines, validation_sequence

EES = ("left_ee", "right_ee")
HANDS = ("left_hand", "right_hand")
PLANAR_CASES = ("ours", "strict", "no_hip")
ICUB_CASES = ("ours", "strict")
#: Link frames of the stick figure (Fig. 5).
CHAINS = (("torso_1", "torso_2", "torso_3", "hip"),
          ("hip", "left_2", "left_3", "left_4", "left_5", "left_ee"),
          ("hip", "right_2", "right_3", "right_4", "right_5", "right_ee"))


@lru_cache(maxsize=2)
def _robot(name: str) -> Any:
    return robots.load(name)


def setpoint(x0: np.ndarray, goal: np.ndarray, t_start: float, t_end: float
             ) -> tuple[Callable[[float], np.ndarray], Callable[[float], np.ndarray], Callable[[float], np.ndarray]]:
    """A minimum-jerk set-point ``x0 → goal`` over ``[t_start, t_end]``: position, velocity, acceleration."""
    x0, goal = np.asarray(x0, float), np.asarray(goal, float)
    T = t_end - t_start

    def tau(t: float) -> float:
        return min(max((t - t_start) / T, 0.0), 1.0)

    def pos(t: float) -> np.ndarray:
        return x0 + minimum_jerk((t - t_start) / T) * (goal - x0)

    def vel(t: float) -> np.ndarray:
        z = tau(t)
        return (30 * z**2 - 60 * z**3 + 30 * z**4) / T * (goal - x0)

    def acc(t: float) -> np.ndarray:
        z = tau(t)
        return (60 * z - 180 * z**2 + 120 * z**3) / T**2 * (goal - x0)

    return pos, vel, acc


def time_varying_cov(t_on: float, t_i: float, precise: float, loose: float, width: float, dim: int = 3
                     ) -> Callable[[float], np.ndarray]:
    """``(precise + loose (1 − a(t))) I``, ``a = 1`` on ``[t_on, t_i]`` with Gaussian shoulders of
    ``width`` s outside: the task matters while its hand approaches, up to its own time ``t_i``."""
    def cov(t: float) -> np.ndarray:
        gap = max(t_on - t, 0.0, t - t_i)
        return (precise + loose * (1.0 - np.exp(-0.5 * (gap / width) ** 2))) * np.eye(dim)

    return cov


@dataclass(frozen=True)
class ExpertSettings(Settings):
    """``expert``: ``trials`` trials.  Planar: experts' gains ``kp`` (1/s²), ``kd`` (1/s) and covariance
    ``expert_cov`` ((m/s²)²), set-point moved in ``approach_time`` s; posture prior ``posture_kp``,
    width ``posture_cov`` (planar) and ``icub_posture_cov``; hip ProMP from ``hip_demos`` demonstrations with
    ``n_basis``, ``shrinkage``, ``shrinkage_target``.  ``protocol``: ``"protocol"`` chooses what is not given
    (None) by rule P1 (grid ``p1_n_basis`` × ``p1_shrinkage`` × ``p1_targets``) and P2 (the widths in
    ``p2_posture`` on ``validation_starts`` validation draws), ``"fixed"`` takes 15, 0, diagonal and s = 1.
    Start perturbed by N(0, ``q0_std``²) rad; ``plant`` at ``dt`` s, a path point every
    ``record_every`` steps.  iCub (if ``icub``): covariance ``icub_precise`` … ``icub_precise +
    icub_loose`` with shoulders ``icub_width`` s, approach ``icub_approach`` s; ``icub_plant`` at
    ``icub_dt`` s, a point every ``icub_record_every`` steps."""

    kp: float = 100.0
    kd: float = 20.0
    expert_cov: float = 1e-3
    approach_time: float = 1.0
    posture_kp: float = 10.0
    posture_cov: float | None = None
    icub_posture_cov: float | None = None
    robust: bool = True
    protocol: Literal["protocol", "fixed"] = "protocol"
    n_basis: int | None = None
    shrinkage: float | None = None
    shrinkage_target: ShrinkageTarget | None = None
    p1_n_basis: tuple[int, ...] = P1_N_BASIS
    p1_shrinkage: tuple[float, ...] = P1_SHRINKAGE
    p1_targets: tuple[ShrinkageTarget, ...] = P1_TARGETS
    p2_posture: tuple[float, ...] = (0.1, 1.0, 10.0, 100.0)
    validation_starts: int = 3
    q0_std: float = 0.01
    icub_precise: float = 1e-3
    icub_loose: float = 10.0
    icub_width: float = 0.3
    icub_approach: float = 0.8
    hip_demos: int = 10
    dt: float = 0.001
    plant: PlantKind = "bullet"
    record_every: int = 10
    icub: bool = True
    icub_dt: float = 0.002
    icub_plant: PlantKind = "kinematic"
    icub_record_every: int = 5

    positive = ("expert_cov", "approach_time", "posture_cov", "icub_posture_cov", "icub_precise", "icub_width",
                "icub_approach", "hip_demos", "n_basis", "p1_n_basis", "p2_posture", "validation_starts", "dt",
                "record_every", "icub_dt", "icub_record_every")


FULL = ExpertSettings(trials=10)
#: Smoke: P1 over 4 candidates instead of 45 (so its hip ProMP has 10 basis functions or fewer), P2 with one
#: candidate, s = 1 (no validation run; tests/comparisons/test_expert.py runs P2 itself).
SMOKE = replace(FULL, trials=1, hip_demos=6, dt=0.005, plant="kinematic", record_every=2, icub_dt=0.01,
                icub_record_every=1, p1_n_basis=(5, 10), p1_shrinkage=(0.0, 0.5), p1_targets=("diagonal",),
                p2_posture=(1.0,), validation_starts=1)
#: The choices of before the protocol (``protocol = "fixed"``).
FIXED_PROMP = {"n_basis": 15, "shrinkage": 0.0, "shrinkage_target": "diagonal"}
FIXED_POSTURE = 1.0
#: P2's scores are compared at this resolution (cm): closer scores are a tie, which goes to the smaller width.
P2_RESOLUTION_CM = 1e-3


class Expert(Experiment):
    name = "expert"
    section = "Sec. V-B, Fig. 4–5"
    summary = "two-arm planar robot and iCub: learned hip movement + expert PD attractors on the end-effectors"
    seeds_by = "trials"
    #: Rule P3/P4: the planar and iCub cases' figures (``headline`` figures) and the paired differences the
    #: claims rest on (ours − strict, ours − no hip, ...).
    headline = ("planar", "icub", "paired")
    #: Rule P4: the posture widths (× 1/100 … × 100 around P2's grid) and the hip ProMP's P1 choices.
    sensitivity = {"posture_cov": (1e-3, 1e-2, 0.1, 1.0, 10.0, 100.0, 1e3, 1e4),
                   "icub_posture_cov": (1e-3, 1e-2, 0.1, 1.0, 10.0, 100.0, 1e3, 1e4),
                   "n_basis": (5, 10, 15, 20, 25, 30, 40), "shrinkage": (0.0, 0.25, 0.5, 0.75, 0.9, 0.95),
                   "shrinkage_target": ("diagonal", "blocks")}

    def settings(self, smoke: bool) -> ExpertSettings:
        return SMOKE if smoke else FULL

    # ------------------------------------------------------------------ trial
    def trial(self, index: int, seed: int, settings: ExpertSettings, solver: SolverConfig) -> dict[str, Any]:
        """One trial: its hip demonstrations, start and iCub targets from ``seed``; the validation draws of P2 from
        ``validation_sequence(seed, 0)`` (planar) and ``(seed, 1)`` (iCub), disjoint from them."""
        rng = np.random.default_rng(seed)
        out: dict[str, Any] = {"planar": self._planar(index, seed, rng, settings, solver)}
        if settings.icub:
            out["icub"] = self._icub(index, seed, rng, settings, solver)
        return out

    @staticmethod
    def _hip_promp(demos: Any, s: ExpertSettings) -> tuple[Any, dict[str, Any]]:
        """The hip ProMP of ``demos`` with its setting by ``s.protocol`` (rule P1), and the setting's record."""
        rec = promp_choice.choose(demos.times, demos.channels["hip"], protocol=s.protocol,
                                  given={k: getattr(s, k) for k in promp_choice.KEYS}, fixed=FIXED_PROMP,
                                  grid={"n_basis": s.p1_n_basis, "shrinkage": s.p1_shrinkage,
                                        "targets": s.p1_targets}, name="hip")
        return promp_choice.fit(demos.times, demos.channels["hip"], rec), rec

    @staticmethod
    def _choose_width(name: str, given: float | None, s: ExpertSettings, score: Callable[[float], float],
                      data: str) -> tuple[float, dict[str, Any] | None]:
        """Rule P2 for a posture width: ``given`` if set, ``FIXED_POSTURE`` under ``protocol = "fixed"``, else
        the width of ``s.p2_posture`` with the lowest ``score`` (cm, at ``P2_RESOLUTION_CM``; the smaller width
        on a tie) and its :func:`p2_choice` record."""
        if given is not None:
            return float(given), None
        if s.protocol == "fixed":
            return FIXED_POSTURE, None
        grid = sorted(float(w) for w in s.p2_posture)
        if len(grid) == 1:  # nothing to choose: no validation run
            return grid[0], p2_choice(name, grid, ["not run (one candidate)"], grid[0], "the only candidate", data)
        scores = [score(w) for w in grid]
        keyed = [round(x / P2_RESOLUTION_CM) if np.isfinite(x) else np.inf for x in scores]
        best = grid[int(np.argmin(keyed))]  # argmin takes the first: the smaller width on a tie
        rule = (f"lowest mean over the validation draws of the worst task error of ours (cm, at "
                f"{P2_RESOLUTION_CM:g}); a tie goes to the smaller s")
        return best, p2_choice(name, grid, [float(x) for x in scores], best, rule, data)

    def _planar_runs(self, robot: Any, hip_promp: Any, q0: np.ndarray, s: ExpertSettings, solver: SolverConfig,
                     width: float, cases: Sequence[str], frames: Sequence[str]) -> dict[str, tuple[Any, dict]]:
        """The planar ``cases`` from ``q0`` with the posture prior ``Σ = width I``: ``{case: (rollout, figures)}``."""
        dt = s.dt
        T = hip_promp.duration
        hip = FrameProMPTask(robot, "hip", policy(hip_promp, dt, s.robust), coords="xy", name="hip")
        experts = []
        for f in EES:
            pos, vel, acc = setpoint(robot.frame_position(q0, f)[:2], scen.EXPERT_TARGETS[f], 0.0,
                                     s.approach_time)
            experts.append(ExpertPDTask(robot, f, pos, kp=s.kp, kd=s.kd, cov=s.expert_cov,
                                        coords="xy", name=f, target_velocity=vel, target_acceleration=acc))
        prior = PosturePrior(scen.HOME_Q, kp=s.posture_kp, cov=width)
        hip_mean = lambda ts: np.asarray([hip_promp.mean(min(t, T))[:2] for t in ts])  # noqa: E731
        table = {"ours": ([hip, *experts], solver.make()), "strict": ([hip, *experts], make_solver("strict")),
                 "no_hip": (experts, solver.make())}
        out: dict[str, tuple[Any, dict]] = {}
        for case in cases:
            tasks, solv = table[case]
            r = reproduce(WholeBodyController(robot, prior, tasks, solv, limits=robot_limits(s)), s.plant, dt, q0, T,
                          frames, every=s.record_every)
            H = r.frames["hip"][:, :2]
            dev = np.abs(H[:, 1] - scen.HIP[1])
            res = {"ok": r.ok, "reason": r.reason,
                   "hip_height_max_cm": 100 * float(dev.max()), "hip_height_rms_cm": 100 * float(np.sqrt(np.mean(dev**2))),
                   "hip_x_dev_max_cm": 100 * float(np.abs(H[:, 0] - hip_mean(r.t)[:, 0]).max())}
            for f in EES:
                res[f"{f}_err_cm"] = 100 * float(np.linalg.norm(r.frames[f][-1, :2] - scen.EXPERT_TARGETS[f]))
            out[case] = (r, res)
        return out

    def _planar(self, index: int, seed: int, rng: np.random.Generator, s: ExpertSettings, solver: SolverConfig
                ) -> dict[str, Any]:
        robot = _robot("planar_two_arm")
        demos = scen.hip_demos(robot, s.hip_demos, rng, sub_dt=0.005)
        hip_promp, hip_rec = self._hip_promp(demos, s)
        T = hip_promp.duration
        q0 = scen.HOME_Q + s.q0_std * rng.standard_normal(robot.nv)
        protocol: dict[str, Any] = {"promp_settings": {"hip": hip_rec}}
        if s.posture_cov is None and s.protocol == "protocol":
            # validation: its own hip demonstrations (and P1 on them) and starts, never this trial's; drawn on the
            # first call of the score (P2 with one candidate runs nothing)
            val: dict[str, Any] = {}

            def validation() -> dict[str, Any]:
                if not val:
                    vrng = np.random.default_rng(validation_sequence(seed, 0))
                    vdemos = scen.hip_demos(robot, s.hip_demos, vrng, sub_dt=0.005)
                    val["promp"], protocol["promp_settings"]["hip (validation set)"] = self._hip_promp(vdemos, s)
                    val["starts"] = [scen.HOME_Q + s.q0_std * vrng.standard_normal(robot.nv)
                                     for _ in range(s.validation_starts)]
                return val

            def score(width: float) -> float:
                v = validation()
                worst = []
                for v0 in v["starts"]:
                    r, res = self._planar_runs(robot, v["promp"], v0, s, solver, width, ["ours"], ["hip", *EES])["ours"]
                    worst.append(max(res["hip_height_max_cm"], *(res[f"{f}_err_cm"] for f in EES)) if r.ok else np.inf)
                return float(np.mean(worst))
        else:
            score = None  # type: ignore[assignment]
        width, choice = self._choose_width("posture width s (planar)", s.posture_cov, s, score,  # type: ignore[arg-type]
                                           f"{s.hip_demos} hip demonstrations and {s.validation_starts} starts from "
                                           f"validation_sequence(trial seed, 0)")
        protocol["posture_cov"] = width
        if choice is not None:
            protocol["p2"] = [choice]
        frames = ["hip", *EES] + (sorted({f for c in CHAINS for f in c} - {"hip", *EES}) if index == 0 else [])
        runs = self._planar_runs(robot, hip_promp, q0, s, solver, width, PLANAR_CASES, frames)
        cases = {case: res for case, (_, res) in runs.items()}
        out: dict[str, Any] = {"cases": cases, "protocol": protocol}
        if index == 0:
            out["paths"] = {case: {"t": r.t.tolist(), **{f: r.frames[f][:, :2].tolist() for f in frames}}
                            for case, (r, _) in runs.items()}
            ts = np.linspace(0, T, 41)
            out["hip_promp"] = {"t": list(ts), "mean": [hip_promp.mean(t)[:2].tolist() for t in ts],
                                "std": [np.sqrt(np.diag(hip_promp.cov(t))[:2]).tolist() for t in ts]}
        return out

    def _icub_runs(self, robot: Any, q0: np.ndarray, targets: Mapping[str, np.ndarray], s: ExpertSettings,
                   solver: SolverConfig, width: float, cases: Sequence[str]) -> dict[str, tuple[Any, dict]]:
        """The iCub ``cases`` towards ``targets`` with the posture prior ``Σ = width I``."""
        times = {"left_hand": icub_scene.LEFT_TIME, "right_hand": icub_scene.RIGHT_TIME}
        tasks = []
        for f in HANDS:
            t_i = times[f]
            pos, vel, acc = setpoint(robot.frame_position(q0, f), targets[f], t_i - s.icub_approach, t_i)
            tasks.append(ExpertPDTask(robot, f, pos, kp=s.kp, kd=s.kd, target_acceleration=acc,
                                      cov=time_varying_cov(t_i - s.icub_approach, t_i,
                                                           s.icub_precise, s.icub_loose,
                                                           s.icub_width),
                                      coords="xyz", name=f, target_velocity=vel))
        prior = PosturePrior(q0, kp=s.posture_kp, cov=width)
        solvers = {"ours": solver.make, "strict": lambda: make_solver("strict")}
        out: dict[str, tuple[Any, dict]] = {}
        for case in cases:
            r = reproduce(WholeBodyController(robot, prior, tasks, solvers[case](), limits=robot_limits(s)),
                          s.icub_plant, s.icub_dt, q0, icub_scene.DURATION, [*HANDS, "hip"],
                          every=s.icub_record_every)
            res: dict[str, Any] = {"ok": r.ok, "reason": r.reason,
                                   "hip_motion_cm": 100 * float(np.abs(r.frames["hip"] - r.frames["hip"][0]).max())}
            for f, other in (("left_hand", "right_hand"), ("right_hand", "left_hand")):
                dist = np.linalg.norm(r.frames[f] - targets[f], axis=1)
                res[f"{f}_err_cm"] = 100 * float(dist[int(np.argmin(np.abs(r.t - times[f])))])
                res[f"{f}_at_other_time_cm"] = 100 * float(dist[int(np.argmin(np.abs(r.t - times[other])))])
                res[f"{f}_start_cm"] = 100 * float(dist[0])
            out[case] = (r, res)
        return out

    def _icub(self, index: int, seed: int, rng: np.random.Generator, s: ExpertSettings, solver: SolverConfig
              ) -> dict[str, Any]:
        robot = _robot("icub")
        q0 = icub_scene.home_q(robot)
        targets = icub_scene.sample_targets(robot, rng)
        if s.icub_posture_cov is None and s.protocol == "protocol":
            vrng = np.random.default_rng(validation_sequence(seed, 1))
            draws = [icub_scene.sample_targets(robot, vrng) for _ in range(s.validation_starts)]

            def score(width: float) -> float:
                worst = []
                for tg in draws:
                    r, res = self._icub_runs(robot, q0, tg, s, solver, width, ["ours"])["ours"]
                    worst.append(max(res["left_hand_err_cm"], res["right_hand_err_cm"]) if r.ok else np.inf)
                return float(np.mean(worst))
        else:
            score = None  # type: ignore[assignment]
        width, choice = self._choose_width("posture width s (iCub)", s.icub_posture_cov, s, score,  # type: ignore[arg-type]
                                           f"{s.validation_starts} target draws from validation_sequence(trial seed, 1)")
        runs = self._icub_runs(robot, q0, targets, s, solver, width, ICUB_CASES)
        out: dict[str, Any] = {"targets": {f: targets[f].tolist() for f in HANDS},
                               "cases": {case: res for case, (_, res) in runs.items()},
                               "protocol": {"posture_cov": width, **({"p2": [choice]} if choice is not None else {})}}
        if index == 0:
            out["paths"] = {case: {"t": r.t.tolist(), **{f: np.linalg.norm(r.frames[f] - targets[f], axis=1).tolist()
                                                         for f in HANDS}} for case, (r, _) in runs.items()}
        return out

    # -------------------------------------------------------------- summaries
    def summarize(self, trials: Sequence[dict[str, Any]], settings: ExpertSettings) -> dict[str, Any]:
        """Rule P3: every case's figures as :func:`headline` figures over the trials (one reproduction each, in
        trial order), ``paired``: ours minus each other case trial by trial, ``protocol``: the P1 and P2 records."""
        figs: dict[str, Any] = {"planar": {}}
        keys = ("hip_height_max_cm", "hip_height_rms_cm", "hip_x_dev_max_cm", "left_ee_err_cm", "right_ee_err_cm")
        for case in PLANAR_CASES:
            cs = [t["planar"]["cases"][case] for t in trials]
            figs["planar"][case] = {"failed": int(sum(not c["ok"] for c in cs)),
                                    **{k: headline([c[k] for c in cs]) for k in keys}}
        figs["paired"] = {"planar": {
            f"ours_minus_{other}": {k: paired_difference([[t["planar"]["cases"]["ours"][k] for t in trials]],
                                                         [[t["planar"]["cases"][other][k] for t in trials]])
                                    for k in keys}
            for other in PLANAR_CASES if other != "ours"}}
        protocol: dict[str, Any] = {"planar": {
            "promp_settings": {name: promp_choice.tally([t["planar"]["protocol"]["promp_settings"][name]
                                                         for t in trials if name in t["planar"]["protocol"]["promp_settings"]])
                               for name in (trials[0]["planar"]["protocol"]["promp_settings"] if trials else {})},
            "posture_cov": [t["planar"]["protocol"]["posture_cov"] for t in trials],
            "p2": [c for t in trials for c in t["planar"]["protocol"].get("p2", [])]}}
        if all("icub" in t for t in trials) and trials:
            figs["icub"] = {}
            for case in ICUB_CASES:
                ic = [t["icub"]["cases"][case] for t in trials]
                figs["icub"][case] = {"failed": int(sum(not c["ok"] for c in ic)),
                                      "hip_motion_cm": max(c["hip_motion_cm"] for c in ic),
                                      **{f"{f}_{k}": headline([c[f"{f}_{k}"] for c in ic])
                                         for f in HANDS for k in ("err_cm", "at_other_time_cm", "start_cm")}}
            figs["paired"]["icub"] = {"ours_minus_strict": {
                f"{f}_{k}": paired_difference([[t["icub"]["cases"]["ours"][f"{f}_{k}"] for t in trials]],
                                              [[t["icub"]["cases"]["strict"][f"{f}_{k}"] for t in trials]])
                for f in HANDS for k in ("err_cm", "at_other_time_cm")}}
            protocol["icub"] = {"posture_cov": [t["icub"]["protocol"]["posture_cov"] for t in trials],
                                "p2": [c for t in trials for c in t["icub"]["protocol"].get("p2", [])]}
        figs["protocol"] = protocol
        return figs

    def report(self, figures: Mapping[str, Any], settings: ExpertSettings, solver: SolverConfig) -> str:
        s = settings
        P = figures["planar"]
        lines = ["# expert (Sec. V-B, Fig. 4-5)", "",
                 f"{s.trials} trials. Planar 13-DoF robot: hip ProMP from {s.hip_demos} demonstrations "
                 f"(its setting: \"Protocol\" below), experts kp = {s.kp:g}, "
                 f"kd = {s.kd:g}, Σ = {s.expert_cov:g} I, plant `{s.plant}` at dt = {s.dt} s, "
                 f"robust tracking {'on' if s.robust else 'off'}.", "",
                 "The paper gives no numbers for this experiment, only that the robot \"reproduces accurately the hip "
                 "movement staying at the desired height and places its end-effectors at the desired locations\" "
                 "(Fig. 5) and, for the iCub, that it \"can successfully perform all tasks\" (Fig. 4).", "",
                 "## Planar robot: hip at 2.5 m, end-effectors to (−2, 6) and (2, 6) (mean ± std over trials)", "",
                 "| case | hip height error, max (cm) | hip height error, RMS (cm) | hip x off the ProMP mean, max (cm) "
                 "| left EE error (cm) | right EE error (cm) | failed |",
                 "|---|---|---|---|---|---|---|"]
        labels = {"ours": "ours (configured solver)",
                  "strict": "strict hierarchy (hip > left > right)", "no_hip": "experts only (no hip task)"}
        for case in PLANAR_CASES:
            c = P[case]
            lines.append(f"| {labels[case]} | {fmt_ms(c['hip_height_max_cm'])} | {fmt_ms(c['hip_height_rms_cm'])} | "
                         f"{fmt_ms(c['hip_x_dev_max_cm'])} | {fmt_ms(c['left_ee_err_cm'], digits=3)} | "
                         f"{fmt_ms(c['right_ee_err_cm'], digits=3)} | {c['failed']} |")
        lines += ["", "The hip ProMP is precise in height (the demonstrations hold y = 2.5 m up to a few mm) and loose "
                  "sideways (the sway's via point varies by ±10 cm): under the combination the hip gives way sideways, "
                  "where its variance is large, and keeps its height, where it is small."]
        if "icub" in figures:
            I = figures["icub"]
            lines += ["", "## iCub: a target for each hand at its own time, root (hip) fixed", "",
                      f"Time-varying covariance {s.icub_precise:g} (over the {s.icub_approach} s approach up to the "
                      f"hand's own time) … {s.icub_precise + s.icub_loose:g} (away from it), shoulders "
                      f"{s.icub_width} s; "
                      f"plant `{s.icub_plant}` at dt = {s.icub_dt} s.", "",
                      "| case | hand | its time | error at its time (cm) | distance at the other hand's time (cm) "
                      "| distance at the start (cm) |", "|---|---|---|---|---|---|"]
            for case, label in (("ours", "ours (configured solver)"), ("strict", "strict hierarchy (left > right)")):
                for f, t_i in (("left_hand", icub_scene.LEFT_TIME), ("right_hand", icub_scene.RIGHT_TIME)):
                    c = I[case]
                    lines.append(f"| {label} | {f} | {t_i:g} s | {fmt_ms(c[f'{f}_err_cm'], digits=3)} | "
                                 f"{fmt_ms(c[f'{f}_at_other_time_cm'])} | {fmt_ms(c[f'{f}_start_cm'])} |")
            hip = max(I[c]["hip_motion_cm"] for c in ICUB_CASES)
            failed = ", ".join(f"{c} {I[c]['failed']}" for c in ICUB_CASES)
            lines += ["", f"Hip (root_link) motion: {hip:.3g} cm (fixed in the model). Failed rollouts: {failed}.",
                      "", "The strict hierarchy treats both tasks as hard at all times (it has no use for their "
                      "covariance): the left hand is not released after its time."]
        lines += self._paired_lines(figures) + self._protocol_lines(figures, s)
        return "\n".join(lines)

    @staticmethod
    def _paired_lines(figures: Mapping[str, Any]) -> list[str]:
        """Rule P3's verdicts: ours minus each other case, the same trials (demonstrations, start, targets)."""
        paired = figures.get("paired") or {}
        if not paired:
            return []
        out = ["", "## Paired differences (rule P3: the same trials; cm)", "",
               "Ours minus the other case, mean [95 % bootstrap interval over the trials]; a claim only where the "
               "interval excludes zero, \"not distinguishable\" otherwise.", "",
               "| robot | comparison | figure | difference | verdict |", "|---|---|---|---|---|"]
        for robot, per in paired.items():
            for name, table in per.items():
                for key, d in table.items():
                    ci = "–" if d["ci95"] is None else f"[{d['ci95'][0]:+.3g}, {d['ci95'][1]:+.3g}]"
                    verdict = ("fewer than 2 trials: no claim" if d["n"] < 2 else
                               {"larger": "ours larger", "smaller": "ours smaller"}.get(d["verdict"], d["verdict"]))
                    out.append(f"| {robot} | {name.replace('_minus_', ' − ')} | {key} | {d['mean']:+.3g} {ci} | "
                               f"{verdict} |")
        return out

    @staticmethod
    def _protocol_lines(figures: Mapping[str, Any], s: ExpertSettings) -> list[str]:
        """The report's "Protocol" section: P1's hip settings over the trials, P2's posture widths."""
        P = figures.get("protocol") or {}
        if not P:
            return []
        out = ["", "## Protocol (docs/protocol.md)", "",
               f"`protocol = \"{s.protocol}\"`. Rule P1 for the hip ProMP on each trial's {s.hip_demos} training "
               f"demonstrations (grid n_basis ∈ {list(s.p1_n_basis)}, ρ ∈ {list(s.p1_shrinkage)}, targets "
               f"{list(s.p1_targets)}); how often each setting was chosen over the trials, and the mean held-out "
               "log-likelihood of the chosen ones (nats per demonstration):", "",
               "| primitive | setting (n_basis, ρ, target): trials | mean held-out | rule |", "|---|---|---|---|"]
        for name, t in P["planar"]["promp_settings"].items():
            sc = "–" if t["held_out_nats"] is None else f"{t['held_out_nats']:.1f}"
            out.append(f"| {name} | " + "; ".join(f"{k}: {v}" for k, v in t["settings"].items())
                       + f" | {sc} | {'; '.join(t['rules'])} |")
        for robot, label in (("planar", "planar"), ("icub", "iCub")):
            if robot not in P:
                continue
            widths = P[robot]["posture_cov"]
            out += ["", f"Posture prior width s ({label}) per trial: {', '.join(f'{w:g}' for w in widths)}."]
            if P[robot]["p2"]:
                out += ["", f"Rule P2 for the {label} posture width, one row per trial (validation scores in cm):",
                        ""] + protocol_lines(P[robot]["p2"])
            else:
                out += [" Not chosen by P2 here (given in [experiment], or `protocol = \"fixed\"`)."]
        return out

    def plots(self, figures, trials, settings, out: Path) -> list[str]:
        plt = pyplot()

        files: list[str] = []
        tr = next((t for t in trials if "paths" in t["planar"]), None)
        if tr is not None:
            p = tr["planar"]["paths"]
            fig, axes = plt.subplots(1, 2, figsize=(12, 4.8))
            ax = axes[0]
            ours = p["ours"]
            n = len(ours["t"])
            for k, idx in enumerate(np.linspace(0, n - 1, 6).astype(int)):
                shade = 0.8 - 0.7 * k / 5
                for chain in CHAINS:
                    xy = np.array([ours[f][idx] for f in chain])
                    ax.plot(xy[:, 0], xy[:, 1], "-o", color=(shade, shade, 1.0 - 0.5 * shade), ms=2, lw=1.5)
            for f in EES:
                ax.plot(*np.asarray(ours[f]).T, ":", color="tab:green", lw=1)
                ax.plot(*scen.EXPERT_TARGETS[f], "rs", ms=9, mfc="none")
            ax.axhline(scen.HIP[1], color="tab:red", lw=0.8, ls="--")
            ax.set_aspect("equal")
            ax.set_xlabel("x-axis [m]")
            ax.set_ylabel("y-axis [m]")
            ax.set_title("ours: configurations over time (dark = late)")
            ax = axes[1]
            for case, col in (("ours", "tab:blue"), ("strict", "tab:orange"), ("no_hip", "tab:gray")):
                ax.plot(p[case]["t"], np.asarray(p[case]["hip"])[:, 1], color=col, label=case)
            hp = tr["planar"]["hip_promp"]
            m, sd = np.asarray(hp["mean"]), np.asarray(hp["std"])
            ax.fill_between(hp["t"], m[:, 1] - 2 * sd[:, 1], m[:, 1] + 2 * sd[:, 1], color="tab:blue", alpha=0.15,
                            label="hip ProMP ±2σ")
            ax.set_xlabel("t [s]")
            ax.set_ylabel("hip height [m]")
            ax.set_title("hip height (target 2.5 m)")
            ax.legend()
            fig.tight_layout()
            fig.savefig(out / "expert-planar.png", dpi=100)
            plt.close(fig)
            files.append("expert-planar.png")
        tr = next((t for t in trials if "icub" in t and "paths" in t["icub"]), None)
        if tr is not None:
            p = tr["icub"]["paths"]["ours"]
            fig, ax = plt.subplots(figsize=(6.5, 3.8))
            for f, t_i, col in (("left_hand", icub_scene.LEFT_TIME, "tab:blue"),
                                ("right_hand", icub_scene.RIGHT_TIME, "tab:orange")):
                ax.semilogy(p["t"], 100 * np.maximum(np.asarray(p[f]), 1e-6), color=col, label=f)
                ax.axvline(t_i, color=col, ls="--", lw=0.8)
            ax.set_xlabel("t [s]")
            ax.set_ylabel("distance to target [cm]")
            ax.set_title("iCub: each hand precise at its own time (dashed)")
            ax.legend()
            fig.tight_layout()
            fig.savefig(out / "expert-icub.png", dpi=100)
            plt.close(fig)
            files.append("expert-icub.png")
        return files
