"""``tracking`` (Sec. V-A, Fig. 2–3): a joint-space and a task-space ProMP combined on the 7-link planar arm.

Ten demonstrations (:mod:`comparisons.demos.planar_tracking`: IK tracking of a
teacher's reference whose start, via-points, timing and goal are drawn per
demonstration, with independent noise — no variance is written over time;
the end effector is tight at t = 0.33 s because a precise via-point is there)
train a joint-space ProMP (7 joints) and a task-space ProMP (end-effector
x–y).  The joint ProMP's controller is the prior, the end-effector ProMP's
controller the task (``FrameProMPTask``), combined by the configured solver
("ours", Bayesian by default), with robust tracking (Eq. 10–12) at the
``K^SC`` that rule P2 chose, or plain where it chose "off" or a case says so.

**The protocol** (docs/protocol.md).  Rule P1 sets each ProMP's basis count
and the shrinkage of Σ_w and its target by held-out likelihood over the
training demonstrations (:func:`promp_setting`).  Rule P2 sets, on validation
reproductions (a validation demonstration set and validation draws, never a
test trial's; :func:`choices`): ``K^SC`` of ours (grid fractions 0.05–0.4 of
T and "off"), ``K^SC`` of the drift cases' robust arm (the fractions only:
robust vs plain is the claim there) and the damped baseline's λ (11
log-spaced 1e-3…1e2).  ``protocol = "fixed"`` in ``[experiment]`` gives the
choices the figures had before the protocol (:data:`FIXED`); a settings field
given a value fixes that choice alone (:class:`TrackingSettings`).

How the reproduced distribution is made: a rollout starts from a state drawn
from the joint ProMP's distribution at t = 0 (the controller's contract,
docs/promp.md) and at each control step commands a *sample* of the combined
Gaussian over q̈ (Eq. 6–8) instead of its mean — the stochastic controllers'
own noise Σ_u, nothing added.  ``trials`` such rollouts per case give the
reproduced end-effector mean and standard deviation over time, compared with
the demonstrations' (sample statistics, ddof = 1) and with the task-space
ProMP's; each rollout also gets its own figures (:func:`rollout_figures`:
time in the demonstrated 2σ band, distance from the demonstrated mean, the
via-point distance), the headline figures of rule P3 with their bootstrap
intervals, and the paired differences :data:`PAIRS` on the same draws.

Cases (one of each per trial, the same draws across cases):

* ``reproduce``: the combination as learned (Fig. 3 row 1);
* ``reproduce_rest``: the same, every rollout started at rest at the joint
  ProMP's mean start (the spread then comes from Σ_u alone);
* ``reproduce_plain``: the same with the plain ProMP controllers (no Eq. 10–12);
* ``via_a``, ``via_b``: the end-effector ProMP conditioned at t = 0.66 s on
  one of the two via-points of the scenario (σ = ``via_std``), combined with
  the *unconditioned* joint prior — no IK anywhere (Fig. 2, Fig. 3 rows 2–3);
  ``via_a_plain``, ``via_b_plain`` the same with the plain controllers;
* ``drift_robust``, ``drift_plain``: the start is pushed off the demonstrated
  distribution (the ``reproduce`` start with every joint offset by
  N(0, ``drift_std``²), the same for both), robust vs plain controllers
  (Fig. 3 row 4);
* ``reproduce_coarse`` (a cross-check): ``reproduce`` on the kinematic plant
  at ``coarse_dt``;
* ``via_a_mean``, ``via_b_mean``, ``via_a_damped``, ``via_b_damped``: the
  mean command (no sampling) from the same start, ours and the damped
  baseline (Σq = I, Σx = λI, the same tasks and gains) — the baseline's
  paired comparison.

One more trial (the last index) runs each case once with the *mean* command
from the joint ProMP's mean state at t = 0, for the figure like Fig. 2 and
for the backends side by side: the configured solver, ``strict`` (the task as
a hard constraint, identity weighting) and ``damped`` at P2's λ — distance to
the via-point at 0.66 s and how far the joints stray from the demonstrated
joint distribution (RMS over time of the per-joint z-score under the joint
ProMP).

Figures: ``tracking-distribution.png`` (like Fig. 3: x and y over time,
demonstrated ±2σ against reproduced ±2σ; rows reproduce, via a, via b,
drift robust vs plain), ``tracking-configurations.png`` (like Fig. 2),
``tracking-priority.png`` (tr Σx of the task against tr J Σq Jᵀ of the prior
over time, mean-command runs).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from functools import lru_cache
from pathlib import Path
from typing import Any, Literal

import numpy as np

import robots
from tasks import FrameProMPTask, JointProMPPrior
from wbc.config import SolverConfig
from wbc.controller import WholeBodyController
from wbc.errors import ConfigError
from wbc.linalg import psd_sqrt
from wbc.promp import ProMP
from wbc.solvers import make_solver

from ..demos import planar_tracking as scen
from ..experiment import Call, Experiment, Preparation, fmt_ms, mean_std, pyplot, run_preparation
from ..settings import PlantKind, Settings, ShrinkageTarget
from .common import (Rollout, fit_promp, headline, paired_difference, policy, reproduce, robot_limits,
                     robust_gains, settings_key)
from .protocol import choose_promp_settings, p2_choice, protocol_lines, validation_demo_seed, validation_draws

MODEL_KEYS = ("demo_seed", "demos", "n_basis", "shrinkage", "shrinkage_target", "protocol")
SAMPLED = ("reproduce", "reproduce_rest", "reproduce_plain", "via_a", "via_b", "via_a_plain", "via_b_plain",
           "drift_robust", "drift_plain", "reproduce_coarse")
#: mean-command runs from each trial's start: ours and the damped baseline (its λ by rule P2)
MEAN_CASES = ("via_a_mean", "via_b_mean", "via_a_damped", "via_b_damped")
VIAS = tuple(scen.VIA_POINTS)
#: case → the via-point it is conditioned on
CASE_VIA = {"via_a": "via_a", "via_b": "via_b", "via_a_plain": "via_a", "via_b_plain": "via_b",
            "via_a_mean": "via_a", "via_b_mean": "via_b", "via_a_damped": "via_a", "via_b_damped": "via_b"}
#: What the paper states (Sec. V-A, Fig. 2–3): qualitative only, no numbers.
PAPER = {
    "reproduce": "the reproduced distribution follows the demonstrated one accurately (Fig. 3 row 1)",
    "via": "the reproduction passes accurately through both via-points at t = 0.66 s, no IK (Fig. 2, Fig. 3 rows 2–3)",
    "drift": "the robust controller tracks better than the plain one of [2] (Fig. 3 row 4)",
}
#: Today's fixed choices (``protocol = "fixed"``): what the figures before the protocol used.
FIXED: dict[str, Any] = {"n_basis": 15, "shrinkage": 0.5, "shrinkage_target": "blocks", "ksc_fraction": 0.1,
                         "drift_ksc_fraction": 0.1, "damped_lambda": 1e-2}
P1_FIELDS = ("n_basis", "shrinkage", "shrinkage_target")
#: Rule P2's grids (docs/protocol.md): K^SC's time constant as a fraction of T; the damped baseline's λ.
P2_KSC = (0.05, 0.1, 0.2, 0.4)
P2_LAMBDAS = tuple(float(x) for x in np.logspace(-3, 2, 11))
#: Rule P3's paired differences, ``name → (a, b, figure)``: ``a − b`` reproduction by reproduction (same draws).
PAIRS: dict[str, tuple[str, str, str]] = {
    "drift_plain_minus_robust_distance_cm": ("drift_plain", "drift_robust", "distance_cm"),
    "drift_robust_minus_plain_in_band": ("drift_robust", "drift_plain", "in_band"),
    "reproduce_plain_minus_ours_distance_cm": ("reproduce_plain", "reproduce", "distance_cm"),
    "reproduce_ours_minus_plain_in_band": ("reproduce", "reproduce_plain", "in_band"),
    "via_a_plain_minus_ours_via_cm": ("via_a_plain", "via_a", "via_distance_cm"),
    "via_b_plain_minus_ours_via_cm": ("via_b_plain", "via_b", "via_distance_cm"),
    "via_a_damped_minus_ours_via_cm": ("via_a_damped", "via_a_mean", "via_distance_cm"),
    "via_b_damped_minus_ours_via_cm": ("via_b_damped", "via_b_mean", "via_distance_cm"),
}


@lru_cache(maxsize=4)
def _models(key: tuple, which: str = "train") -> dict[str, Any]:
    """Demonstrations and both ProMPs, built once per process from the settings in ``key``.

    ``which = "train"``: the demonstration set of ``demo_seed``, each ProMP's basis and regularisation set by
    :func:`promp_setting` (rule P1 on these demonstrations, or fixed); ``"validation"``: rule P2's demonstration
    set, drawn from ``validation_demo_seed(demo_seed, 0)``, fitted with the training set's settings."""
    s = dict(key)
    robot = robots.load("planar7")
    if which == "train":
        demos = scen.demos(robot, s["demos"], np.random.default_rng(s["demo_seed"]))
        chosen = {name: promp_setting(demos.times, demos.channels[ch], s) for name, ch in (("joint", "q"), ("ee", "ee"))}
    else:
        chosen = _models(key, "train")["chosen"]
        demos = scen.demos(robot, s["demos"], np.random.default_rng(validation_demo_seed(s["demo_seed"], 0)))
    out: dict[str, Any] = {"robot": robot, "demos": demos, "chosen": chosen}
    for name, ch in (("joint", "q"), ("ee", "ee")):
        c = chosen[name]
        out[name] = fit_promp(demos.times, demos.channels[ch], c["n_basis"], c["shrinkage"], c["shrinkage_target"])
    return out


