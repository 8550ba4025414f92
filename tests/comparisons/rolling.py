"""A tiny experiment for the viewer's tests: each trial runs two short control loops on the planar arm."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import robots
from comparisons.experiment import Experiment
from comparisons.settings import Settings
from tasks import PosturePrior
from wbc.controller import WholeBodyController
from wbc.loop import run


@dataclass(frozen=True)
class RollingSettings(Settings):
    duration: float = 0.1


class Rolling(Experiment):
    name = "rolling"
    section = "none"
    summary = "two short rollouts per trial"

    def settings(self, smoke: bool) -> RollingSettings:
        return RollingSettings(trials=2)

    def trial(self, index, seed, settings, solver):
        robot = robots.load("planar7", gravity=(0.0, 0.0, 0.0))
        goal = np.random.default_rng(seed).uniform(-0.2, 0.2, robot.nq)
        ends = []
        for name in (solver.name, "damped"):
            ctl = WholeBodyController(robot, PosturePrior(goal, kp=5.0, cov=1.0), [], name, limits=None)
            with robots.KinematicPlant(robot, dt=0.005) as plant:
                plant.add_sphere([2.0, 1.0, 0.0], 0.25)
                out = run(ctl, plant, np.zeros(robot.nq), None, settings.duration, mode="acceleration")
            if not out.ok:
                raise RuntimeError(out.reason)
            ends.append(out.q.tolist())
        return {"index": index, "ends": ends}

    def summarize(self, trials, settings):
        return {"n": len(trials)}

    def report(self, figures, settings, solver):
        return f"# rolling\n\n{figures['n']} trials"
