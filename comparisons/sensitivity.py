"""Rule P4 (docs/protocol.md): sensitivity sweeps — each headline figure against each free choice.

``wbc compare EXPERIMENT --sensitivity [FIELD ...]``.  An experiment declares
(:class:`comparisons.experiment.Experiment`)

* ``headline``: its headline figures, ``/``-joined paths into the figures of
  :meth:`~comparisons.experiment.Experiment.summarize` (a path naming a table
  takes every figure in it), each optionally followed by the claim it
  supports, ``"path > x"`` or ``"path < x"`` (the figure's 95 % interval lies
  above / below ``x``);
* ``sensitivity``: settings field → the values its sweep runs.

For every declared value ``v`` of a field, the experiment is run with that
field overridden exactly as ``[experiment] FIELD = v`` in ``--config`` does
(:meth:`comparisons.settings.Settings.replace`), every other setting at its
default (the protocol's value) or as ``--config`` sets it, with ``--seeds``,
``--smoke``, ``--trials``, ``--seed`` as given.  The default value is always
run too (added to the declared values when it is not among them), so that the
claim at the chosen value is measured in the same sweep.  All trials of all
values go to one pool of workers (or one Ray, :mod:`comparisons.cluster`); each
value's figures are then what the experiment's own run gives (the same
:func:`comparisons.runner.assemble`), so a sweep's entry at the default equals
the plain run's figures to the bit.

A *figure* is any node with ``mean``, ``ci95`` and ``n``: a
:func:`~comparisons.experiments.common.headline` figure, a
:func:`~comparisons.experiments.common.paired_difference` (with its
``verdict``), their pooled form across ``--seeds``
(:func:`comparisons.seeds.pooled`), or a Student-t interval.  What the report
says of each (:func:`judge`), for the interval ``[lo, hi]`` at each value:

* a claim with a threshold ``x`` (declared ``> x`` / ``< x``; a paired
  difference without one: the side of 0 that its interval at the default lies
  on): the claim holds at ``v`` where ``lo > x`` (``hi < x``).  It "holds across
  the range" if it holds at every value, "holds only at the chosen value" if
  only at the default, "holds at part of the range" otherwise; where it does
  not hold at the default, the report says so and lists where it would;
* any other figure: "stable across the range" if every value's interval
  overlaps the default's, otherwise it "moves", with the values whose
  interval lies wholly above or below the default's.

Sweeps are reported, never used to choose (P4).  Refused with a
:class:`~wbc.errors.ConfigError` before any trial runs: an experiment without
a declared sweep or headline, a field it does not declare (or that is not one
of its settings), a value its settings refuse, a field that ``--config`` also
sets.
"""

from __future__ import annotations

import math
import os
import re
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from wbc.blas import blas_threads
from wbc.config import SolverConfig
from wbc.errors import ConfigError

from . import registry
from .outdir import write_atomic
from .runner import (Executor, Plan, SeedsPlan, _count, _dumps, _run_jobs, _timing, assemble, check_executor,
                     plan_experiment, plan_groups, plan_seeds, plan_settings_json)

#: ``"path"``, ``"path > x"`` or ``"path < x"``: a headline entry and the claim it supports.
_CLAIM = re.compile(r"^\s*(?P<path>[^<>]+?)\s*(?:(?P<op>[<>])\s*(?P<x>[-+0-9.eE]+|inf|-inf))?\s*$")


@dataclass(frozen=True)
class Headline:
    """One declared headline entry: a ``path`` into the figures and, optionally, its claim ``op`` ∈ {">", "<"}
    against ``threshold``."""

    path: str
    op: str | None = None
    threshold: float | None = None

    @classmethod
    def parse(cls, text: str, experiment: str = "") -> "Headline":
        m = _CLAIM.match(text) if isinstance(text, str) else None
        if m is None or not m["path"].strip("/ "):
            raise ConfigError(f"experiment {experiment!r}: headline entry {text!r} is not 'PATH', 'PATH > X' or "
                              "'PATH < X'")
        try:
            x = None if m["x"] is None else float(m["x"])
        except ValueError:
            x = math.nan
        if x is not None and not math.isfinite(x):
            raise ConfigError(f"experiment {experiment!r}: headline entry {text!r}: the threshold must be a finite "
                              "number")
        return cls(m["path"].strip("/ "), m["op"], x)


