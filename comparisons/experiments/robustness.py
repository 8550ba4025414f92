"""``robustness``: success rate of every backend under faults, on the KUKA iiwa (issue 11) or another arm.

The iiwa in pybullet at 1 kHz under torque control, the robot's position,
velocity and effort limits enforced by every controller (``limits = true``),
under two controllers, each combined by every backend (``bayes``,
``damped``, ``strict``, ``qp``, ``hqp`` and the ``placo`` peer):

* ``primitive``: a learned primitive — the bottle primitive of
  ``library-adaptation``, as that experiment builds it (its ``before`` case):
  the end-effector ProMP conditioned on a goal as a
  :class:`~tasks.FrameProMPTask`, the joint ProMP as the
  :class:`~tasks.JointProMPPrior`, robust tracking (Eq. 10–12) on, the same
  demonstrations (``demo_seed`` 7, 10 demonstrations; ``demonstrations``: ``"drawn"``, the default since
  2026-12-18, :mod:`comparisons.demos.iiwa_library`, variability from drawn task parameters, or
  ``"authored"``, :mod:`comparisons.demos.iiwa_library_authored`, the hand-made envelopes the figures of
  before were measured on).  Each of its two ProMPs
  (joint, end effector) gets its basis count and Σ_w shrinkage by rule P1 of
  docs/protocol.md (held-out likelihood over its training demonstrations,
  :mod:`comparisons.experiments.promp_choice`); ``protocol = "fixed"`` gives
  the setting of before the protocol (15 basis functions, Σ_w shrunk by 0.5
  towards its diagonal).  The protocol has no P2 parameter here: the faults
  and the success rule are fixed.  The bottle is the library's first
  primitive: its demonstrations are the first drawn from the demonstration
  seed, so it is exactly that experiment's primitive without fitting the
  other three.  Run for its duration (≈ 2 s) plus ``hold`` = 0.3 s.
* ``expert``: an expert reach — :class:`~tasks.ExpertPDTask` on the ``ee``
  frame (x, y, z) to the same goal, ``kp`` = 100 1/s², ``kd`` = 20 1/s
  (critically damped, the ``expert`` experiment's gains), ``Σ = 1e-3 I``
  (m/s²)², over a posture prior towards the start (``PosturePrior``, kp = 10,
  Σ = I, the ``expert`` experiment's).  The target is constant (a step from
  the start); run for ``expert_duration`` = 1 s (with ω = 10 rad/s the
  critically damped error is below 2 % of the step after 0.6 s).
* ``expert_integral`` (not in the default set: ``controllers`` adds it): the
  expert with the integral term of ``PDTask`` (``ki`` = 400 1/s³, the value
  docs/robots.md measured on this robot with these gains; stable for
  ``ki < kp kd`` = 2000), the remedy docs/robots.md gives for model error.

The goal is drawn per seed from the bottle's 25 cm square
(:func:`comparisons.demos.iiwa_library.sample_goal`), so it is reachable: the
demonstrations reach it.  Both controllers start at rest at ``HOME_Q``
(another arm: at its own start posture, ``Arm.q0``).

Faults (one per cell, :mod:`robots.faults`), magnitudes fixed before any
result was seen; each seed draws the fault's randomness and shares it among
all backends and both controllers (paired comparisons):

* ``push``: a world-frame force of 20, 100 or 400 N on ``lbr_iiwa_link_7``
  (the flange, where the task frame sits) for 0.1 s, direction uniform on the
  sphere, onset uniform in [0.1, 0.5] of the run's duration;
* ``sensor_noise``: white noise on the measured ``q`` with σ = 1e-3 or
  1e-2 rad and on ``q̇`` with ten times that in rad/s (two decades of a
  joint encoder's error and its differentiated speed);
* ``delay``: the controller sees the state of 1 or 5 steps ago (1 and 5 ms);
* ``inertia``: the controller's model has every link's mass and inertia
  scaled by 0.8 or 1.2 (``robots.load(..., inertia_scale=s)``), the plant
  simulates the URDF as written;
* ``torque_limit``: the actuators deliver at most 50 % of the model's effort
  limits (:class:`~robots.faults.TorqueLimit`); the controller does not know;
* ``nominal``: no fault.

Rules, fixed before measuring (docs/experiments.md, "robustness"):

* **success**: the run completed with no safety violation (``rollout.ok``:
  no position, velocity, effort limit or plant speed cap broken, judged on
  the plant's true state by :mod:`wbc.health`) *and* the end effector ends
  within ``success_cm`` = 2 cm of the goal (a grasp's tolerance).  A run that
  broke a limit, stopped on a fault or reached a non-finite state is a
  failure whatever its error;
* **recovery** (push cells): the time from the push's end until the task's
  error — the end effector's distance from the task's own reference, the
  conditioned ProMP's mean at ``t`` (primitive) or the target (expert),
  sampled every ``record_every`` steps on the true state — is back under
  ``recovery_cm`` = 2 cm and stays there to the end; 0 if it never left,
  *not recovered* if it is above at the end;
* runs use ``on_violation="record"``: a violation makes the run a failure
  either way, and going on gives the worst ratio to each limit over the
  whole run (how far past its limits the fault took the robot) and a
  recovery time; stopping would report only the first sample past a limit.

On another arm (``robot = "ur5"`` or ``"panda"``, ``wbc compare robustness
--robot NAME``; the arms' fields are :data:`comparisons.arms.ARMS`): the
``expert`` controller — the part that transfers — with the same gains, the
arm's own start posture, task frame, goal square (drawn as the bottle's is)
and pushed link; the same faults, magnitudes and rules.  The ``primitive``
is refused there: its demonstrations are generated through the iiwa's IK.

Figures per controller × backend × fault × magnitude: the success rate with
its 95 % Wilson interval, the final error (cm) with a 95 % Student-t
interval on the mean, the recovery time (s, t interval over the recovered
runs, and how many recovered), the worst ratio to each limit (from
``rollout.health``: position, velocity, torque, plant speed cap; 1 is the
limit) and how many runs went beyond it.  Rule P3 (docs/protocol.md): the
success rate and the final error of every cell are headline figures
(:func:`~comparisons.experiments.common.headline`: a bootstrap interval over
the seeds, the Wilson interval where a rate is all 0 or all 1), and every
backend is compared with ``bayes`` seed by seed in every cell
(:func:`~comparisons.experiments.common.paired_difference` of the success
and of the final error; a claim only where the interval excludes zero).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from functools import lru_cache
from pathlib import Path
from typing import Any, Literal

import numpy as np

import robots
from robots.faults import Delay, Fault, Push, SensorNoise, TorqueLimit
from tasks import ExpertPDTask, FrameProMPTask, JointProMPPrior, PosturePrior
from wbc.config import SolverConfig
from wbc.controller import WholeBodyController
from wbc.errors import ConfigError
from wbc.loop import Observer, run
from wbc.solvers import make_solver

from ..arms import ARMS, Arm
from ..experiment import Experiment, pyplot
from ..peers import register_peers
from ..settings import Settings, ShrinkageTarget
from . import promp_choice
from .common import headline, make_plant, paired_difference, plant_mode, policy, robot_limits, t_interval, wilson
from .protocol import P1_N_BASIS, P1_SHRINKAGE, P1_TARGETS

OBJECT = "bottle"
#: The controllers; ``expert_integral`` (the expert with an integral term) is not in the default set.
CONTROLLERS = ("primitive", "expert", "expert_integral")
FAULTS = ("push", "sensor_noise", "delay", "inertia", "torque_limit")
#: The magnitude at which each fault is absent (where the nominal cell is drawn in the figure).
NO_FAULT = {"push": 0.0, "sensor_noise": 0.0, "delay": 0.0, "inertia": 1.0, "torque_limit": 1.0}
UNITS = {"push": "N", "sensor_noise": "rad (σ of q)", "delay": "steps (ms)", "inertia": "model / true",
         "torque_limit": "fraction of the effort limit"}
#: The limits of the health record reported per cell (saturation is recorded, not a violation).
CHECKS = ("position", "velocity", "torque", "plant_velocity_cap")
#: Final-error tolerances (cm) at which every cell's success rate is also reported: the 2 cm rule sits on the
#: primitive's nominal errors (docs/experiments.md, "robustness"), so the reader sees how much it decides.
TOLERANCES_CM = (1.0, 2.0, 5.0)
#: The controllers that need the experiment's demonstrations (refused on an arm that has none).
NEEDS_DEMOS = ("primitive",)
#: The backend every other one is compared with, seed by seed (rule P3's paired differences).
REFERENCE = "bayes"
#: The arm of the default run (its JSON carries no ``robot`` key: it is the run as before ``--robot``).
DEFAULT_ROBOT = "kuka_iiwa"


@dataclass(frozen=True)
class RobustnessSettings(Settings):
    """``robustness``: ``trials`` seeds, each one trial run in every cell (controller × backend × fault ×
    magnitude); the ``backends`` and ``controllers`` to run; fault magnitudes ``push_forces`` (N, on
    ``push_link`` for ``push_duration`` s), ``noise_q_std`` (rad; q̇ gets ``noise_qd_ratio`` times it in
    rad/s), ``delays`` (steps), ``inertia_scales`` (the controller's model over the plant's),
    ``torque_fractions`` (of the effort limits), for the ``faults`` listed; ``nominal`` adds the fault-free
    cell.  Rules: ``success_cm`` final error, ``recovery_cm`` recovery threshold.  Plant ``bullet`` at
    ``dt`` s; primitive from ``demos`` demonstrations (``demo_seed``, generator ``demonstrations``: ``"drawn"``
    or ``"authored"``), its ProMP settings by ``protocol``
    (``"protocol"``: rule P1 over the grid ``p1_n_basis`` × ``p1_shrinkage`` × ``p1_targets``; ``"fixed"``:
    15 basis functions, ρ = 0.5 towards the diagonal; ``n_basis``, ``shrinkage``, ``shrinkage_target``, where
    given, hold that choice in either), goal σ ``goal_std`` (m), robust tracking if ``robust``, held ``hold`` s after its end; expert ``expert_kp``,
    ``expert_kd``, ``expert_cov`` (and ``expert_ki`` for ``expert_integral``), posture ``posture_kp``,
    ``posture_cov``, run ``expert_duration`` s; the task error sampled every ``record_every`` steps.
    ``robot``: the arm (:data:`comparisons.arms.ARMS`); setting it through :meth:`replace` also sets
    ``push_link`` to that arm's and, on an arm without demonstrations, drops ``primitive`` from
    ``controllers``, unless those are given too."""

    backends: tuple[str, ...] = ("bayes", "damped", "strict", "qp", "hqp", "placo")
    controllers: tuple[str, ...] = ("primitive", "expert")
    faults: tuple[str, ...] = FAULTS
    nominal: bool = True
    push_forces: tuple[float, ...] = (20.0, 100.0, 400.0)
    push_link: str = "lbr_iiwa_link_7"
    push_duration: float = 0.1
    noise_q_std: tuple[float, ...] = (1e-3, 1e-2)
    noise_qd_ratio: float = 10.0
    delays: tuple[int, ...] = (1, 5)
    inertia_scales: tuple[float, ...] = (0.8, 1.2)
    torque_fractions: tuple[float, ...] = (0.5,)
    success_cm: float = 2.0
    recovery_cm: float = 2.0
    dt: float = 0.001
    demos: int = 10
    protocol: Literal["protocol", "fixed"] = "protocol"
    n_basis: int | None = None
    shrinkage: float | None = None
    shrinkage_target: ShrinkageTarget | None = None
    p1_n_basis: tuple[int, ...] = P1_N_BASIS
    p1_shrinkage: tuple[float, ...] = P1_SHRINKAGE
    p1_targets: tuple[ShrinkageTarget, ...] = P1_TARGETS
    demo_seed: int = 7
    demonstrations: Literal["drawn", "authored"] = "drawn"
    goal_std: float = 1e-3
    robust: bool = True
    hold: float = 0.3
    expert_kp: float = 100.0
    expert_kd: float = 20.0
    expert_cov: float = 1e-3
    posture_kp: float = 10.0
    posture_cov: float = 1.0
    expert_duration: float = 1.0
    expert_ki: float = 400.0
    record_every: int = 10
    robot: str = DEFAULT_ROBOT

    positive = ("push_forces", "push_duration", "noise_q_std", "delays", "inertia_scales", "torque_fractions",
                "success_cm", "recovery_cm", "dt", "demos", "n_basis", "p1_n_basis", "goal_std", "expert_cov", "posture_cov",
                "expert_duration", "record_every")

    def __post_init__(self) -> None:
        super().__post_init__()
        for what, names, valid in (("faults", self.faults, FAULTS), ("controllers", self.controllers, CONTROLLERS)):
            bad = sorted(set(names) - set(valid))
            if bad:
                raise ConfigError(f"{what}: unknown {', '.join(map(repr, bad))}; valid: {', '.join(valid)}")
        if self.robot not in ARMS:
            raise ConfigError(f"robot: unknown {self.robot!r}; valid: {', '.join(ARMS)}")
        arm = ARMS[self.robot]
        refused = [c for c in self.controllers if c in NEEDS_DEMOS] if not arm.demonstrations else []
        if refused:
            raise ConfigError(f"controllers: {', '.join(map(repr, refused))} cannot run on robot {self.robot!r}: "
                              "the learned primitive is fitted to demonstrations generated through the iiwa's IK, "
                              f"and there are none for the {arm.title}; valid there: "
                              f"{', '.join(c for c in CONTROLLERS if c not in NEEDS_DEMOS)}")

    def replace(self, overrides: Mapping[str, Any] | None = None, where: str = "[experiment]",
                experiment: str | None = None) -> RobustnessSettings:
        """:meth:`Settings.replace`; a new ``robot`` brings its own ``push_link`` and, on an arm without
        demonstrations, ``controllers`` without ``primitive`` — unless the overrides give those too."""
        name = overrides.get("robot") if overrides else None
        if isinstance(name, str) and name in ARMS and name != self.robot:
            arm, filled = ARMS[name], dict(overrides)
            filled.setdefault("push_link", arm.push_link)
            kept = [c for c in self.controllers if c not in NEEDS_DEMOS]
            if not arm.demonstrations and "controllers" not in overrides and kept:
                filled["controllers"] = kept
            overrides = filled
        return super().replace(overrides, where, experiment)

    def as_dict(self) -> dict[str, Any]:
        """:meth:`Settings.as_dict`, without ``robot`` when it is the iiwa (the JSON of the run as it was)."""
        out = super().as_dict()
        if out["robot"] == DEFAULT_ROBOT:
            del out["robot"]
        return out

    @property
    def arm(self) -> Arm:
        """The arm the experiment runs on."""
        return ARMS[self.robot]

    def cells(self) -> list[tuple[str, float]]:
        """``(fault, magnitude)`` of every cell, the nominal one first (``("nominal", 0.0)``)."""
        out: list[tuple[str, float]] = [("nominal", 0.0)] if self.nominal else []
        for fault, mags in (("push", self.push_forces), ("sensor_noise", self.noise_q_std),
                            ("delay", self.delays), ("inertia", self.inertia_scales),
                            ("torque_limit", self.torque_fractions)):
            if fault in self.faults:
                out += [(fault, float(m)) for m in mags]
        return out


FULL = RobustnessSettings(trials=10)
#: A check that the pieces run, not figures: 2 seeds, the nominal cell and the largest push, pybullet at
#: 200 Hz (5× fewer steps than at full size), rule P1 over 4 candidates instead of 45.
SMOKE = replace(FULL, trials=2, faults=("push",), push_forces=(400.0,), dt=0.005, record_every=2,
                p1_n_basis=(10, 15), p1_shrinkage=(0.5, 0.9), p1_targets=("diagonal",))
#: The setting of before the protocol (``protocol = "fixed"``).
FIXED_PROMP = {"n_basis": 15, "shrinkage": 0.5, "shrinkage_target": "diagonal"}
#: The settings a primitive is built from (its cache key).
PRIMITIVE_KEYS = ("demo_seed", "demos", "demonstrations", "protocol", "n_basis", "shrinkage", "shrinkage_target",
                  "p1_n_basis",
                  "p1_shrinkage", "p1_targets")


# ------------------------------------------------------------------ models
def _robot(inertia_scale: float = 1.0, robot: str = DEFAULT_ROBOT) -> Any:
    """The arm ``robot`` (the iiwa by default), its links' masses and inertias scaled by ``inertia_scale`` (the
    URDF's for 1); loaded once per process (:meth:`comparisons.arms.Arm.load`)."""
    return ARMS[robot].load(inertia_scale)


