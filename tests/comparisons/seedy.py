"""Tiny experiments for the ``--seeds`` tests: a demonstration set drawn from ``demo_seed`` (``Seedy``) or
drawn by every trial (``SeedyTrials``); the figures are sample means, so their intervals can be recomputed."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from comparisons.experiment import Experiment, mean_std
from comparisons.settings import Settings


@dataclass(frozen=True)
class SeedySettings(Settings):
    demo_seed: int = 7
    demos: int = 4


class Seedy(Experiment):
    """``trials`` reproductions of one demonstration set: the set's mean plus reproduction noise."""

    name = "seedy"
    section = "none"
    summary = "draws numbers"
    seeds_by = "demo_seed"

    def settings(self, smoke: bool) -> SeedySettings:
        return SeedySettings(trials=2 if smoke else 3)

    def n_trials(self, settings: SeedySettings) -> int:
        return settings.trials + 1  # like tracking: one extra trial of its own kind

    def trial(self, index, seed, settings, solver):
        demo_mean = float(np.random.default_rng(settings.demo_seed).normal(size=settings.demos).mean())
        noise = float(np.random.default_rng(seed).normal())
        return {"index": index, "seed": seed, "demo_mean": demo_mean, "value": demo_mean + 0.1 * noise}

    def summarize(self, trials, settings):
        return {"value": mean_std([t["value"] for t in trials]), "first": trials[0]["value"],
                "label": "same", "pair": [trials[0]["value"], 2.0], "ok": all(t["value"] < 10 for t in trials)}

    def report(self, figures, settings, solver):
        return f"# seedy\n\nvalue {figures['value']['mean']:.3f}"


class SeedyTrials(Seedy):
    """Every trial draws its own demonstration set."""

    name = "seedy-trials"
    seeds_by = "trials"

    def n_trials(self, settings: SeedySettings) -> int:
        return settings.trials

    def trial(self, index, seed, settings, solver):
        rng = np.random.default_rng(seed)
        return {"index": index, "seed": seed, "value": float(rng.normal(size=settings.demos).mean())}


class Unseeded(Seedy):
    name = "unseeded"
    seeds_by = None
    seeds_refusal = "its demonstrations are fixed files"