def promp_setting(times: Sequence[np.ndarray], values: Sequence[np.ndarray], s: Mapping[str, Any]) -> dict[str, Any]:
    """One primitive's ``n_basis``, ``shrinkage``, ``shrinkage_target`` and where each came from.

    A field of ``s`` that holds a value fixes it; a field left None takes rule P1's choice on these training
    demonstrations (``protocol = "protocol"``, P1 run on its whole grid, its other choices kept) or today's value
    :data:`FIXED` (``protocol = "fixed"``).  With P1 run, its held-out score of the setting used and of
    today's (15, 0.5, blocks) are kept."""
    free = [k for k in P1_FIELDS if s[k] is None]
    out: dict[str, Any] = {}
    if free and s["protocol"] == "protocol":
        sel = choose_promp_settings(times, values)
        rows = {(r["n_basis"], r["shrinkage"], r["shrinkage_target"]): r for r in sel.table()}
        base, rule = sel.best, "P1: " + sel.rule
        out["p1_best"] = dict(sel.best)
    else:
        base, rule, rows = FIXED, 'protocol = "fixed": today\'s setting', None
    for k in P1_FIELDS:
        out[k] = s[k] if s[k] is not None else base[k]
    out["rule"] = {k: ("fixed in [experiment]" if s[k] is not None else rule) for k in P1_FIELDS}
    if rows is not None:
        used = rows.get((out["n_basis"], out["shrinkage"], out["shrinkage_target"]))
        if used is None and out["shrinkage"] == 0.0:
            used = rows.get((out["n_basis"], 0.0, "diagonal"))
        today = rows.get((FIXED["n_basis"], FIXED["shrinkage"], FIXED["shrinkage_target"]))  # None off the grid
        out["held_out_nats"] = None if used is None else {"mean": used["mean"], "sem": used["sem"]}
        out["held_out_nats_fixed"] = None if today is None else {"mean": today["mean"], "sem": today["sem"]}
    return out