def primitive_key(s: RobustnessSettings) -> tuple:
    """What the primitive is built from: the values of :data:`PRIMITIVE_KEYS`."""
    return tuple(getattr(s, k) for k in PRIMITIVE_KEYS)


@lru_cache(maxsize=2)
def _primitive(key: tuple) -> dict[str, Any]:
    """The bottle's joint and end-effector ProMPs from the demonstrations ``library-adaptation`` fits them on
    (the first primitive drawn from ``demo_seed``: the same demonstrations, without the other primitives), each
    with its setting by ``protocol`` (:mod:`~comparisons.experiments.promp_choice`); ``"chosen"``: the records."""
    from .library_adaptation import scenario

    k = dict(zip(PRIMITIVE_KEYS, key))
    rng = np.random.default_rng(k["demo_seed"])
    d = scenario(k["demonstrations"]).library_demos(_robot(), OBJECT, k["demos"], rng, posture_ramp=True)
    given = {name: k[name] for name in promp_choice.KEYS}
    grid = {"n_basis": k["p1_n_basis"], "shrinkage": k["p1_shrinkage"], "targets": k["p1_targets"]}
    out: dict[str, Any] = {"chosen": {}}
    for part, channel in (("joint", "q"), ("ee", "ee")):
        rec = promp_choice.choose(d.times, d.channels[channel], protocol=k["protocol"], given=given,
                                  fixed=FIXED_PROMP, grid=grid, name=f"{OBJECT}/{part}")
        out["chosen"][f"{OBJECT}/{part}"] = rec
        out[part] = promp_choice.fit(d.times, d.channels[channel], rec)
    return out