@dataclass(frozen=True)
class Sweep:
    """One field's sweep: its values (the default included), which one is the default, one checked plan each."""

    field: str
    values: tuple[Any, ...]
    default: int
    plans: tuple[Plan | SeedsPlan, ...]


@dataclass(frozen=True)
class SensitivityPlan:
    """Every sweep of one experiment, checked and ready to run."""

    name: str
    headline: tuple[Headline, ...]
    sweeps: tuple[Sweep, ...]
    seeds: int | None
    smoke: bool

    @property
    def experiment(self) -> Any:
        return registry.get(self.name)


def declared(name: str) -> bool:
    """Whether experiment ``name`` declares a sensitivity sweep and headline figures."""
    exp = registry.get(name)
    return bool(exp.sensitivity) and bool(exp.headline)


def plan_sensitivity(name: str, fields: Sequence[str] | None = None, *, solver: SolverConfig | None = None,
                     overrides: Mapping[str, Any] | None = None, trials: int | None = None, seed: int = 0,
                     smoke: bool = False, seeds: int | None = None) -> SensitivityPlan:
    """Check the sweeps of ``fields`` (default: every declared one) of experiment ``name`` before anything
    runs: one plan per value (:func:`~comparisons.runner.plan_experiment`, or
    :func:`~comparisons.runner.plan_seeds` with ``seeds``); ``ConfigError`` naming what is wrong."""
    exp = registry.get(name)
    declared_fields = dict(exp.sensitivity)
    if not declared_fields:
        raise ConfigError(f"experiment {name!r} declares no sensitivity sweep (its Experiment.sensitivity is "
                          f"empty); experiments that do: {', '.join(_sweepable()) or 'none'}")
    if not exp.headline:
        raise ConfigError(f"experiment {name!r} declares no headline figures (Experiment.headline is empty): a "
                          "sweep would have nothing to show")
    heads = tuple(Headline.parse(h, name) for h in exp.headline)
    fields = list(declared_fields) if not fields else list(fields)
    if len(set(fields)) != len(fields):
        raise ConfigError(f"--sensitivity names a field twice: {', '.join(fields)}")
    overrides = dict(overrides or {})

    def plan(extra: Mapping[str, Any]) -> Plan | SeedsPlan:
        kw = dict(solver=solver, overrides={**overrides, **extra}, trials=trials, seed=seed, smoke=smoke)
        return plan_experiment(name, **kw) if seeds is None else plan_seeds(name, seeds, **kw)

    base = plan({})
    base_settings = (base.groups[0] if isinstance(base, SeedsPlan) else base).settings
    names = set(base_settings.as_dict())
    sweeps = []
    for field in fields:
        if field not in declared_fields:
            raise ConfigError(f"experiment {name!r} has no sensitivity sweep of {field!r}; its sweeps: "
                              f"{', '.join(declared_fields)}")
        if field not in names or field == "trials":
            raise ConfigError(f"experiment {name!r} declares a sweep of {field!r}, which is not one of its "
                              f"settings (a defect in its declaration); settings: {', '.join(sorted(names))}")
        if field in overrides:
            raise ConfigError(f"--sensitivity {field} sweeps {field!r}, and --config sets it too "
                              f"([experiment] {field} = {overrides[field]!r}): give one")
        if seeds is not None and isinstance(base, SeedsPlan) and field == base.by:
            raise ConfigError(f"--sensitivity {field}: {field!r} is what --seeds drives; sweep another field")
        values = tuple(declared_fields[field])
        if not values:
            raise ConfigError(f"experiment {name!r}: the sweep of {field!r} declares no values")
        default = getattr(base_settings, field)
        coerced, plans = [], []
        for v in values:
            try:
                p = plan({field: v})
            except ConfigError as e:
                raise ConfigError(f"experiment {name!r}, sensitivity sweep of {field} = {v!r}: {e}") from None
            coerced.append(getattr((p.groups[0] if isinstance(p, SeedsPlan) else p).settings, field))
            plans.append(p)
        if default not in coerced:
            at = _insertion(coerced, default)
            coerced.insert(at, default)
            plans.insert(at, base)
        sweeps.append(Sweep(field, tuple(coerced), coerced.index(default), tuple(plans)))
    return SensitivityPlan(name, heads, tuple(sweeps), seeds, smoke)


