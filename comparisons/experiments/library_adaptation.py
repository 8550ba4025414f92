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
  squares, the paper's "Std. approaches");
* ``schedule`` (a baseline, issue 13): the same means with hand-scheduled soft
  priorities, the task weights of the whole-body-control literature: ``Σq =
  I``, ``Σx = λ(t) I`` with ``λ(t) = w_prior(t) / w_task(t)`` falling from the
  weight ratio ``r`` (the avoidance prior dominates) to ``1/r`` (the end
  effector dominates) along a ramp in ``log λ`` of width ``SCHEDULE_RAMP × T``
  centred at the switch time ``t_s`` (:func:`schedule_lambda`);
* ``strict``: the end-effector task as a hard constraint over the avoidance
  prior's mean (null-space projection, identity weighting);
* ``qp_collision``, ``hqp_collision`` (baselines, issue 13): the ``before``
  controller — the library primitive alone — solved by ``qp`` / ``hqp`` with
  every link of the arm kept off the sphere by a distance inequality
  (:class:`tasks.collision.CollisionLimits`, its default 2 cm safety distance,
  not tuned) beside the robot's limits: the standard approach that knows where
  the obstacle is, where ours only has an avoidance primitive;
* ablations (``protocol = "fixed"`` only; under the protocol both are points
  of the sensitivity sweep): ``after_stiff_sc``, ``after`` with ``K^SC = (100,
  20)``; ``after_other_shrinkage``, ``after`` with Σ_w shrunk towards the other
  target.

Every case uses the same ProMPs and the same robust-tracking gains ``K^SC``.

**The protocol** (docs/protocol.md, the default ``protocol = "protocol"``):

* rule P1 fits every primitive with the basis and regularisation that
  held-out likelihood chooses on its own training demonstrations;
* rule P2 chooses ``K^SC`` of Eq. 12 (time constant ``fraction × T``, or "off",
  the plain controller), then with it λ of ``standard`` and ``(t_s, r)`` of
  ``schedule``, on validation reproductions: ``validation_goals`` goals per
  primitive drawn from :func:`~comparisons.experiments.protocol.validation_sequence`
  ``(demo_seed, 0)``, reproduced with ProMPs fitted (by P1) on a validation
  demonstration set drawn from
  :func:`~comparisons.experiments.protocol.validation_demo_seed`
  ``(demo_seed, 0)`` — never the test goals nor the test demonstrations.  One
  choice per demonstration set, pooled over the three primitives;
* a value given in ``[experiment]`` (``ksc_fraction``, ``lam``,
  ``schedule_switch`` with ``schedule_ratio``; ``n_basis``, ``shrinkage``,
  ``shrinkage_target``) overrides its rule: P2 is not run for it, and P1
  chooses the remaining ProMP settings on the grid restricted to the given
  ones.  The report says which rule set each value.

``protocol = "fixed"`` is the run the figures had before the protocol: every
primitive with 15 basis functions and ρ = 0.5 towards the diagonal, ``K^SC``
from :func:`~comparisons.experiments.common.robust_gains` (fraction 0.1), the
damped baseline at every λ of ``lambdas`` on the test goals (the row with the
smallest mean error reported, and the best among those that avoid), both
ablations, no schedule baseline.

Collision: the signed distance from every link to the obstacle (pybullet),
at every control step; a reproduction avoids the obstacle if it stays
positive.  End-effector error: distance to the goal at the end, cm.  The
scenario is fixed in :mod:`comparisons.demos.iiwa_library`.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from functools import lru_cache
from itertools import product
from pathlib import Path
from typing import Any, Literal

import numpy as np

import robots
from robots.collision import CollisionScene, Sphere
from tasks import FrameProMPTask, JointProMPPrior
from tasks.base import ConstraintTask, PriorTask
from tasks.collision import CollisionLimits
from wbc import Gaussian, SoftConstraint
from wbc.config import SolverConfig
from wbc.controller import WholeBodyController
from wbc.errors import ConfigError
from wbc.promp.robust import RobustController
from wbc.solvers import make_solver

from ..demos import iiwa_library as scen
from ..demos import iiwa_library_authored
from ..experiment import Call, Experiment, Preparation, fmt_ms, mean_std, pyplot, run_preparation
from ..settings import PlantKind, Settings, ShrinkageTarget
from .common import (fit_promp, headline, paired_difference, policy, reproduce, robot_limits, robust_gains,
                     settings_key)
from .protocol import (P1_N_BASIS, P1_SHRINKAGE, P1_TARGETS, choose_promp_settings, p1_grid, p2_choice,
                       protocol_lines, validation_demo_seed, validation_draws)


def scenario(demonstrations: str, obstacle: str = "path-midpoint") -> Any:
    """The demonstration module of ``demonstrations``: ``"drawn"`` (:mod:`comparisons.demos.iiwa_library`, the
    default: variability from drawn task parameters, the obstacle placed from the task) or ``"authored"``
    (:mod:`comparisons.demos.iiwa_library_authored`: the hand-made variance envelopes and the obstacle on the
    library's mean, which every figure before the protocol came from).

    ``obstacle`` places the drawn scenario's obstacle: ``"path-midpoint"`` (the default, half-way on the direct
    path) or ``"goals-clear"`` (:data:`~comparisons.demos.iiwa_library.GOALS_CLEAR`: rule O1′'s place, 4 cm off
    the same path where home and every goal posture of the grid clear the sphere, and avoidance demonstrations
    at rule O2's margin; docs/protocol.md).  The authored scenario has its own obstacle and takes only the
    default."""
    if obstacle not in ("path-midpoint", "goals-clear"):
        raise ConfigError(f"obstacle must be 'path-midpoint' or 'goals-clear', got {obstacle!r}")
    if demonstrations == "authored":
        if obstacle != "path-midpoint":
            raise ConfigError(f"obstacle = {obstacle!r} places the drawn scenario's obstacle; the authored "
                              "demonstrations (demonstrations = \"authored\") have their own")
        return iiwa_library_authored
    return scen.GOALS_CLEAR if obstacle == "goals-clear" else scen


OBJECTS = ("bottle", "peg", "button")
PAPER = {
    "before": {"bottle": 0.0, "peg": 0.1, "button": 0.3},
    "after": {"bottle": 0.9, "peg": 1.0, "button": 1.0},
    "standard": {"bottle": 1.0, "peg": 1.0, "button": 1.0},
    "after_err": {"bottle": (0.48, 0.23), "peg": (0.67, 0.23), "button": (0.45, 0.51)},
    "standard_err": {"bottle": (12.83, 4.57), "peg": (3.21, 1.45), "button": (2.12, 1.53)},
}
MODEL_KEYS = ("demo_seed", "demos", "n_basis", "shrinkage", "shrinkage_target", "posture_ramp", "promp_rule",
              "demonstrations", "obstacle")
#: The fixed-choice run's ProMP settings (``protocol = "fixed"``, and any of them left unset there).
FIXED_PROMP = {"n_basis": 15, "shrinkage": 0.5, "shrinkage_target": "diagonal"}
#: The fixed-choice run's K^SC: :func:`robust_gains`'s time constant, as a fraction of the duration.
FIXED_KSC_FRACTION = 0.1
#: Width of the schedule baseline's ramp, a fraction of the duration T (fixed with its form, not tuned).
SCHEDULE_RAMP = 0.2
#: The baselines paired against ``after`` (rule P3).
PAIRED = ("standard", "schedule", "strict", "qp_collision", "hqp_collision", "before")