@lru_cache(maxsize=64)
def _policies(key: tuple, dt: float, via: str | None, via_std: float, ksc: float | None,
              which: str = "train") -> tuple[Any, Any]:
    """The joint prior's and the end-effector task's controllers: robust tracking (Eq. 10–12) with ``K^SC`` of
    time constant ``ksc × T`` (:func:`~comparisons.experiments.common.robust_gains`), plain for ``ksc = None``."""
    m = _models(key, which)
    ee = m["ee"]
    if via is not None:
        ee = ee.condition(scen.VIA_TIME, scen.VIA_POINTS[via], via_std ** 2 * np.eye(2))

    def make(p: ProMP) -> Any:
        if ksc is None:
            return policy(p, dt, False)
        return policy(p, dt, True, robust_gains(p.duration, ksc))

    return make(m["joint"]), make(ee)


def initial_state(promp: ProMP, rng: np.random.Generator) -> np.ndarray:
    """A start ``y_0 = [q, q̇]`` drawn from the joint ProMP's distribution at t = 0 (the controller's contract)."""
    mean = promp.mean(0.0)
    return mean + psd_sqrt(promp.cov(0.0)) @ rng.standard_normal(mean.shape[0])


def draws(promp: ProMP, rng: np.random.Generator, drift_std: float) -> tuple[int, np.ndarray, np.ndarray]:
    """One reproduction's draws, in this order: the controller's sampling seed, the start
    (:func:`initial_state`) and the drift cases' joint offset N(0, drift_std² I) (rad)."""
    ctrl_seed = int(rng.integers(2**31))
    start = initial_state(promp, rng)
    offset = drift_std * rng.standard_normal(7)
    return ctrl_seed, start, offset


def demo_statistics(m: Mapping[str, Any], grid: np.ndarray) -> dict[str, np.ndarray]:
    """The demonstrated end-effector distribution on ``grid`` (s): sample mean and std (ddof 1), and the ProMP's."""
    X = np.array([np.array([np.interp(grid, t, x[:, j]) for j in range(2)]).T
                  for t, x in zip(m["demos"].times, m["demos"].channels["ee"])])
    ee = m["ee"]
    tt = np.clip(grid, 0.0, ee.duration)
    return {"mean": X.mean(0), "std": X.std(0, ddof=1), "promp_mean": ee.mean(tt)[:, :2],
            "promp_std": np.sqrt(np.einsum("tii->ti", ee.cov(tt))[:, :2])}


def rollout_figures(t: np.ndarray, ee: np.ndarray, demo: Mapping[str, np.ndarray], grid: np.ndarray, T: float,
                    via: str | None = None) -> dict[str, float | None]:
    """One reproduction's own figures against the demonstrated distribution ``demo`` on ``grid`` (s):

    * ``in_band``: the fraction of the recorded points with t ≥ 0.1 T inside the demonstrated ±2σ band on both
      axes (points a failed run did not reach count as outside);
    * ``distance_cm``: the time-mean over those points of |x(t) − demonstrated mean(t)| (cm; None if the run
      stopped early);
    * with ``via``: ``via_distance_cm`` at ``VIA_TIME`` (cm; None if not reached) and ``via_within_1cm`` (0/1).
    """
    w = grid >= 0.1 * T
    n = min(len(t), len(grid))
    full = n == len(grid)
    x = np.full((len(grid), 2), np.nan)
    x[:n] = ee[:n]
    inside = np.all(np.abs(x - demo["mean"]) <= 2 * demo["std"], axis=1)
    out: dict[str, float | None] = {"in_band": float(inside[w].mean()),
                                    "distance_cm": float(100 * np.linalg.norm(x - demo["mean"], axis=1)[w].mean())
                                    if full else None}
    if via is not None:
        i = _at(grid, scen.VIA_TIME)
        d = float(100 * np.linalg.norm(x[i] - scen.VIA_POINTS[via])) if i < n else None
        out["via_distance_cm"] = d
        out["via_within_1cm"] = float(d is not None and d < 1.0)
    return out