def _sweepable() -> list[str]:
    return [n for n in registry.available() if registry.get(n).sensitivity]


def _insertion(values: Sequence[Any], x: Any) -> int:
    """Where ``x`` goes among ``values``: in order when all are plain numbers and ascending, else at the end."""
    def number(v: Any) -> bool:
        return isinstance(v, (int, float)) and not isinstance(v, bool)

    if number(x) and all(number(v) for v in values) and list(values) == sorted(values):
        return sum(v < x for v in values)
    return len(values)


# ----------------------------------------------------------------------------- figures and claims
def is_figure(node: Any) -> bool:
    """A figure: ``{"mean", "ci95", "n", ...}`` with a number (or None) as mean."""
    return (isinstance(node, Mapping) and {"mean", "ci95", "n"} <= set(node)
            and (node["mean"] is None or isinstance(node["mean"], (int, float))))


def resolve(figures: Mapping[str, Any], path: str) -> list[tuple[str, Mapping[str, Any]]]:
    """``(path, figure)`` of the figure at ``path`` (``/``-joined keys), or of every figure under the table
    there, in order; ``[]`` when the path is not in the figures."""
    node: Any = figures
    for key in path.split("/"):
        if not isinstance(node, Mapping) or key not in node:
            return []
        node = node[key]
    return list(_leaves(node, path))


def _leaves(node: Any, path: str) -> Any:
    if is_figure(node):
        yield path, node
    elif isinstance(node, Mapping):
        for k, v in node.items():
            yield from _leaves(v, f"{path}/{k}")


def headline_figures(figures: Mapping[str, Any], heads: Sequence[Headline]) -> dict[str, dict[str, Any]]:
    """Every declared headline figure as ``{"mean", "ci95", "n"}`` (and ``"verdict"`` for a paired difference),
    by path; a declared path that is not in the figures as ``{"mean": None, "ci95": None, "n": 0,
    "missing": True}``."""
    out: dict[str, dict[str, Any]] = {}
    for h in heads:
        found = resolve(figures, h.path)
        if not found:
            out[h.path] = {"mean": None, "ci95": None, "n": 0, "missing": True}
        for p, f in found:
            out[p] = {"mean": f["mean"], "ci95": None if f["ci95"] is None else [float(x) for x in f["ci95"]],
                      "n": f["n"], **({"verdict": f["verdict"]} if "verdict" in f else {})}
    return out


def _claim_of(path: str, heads: Sequence[Headline]) -> Headline | None:
    """The declared entry that ``path`` came from (the longest matching prefix)."""
    best = None
    for h in heads:
        if path == h.path or path.startswith(h.path + "/"):
            if best is None or len(h.path) > len(best.path):
                best = h
    return best


#: The report's name for a swept value None, unless the experiment says otherwise
#: (:attr:`comparisons.experiment.Experiment.sensitivity_none`): the setting is left to its rule.
NONE_LABEL = "rule's choice"