def schedule_lambda(t: float, duration: float, switch: float, ratio: float, ramp: float = SCHEDULE_RAMP) -> float:
    """The schedule baseline's ``λ(t) = w_prior(t) / w_task(t)`` (the damped baseline's λ, now over time).

    ``log λ`` falls linearly from ``log r`` to ``−log r`` over ``[t_s − ramp T / 2, t_s + ramp T / 2]``,
    ``t_s = switch × T``, ``r = ratio``: the avoidance prior weighs ``r`` times the end-effector task before
    the ramp and ``1/r`` times after it.  ``t``, ``duration`` in s; ``switch``, ``ramp`` fractions of T.
    """
    s = min(max((t / duration - switch) / ramp + 0.5, 0.0), 1.0)
    return float(ratio ** (1.0 - 2.0 * s))


class UnitPrior(PriorTask):
    """A prior task's mean with ``Σq = I`` (the damped baseline's prior), for the schedule baseline."""

    def __init__(self, inner: PriorTask):
        self.inner, self.name = inner, inner.name

    def check_robot(self, robot: Any) -> None:
        self.inner.check_robot(robot)

    def prior(self, robot: Any, q: np.ndarray, qd: np.ndarray, t: float) -> Gaussian:
        g = self.inner.prior(robot, q, qd, t)
        return Gaussian(g.mean, np.eye(g.mean.shape[0]))


class ScheduledTask(ConstraintTask):
    """A constraint task's ``A q̈ ≈ b`` with ``Σx = λ(t) I``: hand-scheduled soft priority."""

    def __init__(self, inner: ConstraintTask, lam: Callable[[float], float]):
        self.inner, self.lam, self.name = inner, lam, inner.name

    def check_robot(self, robot: Any) -> None:
        self.inner.check_robot(robot)

    def constraint(self, robot: Any, q: np.ndarray, qd: np.ndarray, t: float) -> SoftConstraint | None:
        c = self.inner.constraint(robot, q, qd, t)
        if c is None:
            return None
        return SoftConstraint.from_validated(c.A, c.b, self.lam(t) * np.eye(c.rows), c.name)

    def error(self, robot: Any, q: np.ndarray, qd: np.ndarray, t: float) -> np.ndarray | None:
        return self.inner.error(robot, q, qd, t)


#: The primitives of one demonstration set, in the order they are drawn, fitted and reported.
PRIMITIVES = (*(f"{o}/{k}" for o in OBJECTS for k in ("joint", "ee")), "avoid/joint")


#: The settings a demonstration set is drawn from (a sweep of the ProMP settings draws it once).
DEMO_KEYS = ("demo_seed", "demos", "posture_ramp", "demonstrations", "obstacle")


def _demonstrations(key: tuple) -> tuple[dict[str, tuple[Any, Any]], dict[str, Any]]:
    """The training demonstrations of the settings in ``key`` (:data:`DEMO_KEYS` at least) and what the
    scenario recorded of them: ``({primitive: (times, values)}, {"margin_rule": …})``, the primitives in
    :data:`PRIMITIVES` order, drawn from one generator seeded with ``demo_seed`` (a preparation call)."""
    s = dict(key)
    robot = robots.load("kuka_iiwa")
    rng = np.random.default_rng(s["demo_seed"])
    gen = scenario(s["demonstrations"], s["obstacle"])
    sets: dict[str, Any] = {}
    for obj in OBJECTS:
        demos = gen.library_demos(robot, obj, s["demos"], rng, posture_ramp=s["posture_ramp"])
        sets[f"{obj}/joint"] = (demos.times, demos.channels["q"])
        sets[f"{obj}/ee"] = (demos.times, demos.channels["ee"])
    av = gen.avoidance_demos(robot, s["demos"], rng, posture_ramp=s["posture_ramp"])
    sets["avoid/joint"] = (av.times, av.channels["q"])
    return sets, {"margin_rule": av.meta.get("margin_rule")}  # obstacle = "goals-clear": rule O2's record


def _fit(key: tuple, name: str, times: Sequence[np.ndarray], values: Sequence[np.ndarray]) -> tuple[dict, Any]:
    """One primitive's ``(chosen settings, ProMP)`` (a preparation call): rule P1 on its own training
    demonstrations (docs/protocol.md; the grid restricted to what ``[experiment]`` fixes), or the fixed
    settings, and the ProMP fitted with them."""
    s = dict(key)
    fixed = {k: s[k] for k in FIXED_PROMP if s[k] is not None}
    if s["promp_rule"] == "p1":  # docs/protocol.md, rule P1: on these training demonstrations only
        grid = p1_grid(n_basis=(fixed["n_basis"],) if "n_basis" in fixed else P1_N_BASIS,
                       shrinkage=(fixed["shrinkage"],) if "shrinkage" in fixed else P1_SHRINKAGE,
                       targets=(fixed["shrinkage_target"],) if "shrinkage_target" in fixed else P1_TARGETS)
        sel = choose_promp_settings(times, values, grid)
        score = next(mean for cand, mean, _ in sel.scores if cand == sel.best)
        rule = sel.rule + ("; " + ", ".join(f"{k} = {v} fixed in [experiment]" for k, v in fixed.items())
                           if fixed else "")
        b = sel.best
        return ({**b, "held_out_nats": score, "rule": rule},
                fit_promp(times, values, b["n_basis"], b["shrinkage"], b["shrinkage_target"]))
    c = {**FIXED_PROMP, **fixed}
    return {**c, "rule": "fixed in the settings"}, fit_promp(times, values, c["n_basis"], c["shrinkage"],
                                                             c["shrinkage_target"])


def _model_stage(keys: Sequence[tuple]) -> Preparation:
    """The ProMPs of the demonstration sets of ``keys``, as preparation batches: every set drawn (one call
    each), then every primitive of every set chosen by rule P1 and fitted (one call each).  Returns per key
    ``{"key", "chosen": {primitive: settings}, "promps": {primitive: ProMP}, "margin_rule"}`` (:func:`_live`
    makes it usable)."""
    sets = yield [Call(_demonstrations, (tuple((n, v) for n, v in k if n in DEMO_KEYS),)) for k in keys]
    fits = yield [Call(_fit, (k, name, *demos[name])) for k, (demos, _) in zip(keys, sets) for name in PRIMITIVES]
    out = []
    for i, k in enumerate(keys):
        mine = dict(zip(PRIMITIVES, fits[i * len(PRIMITIVES):(i + 1) * len(PRIMITIVES)]))
        out.append({"key": k, "chosen": {n: c for n, (c, _) in mine.items()},
                    "promps": {n: p for n, (_, p) in mine.items()}, "margin_rule": sets[i][1]["margin_rule"]})
    return out


#: The models in use in this process (:func:`_live`), by their key and chosen settings (as JSON), the most recent last.
_LIVE: dict[str, dict[str, Any]] = {}


def _live(models: Mapping[str, Any]) -> dict[str, Any]:
    """The models of :func:`_model_stage` as the scenes use them — ``{"robot", "library", "avoid", "chosen",
    "policies", "margin_rule"}`` —, one per process and models, so that their controllers (``policies``) are built once per
    process, as the trials of a run share them."""
    tag = json.dumps([list(models["key"]), models["chosen"]], default=str)
    m = _LIVE.pop(tag, None)
    if m is None:
        p = models["promps"]
        m = {"robot": robots.load("kuka_iiwa"), "chosen": models["chosen"], "policies": {},
             "library": {o: {"joint": p[f"{o}/joint"], "ee": p[f"{o}/ee"]} for o in OBJECTS},
             "avoid": p["avoid/joint"], "margin_rule": models.get("margin_rule")}
    _LIVE[tag] = m
    while len(_LIVE) > 4:
        del _LIVE[next(iter(_LIVE))]
    return m