@dataclass(frozen=True)
class TrackingSettings(Settings):
    """``tracking``: ``trials`` sampled rollouts per case (plus one mean-command trial); ``demos``
    demonstrations (drawn with ``demo_seed``); ``plant`` at ``dt`` s (``reproduce_coarse``: kinematic at
    ``coarse_dt`` s); ``via_std`` (m): the conditioning σ at the via-points; ``drift_std`` (rad): the start
    offset of the drift cases; a path point every ``record_dt`` s; ``lambdas``: more damped rows in the
    mean-command table beside P2's λ (read only, never chosen from).

    The free choices (docs/protocol.md): ``n_basis``, ``shrinkage``, ``shrinkage_target`` of both ProMPs
    (rule P1), ``ksc_fraction`` — K^SC of Eq. 12 for "ours" (the reproduce and via-point cases), a time
    constant ``fraction × T`` or ``"off"`` (the plain controllers) —, ``drift_ksc_fraction`` (the robust arm
    of the drift cases; never off) and ``damped_lambda`` (the damped baseline; rule P2 on
    ``validation_rollouts`` validation rollouts).  **How a value overrides a rule:** a field left unset
    (None, the default) is chosen by its rule under ``protocol = "protocol"`` (the default) or takes today's
    value (:data:`FIXED`) under ``protocol = "fixed"``; a field given a value in ``[experiment]`` is fixed at
    it under either, its rule is not run for it (for the ProMP fields P1 still runs when another of the three
    is unset, and the unset ones keep P1's choice), and the report's Protocol section says "fixed in
    [experiment]"."""

    demos: int = 10
    protocol: Literal["protocol", "fixed"] = "protocol"
    n_basis: int | None = None
    shrinkage: float | None = None
    shrinkage_target: ShrinkageTarget | None = None
    ksc_fraction: float | Literal["off"] | None = None
    drift_ksc_fraction: float | None = None
    damped_lambda: float | None = None
    validation_rollouts: int = 10
    lambdas: tuple[float, ...] = (1e-2, 1.0)
    via_std: float = 1e-3
    drift_std: float = 0.03
    demo_seed: int = 7
    record_dt: float = 0.01
    coarse_dt: float = 0.005
    dt: float = 0.001
    plant: PlantKind = "bullet"

    positive = ("demos", "n_basis", "drift_ksc_fraction", "damped_lambda", "validation_rollouts", "lambdas", "via_std",
                "record_dt", "coarse_dt", "dt")

    def __post_init__(self) -> None:
        super().__post_init__()
        if isinstance(self.ksc_fraction, float) and not self.ksc_fraction > 0:
            raise ConfigError(f"ksc_fraction must be positive or \"off\", got {self.ksc_fraction!r}")
        if self.shrinkage is not None and not 0.0 <= self.shrinkage < 1.0:
            raise ConfigError(f"shrinkage must be in [0, 1), got {self.shrinkage!r}")
        if self.demos < 3 and self.protocol == "protocol" and None in (self.n_basis, self.shrinkage, self.shrinkage_target):
            raise ConfigError(f"rule P1 cross-validates over at least 3 demonstrations, got demos = {self.demos}; "
                              "give n_basis, shrinkage and shrinkage_target, or protocol = \"fixed\"")


FULL = TrackingSettings(trials=30)
SMOKE = replace(FULL, trials=6, dt=0.005, plant="kinematic", validation_rollouts=2, lambdas=(1e-2,))


def _ksc(value: float | str) -> float | None:
    """A ``ksc_fraction`` value as :func:`_policies` takes it (None: the plain controllers)."""
    return None if value == "off" else float(value)


_CHOICES: dict[tuple, dict[str, Any]] = {}


def choices(settings: TrackingSettings, solver: SolverConfig) -> dict[str, Any]:
    """Rule P2's controller parameters for these settings and solver, cached per process:
    ``{"values": {"ksc_fraction", "drift_ksc_fraction", "damped_lambda"}, "records": [p2_choice …]}``
    (computed here one reproduction after another; the runner's preparation stage, :meth:`Tracking.prepare`,
    runs the same reproductions in parallel: :func:`_choices`).

    Validation (docs/protocol.md): the ProMPs of the validation demonstration set (:func:`_models`,
    ``"validation"``) and ``validation_rollouts`` reproductions whose draws (:func:`draws`) come from
    ``validation_sequence(demo_seed, 0)``'s second child — never a test trial's.  Reproduction ``i`` is
    conditioned on via-point a for even ``i`` and b for odd ``i``.

    * ``ksc_fraction`` ("ours"): candidates :data:`P2_KSC` and "off"; sampled via-point reproductions; the
      highest rate within 1 cm, then the lowest mean distance (cm); a tie goes to "off", then to the earlier.
    * ``drift_ksc_fraction`` (the robust arm of the drift cases; "off" is the other arm, so not a candidate):
      :data:`P2_KSC`; sampled drift reproductions (start offset N(0, drift_std²) per joint); the highest mean
      fraction in the demonstrated 2σ band, then the lowest mean distance from the demonstrated mean; a tie
      goes to the earlier.
    * ``damped_lambda``: :data:`P2_LAMBDAS`; the damped backend (Σq = I, Σx = λI) with ours' tasks and gains,
      mean command, via-point reproductions; the highest rate within 1 cm, then the lowest mean distance; a tie
      goes to the larger λ.
    """
    ck = (settings, json.dumps(solver.as_dict(), sort_keys=True, default=str))
    if ck not in _CHOICES:
        _CHOICES[ck] = run_preparation(_choices(settings, solver))
    return _CHOICES[ck]


@lru_cache(maxsize=4)
def _validation_draws(settings: TrackingSettings) -> list[tuple[int, np.ndarray, np.ndarray]]:
    """The ``validation_rollouts`` draws of rule P2 (:func:`draws` on the validation joint ProMP, from
    ``validation_draws(demo_seed, 0)``), once per process."""
    vm = _models(settings_key(settings, MODEL_KEYS), "validation")
    rng = validation_draws(settings.demo_seed, 0)
    return [draws(vm["joint"], rng, settings.drift_std) for _ in range(settings.validation_rollouts)]