def judge(values: Sequence[Any], figures: Sequence[Mapping[str, Any]], default: int, *, op: str | None = None,
          threshold: float | None = None, paired: bool = False, none_label: str = NONE_LABEL) -> dict[str, Any]:
    """What a sweep shows about one figure (see the module docstring): ``{"kind", "claim", "holds_at",
    "fails_at", "verdict", "sentence"}``.  ``values[k]`` / ``figures[k]``: the value and its figure;
    ``default``: the index of the chosen value; ``none_label``: how the sentences name a value None."""

    def show(v: Any) -> str:
        return _show(v, none_label)

    cis = [f.get("ci95") for f in figures]
    if op is None and paired:  # a paired difference: the claim is the default's side of zero, if any
        ci = cis[default]
        op, threshold = (">" if ci[0] > 0 else "<" if ci[1] < 0 else None, 0.0) if ci is not None else (None, 0.0)
        if op is None:
            sides = {show(values[k]): ("> 0" if c[0] > 0 else "< 0") for k, c in enumerate(cis)
                     if c is not None and (c[0] > 0 or c[1] < 0)}
            where = "; ".join(f"{s} at {v}" for v, s in sides.items())
            return {"kind": "paired", "claim": None, "holds_at": [], "fails_at": [], "verdict": "no claim",
                    "sentence": "not distinguishable from 0 at the chosen value, so no claim"
                                + (f"; its interval excludes 0 at: {where}" if where else
                                   ", nor at any other value of the range")}
    if op is not None:
        x = float(threshold)  # type: ignore[arg-type]
        ok = [c is not None and (c[0] > x if op == ">" else c[1] < x) for c in cis]
        holds = [values[k] for k in range(len(values)) if ok[k]]
        fails = [values[k] for k in range(len(values)) if not ok[k]]
        claim = f"{op} {x:g}"
        if not ok[default]:
            verdict = "not at the chosen value"
            sentence = (f"the claim ({claim}) does not hold at the chosen value"
                        + (f"; it holds at {', '.join(map(show, holds))}" if holds else ", nor anywhere in the range"))
        elif not fails:
            verdict = "holds across the range"
            sentence = f"the claim ({claim}) holds across the range (at all {len(values)} values swept)"
        elif len(holds) == 1:
            verdict = "holds only at the chosen value"
            sentence = f"the claim ({claim}) holds only at the chosen value; not at {', '.join(map(show, fails))}"
        else:
            verdict = "holds at part of the range"
            sentence = (f"the claim ({claim}) holds at {', '.join(map(show, holds))}; not at "
                        f"{', '.join(map(show, fails))}")
        return {"kind": "paired" if paired else "threshold", "claim": claim, "holds_at": holds, "fails_at": fails,
                "verdict": verdict, "sentence": sentence}
    ref = cis[default]
    if ref is None:
        return {"kind": "stability", "claim": None, "holds_at": [], "fails_at": [], "verdict": "undetermined",
                "sentence": "no interval at the chosen value (too few reproductions), so no comparison"}
    above = [values[k] for k, c in enumerate(cis) if c is not None and c[0] > ref[1]]
    below = [values[k] for k, c in enumerate(cis) if c is not None and c[1] < ref[0]]
    none = [values[k] for k, c in enumerate(cis) if c is None]
    tail = f" (no interval at {', '.join(map(show, none))})" if none else ""
    if not above and not below:
        return {"kind": "stability", "claim": None, "holds_at": [], "fails_at": [], "verdict": "stable",
                "sentence": "stable across the range: every value's interval overlaps the chosen value's" + tail}
    parts = ([f"above the chosen value's interval at {', '.join(map(show, above))}"] if above else []) + \
            ([f"below it at {', '.join(map(show, below))}"] if below else [])
    return {"kind": "stability", "claim": None, "holds_at": [], "fails_at": above + below, "verdict": "moves",
            "sentence": "moves with the setting: " + "; ".join(parts) + tail}


def none_label(exp: Any, field: str) -> str:
    """How a sweep's report names the value None of ``field`` (:attr:`~comparisons.experiment.Experiment.
    sensitivity_none`, or :data:`NONE_LABEL`)."""
    return getattr(exp, "sensitivity_none", {}).get(field, NONE_LABEL)


def _show(v: Any, none: str = NONE_LABEL) -> str:
    if v is None:
        return none
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, (tuple, list)):
        return "(" + ", ".join(_show(x, none) for x in v) + ("," if len(v) == 1 else "") + ")"
    return str(v)