@dataclass(frozen=True)
class Draw:
    """What a seed decides, shared by every backend and both controllers: the goal (m), the push's unit
    direction and onset (a fraction of the run's duration), the faults' own seed."""

    goal: np.ndarray
    direction: np.ndarray
    onset: float
    fault_seed: int

    @classmethod
    def from_seed(cls, seed: int, arm: Arm = ARMS[DEFAULT_ROBOT]) -> Draw:
        """The draw of ``seed``, the goal from ``arm``'s square (for the iiwa, the bottle's)."""
        rng = np.random.default_rng(seed)
        goal = arm.sample_goal(rng)
        v = rng.standard_normal(3)
        return cls(goal, v / np.linalg.norm(v), float(rng.uniform(0.1, 0.5)), int(rng.integers(2**31)))


@lru_cache(maxsize=2)
def _prior_policy(key: tuple, dt: float, robust: bool) -> Any:
    """The primitive's joint-space controller (the prior's), built once per process: its discrete gains over
    the whole movement take about as long to compute as a run."""
    return policy(_primitive(key)["joint"], dt, robust)


def task_policy(goal: np.ndarray, s: RobustnessSettings) -> tuple[Any, float, MeanPath]:
    """The end-effector controller of the primitive conditioned on ``goal`` (σ ``goal_std``), its duration and
    its mean path (the task's reference, tabulated every ``record_every`` steps): built once per seed and
    shared by every cell and backend (none holds state of a run)."""
    ee = _primitive(primitive_key(s))["ee"]
    T = ee.duration
    cond = ee.condition(T, goal, (s.goal_std ** 2) * np.eye(3))
    return policy(cond, s.dt, s.robust), T, MeanPath(cond, s.record_every * s.dt)