@lru_cache(maxsize=4)
def _models(key: tuple) -> dict[str, Any]:
    """Demonstrations and ProMPs, built here once per process from the settings in ``key`` (what a trial
    without the runner's context uses; the same calls as the preparation stage's, one after another)."""
    return _live(run_preparation(_model_stage([key]))[0])


def _gains(ksc: float | str, duration: float, robust: bool) -> tuple[float, float] | None:
    """``K^SC`` of Eq. 12 for a fraction of the duration (:func:`robust_gains`), None for the plain controller."""
    if not robust or ksc == "off":
        return None
    return robust_gains(duration, float(ksc))


def _policy(m: dict[str, Any], key: str, promp: Any, dt: float, K_sc: tuple[float, float] | None) -> Any:
    """``promp``'s controller at ``dt``, wrapped in robust tracking with ``K_sc`` (None: the plain one); the
    library's and the avoidance primitive's are built once per process (``key``), the same objects every
    trial uses (they hold no state)."""
    cache = m["policies"]
    if (key, dt) not in cache:
        cache[(key, dt)] = promp.controller(dt)
    ctrl = cache[(key, dt)]
    if K_sc is None:
        return ctrl
    if (key, dt, K_sc) not in cache:
        cache[(key, dt, K_sc)] = RobustController(ctrl, K_sc=K_sc)
    return cache[(key, dt, K_sc)]


class _Scene:
    """One goal of one primitive: the tasks every case combines, and a runner of one reproduction."""

    def __init__(self, m: dict[str, Any], obj: str, goal: np.ndarray, settings: "LibrarySettings", ksc: float | str):
        self.m, self.obj, self.goal, self.settings = m, obj, goal, settings
        robot, dt = m["robot"], settings.dt
        ee = m["library"][obj]["ee"]
        self.T = ee.duration
        self.ee_cond = ee.condition(self.T, goal, (settings.goal_std ** 2) * np.eye(3))
        K_ee = _gains(ksc, self.ee_cond.duration, settings.robust)  # each primitive's K^SC from its own duration
        self.ee_task = FrameProMPTask(robot, "ee", policy(self.ee_cond, dt, K_ee is not None, K_ee),
                                      coords="xyz", name="ee")
        lib, avoid = m["library"][obj]["joint"], m["avoid"]
        self.lib_prior = JointProMPPrior(_policy(m, f"{obj}/joint", lib, dt, _gains(ksc, lib.duration, settings.robust)),
                                         name="library_joint")
        self.avoid_prior = JointProMPPrior(_policy(m, "avoid/joint", avoid, dt, _gains(ksc, avoid.duration, settings.robust)),
                                           name="avoid_joint")

    def run(self, prior: Any, solver: Any, probe: Callable | None = None, task: Any = None,
            limits: Any = "default") -> tuple[Any, dict[str, Any]]:
        s, robot = self.settings, self.m["robot"]
        lims = robot_limits(s) if limits == "default" else limits
        r = reproduce(WholeBodyController(robot, prior, [task or self.ee_task], solver, limits=lims), s.plant, s.dt,
                      scen.HOME_Q, self.T, ["ee"], every=s.record_every,
                      obstacle=_obstacle(s), probe=probe)
        err = float(np.linalg.norm(r.frames["ee"][-1] - self.goal))
        return r, {"ok": r.ok, "reason": r.reason, "avoided": bool(r.ok and r.min_distance > 0.0),
                   "min_distance_cm": 100 * r.min_distance, "ee_error_cm": 100 * err}

    def case(self, name: str, ours: Any, lam: float | None = None, schedule: tuple[float, float] | None = None,
             probe: Callable | None = None) -> tuple[Any, dict[str, Any]]:
        """One reproduction of case ``name`` (``before``, ``after``, ``strict``, ``standard`` at ``lam``,
        ``schedule`` at ``(switch, ratio)``, ``qp_collision``, ``hqp_collision``); ``ours`` solves before/after."""
        if name == "before":
            return self.run(self.lib_prior, ours)
        if name == "after":
            return self.run(self.avoid_prior, ours, probe)
        if name == "strict":
            return self.run(self.avoid_prior, make_solver("strict"))
        if name == "standard":
            return self.run(self.avoid_prior, make_solver("damped", lam=float(lam)))
        if name == "schedule":
            switch, ratio = schedule
            T = self.T
            return self.run(UnitPrior(self.avoid_prior), make_solver("bayes"),
                            task=ScheduledTask(self.ee_task, lambda t: schedule_lambda(t, T, switch, ratio)))
        if name in ("qp_collision", "hqp_collision"):  # the library primitive, every link kept off the sphere
            scene = CollisionScene(self.m["robot"], [Sphere(*_obstacle(self.settings))])
            lims = [x for x in (robot_limits(self.settings), CollisionLimits(scene)) if x is not None]
            return self.run(self.lib_prior, make_solver(name.split("_")[0]), limits=lims)
        raise ConfigError(f"unknown library-adaptation case {name!r}")