# ----------------------------------------------------------------------------- running
def execute_sensitivity(plan: SensitivityPlan, *, out: Path | None = None, json_path: Path | None = None,
                        workers: int | None = None, progress: bool | None = None, executor: Executor = "process",
                        address: str | None = None) -> dict[str, Any]:
    """Run every value of every sweep (all their trials in one pool, or on one Ray), then each value's figures
    as the experiment's own run gives them, the claims and the report; written to ``out`` as
    ``NAME.sensitivity.json`` / ``.md`` and one ``NAME-sensitivity-FIELD.png`` per field (and to
    ``json_path``).  The JSON is the same to the bit whichever executor runs the trials, timing aside."""
    exp = plan.experiment
    workers = (os.cpu_count() or 1) if workers is None else _count(workers, "workers", 1)
    executor, address = check_executor(executor, address)
    groups = []  # every value's plans (one per seed with --seeds), each with its trials keyed (sweep, value, ...)
    for i, sw in enumerate(plan.sweeps):
        for j, p in enumerate(sw.plans):
            for q, jobs in plan_groups(p):
                groups.append((q, [((i, j, *(job[0] if isinstance(job[0], tuple) else (job[0],))), *job[1:])
                                   for job in jobs]))
    base = plan.sweeps[0].plans[plan.sweeps[0].default]
    settings_json = {**plan_settings_json(base), "sensitivity": {sw.field: list(sw.values) for sw in plan.sweeps}}
    label = f"{plan.name}.sensitivity"
    partial = out / f"{label}.incomplete.json" if out is not None else None
    t0 = time.perf_counter()
    # on Ray, cluster.ray_trials starts (and stops) a local Ray when none is running; the CLI holds one session
    # every value's preparation (docs: comparisons.runner) runs once per plan, side by side, before the trials
    done, seconds, prep = _run_jobs(label, groups, workers=workers, executor=executor, address=address,
                                    partial=partial, settings_json=settings_json, progress=progress)
    sens: dict[str, list[dict[str, Any]]] = {}
    claims: dict[str, dict[str, Any]] = {}
    trial_time: dict[str, list[Any]] = {}
    for i, sw in enumerate(plan.sweeps):
        entries, times = [], []
        for j, (v, p) in enumerate(zip(sw.values, sw.plans)):
            mine = {k[2] if len(k) == 3 else k[2:]: r for k, r in done.items() if k[:2] == (i, j)}
            secs = {k[2] if len(k) == 3 else k[2:]: s for k, s in seconds.items() if k[:2] == (i, j)}
            with blas_threads(1):  # as comparisons.runner.execute summarizes
                result, _, _, t = assemble(p, mine, secs)
            entries.append({"value": v, "default": j == sw.default,
                            "figures": headline_figures(result["figures"], plan.headline)})
            times.append(t)
        sens[sw.field], trial_time[sw.field] = entries, times
        claims[sw.field] = {}
        for path in entries[sw.default]["figures"]:
            if entries[sw.default]["figures"][path].get("missing"):  # a declared path the figures do not have
                claims[sw.field][path] = {"kind": "missing", "claim": None, "holds_at": [], "fails_at": [],
                                          "verdict": "not in the figures",
                                          "sentence": "not in the experiment's figures (check its headline "
                                                      "declaration)"}
                continue
            h = _claim_of(path, plan.headline)
            figs = [e["figures"].get(path, {"mean": None, "ci95": None, "n": 0}) for e in entries]
            claims[sw.field][path] = judge(sw.values, figs, sw.default, op=h.op if h else None,
                                           threshold=h.threshold if h else None,
                                           paired="verdict" in entries[sw.default]["figures"][path],
                                           none_label=none_label(exp, sw.field))
    result = {
        "experiment": plan.name,
        "section": exp.section,
        "headline": [h.path + (f" {h.op} {h.threshold:g}" if h.op else "") for h in plan.headline],
        "sensitivity": sens,
        "claims": claims,
        "settings": settings_json,
        "timing": _timing(time.perf_counter() - t0, trial_time, workers, executor, address,  # type: ignore[arg-type]
                          prep),
    }
    report = sensitivity_report(plan, result)
    if out is not None:
        files = plot_sensitivity(plan, result, out)
        result["figures_files"] = files
        write_atomic(out / f"{label}.md", report + "\n")
        write_atomic(out / f"{label}.json", _dumps(result))
        partial.unlink()  # type: ignore[union-attr]
    if json_path is not None:
        write_atomic(json_path, _dumps(result))
    result["report"] = report
    return result


def _cell(f: Mapping[str, Any]) -> str:
    if f.get("missing"):
        return "not in the figures"
    m, ci = f.get("mean"), f.get("ci95")
    text = "–" if m is None else f"{m:.4g}"
    return text + ("" if ci is None else f" [{ci[0]:.4g}, {ci[1]:.4g}]")


