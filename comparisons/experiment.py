"""The experiment framework: settings, seeded trials, results, reports.

An :class:`Experiment` declares its settings — a frozen record
(:class:`comparisons.settings.Settings`) of full and ``--smoke`` size —, runs one *trial* from a seed (a pure function of its inputs, so that
trials can run in parallel processes and give the same numbers as a serial
run), and summarizes the trials into figures, a Markdown report and PNG
plots.  The runner (:mod:`comparisons.runner`) does the rest.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Generator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from wbc.config import SolverConfig

from .settings import Settings


@dataclass(frozen=True)
class Call:
    """One independent piece of a preparation: ``fn(*args)``.

    ``fn`` is a module-level function (pickled by reference, so a process-pool worker or a Ray worker finds
    it), ``args`` are picklable, and the result is a pure function of them (picklable too): the runner may run
    the calls of a batch in any order, in any process, and runs calls that pickle alike once."""

    fn: Callable[..., Any]
    args: tuple[Any, ...] = ()

    def __call__(self) -> Any:
        return self.fn(*self.args)


#: What :meth:`Experiment.prepare` returns: a generator that yields batches (sequences) of :class:`Call` and is
#: sent each batch's results as a list in the batch's order; its return value is the context.
Preparation = Generator[Sequence[Call], list[Any], Any]


def run_preparation(stage: Preparation | None) -> Any:
    """Drive a preparation here, one call after another; returns its context (None for no preparation).

    What a trial does when it is called without a context; the runner's stage (:mod:`comparisons.runner`)
    runs the same calls in parallel and gives the same context."""
    if stage is None:
        return None
    try:
        batch = next(stage)
        while True:
            batch = stage.send([call() for call in batch])
    except StopIteration as done:
        return done.value


class Experiment(ABC):
    """One of the paper's experiments."""

    name: ClassVar[str]
    section: ClassVar[str]
    summary: ClassVar[str]
    #: The solver of the "ours" rows (``--solver`` / ``[solver]`` override it).
    default_solver: ClassVar[SolverConfig] = SolverConfig("bayes")
    #: The runs that do not enforce the robot's limits even with ``limits = true``, and why ("" for none).
    unlimited_runs: ClassVar[str] = ""
    #: The setting that ``--seeds N`` drives (:mod:`comparisons.seeds`): a field that seeds the demonstration
    #: set (``"demo_seed"``: N runs, one per demonstration set), ``"trials"`` when every trial draws its own
    #: set (N trials), or None: ``--seeds`` is refused, with ``seeds_refusal`` saying why.
    seeds_by: ClassVar[str | None] = None
    seeds_refusal: ClassVar[str] = ""
    #: The ``--robot`` values the experiment takes (:data:`comparisons.arms.ARMS` names, its ``robot`` setting);
    #: empty: it runs on its own robot only (its demonstrations and scenario are that robot's).
    arms: ClassVar[tuple[str, ...]] = ()
    #: Rule P4 (docs/protocol.md): the headline figures, as ``/``-joined paths into :meth:`summarize`'s figures
    #: (e.g. ``"after/bottle/ee_error_cm"``; a path may name a table, whose headline figures are all taken).
    headline: ClassVar[tuple[str, ...]] = ()
    #: Rule P4: each free choice, a settings field, with the values its sensitivity sweep runs (the others held
    #: at the protocol's values); reported, never used to choose.
    sensitivity: ClassVar[Mapping[str, tuple[Any, ...]]] = {}
    #: What a swept field's value None means, as the sweep's report names it (default :data:`comparisons.sensitivity.NONE_LABEL`: a
    #: setting left None is chosen by its rule of the protocol; a field where None turns something off says so).
    sensitivity_none: ClassVar[Mapping[str, str]] = {}

    @abstractmethod
    def settings(self, smoke: bool) -> Settings:
        """The default settings (trials, sizes, durations …): the full-size or the smoke-size record."""

    def prepare(self, settings: Any, solver: SolverConfig) -> Preparation | None:
        """The run's preparation stage, or None (the default): work that every trial of a plan shares.

        A generator (see :data:`Preparation`): ``results = yield [Call(f, args), ...]`` as many times as the
        work has sequential steps, then ``return context``.  The calls of one batch are independent of each
        other; the runner runs them in parallel where the trials run (this process, the pool, Ray), once per
        plan — with ``--seeds`` once per demonstration seed, in a sweep once per value, the plans' batches side
        by side — and passes the context (picklable; not None) to each of the plan's trials as
        ``trial(index, seed, settings, solver, context=context)``.  An experiment with a preparation takes
        ``context=None`` in :meth:`trial` as "make it here" (:func:`run_preparation`), so that the trial's
        result is the same either way."""
        return None

    @abstractmethod
    def trial(self, index: int, seed: int, settings: Any, solver: SolverConfig) -> dict[str, Any]:
        """One trial; returns JSON-serialisable figures.  Must depend only on its arguments (and the context of
        :meth:`prepare`, itself a function of the settings and the solver, where the experiment has one)."""

    @abstractmethod
    def summarize(self, trials: Sequence[dict[str, Any]], settings: Any) -> dict[str, Any]:
        """The experiment's figures from all trials (JSON-serialisable)."""

    @abstractmethod
    def report(self, figures: Mapping[str, Any], settings: Any, solver: SolverConfig) -> str:
        """A Markdown report of the figures, with the paper's values beside them."""

    def plots(self, figures: Mapping[str, Any], trials: Sequence[dict[str, Any]], settings: Any,
              out: Path) -> list[str]:
        """Write PNG figures into ``out``; returns the file names."""
        return []

    def limits_statement(self, settings: Settings) -> str:
        """The report's sentence on whether the controllers enforce the robot's limits (the runner puts it
        under the report's title)."""
        if not settings.limits:
            return "Limits: off (`limits = false`): no controller enforces the robot's limits."
        tail = f", except {self.unlimited_runs}" if self.unlimited_runs else ""
        return ("Limits: on — every controller enforces the robot's position, velocity and effort limits, read "
                f"from its model (`limits = false` in `[experiment]` turns them off){tail}.")

    def n_trials(self, settings: Any) -> int:
        """How many trials the runner starts (``settings.trials`` unless the experiment adds its own)."""
        return settings.trials


def pyplot() -> Any:
    """``matplotlib.pyplot`` on the headless Agg backend (imported when a report draws its figures)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def mean_std(values: Sequence[float]) -> dict[str, float]:
    a = np.asarray(values, dtype=float)
    if a.size == 0:
        return {"mean": float("nan"), "std": float("nan"), "n": 0}
    return {"mean": float(a.mean()), "std": float(a.std()), "n": int(a.size)}


def fmt_ms(d: Mapping[str, float], scale: float = 1.0, digits: int = 2) -> str:
    return f"{d['mean'] * scale:.{digits}f} ± {d['std'] * scale:.{digits}f}"