def _validation_run(settings: TrackingSettings, solver: SolverConfig, what: str, candidate: Any, i: int) -> Any:
    """Validation reproduction ``i`` of one P2 candidate (a preparation call), on the validation set's ProMPs:

    * ``what = "ours"``: K^SC fraction ``candidate`` (None: plain), sampled, via-point a / b alternately;
    * ``"damped"``: ``candidate = (λ, ours' K^SC)``, the damped backend, mean command, via a / b alternately;
    * ``"drift"``: K^SC fraction ``candidate``, sampled, from the drawn start offset.

    Returns the via-point distance (cm; inf for a run that failed), or for ``"drift"`` the run's
    :func:`rollout_figures` (a failed run outside the band and without a distance)."""
    cs, y0, off = _validation_draws(settings)[i]
    exp = Tracking()
    if what == "drift":
        vm = _models(settings_key(settings, MODEL_KEYS), "validation")
        vgrid = np.arange(0.0, vm["ee"].duration + 1e-9, settings.record_dt)
        r = exp._run(settings, solver.make(), ksc=candidate, via=None, y0=y0 + np.r_[off, np.zeros(7)],
                     sample=True, seed=cs, which="validation")
        f = rollout_figures(r.t, r.frames["ee"][:, :2], demo_statistics(vm, vgrid), vgrid, vm["ee"].duration)
        # a run that broke a limit (ok False) scores as outside the band and infinitely far: it ranks last
        return f if r.ok else {**f, "in_band": 0.0, "distance_cm": None}
    via = VIAS[i % 2]
    if what == "ours":
        r = exp._run(settings, solver.make(), ksc=candidate, via=via, y0=y0, sample=True, seed=cs,
                     which="validation")
    else:
        lam, ksc = candidate
        r = exp._run(settings, make_solver("damped", lam=lam), ksc=ksc, via=via, y0=y0, sample=False, seed=cs,
                     which="validation")
    return _via_distance(r.t, r.frames["ee"][:, :2], via) if r.ok else math.inf


def _choices(settings: TrackingSettings, solver: SolverConfig) -> Preparation:
    """:func:`choices` as preparation batches: ours' and the drift arm's K^SC candidates together (one call
    per candidate and validation reproduction), then, with ours' K^SC, λ's."""
    values: dict[str, Any] = {}
    records: list[dict[str, Any]] = []
    n = settings.validation_rollouts
    data = (f"{n} validation reproductions on the validation demonstration set (validation_demo_seed"
            f"({settings.demo_seed}, 0)), draws from validation_sequence({settings.demo_seed}, 0)")

    def fixed(name: str) -> Any:
        v = getattr(settings, name)
        if v is not None:
            return v, "fixed in [experiment]"
        if settings.protocol == "fixed":
            return FIXED[name], 'protocol = "fixed": today\'s value'
        return None, None

    def calls(what: str, grid: Sequence[Any]) -> list[Call]:
        return [Call(_validation_run, (settings, solver, what, g, i)) for g in grid for i in range(n)]

    def via_score(d: Sequence[float]) -> dict[str, float]:
        d = np.asarray(d)
        return {"within_1cm": float(np.mean(d < 1.0)),
                "via_cm": float(np.mean(d)) if np.isfinite(d).all() else math.inf}

    ours, ours_why = fixed("ksc_fraction")
    drift, drift_why = fixed("drift_ksc_fraction")
    ours_grid = ["off", *P2_KSC] if ours is None else []
    drift_grid = list(P2_KSC) if drift is None else []
    batch = calls("ours", [_ksc(g) for g in ours_grid]) + calls("drift", drift_grid)
    done = (yield batch) if batch else []
    # K^SC of ours
    if ours is None:
        grid = ours_grid
        scores = [via_score(done[j * n:(j + 1) * n]) for j in range(len(grid))]
        best = max(range(len(grid)), key=lambda j: (scores[j]["within_1cm"], -scores[j]["via_cm"], -j))
        ours = grid[best]
        records.append(p2_choice("K^SC fraction, ours (reproduce, via-points)", grid, _shown_scores(scores), ours,
                                 "highest rate within 1 cm of the via-point, then lowest mean distance; tie → off",
                                 data + "; sampled, via a / b alternately"))
    else:
        records.append(p2_choice("K^SC fraction, ours (reproduce, via-points)", [ours], ["–"], ours, ours_why, "–"))
    values["ksc_fraction"] = ours
    # K^SC of the drift cases' robust arm
    if drift is None:
        grid = drift_grid
        rest = done[len(ours_grid) * n:]
        scores = []
        for j in range(len(grid)):
            figs = rest[j * n:(j + 1) * n]
            dist = [f["distance_cm"] for f in figs]
            scores.append({"in_band": float(np.mean([f["in_band"] for f in figs])),
                           "distance_cm": math.inf if None in dist else float(np.mean(dist))})
        best = max(range(len(grid)), key=lambda j: (scores[j]["in_band"], -scores[j]["distance_cm"], -j))
        drift = grid[best]
        records.append(p2_choice("K^SC fraction, drift (robust arm)", grid, _shown_scores(scores), drift,
                                 "highest mean fraction in the demonstrated 2σ band, then lowest mean distance "
                                 "from the demonstrated mean; off is the other arm, not a candidate",
                                 data + f"; sampled, start offset N(0, {settings.drift_std}²) rad per joint"))
    else:
        records.append(p2_choice("K^SC fraction, drift (robust arm)", [drift], ["–"], drift, drift_why, "–"))
    values["drift_ksc_fraction"] = drift
    # λ of the damped baseline, with ours' tasks and gains
    v, why = fixed("damped_lambda")
    if v is None:
        grid = list(P2_LAMBDAS)
        done = yield calls("damped", [(lam, _ksc(values["ksc_fraction"])) for lam in grid])
        scores = [via_score(done[j * n:(j + 1) * n]) for j in range(len(grid))]
        best = max(range(len(grid)), key=lambda j: (scores[j]["within_1cm"], -scores[j]["via_cm"], j))
        v = grid[best]
        records.append(p2_choice("λ of damped", [f"{g:.3g}" for g in grid], _shown_scores(scores), f"{v:.3g}",
                                 "highest rate within 1 cm of the via-point, then lowest mean distance; tie → larger λ",
                                 data + "; mean command, via a / b alternately"))
    else:
        records.append(p2_choice("λ of damped", [v], ["–"], v, why, "–"))
    values["damped_lambda"] = float(v)
    return {"values": values, "records": records}


