"""One trial: learn the six hand ProMPs (and the joint ProMP prior) from fresh demonstrations, reproduce every case."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from tasks import FrameProMPTask, JointProMPPrior, PriorTask
from wbc.blas import blas_threads
from wbc.config import SolverConfig
from wbc.controller import ControlStep, WholeBodyController
from wbc.promp import ProMP
from wbc.solvers import Solver, make_solver

from ...demos import icub_reaching as scen
from ..common import Rollout, fit_promp, policy, reproduce, robot_limits
from .scenario import COMBOS, CONTACTS, OBJECTS, ICubContactsSettings, combo_key, icub, posture_prior

FRAMES = ["left_hand", "right_hand"]


@dataclass
class Learned:
    """What a trial learns from its demonstrations: a ProMP per task (retimed to the nominal 2 s), their
    controllers, figures of the demonstrations themselves, and the joint ProMP prior (if asked)."""

    promps: dict[str, ProMP]
    policies: dict[str, Any]
    demos: dict[str, dict[str, float]]
    joint_prior: JointProMPPrior | None


def learn(robot: Any, settings: ICubContactsSettings, rng: np.random.Generator, feet: np.ndarray) -> Learned:
    """Demonstrate each task with one arm (``settings.demos`` times), fit its hand ProMP; from all of them, a
    joint ProMP over the 32 joints when ``settings.joint_prior_case``."""
    T = scen.DURATION
    promps, demo_stats, joint_t, joint_q = {}, {}, [], []
    for side, names in (("left", CONTACTS), ("right", OBJECTS)):
        for name in names:
            d = scen.task_demos(robot, side, name, settings.demos, rng, settings.record_dt, settings.ik_dt)
            p = fit_promp(d.times, d.channels["hand"], settings.n_basis, settings.shrinkage,
                          settings.shrinkage_target).retimed(T)  # both hands on the nominal 2 s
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
    # the controllers are stateless tables (robust tracking too): built once per task, shared by the cases
    policies = {name: policy(p, settings.dt, settings.robust) for name, p in promps.items()}
    joint_prior = None
    if settings.joint_prior_case:
        # the paper's joint-space prior: one joint ProMP over all 32 joints from every single-arm demonstration
        jp = fit_promp(joint_t, joint_q, settings.joint_n_basis, settings.shrinkage,
                       settings.shrinkage_target).retimed(T)
        joint_prior = JointProMPPrior(policy(jp, settings.dt, settings.robust), name="joint_promp")
    return Learned(promps, policies, demo_stats, joint_prior)


class PriorityProfile:
    """Records, at each probed step, each hand task's ``tr Σx`` and the prior's ``tr A Σq Aᵀ`` at that hand
    ((m/s²)²), and how many tasks the solver flagged incompatible (Sec. III-C)."""

    def __init__(self) -> None:
        self.data: dict[str, list[float]] = {"t": [], "left": [], "right": [], "prior_left": [], "prior_right": [],
                                             "incompatible": []}

    def __call__(self, t: float, step: ControlStep) -> None:
        self.data["t"].append(t)
        for c in step.constraints:
            self.data[c.name].append(float(np.trace(c.cov)))
            self.data[f"prior_{c.name}"].append(float(np.trace(c.A @ step.prior.cov @ c.A.T)))
        self.data["incompatible"].append(int(sum(d.incompatible for d in step.result.diagnostics)))


@dataclass
class Reproduction:
    """Reproduces hand tasks from the home posture on the configured plant and measures the outcome."""

    robot: Any
    settings: ICubContactsSettings
    learned: Learned
    home: np.ndarray
    feet: np.ndarray

    def run(self, names: Mapping[str, str], solver: Solver, prior: PriorTask,
            order: tuple[str, str] = ("left", "right"), probe: PriorityProfile | None = None
            ) -> tuple[Rollout, dict[str, Any]]:
        """Reproduce the tasks ``names`` (side → task), highest priority first by ``order``, over ``prior``."""
        s = self.settings
        tasks = [FrameProMPTask(self.robot, scen.HAND[side], self.learned.policies[names[side]], coords="xyz",
                                name=side) for side in order if side in names]
        r = reproduce(WholeBodyController(self.robot, prior, tasks, solver, limits=robot_limits(s)), s.plant, s.dt, self.home,
                      scen.DURATION, FRAMES, every=s.record_every, probe=probe)
        return r, self.measure(r, names)

    def measure(self, r: Rollout, names: Mapping[str, str]) -> dict[str, Any]:
        """Final hand errors to the targets and to the ProMPs' mean ends (cm); the CoM's margin in the feet's
        support polygon (cm, positive inside) over the movement and at the end, with the left hand's contact
        point added at the end."""
        robot, T = self.robot, scen.DURATION
        com = np.array([robot.com_position(q) for q in r.q])
        margins = [scen.polygon_margin(self.feet, c) for c in com]
        out: dict[str, Any] = {"ok": r.ok, "reason": r.reason,
                               "com_margin_min_cm": 100 * float(min(margins)),
                               "com_margin_end_cm": 100 * float(margins[-1]),
                               "com_outside": bool(min(margins) < 0.0),
                               "torso_end": r.q[-1][scen.torso_joints(robot)].tolist()}
        for side, name in names.items():
            x_end = r.frames[scen.HAND[side]][-1]
            out[f"{side}_error_cm"] = 100 * float(np.linalg.norm(x_end - scen.task_target(side, name)))
            out[f"{side}_deviation_cm"] = 100 * float(np.linalg.norm(x_end - self.learned.promps[name].mean(T)[:3]))
        if "left" in names:
            supp = scen.support_polygon(robot, self.home, [r.frames["left_hand"][-1]])
            out["com_margin_end_with_contact_cm"] = 100 * float(scen.polygon_margin(supp, com[-1]))
        return out


def trial(index: int, seed: int, settings: ICubContactsSettings, solver: SolverConfig) -> dict[str, Any]:
    """All nine combinations (and the single tasks alone) under every case of the settings, from a freshly
    drawn demonstration set.  Single-threaded BLAS whatever the process inherited: the 64×64 and 640×640
    products of the joint ProMP are several times slower with a second OpenBLAS thread spin-waiting."""
    with blas_threads(1):
        return _trial(index, seed, settings, solver)


def _trial(index: int, seed: int, settings: ICubContactsSettings, solver: SolverConfig) -> dict[str, Any]:
    robot = icub()
    rng = np.random.default_rng(seed)
    home = scen.home_posture(robot)
    feet = scen.support_polygon(robot, home)  # the hip is fixed: the soles do not move
    learned = learn(robot, settings, rng, feet)
    prior = posture_prior(robot, settings)
    tight = posture_prior(robot, settings, settings.ablation_prior_free or None)
    ours = solver.make()
    posterior = make_solver("bayes", covariance="posterior")
    rep = Reproduction(robot, settings, learned, home, feet)
    joint_prior = learned.joint_prior

    combos: dict[str, Any] = {}
    paths: dict[str, Any] = {}
    profiles: dict[str, PriorityProfile] = {}

    def profile(case: str, recorded: bool) -> PriorityProfile | None:
        if not recorded:
            return None
        profiles[case] = PriorityProfile()
        return profiles[case]

    for k, (contact, obj) in enumerate(COMBOS):
        names = {"left": contact, "right": obj}
        key = combo_key(contact, obj)
        first = index == 0 and k == len(COMBOS) - 1  # the priority profiles of red-cake in the first trial
        r, res = rep.run(names, ours, prior, probe=profile("ours", first))
        entry = {"ours": res}
        if settings.strict_case:
            entry["strict"] = rep.run(names, make_solver("strict"), prior)[1]
        if settings.ablation_prior_free is not None:
            entry["tight_prior"] = rep.run(names, ours, tight)[1]
        if joint_prior is not None:
            entry["joint_prior"] = rep.run(names, ours, joint_prior, probe=profile("joint_prior", first))[1]
            if settings.order_case:
                entry["joint_prior_right_first"] = rep.run(names, ours, joint_prior, order=("right", "left"))[1]
                # the single-step posterior (Sec. III-C): order-invariant by construction
                entry["joint_prior_posterior"] = rep.run(names, posterior, joint_prior)[1]
        combos[key] = entry
        if index == 0:
            paths[key] = {"com": [robot.com_position(q)[:2].tolist() for q in r.q],
                          "left": r.frames["left_hand"].tolist(), "right": r.frames["right_hand"].tolist()}
    alone: dict[str, Any] = {}
    if settings.alone_case:
        for side, names_ in (("left", CONTACTS), ("right", OBJECTS)):
            for name in names_:
                alone[name] = rep.run({side: name}, ours, prior)[1]
    out: dict[str, Any] = {"combos": combos, "alone": alone, "demos": learned.demos}
    if index == 0:
        out["paths"] = paths
        out["profiles"] = {case: p.data for case, p in profiles.items()}
    return out