def controller_parts(kind: str, robot: Any, goal: np.ndarray, s: RobustnessSettings,
                     ee_policy: tuple[Any, float, MeanPath] | None = None
                     ) -> tuple[Any, list[Any], float, Any]:
    """``(prior, tasks, duration, reference)`` of controller ``kind`` ("primitive" or "expert") on the model
    ``robot``, ``reference(t)`` the task's own reference position (m); ``ee_policy`` is :func:`task_policy`
    of ``goal`` (computed here if not given)."""
    if kind == "primitive":
        if not s.arm.demonstrations:  # the settings refuse it already; a direct call is refused here too
            raise ConfigError(f"controller 'primitive' needs demonstrations; robot {s.robot!r} has none")
        ctrl, T, mean_path = ee_policy if ee_policy is not None else task_policy(goal, s)
        prior = JointProMPPrior(_prior_policy(primitive_key(s), s.dt, s.robust),
                                name="library_joint")
        task = FrameProMPTask(robot, "ee", ctrl, coords="xyz", name="ee")
        return prior, [task], T + s.hold, mean_path
    if kind in ("expert", "expert_integral"):
        prior = PosturePrior(s.arm.start(), kp=s.posture_kp, cov=s.posture_cov)
        task = ExpertPDTask(robot, s.arm.frame, goal, kp=s.expert_kp, kd=s.expert_kd, cov=s.expert_cov, coords="xyz",
                            name="ee", ki=s.expert_ki if kind == "expert_integral" else 0.0)
        target = np.array(goal, dtype=float)
        return prior, [task], s.expert_duration, lambda t: target
    raise ValueError(f"unknown controller {kind!r}; valid: {', '.join(CONTROLLERS)}")


def cell_faults(fault: str, magnitude: float, draw: Draw, duration: float, s: RobustnessSettings) -> list[Fault]:
    """The plant's faults for a cell (none for ``nominal`` and ``inertia``: that one is in the model)."""
    if fault == "push":
        return [Push(s.push_link, force=magnitude * draw.direction, t0=draw.onset * duration,
                     duration=s.push_duration)]
    if fault == "sensor_noise":
        return [SensorNoise(q_std=magnitude, qd_std=s.noise_qd_ratio * magnitude)]
    if fault == "delay":
        return [Delay(int(magnitude))]
    if fault == "torque_limit":
        return [TorqueLimit(fraction=magnitude)]
    if fault in ("nominal", "inertia"):
        return []
    raise ValueError(f"unknown fault {fault!r}")


class ErrorTrace(Observer):
    """The task's error (m) on the plant's *true* state every ``every``-th state and the last one:
    the distance of ``frame`` from ``reference(t)`` (the task's own reference, (3,) m)."""

    def __init__(self, plant: Any, robot: Any, frame: str, reference: Any, every: int):
        self.plant, self.robot, self.frame, self.reference, self.every = plant, robot, frame, reference, int(every)
        self.t: list[float] = []
        self.e: list[float] = []
        self._k = -1

    def state(self, k: int, t: float, q: np.ndarray, qd: np.ndarray) -> None:
        self._k = k
        if k % self.every == 0:
            self._sample(t)

    def _sample(self, t: float) -> None:
        q = np.asarray(getattr(self.plant, "true_q", self.plant.q))
        self.t.append(t)
        self.e.append(float(np.linalg.norm(self.robot.frame_position(q, self.frame) - self.reference(t))))

    def end(self, rollout: Any) -> None:
        if self._k >= 0 and self._k % self.every:
            self._sample(rollout.t_end)