def sensitivity_report(plan: SensitivityPlan, result: Mapping[str, Any]) -> str:
    """The Markdown report of a sweep: per field, each headline figure at each value, and what it shows."""
    exp = plan.experiment
    seeds = (f"{plan.seeds} demonstration seeds per value (`--seeds {plan.seeds}`)" if plan.seeds is not None
             else "one demonstration set per value (no `--seeds`)")
    L = [f"# {plan.name} ({exp.section}): sensitivity (rule P4)", "",
         "Rule P4 of docs/protocol.md: each free choice swept over the range below, every other setting at the "
         f"protocol's value; {seeds}; the test reproductions. Reported, never used to choose. Each cell: mean "
         "[95 % interval] (n in the JSON); **bold**: the chosen value.", ""]
    if plan.smoke:
        L += ["Smoke size (`--smoke`): this checks the code and carries no claim.", ""]
    for sw in plan.sweeps:
        entries = result["sensitivity"][sw.field]
        lab = none_label(exp, sw.field)
        L += [f"## `{sw.field}` (chosen: {_show(sw.values[sw.default], lab)})", "",
              "| figure | " + " | ".join(("**" + _show(e["value"], lab) + "**") if e["default"] else _show(e["value"], lab)
                                       for e in entries) + " |",
              "|---|" + "---|" * len(entries)]
        for path in entries[sw.default]["figures"]:
            L.append(f"| `{path}` | " + " | ".join(_cell(e["figures"].get(path, {})) for e in entries) + " |")
        L.append("")
        for path, j in result["claims"][sw.field].items():
            L.append(f"- `{path}`: {j['sentence']}.")
        L.append("")
    return "\n".join(L)


def plot_sensitivity(plan: SensitivityPlan, result: Mapping[str, Any], out: Path) -> list[str]:
    """One PNG per field: each headline figure (a panel) against the value, with its 95 % interval, the chosen
    value marked and a claim's threshold drawn."""
    from .experiment import pyplot

    plt = pyplot()
    files = []
    for sw in plan.sweeps:
        entries = result["sensitivity"][sw.field]
        paths = list(entries[sw.default]["figures"])
        if not paths:
            continue
        cols = min(3, len(paths))
        rows = -(-len(paths) // cols)
        fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.0 * rows), squeeze=False)
        x = list(range(len(entries)))
        labels = [_show(e["value"], none_label(plan.experiment, sw.field)) for e in entries]
        for ax, path in zip(axes.flat, paths):
            for k, e in enumerate(entries):
                f = e["figures"].get(path, {})
                m, ci = f.get("mean"), f.get("ci95")
                if m is None:
                    continue
                err = None if ci is None else [[max(m - ci[0], 0.0)], [max(ci[1] - m, 0.0)]]
                ax.errorbar([k], [m], yerr=err, fmt="o", capsize=3,
                            color="tab:red" if e["default"] else "tab:blue", ms=6 if e["default"] else 4)
            ax.axvline(sw.default, color="tab:red", lw=0.8, ls=":")
            j = result["claims"][sw.field].get(path, {})
            if j.get("claim"):
                ax.axhline(float(j["claim"].split()[1]), color="0.4", lw=0.8, ls="--")
            ax.set_xticks(x)
            ax.set_xticklabels(labels, rotation=30 if max(map(len, labels)) > 5 else 0, fontsize=7)
            ax.set_title(path, fontsize=7)
            ax.tick_params(axis="y", labelsize=7)
        for ax in list(axes.flat)[len(paths):]:
            ax.axis("off")
        fig.suptitle(f"{plan.name}: headline figures against {sw.field} (red: chosen)", fontsize=9)
        fig.tight_layout()
        name = f"{plan.name}-sensitivity-{sw.field}.png"
        fig.savefig(out / name, dpi=90)
        plt.close(fig)
        files.append(name)
    return files


__all__ = ["Headline", "SensitivityPlan", "Sweep", "declared", "execute_sensitivity", "headline_figures", "judge",
           "plan_sensitivity", "resolve", "sensitivity_report"]
