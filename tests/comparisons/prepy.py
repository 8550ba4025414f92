"""A tiny experiment with a preparation stage (``Experiment.prepare``), for the runner's tests: the shape of
library-adaptation's rules P1 and P2 — a first batch whose results a second batch needs, the trials sharing the
context — at no cost, with everything recomputable in closed form."""

from __future__ import annotations

import os
import time
from dataclasses import dataclass

import numpy as np

from comparisons.experiment import Call, Experiment, run_preparation
from comparisons.experiments.common import headline
from comparisons.settings import Settings


@dataclass(frozen=True)
class PrepySettings(Settings):
    """``demos`` numbers drawn from ``demo_seed`` (batch 1, one call each, independent of ``gain``); each of
    ``candidates`` scored on their mean and ``gain`` (batch 2); the best candidate is the context's choice.
    ``fail``: ``"call"`` makes a call of batch 2 raise; ``sleep`` (s): every call of batch 1 sleeps first."""

    demo_seed: int = 7
    demos: int = 3
    gain: float = 1.0
    candidates: tuple[float, ...] = (0.5, 1.0, 2.0)
    fail: str = ""
    sleep: float = 0.0


def draw(demo_seed: int, k: int, sleep: float) -> dict[str, float]:
    """Batch 1: demonstration ``k`` of the set ``demo_seed`` (and the process that drew it, for the tests)."""
    if sleep:
        time.sleep(sleep)
    return {"value": float(np.random.default_rng([demo_seed, k]).normal()), "pid": os.getpid()}


def score(mean: float, candidate: float, gain: float, fail: str) -> float:
    """Batch 2: a candidate's score given batch 1's mean."""
    if fail == "call":
        raise RuntimeError("prepy: a preparation call failed on purpose")
    return -abs(gain * mean - candidate)


def stage(s: PrepySettings):
    drawn = yield [Call(draw, (s.demo_seed, k, s.sleep)) for k in range(s.demos)]
    mean = float(np.mean([d["value"] for d in drawn]))
    scores = yield [Call(score, (mean, c, s.gain, s.fail)) for c in s.candidates]
    return {"mean": mean, "choice": s.candidates[int(np.argmax(scores))], "scores": scores,
            "pids": sorted({d["pid"] for d in drawn})}  # not in any trial's figures: they differ run to run


class Prepy(Experiment):
    name = "prepy"
    section = "none"
    summary = "a preparation stage, then trials that use its context"
    seeds_by = "demo_seed"
    headline = ("err",)
    sensitivity = {"gain": (0.5, 2.0)}

    def settings(self, smoke: bool) -> PrepySettings:
        return PrepySettings(trials=3)

    def prepare(self, settings, solver):
        return stage(settings)

    def trial(self, index, seed, settings, solver, context=None):
        if context is None:  # called without the runner's stage: make it here
            context = run_preparation(stage(settings))
        noise = float(np.random.default_rng(seed).normal(scale=0.01))
        return {"err": abs(settings.gain * context["mean"] - context["choice"]) + noise,
                "choice": context["choice"], "scores": context["scores"]}

    def summarize(self, trials, settings):
        return {"err": headline([t["err"] for t in trials]), "choice": trials[0]["choice"]}

    def report(self, figures, settings, solver):
        return f"# prepy\n\nchoice {figures['choice']}, err {figures['err']['mean']:.3f}"