class MeanPath:
    """A ProMP's mean position over time, tabulated on a grid of ``step`` s (``t`` clipped to the duration):
    ``ProMP.mean`` evaluates the basis at every call, 0.1–0.5 ms, as much as a control step."""

    def __init__(self, promp: Any, step: float):
        T = promp.duration
        self.step = float(step)
        n = int(np.ceil(T / self.step)) + 1
        self.table = np.array([promp.mean(min(i * self.step, T))[:3] for i in range(n)])

    def __call__(self, t: float) -> np.ndarray:
        return self.table[min(max(int(round(t / self.step)), 0), len(self.table) - 1)]


def recovery_time(t: Sequence[float], err: Sequence[float], t_release: float, threshold: float) -> float | None:
    """Seconds from ``t_release`` until ``err`` (sampled at ``t``) is under ``threshold`` and stays under it
    to the end; 0 if it never leaves; None if it is not under it at the end (or nothing was sampled after)."""
    t, err = np.asarray(t, float), np.asarray(err, float)
    after = t >= t_release - 1e-12
    if not after.any():
        return None
    ta, ea = t[after], err[after]
    above = ~(ea < threshold)  # NaN counts as above
    if above[-1]:
        return None
    if not above.any():
        return 0.0
    last = int(np.flatnonzero(above)[-1])
    return float(ta[last + 1] - t_release)


def run_case(kind: str, backend: str, fault: str, magnitude: float, draw: Draw, s: RobustnessSettings,
             extra_faults: Sequence[Fault] = (), ee_policy: tuple[Any, float, MeanPath] | None = None
             ) -> dict[str, Any]:
    """One rollout: controller ``kind`` combined by ``backend`` under ``(fault, magnitude)``; its figures.

    ``extra_faults`` are added to the plant (tests use them to make a plant blow up); ``ee_policy``: the
    primitive's :func:`task_policy` for ``draw.goal``, if already built.  The controller's
    model is the nominal arm (``s.robot``) except under ``inertia`` (then scaled by ``magnitude``); the plant is
    always the nominal one.
    """
    arm = s.arm
    true_robot = _robot(robot=s.robot)
    model = _robot(magnitude, s.robot) if fault == "inertia" else true_robot
    prior, tasks, duration, reference = controller_parts(kind, model, draw.goal, s, ee_policy)
    controller = WholeBodyController(model, prior, tasks, make_solver(backend), limits=robot_limits(s))
    faults = [*cell_faults(fault, magnitude, draw, duration, s), *extra_faults]
    with robots.with_faults(make_plant(true_robot, "bullet", s.dt), *faults, seed=draw.fault_seed) as plant:
        trace = ErrorTrace(plant, true_robot, arm.frame, reference, s.record_every)
        r = run(controller, plant, arm.start(), None, duration, mode=plant_mode("bullet"), observers=[trace],
                on_violation="record", task_every=100)
        q_end = np.asarray(plant.true_q, dtype=float)
    final = (float(np.linalg.norm(true_robot.frame_position(q_end, arm.frame) - draw.goal))
             if np.isfinite(q_end).all() else float("nan"))
    final_cm = 100 * final
    completed = r.t_end >= duration - 0.5 * s.dt
    success = bool(r.ok and completed and math.isfinite(final_cm) and final_cm < s.success_cm)
    health = r.health.as_dict() if r.health is not None else {"checks": {}}
    out: dict[str, Any] = {
        "ok": bool(r.ok), "completed": bool(completed), "reason": r.reason, "success": success,
        "final_error_cm": final_cm if math.isfinite(final_cm) else None,
        "worst_ratio": {c: float(health["checks"][c]["worst_ratio"]) for c in CHECKS if c in health["checks"]},
        "beyond": {c: int(health["checks"][c]["beyond"]) for c in CHECKS if c in health["checks"]},
    }
    if fault == "push":
        release = draw.onset * duration + s.push_duration
        out["recovery_s"] = recovery_time(trace.t, trace.e, release, s.recovery_cm / 100)
    return out


def magnitude_key(m: float) -> str:
    return f"{m:g}"


def _rate(flags: Sequence[bool]) -> dict[str, Any]:
    n, k = len(flags), int(sum(flags))
    return {"mean": k / n if n else None, "ci95": wilson(k, n), "n": n}


def is_success(r: Mapping[str, Any], tolerance_cm: float) -> bool:
    """The success rule at ``tolerance_cm``: no safety limit broken (``ok``), the run *completed* (a run stopped
    early never succeeds, whatever its last error), and a finite final error below the tolerance."""
    return bool(r["ok"] and r["completed"] and r["final_error_cm"] is not None and r["final_error_cm"] < tolerance_cm)