def _shown_scores(scores: Sequence[Mapping[str, float]]) -> list[dict[str, float | None]]:
    """Validation scores as the JSON keeps them: a distance that a failed run made infinite becomes None."""
    return [{k: (v if math.isfinite(v) else None) for k, v in sc.items()} for sc in scores]


class Tracking(Experiment):
    name = "tracking"
    section = "Sec. V-A, Fig. 2–3"
    summary = "planar 7-link arm: joint + task-space ProMPs combined; reproduction, via-points at 0.66 s, robust vs plain"
    seeds_by = "demo_seed"
    #: Rule P3's headline figures (per reproduction, :func:`~comparisons.experiments.common.headline`) and the
    #: paired differences.
    headline = ("per_rollout/reproduce", "per_rollout/via_a", "per_rollout/via_b", "per_rollout/drift_robust",
                "per_rollout/drift_plain", "per_rollout/via_a_mean", "per_rollout/via_b_mean",
                "per_rollout/via_a_damped", "per_rollout/via_b_damped", "paired")
    #: Rule P4's sweeps (docs/protocol.md), each a settings field; the others held at the protocol's values.
    sensitivity = {
        "ksc_fraction": (0.02, 0.05, 0.1, 0.2, 0.4, 1.0, "off"),
        "drift_ksc_fraction": (0.02, 0.05, 0.1, 0.2, 0.4, 1.0),
        "shrinkage": (0.0, 0.25, 0.5, 0.75, 0.9, 0.95),
        "shrinkage_target": ("diagonal", "blocks"),
        "n_basis": (5, 10, 15, 20, 25, 30, 40),
        "damped_lambda": tuple(float(x) for x in np.logspace(-4, 3, 8)),
    }

    def settings(self, smoke: bool) -> TrackingSettings:
        return SMOKE if smoke else FULL

    def n_trials(self, settings: TrackingSettings) -> int:
        return settings.trials + 1  # the last one: mean-command runs and the backends

    # ------------------------------------------------------------------ trial
    def _run(self, settings, solver, *, ksc: float | None, via: str | None, y0: np.ndarray, sample: bool,
             seed: int | None, dt: float | None = None, plant_kind: str | None = None, probe: Any = None,
             which: str = "train") -> Rollout:
        key = settings_key(settings, MODEL_KEYS)
        m = _models(key, which)
        robot = m["robot"]
        dt = settings.dt if dt is None else dt
        kind = settings.plant if plant_kind is None else plant_kind
        jpol, epol = _policies(key, dt, via, settings.via_std, ksc, which)
        ctrl = WholeBodyController(robot, JointProMPPrior(jpol, name="joint"),
                                   [FrameProMPTask(robot, "ee", epol, coords="xy", name="ee")], solver,
                                   sample=sample, rng=seed, limits=robot_limits(settings))
        nv = robot.nv
        return reproduce(ctrl, kind, dt, np.asarray(y0[:nv], dtype=float), m["ee"].duration, ["ee"],
                         qd0=np.asarray(y0[nv:], dtype=float), every=max(1, int(round(settings.record_dt / dt))),
                         probe=probe)

    def prepare(self, settings: TrackingSettings, solver: SolverConfig) -> Preparation:
        """Rule P2's validation reproductions once per run, in parallel (:func:`_choices`); the context is what
        :func:`choices` returns."""
        return _choices(settings, solver)

    def trial(self, index: int, seed: int, settings: TrackingSettings, solver: SolverConfig,
              context: Mapping[str, Any] | None = None) -> dict[str, Any]:
        ch = choices(settings, solver) if context is None else context
        if index == settings.trials:
            return {**self._mean_trial(settings, solver, ch["values"]), "protocol": ch}
        m = _models(settings_key(settings, MODEL_KEYS))
        ctrl_seed, start, offset = draws(m["joint"], np.random.default_rng(seed), settings.drift_std)
        pushed = start + np.r_[offset, np.zeros(7)]
        rest = np.r_[m["joint"].mean(0.0)[:7], np.zeros(7)]
        ours = _ksc(ch["values"]["ksc_fraction"])
        drift = float(ch["values"]["drift_ksc_fraction"])
        lam = ch["values"]["damped_lambda"]
        solv = solver.make()
        specs = {
            "reproduce": dict(ksc=ours, via=None, y0=start),
            "reproduce_rest": dict(ksc=ours, via=None, y0=rest),
            "reproduce_plain": dict(ksc=None, via=None, y0=start),
            "via_a": dict(ksc=ours, via="via_a", y0=start),
            "via_b": dict(ksc=ours, via="via_b", y0=start),
            "via_a_plain": dict(ksc=None, via="via_a", y0=start),
            "via_b_plain": dict(ksc=None, via="via_b", y0=start),
            "drift_robust": dict(ksc=drift, via=None, y0=pushed),
            "drift_plain": dict(ksc=None, via=None, y0=pushed),
            "reproduce_coarse": dict(ksc=ours, via=None, y0=start, dt=settings.coarse_dt, plant_kind="kinematic"),
            "via_a_mean": dict(ksc=ours, via="via_a", y0=start, sample=False),
            "via_b_mean": dict(ksc=ours, via="via_b", y0=start, sample=False),
            "via_a_damped": dict(ksc=ours, via="via_a", y0=start, sample=False, solver=("damped", lam)),
            "via_b_damped": dict(ksc=ours, via="via_b", y0=start, sample=False, solver=("damped", lam)),
        }
        out: dict[str, Any] = {"kind": "sampled", "offset_rad": offset.tolist(), "cases": {},
                               "protocol": {"values": ch["values"]}}
        for case, kw in specs.items():
            kw = dict(kw)
            sv = kw.pop("solver", None)
            s_ = solv if sv is None else make_solver(sv[0], lam=sv[1])
            r = self._run(settings, s_, sample=kw.pop("sample", True), seed=ctrl_seed, **kw)
            out["cases"][case] = {"ok": r.ok, "reason": r.reason, "t": r.t.tolist(), "ee": r.frames["ee"][:, :2].tolist()}
        return out

    def _mean_trial(self, settings: TrackingSettings, solver: SolverConfig, values: Mapping[str, Any]) -> dict[str, Any]:
        m = _models(settings_key(settings, MODEL_KEYS))
        jp = m["joint"]
        ours = _ksc(values["ksc_fraction"])
        lam = float(values["damped_lambda"])
        backends = {"ours": solver.make(), "strict": make_solver("strict"),
                    f"damped λ={lam:.3g} (chosen)": make_solver("damped", lam=lam)}
        for extra in settings.lambdas:  # more damped rows beside the chosen λ, for reading only
            if f"{float(extra):.3g}" != f"{lam:.3g}":
                backends[f"damped λ={float(extra):.3g}"] = make_solver("damped", lam=float(extra))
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

                r = self._run(settings, solv, ksc=ours, via=via, y0=jp.mean(0.0), sample=False, seed=None,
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
            "demo_mean_m_at_0.66": demo["mean"][_at(grid, scen.VIA_TIME)].tolist(),
            "demo_std_cm_max": (100 * demo["std"].max(axis=0)).tolist(),
        }
        # rule P3: each reproduction's own figures, and the paired differences on the same draws
        figs["per_rollout"], figs["paired"] = {}, {}
        rows: dict[str, list[dict[str, float | None]]] = {}
        for case in (*SAMPLED, *MEAN_CASES):
            rows[case] = []
            for t in sampled:
                r = t["cases"][case]
                f = rollout_figures(np.asarray(r["t"]), np.asarray(r["ee"]).reshape(-1, 2), demo, grid, T,
                                    CASE_VIA.get(case))
                if not r["ok"]:
                    f = {k: (0.0 if k == "via_within_1cm" else None) if k != "in_band" else v for k, v in f.items()}
                rows[case].append(f)
            if rows[case]:
                figs["per_rollout"][case] = {k: headline([f[k] for f in rows[case]],
                                                              rate=k in ("in_band", "via_within_1cm"))
                                             for k in rows[case][0]}
        for name, (a, b, key) in PAIRS.items():
            if not rows.get(a) or not rows.get(b):
                continue
            pairs = [(fa[key], fb[key]) for fa, fb in zip(rows[a], rows[b])
                     if fa[key] is not None and fb[key] is not None]
            if not pairs:
                figs["paired"][name] = {"mean": None, "ci95": None, "n": 0, "samples": [], "dropped": len(rows[a]),
                                        "verdict": "not distinguishable"}
                continue
            d = paired_difference([[p[0] for p in pairs]], [[p[1] for p in pairs]],
                                  rate=key in ("in_band", "via_within_1cm"))
            figs["paired"][name] = {**d, "samples": [p[0] - p[1] for p in pairs], "dropped": len(rows[a]) - len(pairs)}
        # the protocol: what P1 chose on the training demonstrations, what P2 chose on validation
        proto = next((t["protocol"] for t in trials if t.get("kind") == "mean"), None)
        if proto is None and sampled:
            proto = {"values": sampled[0]["protocol"]["values"], "records": []}
        figs["protocol"] = {"promp": m["chosen"], **(proto or {})}
        return figs

    def report(self, figures: Mapping[str, Any], settings: TrackingSettings, solver: SolverConfig) -> str:
        c = figures["cases"]
        mod = figures["model"]
        proto = figures.get("protocol", {})
        vals = proto.get("values", {})
        pj = proto.get("promp", {}).get("joint", {})
        pe = proto.get("promp", {}).get("ee", {})
        L = ["# tracking (Sec. V-A, Fig. 2–3)", "",
             f"7-link planar arm, {settings.demos} demonstrations, {settings.trials} sampled rollouts per case, "
             f"plant `{settings.plant}` at dt = {settings.dt} s; joint ProMP {_promp_text(pj)}, end-effector "
             f"ProMP {_promp_text(pe)}; K^SC of ours {_ksc_text(vals.get('ksc_fraction'))}, of the drift cases' "
             f"robust arm {_ksc_text(vals.get('drift_ksc_fraction'))}; `protocol = \"{settings.protocol}\"` "
             "(docs/protocol.md; the Protocol section below). Solver of the prioritized rows "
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
        labels = {"reproduce": "reproduce (ours)", "reproduce_rest": "reproduce, every start at rest at the mean start",
                  "reproduce_plain": "reproduce (plain)",
                  "via_a": "via-point a (ours)", "via_b": "via-point b (ours)", "via_a_plain": "via-point a (plain)",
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
        L += self._p3_lines(figures, settings)
        L += self._protocol_lines(figures, settings)
        return "\n".join(L)

    @staticmethod
    def _p3_lines(figures: Mapping[str, Any], settings: TrackingSettings) -> list[str]:
        """Rule P3's section: each headline figure with its bootstrap interval, the paired differences and their
        verdicts (all computed from the figures)."""
        per, paired = figures.get("per_rollout", {}), figures.get("paired", {})
        if not per:
            return []
        L = ["", "## Headline figures and paired differences (rule P3)", "",
             ("Smoke run: these check the code and carry no claim. " if settings.plant == "kinematic"
              and settings.trials < 10 else "") +
             "Per reproduction: `in_band` = fraction of t ≥ 0.1 T inside the demonstrated ±2σ band, `distance_cm` "
             "= time-mean distance from the demonstrated mean (cm), `via_cm` = distance to the via-point at "
             "0.66 s, `within 1 cm` its rate. Mean [95 % bootstrap interval over the reproductions of this "
             "demonstration set] (n); `--seeds N` pools the seeds by the hierarchical bootstrap.", "",
             "| case | in_band | distance_cm | via_cm | within 1 cm |", "|---|---|---|---|---|"]
        for case, f in per.items():
            cells = [_interval(f.get(k)) for k in ("in_band", "distance_cm", "via_distance_cm", "via_within_1cm")]
            L.append(f"| {case} | " + " | ".join(cells) + " |")
        L += ["", "Paired differences, reproduction by reproduction on the same starts, offsets and sampling "
              "seeds (`a − b`, a pair dropped where either run failed):", "",
              "| difference | mean [95 % interval] (n) | median | dropped | verdict |", "|---|---|---|---|---|"]
        for name, d in paired.items():
            verdict = d["verdict"]
            if verdict != "not distinguishable":
                verdict = "a > b" if verdict == "larger" else "a < b"
            med = "–" if d.get("median") is None else f"{d['median']:.3g}"
            L.append(f"| {PAIR_LABELS.get(name, name)} | {_interval(d)} | {med} | {d.get('dropped', 0)} | {verdict} |")
        return L

    @staticmethod
    def _protocol_lines(figures: Mapping[str, Any], settings: TrackingSettings) -> list[str]:
        """The report's Protocol section: P1's ProMP settings and held-out scores, P2's choices (docs/protocol.md)."""
        proto = figures.get("protocol")
        if not proto:
            return []
        L = ["", "## Protocol", "",
             f"`protocol = \"{settings.protocol}\"`. Rule P1, each ProMP's basis and regularisation, on the "
             f"{settings.demos} training demonstrations (demo_seed {settings.demo_seed}):", "",
             "| ProMP | n_basis | shrinkage ρ | target | rule | held-out nats (± sem) | today's (15, 0.5, blocks) |",
             "|---|---|---|---|---|---|---|"]
        for name, c in proto.get("promp", {}).items():
            rules = set(c["rule"].values())
            rule = "; ".join(f"{k}: {v}" for k, v in c["rule"].items()) if len(rules) > 1 else next(iter(rules))
            ho, hf = c.get("held_out_nats"), c.get("held_out_nats_fixed")
            L.append(f"| {name} | {c['n_basis']} | {c['shrinkage']:g} | {c['shrinkage_target']} | {rule} | "
                     f"{_nats(ho)} | "
                     f"{_nats(hf)} |")
        L += ["", "Rule P2, the controller parameters, on validation reproductions (never the test draws):", ""]
        L += protocol_lines(proto.get("records", []))
        return L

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



def _nats(h: Mapping[str, float] | None) -> str:
    return "–" if h is None else f"{h['mean']:.1f} ± {h['sem']:.1f}"


def _interval(h: Mapping[str, Any] | None) -> str:
    """``mean [lo, hi] (n)`` of a headline figure or a paired difference ("–" where there is none)."""
    if not h or h.get("mean") is None:
        return "–"
    ci = h.get("ci95")
    return f"{h['mean']:.3g}" + (f" [{ci[0]:.3g}, {ci[1]:.3g}]" if ci else "") + f" ({h['n']})"


def _promp_text(c: Mapping[str, Any]) -> str:
    if not c:
        return "–"
    return f"{c['n_basis']} basis functions, Σ_w shrunk {c['shrinkage']:g} towards its {c['shrinkage_target']} target"


def _ksc_text(v: Any) -> str:
    if v is None:
        return "–"
    return "off (the plain controllers)" if v == "off" else f"time constant {v:g} T"


#: the paired differences as the report names them
PAIR_LABELS = {
    "drift_plain_minus_robust_distance_cm": "drift: plain − robust, distance_cm",
    "drift_robust_minus_plain_in_band": "drift: robust − plain, in_band",
    "reproduce_plain_minus_ours_distance_cm": "reproduce: plain − ours, distance_cm",
    "reproduce_ours_minus_plain_in_band": "reproduce: ours − plain, in_band",
    "via_a_plain_minus_ours_via_cm": "via a (sampled): plain − ours, via_cm",
    "via_b_plain_minus_ours_via_cm": "via b (sampled): plain − ours, via_cm",
    "via_a_damped_minus_ours_via_cm": "via a (mean command): damped − ours, via_cm",
    "via_b_damped_minus_ours_via_cm": "via b (mean command): damped − ours, via_cm",
}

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
