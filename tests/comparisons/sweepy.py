"""Tiny experiments for the sensitivity-sweep tests (``comparisons.sensitivity``): figures in rule P3's forms
(``common.headline``, ``paired_difference``) whose dependence on the swept settings is known in closed form."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from comparisons.experiment import Experiment
from comparisons.experiments.common import headline, paired_difference
from comparisons.settings import Settings


@dataclass(frozen=True)
class SweepySettings(Settings):
    """``error = gain · 0.1 + N(0, 0.01²)`` per reproduction (the demonstration set shifts it by
    ``N(0, 0.01²)``), the other method's error ``error + shift`` (``shift`` None: the same method),
    success where the error is below ``tolerance``."""

    demo_seed: int = 7
    gain: float = 1.0
    shift: float | None = 0.05
    tolerance: float = 0.3

    positive = ("gain", "tolerance")


class Sweepy(Experiment):
    name = "sweepy"
    section = "none"
    summary = "draws errors that grow with a gain"
    seeds_by = "demo_seed"
    headline = ("err", "pair", "success > 0.5")
    sensitivity = {"gain": (0.5, 2.0, 8.0), "shift": (0.0, 0.05, None)}
    sensitivity_none = {"shift": "same method"}

    def settings(self, smoke: bool) -> SweepySettings:
        return SweepySettings(trials=3 if smoke else 6)

    def trial(self, index, seed, settings, solver):
        offset = float(np.random.default_rng(settings.demo_seed).normal(scale=0.01))
        rng = np.random.default_rng(seed)
        err = settings.gain * 0.1 + offset + float(rng.normal(scale=0.01))
        other = err + (settings.shift or 0.0) + float(rng.normal(scale=0.001))
        return {"err": err, "other": other}

    def summarize(self, trials, settings):
        e, o = [t["err"] for t in trials], [t["other"] for t in trials]
        return {"err": headline(e), "pair": {"other_minus_ours": paired_difference([o], [e])},
                "success": headline([float(x < settings.tolerance) for x in e], rate=True), "label": "x"}

    def report(self, figures, settings, solver):
        return f"# sweepy\n\nerror {figures['err']['mean']:.3f}"


class BadSweep(Sweepy):
    """A declared value the settings refuse (gain must be positive)."""

    name = "bad-sweep"
    sensitivity = {"gain": (1.0, -1.0)}


class Unswept(Sweepy):
    name = "unswept"
    sensitivity = {}