@dataclass(frozen=True)
class LibrarySettings(Settings):
    """``library-adaptation``: ``trials`` reproductions per primitive; ``demos`` demonstrations per primitive
    (drawn with ``demo_seed``); ``plant`` at ``dt`` s, robust tracking (Eq. 10–12) if ``robust``;
    ``goal_std`` (m): the conditioning σ on the goal; a path point every ``record_every`` steps;
    ``posture_ramp``: see :mod:`comparisons.demos.iiwa_library`.  ``demonstrations``: ``"drawn"`` (default,
    :mod:`comparisons.demos.iiwa_library`) or ``"authored"`` (:mod:`comparisons.demos.iiwa_library_authored`,
    the envelopes every figure before the protocol came from), with each its own obstacle (:func:`scenario`).
    ``obstacle``: the drawn scenario's obstacle placement, ``"path-midpoint"`` (default) or ``"goals-clear"``
    (rules O1, O1′ and O2 of docs/protocol.md; :func:`scenario`).

    ``protocol``: ``"protocol"`` (default) makes every free choice by docs/protocol.md's rules (the module
    docstring), ``"fixed"`` runs the fixed-choice experiment of before the protocol.  ``promp_rule``:
    ``"p1"`` / ``"fixed"`` for the ProMP settings alone (default: as ``protocol``).  ``n_basis``,
    ``shrinkage`` (ρ), ``shrinkage_target``: None = P1's choice (fixed: 15, 0.5, diagonal), a value fixes it.
    ``ksc_fraction``: K^SC's time constant as a fraction of T, ``"off"`` = the plain ProMP controller, None
    = P2's choice among ``"off"`` and ``ksc_grid`` (fixed: 0.1); ``robust = false`` is "off" everywhere.
    ``lam``: the damped baseline's λ, None = P2's choice among ``lambdas`` (fixed: every λ of ``lambdas``
    on the test goals).  ``schedule_switch`` (fraction of T) and ``schedule_ratio``: the schedule baseline,
    None = P2's choice among ``schedule_switches`` × ``schedule_ratios`` (both or neither given);
    ``baseline_schedule``: run it.  ``validation_goals``: P2's goals per primitive.  ``ablation_*``: the two
    ablation cases (None: on under ``"fixed"``, off under the protocol).  ``baseline_collision``: the
    ``qp_collision`` and ``hqp_collision`` cases."""

    demos: int = 10
    n_basis: int | None = None
    dt: float = 0.001
    plant: PlantKind = "bullet"
    robust: bool = True
    lambdas: tuple[float, ...] = (1e-3, 3e-3, 1e-2, 3e-2, 0.1, 0.3, 1.0, 3.0, 10.0, 30.0, 100.0)
    goal_std: float = 1e-3
    demo_seed: int = 7
    record_every: int = 20
    shrinkage: float | None = None
    shrinkage_target: ShrinkageTarget | None = None
    posture_ramp: bool = True
    demonstrations: Literal["drawn", "authored"] = "drawn"
    obstacle: Literal["path-midpoint", "goals-clear"] = "path-midpoint"
    protocol: Literal["protocol", "fixed"] = "protocol"
    promp_rule: Literal["fixed", "p1"] | None = None
    ksc_fraction: float | Literal["off"] | None = None
    ksc_grid: tuple[float, ...] = (0.05, 0.1, 0.2, 0.4)
    lam: float | None = None
    baseline_schedule: bool = True
    schedule_switch: float | None = None
    schedule_ratio: float | None = None
    schedule_switches: tuple[float, ...] = (0.3, 0.4, 0.5, 0.6)
    schedule_ratios: tuple[float, ...] = (1e2, 1e4)
    validation_goals: int = 1
    ablation_stiff_sc: bool | None = None
    ablation_blocks: bool | None = None
    baseline_collision: bool = True

    positive = ("demos", "n_basis", "dt", "lambdas", "goal_std", "record_every", "ksc_grid", "lam",
                "schedule_switches", "schedule_ratios", "validation_goals", "schedule_switch", "schedule_ratio")

    def __post_init__(self) -> None:
        super().__post_init__()
        if (self.schedule_switch is None) != (self.schedule_ratio is None):
            raise ConfigError("schedule_switch and schedule_ratio fix the schedule baseline together: give both "
                              f"or neither (got {self.schedule_switch!r}, {self.schedule_ratio!r})")
        if isinstance(self.ksc_fraction, float) and not self.ksc_fraction > 0:
            raise ConfigError(f"ksc_fraction must be > 0 or 'off', got {self.ksc_fraction!r}")
        scenario(self.demonstrations, self.obstacle)  # a placement the demonstrations do not take is refused here

    @property
    def fixed(self) -> bool:
        return self.protocol == "fixed"

    def model_settings(self) -> "LibrarySettings":
        """The settings with ``promp_rule`` resolved (what the ProMPs are built from)."""
        rule = self.promp_rule or ("fixed" if self.fixed else "p1")
        return replace(self, promp_rule=rule)

    def ablation(self, which: str) -> bool:
        v = getattr(self, f"ablation_{which}")
        return self.fixed if v is None else v


FULL = LibrarySettings(trials=10)
SMOKE = replace(FULL, trials=1, dt=0.005, plant="kinematic", lambdas=(1e-2, 1.0), record_every=10,
                ablation_stiff_sc=False, ablation_blocks=False, ksc_grid=(0.1,), schedule_switches=(0.4,))


def _pick(grid: Sequence[Any], scores: Sequence[Mapping[str, float]], prefer: Sequence[Any]) -> Any:
    """Rule P2's criterion: the highest validation avoidance rate, then the lowest mean final error; an exact
    tie goes to the candidate earliest in ``prefer`` (docs/protocol.md's tie rule, as an order)."""
    rank = {g: i for i, g in enumerate(prefer)}
    return min(zip(grid, scores), key=lambda gs: (-gs[1]["avoidance"], gs[1]["error_cm"], rank[gs[0]]))[0]


def _score(rows: Sequence[Mapping[str, Any]]) -> dict[str, float]:
    return {"avoidance": float(np.mean([r["avoided"] for r in rows])),
            "error_cm": float(np.mean([r["ee_error_cm"] for r in rows if r["ok"]] or [np.nan]))}


def _obstacle(settings: Any) -> tuple[np.ndarray, float]:
    """The obstacle sphere (centre m, radius m) of the settings' demonstrations and ``obstacle`` placement."""
    gen = scenario(settings.demonstrations, getattr(settings, "obstacle", "path-midpoint"))
    return gen.OBSTACLE_CENTER, float(gen.OBSTACLE_RADIUS)


def validation_goals(settings: "LibrarySettings") -> dict[str, list[np.ndarray]]:
    """P2's validation goals: ``validation_goals`` per primitive from the second child of
    ``validation_sequence(demo_seed, 0)`` (the first is the validation demonstration seed's)."""
    rng = validation_draws(settings.demo_seed, 0)
    return {obj: [scen.sample_goal(obj, rng) for _ in range(settings.validation_goals)] for obj in OBJECTS}


_CHOICES: dict[str, dict[str, Any]] = {}


def _p2_needs(s: "LibrarySettings") -> dict[str, bool]:
    """Which controller parameters rule P2 chooses on validation reproductions (the others are fixed)."""
    return {"ksc": s.ksc_fraction is None and s.robust and not s.fixed, "lam": s.lam is None and not s.fixed,
            "schedule": s.baseline_schedule and s.schedule_switch is None and not s.fixed}


def _validation_key(s: "LibrarySettings") -> tuple:
    """The model key of P2's validation demonstration set (drawn from ``validation_demo_seed(demo_seed, 0)``)."""
    return settings_key(replace(s.model_settings(), demo_seed=validation_demo_seed(s.demo_seed, 0)), MODEL_KEYS)


def _validation_run(s: "LibrarySettings", solver: SolverConfig, models: Mapping[str, Any], obj: str,
                    goal: np.ndarray, case: str, ksc: Any, kw: Mapping[str, Any]) -> dict[str, Any]:
    """One of rule P2's validation reproductions (a preparation call): case ``case`` of primitive ``obj`` at the
    validation goal ``goal``, with the validation set's ProMPs ``models`` (:func:`_model_stage`)."""
    return _Scene(_live(models), obj, goal, s, ksc).case(case, solver.make(), **kw)[1]


def choices(settings: "LibrarySettings", solver: SolverConfig) -> dict[str, Any]:
    """The run's controller parameters and how each was set: ``{"ksc", "lam", "schedule", "p2", "validation"}``
    (computed here once per process and settings, one reproduction after another; a pure function of them —
    the runner's preparation stage, :meth:`LibraryAdaptation.prepare`, computes the same in parallel).

    Under the protocol, P2 (docs/protocol.md) on the validation reproductions: ``K^SC`` first, on ``after``;
    then, with it, λ on ``standard`` and ``(switch, ratio)`` on ``schedule``.  A value fixed in the settings
    (or ``protocol = "fixed"``) skips its rule.
    """
    key = json.dumps([{k: v for k, v in settings.as_dict().items() if k != "trials"}, solver.as_dict()],
                     sort_keys=True, default=str)
    if key not in _CHOICES:
        val = (run_preparation(_model_stage([_validation_key(settings)]))[0]
               if any(_p2_needs(settings).values()) else None)
        _CHOICES[key] = run_preparation(_choices(settings, solver, val))
    return _CHOICES[key]


