"""``--seeds N``: N independent demonstration sets, how they are seeded, and how their figures are combined.

What a *seed* is.  A demonstration seed draws one demonstration set; with it
go the reproductions the experiment runs on that set.  An experiment says
which of its settings ``--seeds`` drives (:attr:`Experiment.seeds_by
<comparisons.experiment.Experiment.seeds_by>`):

* a field such as ``"demo_seed"`` (``library-adaptation``, ``tracking``,
  ``robustness``): the demonstrations are drawn once per run from that
  field, and every trial is a reproduction on them.  Seed ``k`` is a whole
  run of the experiment with that field set to :func:`demo_seeds`\\ ``[k]``
  and its own trial seeds (:func:`group_trial_seeds`);
* ``"trials"`` (``data-efficiency``, ``expert``, ``icub-contacts``): every
  trial draws its own demonstrations, so a trial *is* a demonstration set
  with its reproductions; ``--seeds N`` runs N trials, seeded exactly as
  ``--trials N`` is (:func:`comparisons.runner.trial_seeds`).

How the seeds are derived, from the run's ``--seed`` S only (so the same
whatever the executor and the number of workers): seed 0 is the run without
``--seeds`` (the experiment's own ``demo_seed`` and the trial seeds
``SeedSequence(S).spawn(n)``), so ``--seeds 1`` reproduces it to the bit;
seed ``k ≥ 1`` has ``SeedSequence(S, spawn_key=(SEEDS_BRANCH, k))`` — a branch
that no trial seed uses (those are ``spawn_key=(i,)``) — and from it its
demonstration seed (its first 32-bit word) and its trial seeds (its children).
``--seeds 5`` is a prefix of ``--seeds 10``.

How the figures are combined (:func:`aggregate`).  Each seed's figures are
the experiment's own summary of that seed's trials.  A *headline* figure
(:func:`comparisons.experiments.common.headline`) keeps its reproductions'
values, and across seeds it is rule P3's (docs/protocol.md): the mean over
every reproduction of every seed, with the hierarchical bootstrap interval
(:func:`pooled`; seeds resampled, then reproductions within each drawn seed),
``n`` the reproductions.  Any other figure is combined as follows.  The reproductions of one
seed share its demonstrations, so they are not independent of each other;
the seeds are.  Any other figure across seeds is therefore the mean of the
N per-seed values with the 95 % Student-t interval over them,
``x̄ ± t_{0.975, N−1} s / √N`` (:func:`comparisons.experiments.common.t_interval`),
``n`` = N the number of demonstration sets (those where the figure is
finite).  A per-seed summary ``{"mean", "std", "n"}`` contributes its mean;
its count goes to ``reproductions`` (the sum over seeds).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

#: The first word of the spawn key of the seeds k ≥ 1 (trial seeds use one-word keys, ``(i,)``).
SEEDS_BRANCH = 0x5EED5
#: Numeric lists up to this length are combined entry by entry; longer ones (paths, time series) stay per seed.
MAX_LIST = 16
_SUMMARY_KEYS = frozenset({"mean", "std", "ci95", "n"})
#: A :func:`~comparisons.experiments.common.headline` figure carries its reproductions under this key.
_SAMPLES = "samples"


def seed_sequence(seed: int, k: int) -> np.random.SeedSequence:
    """The seed sequence of demonstration seed ``k ≥ 1`` of a run with base ``seed``."""
    if k < 1:
        raise ValueError(f"seed 0 is the run without --seeds; k must be >= 1, got {k}")
    return np.random.SeedSequence(seed, spawn_key=(SEEDS_BRANCH, k))


def demo_seeds(seed: int, n: int, first: int) -> list[int]:
    """The values of the demonstration-seed field for seeds ``0 … n−1``: ``first`` (the run's own), then one
    32-bit word of :func:`seed_sequence` each."""
    return [int(first)] + [int(seed_sequence(seed, k).generate_state(1)[0]) for k in range(1, n)]


def group_trial_seeds(seed: int, k: int, n_trials: int) -> list[int]:
    """The trial seeds of demonstration seed ``k``: seed 0's are the run's own (``SeedSequence(seed).spawn``),
    seed ``k ≥ 1``'s the children of :func:`seed_sequence`."""
    from .runner import trial_seeds

    if k == 0:
        return trial_seeds(seed, n_trials)
    return [int(s.generate_state(1)[0]) for s in seed_sequence(seed, k).spawn(n_trials)]


def _is_number(x: Any) -> bool:
    return isinstance(x, (bool, int, float, np.integer, np.floating, np.bool_))


def _is_summary(x: Any) -> bool:
    """A per-seed statistic such as ``mean_std`` or ``t_interval`` gives: ``{"mean", ...}`` with no other keys."""
    return isinstance(x, Mapping) and "mean" in x and set(x) <= _SUMMARY_KEYS


def interval(values: Sequence[Any]) -> dict[str, Any]:
    """``{"mean", "ci95", "n", "values"}`` of per-seed numbers (None and non-finite left out of the statistics,
    kept in ``values``)."""
    from .experiments.common import t_interval

    vals = [None if v is None else float(v) for v in values]
    out = t_interval([v for v in vals if v is not None and math.isfinite(v)])
    out["values"] = vals
    return out


def pooled(per_seed: Sequence[Any]) -> dict[str, Any]:
    """Rule P3 across seeds: the :func:`~comparisons.experiments.common.hierarchical_bootstrap` of the seeds'
    :func:`~comparisons.experiments.common.headline` figures (seeds resampled, then reproductions within each),
    ``{"mean", "ci95", "n", "groups", "per_seed", "rate"}``: ``mean`` the pooled mean over every reproduction,
    ``n`` their number, ``groups`` the seeds that have one, ``per_seed`` each seed's own mean (None where
    missing), ``rate`` whether the seeds declared the figure a rate (then pooled as one);
    paired differences (:func:`~comparisons.experiments.common.paired_difference`) also get the pooled
    ``median`` and the ``verdict`` of the pooled interval."""
    from .experiments.common import hierarchical_bootstrap

    groups = [[v for v in x[_SAMPLES] if v is not None] if x is not None else [] for x in per_seed]
    present = [x for x in per_seed if x is not None]
    paired = all("verdict" in x for x in present)
    rate = any(x.get("rate") for x in present if x.get("n"))  # declared by the experiment, as in each seed
    out = hierarchical_bootstrap(groups, rate=rate and not paired)
    out["per_seed"] = [None if x is None else x.get("mean") for x in per_seed]
    out["rate"] = rate
    if paired:  # paired differences: the degenerate case as one seed's, the verdict, pooled
        from .experiments.common import degenerate_difference, verdict

        flat = [v for g in groups for v in g]
        if rate:
            out["ci95"] = degenerate_difference(flat) or out["ci95"]
        out["median"] = float(np.median(flat)) if flat else None
        out["verdict"] = verdict(out["ci95"])
    return out


def aggregate(per_seed: Sequence[Any]) -> Any:
    """One figure tree from the seeds' figure trees (the same experiment's summaries; see the module docstring).

    Headline figures (:func:`~comparisons.experiments.common.headline`, which carry their reproductions) become
    :func:`pooled`, rule P3's hierarchical bootstrap; other numbers (and booleans, as 0/1) :func:`interval`; per-seed summaries ``{"mean", "std", "n"}`` the
    interval of their means, with ``reproductions`` the sum of their counts; tables are combined key by key
    (a key missing in a seed counts as None there); strings and lists that every seed has alike are kept;
    numeric lists of one length ≤ ``MAX_LIST`` are combined entry by entry; anything else (paths, differing
    labels) is left out — it stays in each seed's figures.  Returns ``None`` for what is left out.
    """
    from .experiments.common import is_headline

    present = [x for x in per_seed if x is not None]
    if not present:
        return None
    if all(is_headline(x) for x in present):
        return pooled(per_seed)
    if all(_is_summary(x) or x is None for x in per_seed):
        out = interval([x.get("mean") if x is not None else None for x in per_seed])
        counts = [x.get("n") for x in present]
        if all(isinstance(c, (int, np.integer)) and not isinstance(c, bool) for c in counts):
            out["reproductions"] = int(sum(counts))
        return out
    if all(isinstance(x, Mapping) or x is None for x in per_seed):
        keys: list[str] = []
        for x in present:
            keys += [k for k in x if k not in keys]
        table = {k: aggregate([x.get(k) if x is not None else None for x in per_seed]) for k in keys}
        return {k: v for k, v in table.items() if v is not None}
    if all(_is_number(x) or x is None for x in per_seed):
        return interval(per_seed)
    if all(x == present[0] for x in per_seed):
        return present[0]
    if all(isinstance(x, (list, tuple)) for x in per_seed):
        n = len(per_seed[0])
        if 0 < n <= MAX_LIST and all(len(x) == n and all(_is_number(v) or v is None for v in x) for x in per_seed):
            return [interval([x[i] for x in per_seed]) for i in range(n)]
    return None


def describe(by: str, n: int, seed: int) -> str:
    """The report's paragraph on what the seeds were and how the intervals were made."""
    if by == "trials":
        what = (f"{n} demonstration sets: every trial draws its own demonstrations, so seed k is trial k "
                f"(seeded as `--trials {n}` is, from `--seed {seed}`)")
    else:
        what = (f"{n} demonstration sets, each a whole run of the experiment with its own `{by}`: seed 0 is the "
                f"run without `--seeds`, seed k ≥ 1 draws `{by}` and its trial seeds from "
                f"`SeedSequence({seed}, spawn_key=({SEEDS_BRANCH:#x}, k))`")
    return (f"Seeds: {what}. A headline figure (one that keeps its reproductions) is pooled over every "
            "reproduction of every seed, with rule P3's hierarchical bootstrap interval (seeds resampled, then "
            "reproductions within each; n counts reproductions); any other figure is the mean over the seeds "
            "of that seed's own figure, with the 95 % Student-t interval over the seeds (the reproductions of "
            "one seed share its demonstrations, so the seeds are the independent units; n counts the seeds "
            "where the figure is finite). Every seed's own figures are in the JSON under `seeds`.")


def flatten(tree: Any, prefix: str = "") -> list[tuple[str, dict[str, Any]]]:
    """``(path, interval)`` of every interval in an aggregated tree, in order; paths joined with ``/``."""
    if isinstance(tree, Mapping) and "ci95" in tree and ("values" in tree or "per_seed" in tree):
        return [(prefix, dict(tree))]
    out: list[tuple[str, dict[str, Any]]] = []
    if isinstance(tree, Mapping):
        for k, v in tree.items():
            out += flatten(v, f"{prefix}/{k}" if prefix else str(k))
    elif isinstance(tree, list):
        for i, v in enumerate(tree):
            out += flatten(v, f"{prefix}[{i}]")
    return out


def table(tree: Any) -> list[str]:
    """The Markdown rows (header included) of every figure of an aggregated tree: mean, 95 % interval, n."""
    lines = ["| figure | mean | 95 % interval | interval | n |", "|---|---|---|---|---|"]
    for path, d in flatten(tree):
        mean = "–" if d["mean"] is None else f"{d['mean']:.4g}"
        ci = "–" if d["ci95"] is None else f"[{d['ci95'][0]:.4g}, {d['ci95'][1]:.4g}]"
        how = (f"bootstrap, {d.get('groups', 0)} seeds" if "per_seed" in d else "t over seeds")
        lines.append(f"| `{path}` | {mean} | {ci} | {how} | {d['n']} |")
    return lines
