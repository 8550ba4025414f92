"""A tiny experiment for the runner's tests: each trial sleeps, or fails at one index."""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

from comparisons.experiment import Experiment
from comparisons.settings import Settings


@dataclass(frozen=True)
class SleepySettings(Settings):
    delay: float = 0.0
    fail_at: int = -1
    label: str = "zzz"
    scale: tuple[float, ...] = (1.0,)


class Sleepy(Experiment):
    name = "sleepy"
    section = "none"
    summary = "sleeps"

    def settings(self, smoke: bool) -> SleepySettings:
        full = SleepySettings(trials=3)
        return replace(full, trials=2) if smoke else full

    def trial(self, index, seed, settings, solver):
        if index == settings.fail_at:
            raise RuntimeError(f"trial {index} broke")
        time.sleep(settings.delay * (1 + index))
        return {"index": index, "seed": seed, "value": index * settings.scale[0]}

    def summarize(self, trials, settings):
        return {"sum": sum(t["value"] for t in trials)}

    def report(self, figures, settings, solver):
        return f"# sleepy\n\nsum {figures['sum']}"