def _choices(s: "LibrarySettings", solver: SolverConfig, val: Mapping[str, Any] | None) -> Preparation:
    """:func:`choices` as preparation batches, with the validation set's models ``val`` (None: no rule needs
    them): the K^SC candidates' reproductions, then, with the chosen K^SC, λ's and the schedule's together."""
    val_seed = validation_demo_seed(s.demo_seed, 0)
    data = (f"{s.validation_goals} goal(s) per primitive from validation_sequence({s.demo_seed}, 0), "
            f"reproduced with the ProMPs of the validation demonstration set (demo_seed {val_seed})")
    records: list[dict[str, Any]] = []
    runs: dict[str, Any] = {}
    goals: dict[str, list[np.ndarray]] = {}
    if any(_p2_needs(s).values()):
        goals = validation_goals(s)
        runs["promp_settings"] = val["chosen"]
        runs["goals"] = {o: [g.tolist() for g in gs] for o, gs in goals.items()}

    def calls(case: str, ksc: Any, kws: Sequence[Mapping[str, Any]]) -> list[Call]:
        """Every validation reproduction of ``case`` at each of ``kws``: candidate by candidate, then primitive
        by primitive and goal by goal."""
        return [Call(_validation_run, (s, solver, val, o, g, case, ksc, kw)) for kw in kws for o in OBJECTS
                for g in goals[o]]

    def scores(rows: Sequence[Mapping[str, Any]], n: int) -> list[dict[str, float]]:
        """Each of ``n`` candidates' P2 score from its block of ``rows``."""
        per = len(rows) // n
        return [_score(rows[i * per:(i + 1) * per]) for i in range(n)]

    # K^SC of Eq. 12
    if not s.robust:
        ksc: Any = "off"
        records.append(p2_choice("K^SC fraction of T", ["off"], ["–"], "off", "robust = false in [experiment]", "none"))
    elif s.ksc_fraction is not None:
        ksc = s.ksc_fraction
        records.append(p2_choice("K^SC fraction of T", [ksc], ["–"], ksc, "fixed in [experiment] (ksc_fraction)", "none"))
    elif s.fixed:
        ksc = FIXED_KSC_FRACTION
        records.append(p2_choice("K^SC fraction of T", [ksc], ["–"], ksc, "fixed (protocol = \"fixed\")", "none"))
    else:
        grid = ["off", *s.ksc_grid]
        done = yield [c for g in grid for c in calls("after", g, [{}])]  # one batch: every candidate's runs
        sc = scores(done, len(grid))
        ksc = _pick(grid, sc, grid)  # a tie goes to "off", then the smaller fraction
        records.append(p2_choice("K^SC fraction of T", grid, sc, ksc,
                                 "P2: highest validation avoidance rate of `after`, then lowest mean final error "
                                 "(cm); a tie goes to off", data))
    # λ of the damped baseline and the schedule baseline, given K^SC: one batch
    lam_grid = list(s.lambdas) if s.lam is None and not s.fixed else []
    sched_grid = ([(float(a), float(b)) for a, b in product(s.schedule_switches, s.schedule_ratios)]
                  if s.baseline_schedule and s.schedule_switch is None and not s.fixed else [])
    batch = calls("standard", ksc, [{"lam": g} for g in lam_grid]) + \
        calls("schedule", ksc, [{"schedule": g} for g in sched_grid])
    done = (yield batch) if batch else []
    n_lam = len(lam_grid) * sum(len(gs) for gs in goals.values())
    lam: float | None
    if s.lam is not None:
        lam = s.lam
        records.append(p2_choice("λ (standard)", [lam], ["–"], lam, "fixed in [experiment] (lam)", "none"))
    elif s.fixed:
        lam = None  # every λ of the sweep runs on the test goals (the fixed-choice run)
    else:
        sc = scores(done[:n_lam], len(lam_grid))
        lam = _pick(lam_grid, sc, sorted(lam_grid, reverse=True))  # a tie goes to the larger λ
        records.append(p2_choice("λ (standard)", lam_grid, sc, lam,
                                 "P2: highest validation avoidance rate, then lowest mean final error (cm); a tie "
                                 "goes to the larger λ", data))
    schedule: tuple[float, float] | None = None
    if s.baseline_schedule:
        if s.schedule_switch is not None:
            schedule = (s.schedule_switch, s.schedule_ratio)
            records.append(p2_choice("schedule (switch/T, ratio)", [schedule], ["–"], schedule,
                                     "fixed in [experiment] (schedule_switch, schedule_ratio)", "none"))
        elif not s.fixed:
            sc = scores(done[n_lam:], len(sched_grid))
            schedule = _pick(sched_grid, sc, sorted(sched_grid, reverse=True))  # a tie: the later switch, the larger ratio
            records.append(p2_choice("schedule (switch/T, ratio)", sched_grid, sc, schedule,
                                     "P2: highest validation avoidance rate, then lowest mean final error (cm); a "
                                     "tie goes to the later switch, then the larger ratio", data))
    return {"ksc": ksc, "lam": lam, "schedule": schedule, "p2": records,
            "validation": {"demo_seed": val_seed, **runs} if runs else None}


def _prepare(s: "LibrarySettings", solver: SolverConfig) -> Preparation:
    """The run's preparation (:meth:`LibraryAdaptation.prepare`): the test set's and, where P2 runs, the
    validation set's ProMPs by rule P1 (2 draws, then 14 fits, in parallel), then rule P2's validation
    reproductions (:func:`_choices`).  The context: ``{"models": the test set's (:func:`_model_stage`),
    "choices": what :func:`choices` returns}``."""
    keys = [settings_key(s.model_settings(), MODEL_KEYS)]
    if any(_p2_needs(s).values()):
        keys.append(_validation_key(s))
    models = yield from _model_stage(keys)
    ch = yield from _choices(s, solver, models[1] if len(models) > 1 else None)
    return {"models": models[0], "choices": ch}