def summarize_cell(runs: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The figures of one cell from its runs (one per seed, in seed order): ``success_rate`` and
    ``final_error_cm`` are rule P3's headline figures (:func:`~comparisons.experiments.common.headline`)."""
    n = len(runs)
    k = sum(r["success"] for r in runs)
    cell: dict[str, Any] = {
        "success_rate": headline([float(r["success"]) for r in runs], rate=True),
        "successes": int(k),
        "violated": int(sum(not r["ok"] for r in runs)),
        "final_error_cm": headline([np.nan if r["final_error_cm"] is None else r["final_error_cm"] for r in runs]),
        "worst_ratio": {c: max((r["worst_ratio"].get(c, 0.0) for r in runs), default=0.0) for c in CHECKS},
        "runs_beyond": {c: int(sum(r["beyond"].get(c, 0) > 0 for r in runs)) for c in CHECKS},
    }
    if runs and "recovery_s" in runs[0]:
        rec = [r["recovery_s"] for r in runs]
        cell["recovery_s"] = t_interval([x for x in rec if x is not None])
        cell["recovered"] = int(sum(x is not None for x in rec))
    cell["success_by_tolerance_cm"] = {f"{tol:g}": _rate([is_success(r, tol) for r in runs]) for tol in TOLERANCES_CM}
    first_failure = next((r["reason"] for r in runs if not r["ok"]), None)
    if first_failure is not None:
        cell["first_violation"] = first_failure
    return cell


def paired_cell(runs: Sequence[dict[str, Any]], reference: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Rule P3's paired comparison of one backend's runs with the reference backend's in the same cell, seed by
    seed: the success (0/1) difference over every seed, the final-error difference (cm) over the seeds where
    both are finite (``dropped``: the others)."""
    if len(runs) != len(reference):
        raise ValueError("paired_cell: the two backends must have run the same seeds")
    succ = paired_difference([[float(r["success"]) for r in runs]], [[float(r["success"]) for r in reference]],
                             rate=True)
    both = [(a, b) for a, b in zip(runs, reference)
            if a["final_error_cm"] is not None and b["final_error_cm"] is not None]
    err = paired_difference([[a["final_error_cm"] for a, _ in both]], [[b["final_error_cm"] for _, b in both]])
    err["dropped"] = len(runs) - len(both)
    return {"success": succ, "final_error_cm": err}


def _fmt_rate(c: Mapping[str, Any]) -> str:
    sr = c["success_rate"]
    lo, hi = sr["ci95"]
    return f"{c['successes']}/{sr['n']} [{lo:.2f}, {hi:.2f}]"


def _fmt_mean(d: Mapping[str, Any], digits: int = 2) -> str:
    if d["mean"] is None:
        return "–"
    if d["ci95"] is None:
        return f"{d['mean']:.{digits}f}"
    return f"{d['mean']:.{digits}f} [{d['ci95'][0]:.{digits}f}, {d['ci95'][1]:.{digits}f}]"


def _signed(x: float, digits: int = 2) -> str:
    """A signed number at ``digits`` decimals, or in exponent form where it would print as ±0.00 but is not 0."""
    return f"{x:+.{digits}f}" if x == 0 or abs(x) >= 10 ** -digits else f"{x:+.1e}"


def _ci_text(ci: Sequence[float] | None, digits: int = 2) -> str:
    return "[–]" if ci is None else f"[{_signed(ci[0], digits)}, {_signed(ci[1], digits)}]"


def _cell_label(fault: str, key: str) -> str:
    if fault == "nominal":
        return "nominal"
    unit = {"push": " N", "sensor_noise": " rad", "delay": " ms", "inertia": "×", "torque_limit": "× τ"}[fault]
    return f"{fault} {key}{unit}"


class Robustness(Experiment):
    name = "robustness"
    section = "not in the paper (issue 11)"
    summary = "iiwa (or --robot ur5|panda): success rate of every backend under pushes, noise, delay, model error and weak actuators"
    seeds_by = "demo_seed"
    arms = tuple(ARMS)
    #: Rule P3/P4: every cell's success rate and final error (``headline`` figures) under ``cells``, and the
    #: paired differences between backends the claims rest on.
    headline = ("cells", "paired")
    #: Rule P4: the primitive's P1 choices over wide ranges (the faults and the success rule are not free).
    sensitivity = {"n_basis": (5, 10, 15, 20, 25, 30, 40), "shrinkage": (0.0, 0.25, 0.5, 0.75, 0.9, 0.95),
                   "shrinkage_target": ("diagonal", "blocks")}

    def settings(self, smoke: bool) -> RobustnessSettings:
        return SMOKE if smoke else FULL

    # ------------------------------------------------------------------ trial
    def trial(self, index: int, seed: int, settings: RobustnessSettings, solver: SolverConfig) -> dict[str, Any]:
        """One seed: its draw (goal, push direction and onset, the faults' seed) under every cell, every
        controller and every backend — a paired design, each cell and backend facing the same scenario."""
        register_peers()  # placo, when the trial runs outside the runner's workers
        draw = Draw.from_seed(seed, settings.arm)
        ee = task_policy(draw.goal, settings) if "primitive" in settings.controllers else None
        cells = []
        for fault, magnitude in settings.cells():
            runs = {kind: {b: run_case(kind, b, fault, magnitude, draw, settings, ee_policy=ee)
                           for b in settings.backends}
                    for kind in settings.controllers}
            cells.append({"fault": fault, "magnitude": magnitude, "runs": runs})
        out = {"goal": draw.goal.tolist(), "push_direction": draw.direction.tolist(), "push_onset": draw.onset,
               "fault_seed": draw.fault_seed, "cells": cells}
        if "primitive" in settings.controllers:
            out["promp_settings"] = _primitive(primitive_key(settings))["chosen"]
        return out

    # -------------------------------------------------------------- summaries
    def summarize(self, trials: Sequence[dict[str, Any]], settings: RobustnessSettings) -> dict[str, Any]:
        cells: dict[str, Any] = {}
        for kind in settings.controllers:
            cells[kind] = {}
            for b in settings.backends:
                per: dict[str, Any] = {}
                for fault, mag in settings.cells():
                    key = magnitude_key(mag)
                    runs = [c["runs"][kind][b] for t in trials for c in t["cells"]
                            if c["fault"] == fault and c["magnitude"] == mag]
                    per.setdefault(fault, {})[key] = summarize_cell(runs)
                cells[kind][b] = per
        paired: dict[str, Any] = {}
        if REFERENCE in settings.backends:
            for kind in settings.controllers:
                for b in settings.backends:
                    if b == REFERENCE:
                        continue
                    for fault, mag in settings.cells():
                        def runs_of(backend: str) -> list[dict[str, Any]]:
                            return [c["runs"][kind][backend] for t in trials for c in t["cells"]
                                    if c["fault"] == fault and c["magnitude"] == mag]
                        paired.setdefault(kind, {}).setdefault(f"{b}_minus_{REFERENCE}", {}).setdefault(
                            fault, {})[magnitude_key(mag)] = paired_cell(runs_of(b), runs_of(REFERENCE))
        chosen = next((t["promp_settings"] for t in trials if "promp_settings" in t), None)
        return {
            "cells": cells,
            "paired": paired,
            **({"promp_settings": chosen} if chosen is not None else {}),
            "rules": {"success": f"rollout.ok (no safety limit broken, run completed) and final end-effector "
                                 f"error < {settings.success_cm:g} cm",
                      "recovery": f"time after the push ends until the task error is under {settings.recovery_cm:g} "
                                  "cm and stays under it to the end (not recovered: above at the end)",
                      "success_ci": "Wilson score interval, 95 %",
                      "error_ci": "Student-t interval on the mean, 95 %",
                      "on_violation": "record"},
            "faults": [{"fault": f, "magnitude": m} for f, m in settings.cells()],
        }

    @staticmethod
    def _controllers_sentence(s: RobustnessSettings) -> str:
        """The report's sentence on the controllers run (with the default two, the sentence of the iiwa's report
        before ``--robot``; on another arm it names the arm's frame and goal square)."""
        primitive = (f"`primitive` (the library's bottle primitive, joint ProMP prior + end-effector ProMP task, "
                     f"robust tracking {'on' if s.robust else 'off'}, run ≈ 2 s + {s.hold:g} s)")
        if "primitive" in s.controllers:
            expert = (f"`expert` (ExpertPDTask kp = {s.expert_kp:g}, kd = {s.expert_kd:g} to the same goal over a "
                      f"posture prior, {s.expert_duration:g} s)")
        else:
            expert = (f"`expert` (ExpertPDTask on `{s.arm.frame}`, kp = {s.expert_kp:g}, kd = {s.expert_kd:g}, to a "
                      f"goal drawn from a {100 * s.arm.goal_side:g} cm square, over a posture prior towards the "
                      f"start posture, {s.expert_duration:g} s)")
        integral = f"`expert_integral` (the expert with ki = {s.expert_ki:g})"
        parts = [{"primitive": primitive, "expert": expert, "expert_integral": integral}[k] for k in s.controllers]
        return "Controllers: " + (" and ".join(parts) if len(parts) <= 2 else
                                  ", ".join(parts[:-1]) + " and " + parts[-1]) + "."

    def report(self, figures: Mapping[str, Any], settings: RobustnessSettings, solver: SolverConfig) -> str:
        s = settings
        cells = s.cells()
        lines = [f"# robustness (issue 11): every backend under faults, {s.arm.title}", "",
                 f"pybullet at dt = {s.dt} s, torque control; {s.trials} seed(s) per cell; backends "
                 f"{', '.join(s.backends)}. {self._controllers_sentence(s)}", "",
                 f"**Success**: no safety limit broken (health record, `on_violation=\"record\"`) and final error "
                 f"< {s.success_cm:g} cm; k/n [95 % interval: rule P3's bootstrap over the seeds, the Wilson "
                 f"interval where all are 0 or all 1]. **Final error**: cm, mean [95 % bootstrap interval]. "
                 f"**Recovery**: s after the push ends until the task error stays under "
                 f"{s.recovery_cm:g} cm, mean [95 % t interval] over the recovered runs (recovered/n). Pushes: "
                 f"{s.push_duration:g} s on `{s.push_link}`, random direction, onset in [0.1, 0.5] of the run.",
                 ""]
        header = "| backend | " + " | ".join(_cell_label(f, magnitude_key(m)) for f, m in cells) + " |"
        rule = "|---|" + "---|" * len(cells)
        for kind in s.controllers:
            C = figures["cells"][kind]
            for title, fmt in (("success", _fmt_rate),
                               ("final error, cm", lambda c: _fmt_mean(c["final_error_cm"]))):
                lines += [f"## {kind}: {title}", "", header, rule]
                for b in s.backends:
                    lines.append(f"| {b} | " + " | ".join(fmt(C[b][f][magnitude_key(m)]) for f, m in cells) + " |")
                lines.append("")
            pushes = [(f, m) for f, m in cells if f == "push"]
            if pushes:
                lines += [f"## {kind}: recovery after a push, s", "",
                          "| backend | " + " | ".join(_cell_label(f, magnitude_key(m)) for f, m in pushes) + " |",
                          "|---|" + "---|" * len(pushes)]
                for b in s.backends:
                    row = []
                    for f, m in pushes:
                        c = C[b][f][magnitude_key(m)]
                        row.append(f"{_fmt_mean(c['recovery_s'])} ({c['recovered']}/{c['success_rate']['n']})")
                    lines.append(f"| {b} | " + " | ".join(row) + " |")
                lines.append("")
            lines += [f"## {kind}: worst ratio to each limit over the cell's runs (1 = at the limit; runs beyond "
                      "in brackets)", "",
                      "position / velocity / torque / plant speed cap", "", header, rule]
            for b in s.backends:
                row = []
                for f, m in cells:
                    c = C[b][f][magnitude_key(m)]
                    row.append(" / ".join(f"{c['worst_ratio'][k]:.2f}" + (f" ({c['runs_beyond'][k]})"
                                                                           if c["runs_beyond"][k] else "")
                                          for k in CHECKS))
                lines.append(f"| {b} | " + " | ".join(row) + " |")
            lines.append("")
        if s.nominal:
            tols = [f"{t:g}" for t in TOLERANCES_CM]
            lines += ["## How much the tolerance decides: success in the nominal cell at other final-error "
                      "tolerances", "",
                      "| backend | " + " | ".join(f"{k} < {t} cm" for k in s.controllers for t in tols) + " |",
                      "|---|" + "---|" * (len(tols) * len(s.controllers))]
            for b in s.backends:
                row = []
                for k in s.controllers:
                    by = figures["cells"][k][b]["nominal"]["0"]["success_by_tolerance_cm"]
                    row += [f"{by[t]['mean']:.1f}" for t in tols]
                lines.append(f"| {b} | " + " | ".join(row) + " |")
            lines.append("")
        lines += self._paired_lines(figures, s) + self._protocol_lines(figures, s)
        return "\n".join(lines)

    @staticmethod
    def _paired_lines(figures: Mapping[str, Any], s: RobustnessSettings) -> list[str]:
        """Rule P3's verdicts: every backend against ``bayes`` in every cell, the same seeds."""
        paired = figures.get("paired") or {}
        if not paired:
            return []
        cells = s.cells()
        out = [f"## Paired against `{REFERENCE}` (rule P3: the same seeds, goals and faults)", "",
               "Each entry: the mean difference (backend − bayes) [95 % bootstrap interval over the seeds] and the "
               "verdict — **larger** / **smaller** where the interval excludes zero, n.d. (not distinguishable) "
               "otherwise. Final errors are paired over the seeds where both are finite. Backends that solve the same "
               "problem (one task: `qp`, `placo` and `bayes`; `hqp` and `strict`) differ by rounding, and a verdict "
               "on a difference printed in exponent form (below 0.01) says only that the rounding has a sign.", ""]
        header = "| backend | " + " | ".join(_cell_label(f, magnitude_key(m)) for f, m in cells) + " |"
        rule = "|---|" + "---|" * len(cells)
        short = {"larger": "**larger**", "smaller": "**smaller**", "not distinguishable": "n.d."}
        for kind, per in paired.items():
            for what, key, digits in (("success", "success", 2), ("final error, cm", "final_error_cm", 2)):
                out += [f"### {kind}: {what}", "", header, rule]
                for name, table in per.items():
                    row = []
                    for f, m in cells:
                        d = table[f][magnitude_key(m)][key]
                        row.append("–" if d["mean"] is None else
                                   f"{_signed(d['mean'], digits)} {_ci_text(d['ci95'], digits)} {short[d['verdict']]}")
                    out.append(f"| {name.split('_minus_')[0]} | " + " | ".join(row) + " |")
                out.append("")
        return out

    @staticmethod
    def _protocol_lines(figures: Mapping[str, Any], s: RobustnessSettings) -> list[str]:
        """The report's "Protocol" section: what rule P1 chose for the primitive, and that P2 has nothing here."""
        out = ["## Protocol (docs/protocol.md)", ""]
        chosen = figures.get("promp_settings")
        if chosen:
            grid = (f"n_basis ∈ {list(s.p1_n_basis)}, ρ ∈ {list(s.p1_shrinkage)}, targets {list(s.p1_targets)}"
                    if s.protocol == "protocol" else "none (`protocol = \"fixed\"`)")
            out += [f"Rule P1 on the primitive's training demonstrations (`demo_seed` {s.demo_seed}, {s.demos} "
                    f"{s.demonstrations} demonstrations); grid: {grid}.", ""] + promp_choice.lines(chosen) + [""]
        out += ["P2: no controller parameter is chosen here (the faults, their magnitudes and the success rule are "
                "fixed beforehand; the expert's gains are the `expert` experiment's).", ""]
        return out

    def plots(self, figures, trials, settings: RobustnessSettings, out: Path) -> list[str]:
        plt = pyplot()
        faults = [f for f in FAULTS if any(c[0] == f for c in settings.cells())]
        if not faults:
            return []
        kinds = list(settings.controllers)
        fig, axes = plt.subplots(len(kinds), len(faults), figsize=(3.2 * len(faults), 2.8 * len(kinds)),
                                 squeeze=False, sharey=True)
        for i, kind in enumerate(kinds):
            C = figures["cells"][kind]
            for j, fault in enumerate(faults):
                ax = axes[i][j]
                for n_b, b in enumerate(settings.backends):
                    xs, ys = [], []
                    if "nominal" in C[b]:
                        xs.append(NO_FAULT[fault])
                        ys.append(C[b]["nominal"]["0"]["success_rate"]["mean"])
                    for key, c in C[b][fault].items():
                        xs.append(float(key))
                        ys.append(c["success_rate"]["mean"])
                    order = np.argsort(xs)
                    # backends often tie: widths and markers shrink down the list, so that a tie still shows both
                    ax.plot(np.asarray(xs)[order], np.asarray(ys, dtype=float)[order], label=b,
                            marker="osD^vx"[n_b % 6], ls=("-", "--", ":", "-.")[n_b % 4], lw=3.0 - 0.4 * n_b,
                            ms=9 - n_b, alpha=0.85, mfc="none")
                if fault == "push":
                    ax.set_xscale("symlog", linthresh=20)
                elif fault == "sensor_noise":
                    ax.set_xscale("symlog", linthresh=1e-3)
                ax.set_ylim(-0.05, 1.05)
                ax.set_title(f"{kind}: {fault}", fontsize=9)
                ax.set_xlabel(UNITS[fault], fontsize=8)
                if j == 0:
                    ax.set_ylabel("success rate")
        axes[0][0].legend(fontsize=7)
        fig.suptitle(f"success = no safety limit broken and final error < {settings.success_cm:g} cm "
                     f"\n({settings.trials} seeds per point; the leftmost point of each panel is the nominal cell)",
                     fontsize=9)
        fig.tight_layout()
        fig.savefig(out / "robustness-success.png", dpi=100)
        plt.close(fig)
        return ["robustness-success.png"]