class LibraryAdaptation(Experiment):
    name = "library-adaptation"
    section = "Sec. V-E, Table III"
    summary = "iiwa: adapt a 3-primitive library to an obstacle by prioritizing an avoidance primitive"
    seeds_by = "demo_seed"
    #: Rule P3's headline figures: ours per primitive, and every baseline paired against ours.
    headline = (*(f"{o}/after/{k}" for o in OBJECTS for k in ("avoidance_rate", "ee_error_cm")), "paired")
    #: Rule P4's sweep of every free choice (docs/protocol.md), each a settings field; a value there
    #: overrides its rule (the module docstring), the other choices stay with the protocol.
    sensitivity = {
        "ksc_fraction": (0.02, 0.05, 0.1, 0.2, 0.4, 1.0, "off"),
        "shrinkage": (0.0, 0.25, 0.5, 0.75, 0.9, 0.95),
        "shrinkage_target": ("diagonal", "blocks"),
        "lam": (1e-4, 1e-3, 1e-2, 1e-1, 1.0, 10.0, 100.0, 1e3),
        "n_basis": (5, 10, 15, 20, 25, 30, 40),
    }

    def settings(self, smoke: bool) -> LibrarySettings:
        return SMOKE if smoke else FULL

    def n_trials(self, settings: LibrarySettings) -> int:
        return len(OBJECTS) * settings.trials

    def prepare(self, settings: LibrarySettings, solver: SolverConfig) -> Preparation:
        """Rules P1 and P2 once per run (:func:`_prepare`): the trials take the ProMPs and choices from it."""
        return _prepare(settings, solver)

    # ------------------------------------------------------------------ trial
    def trial(self, index: int, seed: int, settings: LibrarySettings, solver: SolverConfig,
              context: Mapping[str, Any] | None = None) -> dict[str, Any]:
        obj = OBJECTS[index // settings.trials]
        ch = choices(settings, solver) if context is None else context["choices"]
        m = _models(settings_key(settings.model_settings(), MODEL_KEYS)) if context is None else _live(context["models"])
        rng = np.random.default_rng(seed)
        goal = scen.sample_goal(obj, rng)
        sc = _Scene(m, obj, goal, settings, ch["ksc"])
        first = index % settings.trials == 0
        profile: dict[str, list[float]] = {"t": [], "task_var": [], "prior_var": []}

        def probe(t, step):
            c = step.constraints[0]
            profile["t"].append(t)
            profile["task_var"].append(float(np.trace(c.cov)))
            profile["prior_var"].append(float(np.trace(c.A @ step.prior.cov @ c.A.T)))

        ours = solver.make()
        cases: dict[str, Any] = {}
        r_before, cases["before"] = sc.case("before", ours)
        r_after, cases["after"] = sc.case("after", ours, probe=probe if first else None)
        _, cases["strict"] = sc.case("strict", ours)
        if settings.ablation("stiff_sc"):
            K = (100.0, 20.0) if settings.robust else None
            stiff = JointProMPPrior(_policy(m, "avoid/joint", m["avoid"], settings.dt, K), name="avoid_joint")
            ee_stiff = FrameProMPTask(m["robot"], "ee", policy(sc.ee_cond, settings.dt, K is not None, K),
                                      coords="xyz", name="ee")
            _, cases["after_stiff_sc"] = sc.run(stiff, ours, task=ee_stiff)
        if settings.ablation("blocks") and settings.model_settings().promp_rule == "fixed":
            target = settings.shrinkage_target or FIXED_PROMP["shrinkage_target"]
            other = "blocks" if target == "diagonal" else "diagonal"
            mb = _models(settings_key(replace(settings.model_settings(), shrinkage_target=other), MODEL_KEYS))
            sb = _Scene(mb, obj, goal, settings, ch["ksc"])
            _, cases["after_other_shrinkage"] = sb.case("after", ours)
        if settings.baseline_collision:
            for name in ("qp_collision", "hqp_collision"):
                _, cases[name] = sc.case(name, ours)
        if ch["schedule"] is not None:
            _, cases["schedule"] = sc.case("schedule", ours, schedule=ch["schedule"])
        if ch["lam"] is not None:
            _, cases["standard"] = sc.case("standard", ours, lam=ch["lam"])
        else:  # the fixed-choice run: every λ of the sweep on the test goals
            cases["standard_sweep"] = {repr(float(lam)): sc.case("standard", ours, lam=lam)[1] for lam in settings.lambdas}
        out = {"object": obj, "goal": goal.tolist(), "cases": cases, "promp_settings": m["chosen"],
               "choices": {k: ch[k] for k in ("ksc", "lam", "schedule", "p2", "validation")}}
        out["scenario"] = {"obstacle": settings.obstacle, "center": _obstacle(settings)[0].tolist(),
                           "margin_rule": m.get("margin_rule")}
        if first:  # paths and the priority profile of the first reproduction
            out["paths"] = {"before": r_before.frames["ee"].tolist(), "after": r_after.frames["ee"].tolist()}
            out["profile"] = profile
        return out

    # -------------------------------------------------------------- summaries
    @staticmethod
    def _row(cases: list[dict[str, Any]], with_error: bool = True) -> dict[str, Any]:
        """One case's figures over its reproductions: rule P3's headline avoidance rate and final error (cm),
        the failed runs, the closest approach (cm) and the count within 1 cm."""
        r: dict[str, Any] = {"avoidance_rate": headline([float(c["avoided"]) for c in cases], rate=True),
                             "failed": int(sum(not c["ok"] for c in cases)),
                             "min_distance_cm": mean_std([c["min_distance_cm"] for c in cases]),
                             # a run a fault stopped has no final error: the arm stopped wherever it was
                             "ee_error_cm": headline([c["ee_error_cm"] if c["ok"] else None for c in cases])}
        if with_error:
            r["within_1cm"] = int(sum(bool(c["ok"]) and c["ee_error_cm"] < 1.0 for c in cases))
        return r

    def summarize(self, trials: Sequence[dict[str, Any]], settings: LibrarySettings) -> dict[str, Any]:
        figs: dict[str, Any] = {}
        for obj in OBJECTS:
            ts = [t for t in trials if t["object"] == obj]
            if not ts:
                continue
            row = self._row
            f: dict[str, Any] = {"before": row([t["cases"]["before"] for t in ts], with_error=False),
                                 "after": row([t["cases"]["after"] for t in ts]),
                                 "strict": row([t["cases"]["strict"] for t in ts])}
            if "standard_sweep" in ts[0]["cases"]:  # the fixed-choice run: λ from the test sweep, as before
                sweep = {lam: row([t["cases"]["standard_sweep"][lam] for t in ts]) for lam in ts[0]["cases"]["standard_sweep"]}
                best = min(sweep, key=lambda lam: sweep[lam]["ee_error_cm"]["mean"])
                avoiding = [lam for lam in sweep if sweep[lam]["avoidance_rate"]["mean"] >= 1.0]
                best_avoiding = min(avoiding, key=lambda lam: sweep[lam]["ee_error_cm"]["mean"]) if avoiding else None
                f["standard"] = {**sweep[best], "lam": float(best)}
                f["standard_avoiding"] = ({**sweep[best_avoiding], "lam": float(best_avoiding)}
                                          if best_avoiding is not None else {"lam": None})
                f["standard_sweep"] = sweep
            else:
                f["standard"] = {**row([t["cases"]["standard"] for t in ts]), "lam": ts[0]["choices"]["lam"]}
            for k in ("schedule", "qp_collision", "hqp_collision", "after_stiff_sc", "after_other_shrinkage"):
                if k in ts[0]["cases"]:
                    f[k] = row([t["cases"][k] for t in ts])
            figs[obj] = f
        figs["paired"] = self._paired(trials, figs)
        if trials:
            figs["promp_settings"] = trials[0]["promp_settings"]
            if "scenario" in trials[0]:
                figs["scenario"] = trials[0]["scenario"]
            ch = trials[0]["choices"]
            figs["protocol"] = {"mode": settings.protocol, "ksc_fraction": ch["ksc"], "lam": ch["lam"],
                                "schedule": list(ch["schedule"]) if ch["schedule"] else None, "p2": ch["p2"],
                                "validation": ch["validation"]}
        return figs

    @staticmethod
    def _case_runs(t: Mapping[str, Any], case: str, figs: Mapping[str, Any]) -> dict[str, Any]:
        """A trial's reproduction of ``case`` (the fixed-choice run's ``standard``: at the λ its row reports)."""
        if case == "standard" and "standard_sweep" in t["cases"]:
            return t["cases"]["standard_sweep"][repr(float(figs[t["object"]]["standard"]["lam"]))]
        return t["cases"][case]

    @classmethod
    def _paired(cls, trials: Sequence[dict[str, Any]], figs: Mapping[str, Any]) -> dict[str, Any]:
        """Rule P3's paired comparisons against ``after``, over every reproduction of this run (one demonstration
        set: one group), the same goals in the same order: the final error (cm; a failed run, which has no
        final error, drops its pair) and the avoidance (1 avoided, 0 not; a failed run counts as not avoided).
        Each keeps its per-pair ``samples``, so ``--seeds`` pools them as headline figures."""
        out: dict[str, Any] = {}
        if not trials:
            return out
        for case in PAIRED:
            if case not in trials[0]["cases"] and not (case == "standard" and "standard_sweep" in trials[0]["cases"]):
                continue
            runs = [(cls._case_runs(t, case, figs), t["cases"]["after"]) for t in trials]
            both = [(c, a) for c, a in runs if c["ok"] and a["ok"]]
            a = [[c["ee_error_cm"] for c, _ in both]]
            b = [[x["ee_error_cm"] for _, x in both]]
            out[f"{case}_minus_after_ee_error_cm"] = {**paired_difference(a, b), "dropped": len(runs) - len(both)}
            a = [[float(c["avoided"]) for c, _ in runs]]
            b = [[float(x["avoided"]) for _, x in runs]]
            out[f"{case}_minus_after_avoidance"] = {**paired_difference(a, b, rate=True), "dropped": 0}
        return out

    def report(self, figures: Mapping[str, Any], settings: LibrarySettings, solver: SolverConfig) -> str:
        objs = [o for o in OBJECTS if o in figures]
        proto = figures.get("protocol") or {}
        mode = ("every free choice by docs/protocol.md's rules (P1 for the ProMPs, P2 on validation goals for "
                "K^SC, λ and the schedule)" if not settings.fixed else
                "`protocol = \"fixed\"`: the fixed choices of before the protocol (15 basis functions, ρ = 0.5 "
                "towards the diagonal, K^SC from 0.1 T, λ from the test sweep)")
        lines = ["# library-adaptation (Sec. V-E, Table III)", "",
                 f"KUKA iiwa, {settings.trials} reproductions per primitive, {settings.demos} demonstrations "
                 f"per primitive, plant `{settings.plant}` at dt = {settings.dt} s, robust tracking "
                 f"{'on' if settings.robust else 'off'}; before/after rows solved by "
                 f"`{solver.as_dict()}`. Choices: {mode}.", *self._scenario_lines(figures.get("scenario")), "",
                 "## Obstacle avoidance rate (ours [95 % interval] | paper)", "",
                 "| case | " + " | ".join(objs) + " |", "|---|" + "---|" * len(objs)]
        lam_label = ("Std. approaches (damped, λ by P2)" if not settings.fixed else "Std. approaches (damped, best λ)")
        cases = [("before", "Before adaptation"), ("after", "After adaptation"), ("standard", lam_label),
                 ("schedule", "Scheduled soft priorities (baseline, by P2)"), ("strict", "Strict hierarchy"),
                 ("qp_collision", "QP, library primitive + distance inequality (baseline)"),
                 ("hqp_collision", "HQP, library primitive + distance inequality (baseline)"),
                 ("after_stiff_sc", "After, K^SC = (100, 20) (ablation)"),
                 ("after_other_shrinkage", "After, Σ_w shrunk to the other target (ablation)")]
        for case, label in cases:
            if case not in figures[objs[0]]:
                continue
            cells = []
            for o in objs:
                h = figures[o][case]["avoidance_rate"]
                paper = PAPER.get(case, {}).get(o)
                cells.append(f"{h['mean']:.2f} {_ci(h['ci95'])}" + (f" ({paper:.1f})" if paper is not None else " (–)"))
            lines.append(f"| {label} | " + " | ".join(cells) + " |")
        lines += self._protocol(figures.get("promp_settings"), proto, settings)
        paired = figures.get("paired") or {}
        if paired:
            lines += ["", "## Paired on the same goals: each baseline minus ours (`after`)", "",
                      "Rule P3 (docs/protocol.md): the per-reproduction difference, bootstrapped over the "
                      "reproductions of this run's one demonstration set (`--seeds N` pools N sets). A claim is "
                      "stated only where the 95 % interval excludes zero; otherwise \"not distinguishable\". Error: "
                      "final error in cm (a failed run drops its pair); avoidance: 1 avoided, 0 not.", "",
                      "| baseline | figure | mean | 95 % interval | median | n (dropped) | verdict |",
                      "|---|---|---|---|---|---|---|"]
            for key, d in paired.items():
                case, what = key.split("_minus_after_")
                what = "error, cm" if what == "ee_error_cm" else "avoidance"
                lines.append(f"| {case} | {what} | {d['mean']:+.2f} | {_ci(d['ci95'], signed=True)} | "
                             f"{d['median']:+.2f} | {d['n']} ({d['dropped']}) | {_verdict(case, what, d)} |")
        lines += ["", "## Final end-effector error, cm (mean ± std [95 % interval]; paper in brackets)", "",
                  "| case | " + " | ".join(objs) + " |", "|---|" + "---|" * len(objs)]
        for case, label, pk in [("after", "After adaptation", "after_err"), ("standard", "Std. approaches", "standard_err"),
                                ("schedule", "Scheduled soft priorities", None),
                                ("strict", "Strict hierarchy", None), ("before", "Before adaptation", None),
                                ("qp_collision", "QP + distance inequality", None),
                                ("hqp_collision", "HQP + distance inequality", None),
                                ("after_stiff_sc", "After, K^SC = (100, 20)", None),
                                ("after_other_shrinkage", "After, Σ_w shrunk to the other target", None)]:
            if case not in figures[objs[0]]:
                continue
            cells = []
            for o in objs:
                e = figures[o][case]["ee_error_cm"]
                c = f"{fmt_ms(e)} {_ci(e.get('ci95'))}"
                if pk:
                    pm, ps = PAPER[pk][o]
                    c += f" ({pm:.2f} ± {ps:.2f})"
                cells.append(c)
            lines.append(f"| {label} | " + " | ".join(cells) + " |")
        within = [c for c in ("after", "qp_collision", "hqp_collision", "schedule", "strict", "standard")
                  if "within_1cm" in figures[objs[0]].get(c, {})]
        if within:
            lines += ["", "Reproductions that completed and ended within 1 cm of their goal: " + "; ".join(
                f"{c} " + "/".join(str(figures[o][c]["within_1cm"]) for o in objs) for c in within)
                + f" (of {settings.trials} per primitive)"]
        if "standard_sweep" in figures[objs[0]]:
            lines += self._sweep_lines(figures, objs)
        failed = {o: {c: r["failed"] for c, r in figures[o].items() if isinstance(r, dict) and r.get("failed")}
                  for o in objs}
        if any(failed.values()):
            lines += ["", f"Rollouts stopped by a fault (counted as not avoided): {failed}"]
        lines += ["", "## Against the paper", ""] + self._discussion(figures, objs)
        return "\n".join(lines)

    @staticmethod
    def _scenario_lines(sc: Mapping[str, Any] | None) -> list[str]:
        """Where the obstacle is and, for ``obstacle = "goals-clear"``, the avoidance margin rule O2 chose (per
        demonstration set: under ``--seeds`` the figures hold each seed's value, :func:`comparisons.seeds.interval`)."""
        if not sc:
            return []

        def each(v: Any) -> list[Any]:  # one run's value, or the seeds' values of an aggregated figure
            return list(v.get("values") or [v.get("mean")]) if isinstance(v, Mapping) else [v]

        c = ", ".join(f"{each(x)[0]:.3f}" for x in sc["center"])
        out = ["", f"Obstacle placement `{sc['obstacle']}`: centre ({c}) m."]
        mr = sc.get("margin_rule")
        if mr:
            sets = list(zip(each(mr["margin"]), each(mr["mean_clearance"]), each(mr["qualified"])))
            out[-1] += (" Avoidance demonstrations (rule O2 of docs/protocol.md, on each set's training "
                        "demonstrations): " + "; ".join(
                            f"margin {100 * m:g} cm, their mean joint path clears the sphere by {100 * c:.2f} cm"
                            + ("" if q else " — **below the rule's 1 cm: no margin of the list qualified**")
                            for m, c, q in sets))
            if isinstance(mr.get("tried"), list):
                out[-1] += "; margins tried: " + ", ".join(
                    f"{100 * t['margin']:g} cm " + ("(not drawn)" if t["mean_clearance"] is None
                                                   else f"(mean {100 * t['mean_clearance']:.2f} cm)")
                    for t in mr["tried"])
            out[-1] += "."
        return out

    @staticmethod
    def _sweep_lines(figures: Mapping[str, Any], objs: Sequence[str]) -> list[str]:
        """The fixed-choice run's λ sweep on the test goals, and its two rows."""
        lines = ["", "λ of the standard row (smallest mean final error in the test sweep): " +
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
            cells = [f"{figures[o]['standard_sweep'][lam]['avoidance_rate']['mean']:.1f} / "
                     f"{figures[o]['standard_sweep'][lam]['ee_error_cm']['mean']:.2f}" for o in objs]
            lines.append(f"| {float(lam):g} | " + " | ".join(cells) + " |")
        return lines

    @staticmethod
    def _protocol(chosen: Mapping[str, Any] | None, proto: Mapping[str, Any] | None = None,
                  settings: LibrarySettings | None = None) -> list[str]:
        """The report's "Protocol" section: each primitive's ProMP settings and the rule that set them (P1), then
        every controller parameter with its rule, its validation data and the candidates' validation scores
        (P2, :func:`~comparisons.experiments.protocol.protocol_lines`)."""
        lines: list[str] = []
        if chosen:
            lines += ["", "## Protocol", "", "Each primitive's ProMP settings (rule P1 of docs/protocol.md, or fixed):", "",
                      "| primitive | basis functions | shrinkage ρ | target | rule |", "|---|---|---|---|---|"]
            for name, c in chosen.items():
                rule = c["rule"] + (f"; held-out {c['held_out_nats']:.1f} nats" if "held_out_nats" in c else "")
                lines.append(f"| {name} | {c['n_basis']} | {c['shrinkage']:g} | {c['shrinkage_target']} | {rule} |")
        if proto and proto.get("p2"):
            val = proto.get("validation") or {}
            lines += ["", "Controller parameters (rule P2: avoidance = validation avoidance rate, error_cm = mean "
                      "final error on validation; validation figures appear only here):", ""]
            lines += protocol_lines(proto["p2"])
            if val:
                ps = val.get("promp_settings") or {}
                lines += ["", f"Validation: demonstration set drawn with demo_seed {val['demo_seed']} "
                          "(`validation_demo_seed`), its ProMPs by the same rule as the test set's (" +
                          "; ".join(f"{k}: {c['n_basis']}, {c['shrinkage']:g}, {c['shrinkage_target']}"
                                    for k, c in ps.items()) + "); goals " +
                          "; ".join(f"{o}: " + ", ".join("(" + ", ".join(f"{x:.3f}" for x in g) + ")" for g in gs)
                                    for o, gs in (val.get("goals") or {}).items()) + " m."]
        return lines

    @staticmethod
    def _discussion(figures: Mapping[str, Any], objs: Sequence[str]) -> list[str]:
        """What agrees with Table III and what does not, from the figures (nothing here is a constant)."""
        f = figures
        out = []
        after = [f[o]["after"]["avoidance_rate"]["mean"] for o in objs]
        before = [f[o]["before"]["avoidance_rate"]["mean"] for o in objs]
        err = [f[o]["after"]["ee_error_cm"]["mean"] for o in objs]
        paper_err = [PAPER["after_err"][o][0] for o in objs]
        out.append(f"* After adaptation the obstacle is avoided in {min(after):.0%}–{max(after):.0%} of the "
                   f"reproductions (paper 90–100 %) and the goal reached to {min(err):.2f}–{max(err):.2f} cm "
                   f"(paper {min(paper_err):.2f}–{max(paper_err):.2f} cm).")
        out.append(f"* Before adaptation {max(before):.0%} avoid at most (paper 0–30 %).")
        std = [f[o]["standard"] for o in objs]
        e = [r["ee_error_cm"]["mean"] for r in std]
        a = [r["avoidance_rate"]["mean"] for r in std]
        lams = sorted({r["lam"] for r in std})
        how = "chosen on validation goals (P2)" if "standard_sweep" not in f[objs[0]] else "with the smallest test error"
        out.append(f"* The damped baseline, λ {how} ({', '.join(f'{x:g}' for x in lams)}), avoids in "
                   f"{min(a):.0%}–{max(a):.0%} and ends {min(e):.2f}–{max(e):.2f} cm from the goals.")
        if "standard_avoiding" in f[objs[0]] and all(f[o]["standard_avoiding"]["lam"] is not None for o in objs):
            ea = [f[o]["standard_avoiding"]["ee_error_cm"]["mean"] for o in objs]
            pe = [PAPER["standard_err"][o][0] for o in objs]
            out.append(f"* Among the λ that avoid on the test goals, the best leaves {min(ea):.1f}–{max(ea):.1f} cm "
                       f"(paper {min(pe):.1f}–{max(pe):.1f} cm).")
        if "schedule" in f[objs[0]]:
            sa = [f[o]["schedule"]["avoidance_rate"]["mean"] for o in objs]
            se = [f[o]["schedule"]["ee_error_cm"]["mean"] for o in objs]
            out.append(f"* The scheduled soft priorities avoid in {min(sa):.0%}–{max(sa):.0%} and end "
                       f"{min(se):.2f}–{max(se):.2f} cm from the goals.")
        strict = [f[o]["strict"]["avoidance_rate"]["mean"] for o in objs]
        out.append(f"* The strict hierarchy (end effector exact, the avoidance prior in its null space) avoids in "
                   f"{max(strict):.0%} at most.")
        paired = f.get("paired") or {}
        claims = [f"{k.split('_minus_after_')[0]} ({'error' if k.endswith('cm') else 'avoidance'}: "
                  f"{d['mean']:+.2f} {_ci(d['ci95'], signed=True)})" for k, d in paired.items()
                  if d["verdict"] != "not distinguishable"]
        same = [f"{k.split('_minus_after_')[0]} ({'error' if k.endswith('cm') else 'avoidance'})"
                for k, d in paired.items() if d["verdict"] == "not distinguishable"]
        if claims:
            out.append("* Paired against ours, the interval excludes zero for: " + "; ".join(claims) + ".")
        if same:
            out.append("* Not distinguishable from ours: " + ", ".join(same) + ".")
        if "after_stiff_sc" in f[objs[0]]:
            st = [f[o]["after_stiff_sc"]["avoidance_rate"]["mean"] for o in objs]
            out.append(f"* With K^SC = (100, 20) the adapted primitives avoid in {min(st):.0%}–{max(st):.0%}.")
        if "after_other_shrinkage" in f[objs[0]]:
            sb = [f[o]["after_other_shrinkage"]["ee_error_cm"]["mean"] for o in objs]
            out.append(f"* With Σ_w shrunk to the other target the final error is {min(sb):.1f}–{max(sb):.1f} cm.")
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
            centre, radius = _obstacle(settings)
            circ = plt.Circle((centre[0], centre[2]), radius, color="tab:red", alpha=0.4)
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


def _ci(ci: Sequence[float] | None, signed: bool = False) -> str:
    if ci is None:
        return "[–]"
    return f"[{ci[0]:+.2f}, {ci[1]:+.2f}]" if signed else f"[{ci[0]:.2f}, {ci[1]:.2f}]"


def _verdict(case: str, what: str, d: Mapping[str, Any]) -> str:
    """The claim a paired difference supports (rule P3): only where its interval excludes zero."""
    if d["verdict"] == "not distinguishable":
        return "not distinguishable from ours"
    if what == "avoidance":
        return f"{case} avoids {'more' if d['verdict'] == 'larger' else 'less'} often than ours"
    return f"{case} ends {'farther from' if d['verdict'] == 'larger' else 'closer to'} the goal than ours"
