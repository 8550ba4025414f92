"""Your own demonstrations: a CSV or ``.npz`` file in, a ProMP out (``wbc fit``), its plot (``wbc show``).

Two file formats are read (docs/userdata.md has an example of each):

**CSV, one file for all demonstrations** ("long" format).  The first line
that is not a comment (``#`` in the first column) is the header; it names the
columns, separated by commas:

==============  ==============================================================
``demo``        the demonstration a row belongs to: any label (``0``, ``a``, ``take-3``)
``t``           time in seconds, strictly increasing within a demonstration
anything else   one dimension of the movement each, in the file's order (its
                name is the dimension's name: ``x``, ``y``, ``z``, ``q1`` …;
                units as you recorded them)
==============  ==============================================================

``demo`` and ``t`` may stand anywhere in the header.  The rows of one
demonstration are consecutive; each demonstration has at least two rows;
demonstrations may differ in length and duration (each is mapped to the
phase ``(t − t₀)/(t_end − t₀)``, docs/promp.md).  Every value is a finite
number (no empty field, ``nan`` or ``inf``).  Blank lines are skipped.
:func:`load_csv` raises :class:`wbc.errors.FileFormatError` naming the file,
the line and the column of whatever breaks these rules.

**npz, the project's demonstration format** ``probprio-demos``
(:mod:`comparisons.demos.format`, docs/files.md): a :class:`DemoSet` of named
channels; one channel is the movement (``channel=``, the only one by
default).  Its dimensions are named by ``meta["dim_names"][channel]`` when
the file has them (a CSV read into a :class:`DemoSet` keeps its header's
names there), ``<channel>[j]`` otherwise.

:func:`fit_file` learns a :class:`wbc.promp.ProMP` (Eq. 1) from either,
keeping the dimensions' names in the saved primitive (``ProMP.dim_names``);
:func:`plot_promp` draws its mean and ±2σ band per dimension over time
(Eq. 2), with the demonstrations on top if given.
"""

from __future__ import annotations

import csv
import math
import os
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from wbc.errors import FileFormatError, InputError, UnknownNameError
from wbc.promp import PriorWarning, ProMP

from .demos.format import DemoSet, load_demos

__all__ = ["CSV_DEMO", "CSV_TIME", "FitOptions", "Movement", "dim_names", "fit_file", "fit_movement", "load_csv",
           "load_demo_file", "movement", "plot_promp", "save_csv", "select_options", "summary"]

#: The CSV column that labels each row's demonstration.
CSV_DEMO = "demo"
#: The CSV column of the times, in seconds.
CSV_TIME = "t"
#: The channel a CSV file's dimensions are put in when it is read into a :class:`DemoSet`.
CSV_CHANNEL = "x"
#: Fewest demonstrations ``wbc fit`` learns from: one gives no variability at all (Σ_w would be the prior).
MIN_DEMOS = 2


# --------------------------------------------------------------------------- CSV
def _number(text: str, path: Path, line: int, column: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise FileFormatError(path, f"line {line}, column {column!r}: {text.strip()!r} is not a number") from None
    if not math.isfinite(value):
        raise FileFormatError(path, f"line {line}, column {column!r}: {text.strip()!r} is not a finite number "
                                    f"(NaN and inf are not allowed: drop or fill the sample)")
    return value


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def load_csv(path: str | os.PathLike, *, name: str | None = None, channel: str = CSV_CHANNEL) -> DemoSet:
    """Read a CSV file of demonstrations (the format of this module's docstring) into a :class:`DemoSet`.

    The dimensions go into one channel ``channel`` (``(T_i, d)`` per
    demonstration); ``meta`` holds ``dim_names`` (``{channel: header names}``),
    ``demo_labels`` (the ``demo`` column's labels, in order) and ``source``
    (the path).  ``name`` defaults to the file's stem.  Every problem is a
    :class:`~wbc.errors.FileFormatError` naming the file, the line and the column.
    """
    p = Path(path)
    try:
        with open(p, newline="", encoding="utf-8-sig") as f:
            lines = list(enumerate(csv.reader(f), start=1))
    except FileNotFoundError:
        raise FileFormatError(p, "no such file") from None
    except IsADirectoryError:
        raise FileFormatError(p, "is a directory, not a file") from None
    except PermissionError:
        raise FileFormatError(p, "permission denied") from None
    except UnicodeDecodeError as e:
        raise FileFormatError(p, f"is not a UTF-8 text file (a CSV is text): {e.reason} at byte {e.start}") from None
    except csv.Error as e:
        raise FileFormatError(p, f"is not a readable CSV file: {e}") from None
    rows = [(n, [field.strip() for field in r]) for n, r in lines
            if r and any(field.strip() for field in r) and not r[0].lstrip().startswith("#")]
    if not rows:
        raise FileFormatError(p, f"is empty: it needs a header line ({CSV_DEMO},{CSV_TIME},<dimension names>) "
                                 f"and rows of numbers")
    head_line, header = rows[0]
    example = f"{CSV_DEMO},{CSV_TIME},x,y,z"
    if all(_is_number(h) for h in header if h):
        raise FileFormatError(p, f"line {head_line} holds numbers, not a header: the first line must name the "
                                 f"columns, e.g. {example!r}")
    for i, h in enumerate(header):
        if not h:
            raise FileFormatError(p, f"line {head_line} (the header): column {i + 1} has no name")
    repeated = sorted({h for h in header if header.count(h) > 1})
    if repeated:
        raise FileFormatError(p, f"line {head_line} (the header) names a column twice: {repeated}")
    if len(header) == 1 and any(sep in header[0] for sep in ";\t"):
        raise FileFormatError(p, f"line {head_line} (the header) is one column {header[0]!r}: the columns must be "
                                 f"separated by commas, e.g. {example!r}")
    for required, what in ((CSV_DEMO, "which demonstration a row belongs to"), (CSV_TIME, "time in seconds")):
        if required not in header:
            raise FileFormatError(p, f"line {head_line} (the header) has no column {required!r} ({what}); "
                                     f"got columns {header}, e.g. {example!r}")
    dims = [h for h in header if h not in (CSV_DEMO, CSV_TIME)]
    if not dims:
        raise FileFormatError(p, f"line {head_line} (the header) names no dimension beside {CSV_DEMO!r} and "
                                 f"{CSV_TIME!r}: add one column per coordinate, e.g. {example!r}")
    i_demo, i_t = header.index(CSV_DEMO), header.index(CSV_TIME)
    i_dims = [header.index(h) for h in dims]
    if len(rows) == 1:
        raise FileFormatError(p, "has a header but no rows of data")
    labels: list[str] = []
    times: list[list[float]] = []
    values: list[list[list[float]]] = []
    for n, r in rows[1:]:
        if len(r) != len(header):
            raise FileFormatError(p, f"line {n} has {len(r)} fields, the header (line {head_line}) has {len(header)} "
                                     f"(a ragged row)")
        label = r[i_demo]
        if not label:
            raise FileFormatError(p, f"line {n}, column {CSV_DEMO!r}: empty (every row names its demonstration)")
        if not labels or label != labels[-1]:
            if label in labels:
                raise FileFormatError(p, f"line {n}: demonstration {label!r} appears again after "
                                         f"{labels[-1]!r}; the rows of one demonstration must be consecutive")
            labels.append(label)
            times.append([])
            values.append([])
        t = _number(r[i_t], p, n, CSV_TIME)
        if times[-1] and not t > times[-1][-1]:
            raise FileFormatError(p, f"line {n}, column {CSV_TIME!r}: t = {t!r} s is not after the previous "
                                     f"sample's {times[-1][-1]!r} s in demonstration {label!r} (times must "
                                     f"increase strictly)")
        times[-1].append(t)
        values[-1].append([_number(r[i], p, n, h) for i, h in zip(i_dims, dims)])
    meta = {"dim_names": {channel: dims}, "demo_labels": labels, "source": str(p)}
    return DemoSet(name if name is not None else p.stem, [np.asarray(t) for t in times],
                   {channel: [np.asarray(v) for v in values]}, meta)


def dim_names(demos: DemoSet, channel: str) -> list[str]:
    """The names of ``channel``'s dimensions: ``meta["dim_names"][channel]``, or ``<channel>[j]``."""
    d = demos.channels[channel][0].shape[1] if len(demos) else 0
    names = demos.meta.get("dim_names", {})
    given = names.get(channel) if isinstance(names, dict) else None
    if isinstance(given, list) and len(given) == d and all(isinstance(s, str) and s for s in given):
        return list(given)
    return [f"{channel}[{j}]" for j in range(d)]


def save_csv(demos: DemoSet, path: str | os.PathLike, channel: str | None = None) -> Path:
    """Write ``channel`` of ``demos`` as a CSV file of this module's format (the exact float64 values, ``repr``).

    Labels are ``meta["demo_labels"]`` when it has one per demonstration, else
    ``0 … N-1``; dimension names as :func:`dim_names`.  The file is written
    whole and then moved over ``path`` (atomic).
    """
    if not isinstance(demos, DemoSet):
        raise InputError(f"save_csv needs a DemoSet, got {type(demos).__name__}")
    channel = _channel(demos, channel, "save_csv")
    names = dim_names(demos, channel)
    for n in names:
        if n in (CSV_DEMO, CSV_TIME) or any(c in n for c in ',"\n\r'):
            raise InputError(f"save_csv: the dimension name {n!r} cannot be a CSV column name here "
                             f"(not {CSV_DEMO!r}, {CSV_TIME!r}, and no comma, quote or line break)")
    labels = demos.meta.get("demo_labels")
    if not (isinstance(labels, list) and len(labels) == len(demos) and len(set(map(str, labels))) == len(labels)):
        labels = list(range(len(demos)))
    lines = [",".join([CSV_DEMO, CSV_TIME, *names])]
    for label, t, x in zip(labels, demos.times, demos.channels[channel]):
        lines += [",".join([str(label), repr(float(ti)), *(repr(float(v)) for v in row)]) for ti, row in zip(t, x)]
    p = Path(path)
    tmp = p.with_name(f".{p.name}.{os.getpid()}.tmp")
    try:
        tmp.write_text("\n".join(lines) + "\n", encoding="utf-8")
        os.replace(tmp, p)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return p


# --------------------------------------------------------------------------- either file
def load_demo_file(path: str | os.PathLike) -> DemoSet:
    """A :class:`DemoSet` from a ``.csv`` (:func:`load_csv`) or a ``.npz`` (:func:`~comparisons.demos.load_demos`)
    file, chosen by the file's suffix."""
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix == ".csv":
        return load_csv(p)
    if suffix == ".npz":
        return load_demos(p)
    raise FileFormatError(p, f"unknown kind of demonstration file {p.suffix or '(no suffix)'!r}: "
                             f"give a .csv (a header demo,t,<dimensions>) or a .npz (probprio-demos) file")


def _channel(demos: DemoSet, channel: str | None, what: str) -> str:
    chans = sorted(demos.channels)
    if channel is None:
        if len(chans) != 1:
            raise InputError(f"{what}: demo set {demos.name!r} has channels {chans}; name the one to use "
                             f"(channel=..., --channel)")
        return chans[0]
    if channel not in demos.channels:
        raise UnknownNameError(f"channel of demo set {demos.name!r}", channel, chans)
    return channel


@dataclass(frozen=True)
class Movement:
    """The demonstrations of one movement as ``ProMP.fit`` takes them: times (T_i,) s, values (T_i, d), names."""

    times: list[np.ndarray]
    values: list[np.ndarray]
    names: tuple[str, ...]
    labels: tuple[str, ...]
    source: str


def movement(demos: DemoSet, channel: str | None = None, dims: Sequence[str] | None = None) -> Movement:
    """The movement in ``demos``: channel ``channel`` (the only one by default), its dimensions ``dims``
    (names, in the order wanted; default all).  A name not in the file is an
    :class:`~wbc.errors.UnknownNameError` listing the valid ones."""
    if not isinstance(demos, DemoSet):
        raise InputError(f"movement needs a DemoSet, got {type(demos).__name__}")
    channel = _channel(demos, channel, "movement")
    names = dim_names(demos, channel)
    if dims is None:
        idx = list(range(len(names)))
    else:
        if isinstance(dims, str):
            dims = [dims]
        idx = []
        for n in dims:
            if n not in names:
                raise UnknownNameError(f"dimension (column) of {demos.meta.get('source', demos.name)}", n, names)
            if names.index(n) in idx:
                raise InputError(f"dimension {n!r} is asked for twice")
            idx.append(names.index(n))
    labels = demos.meta.get("demo_labels")
    if not (isinstance(labels, list) and len(labels) == len(demos)):
        labels = list(range(len(demos)))
    return Movement([np.asarray(t) for t in demos.times], [np.asarray(x)[:, idx] for x in demos.channels[channel]],
                    tuple(names[i] for i in idx), tuple(str(s) for s in labels),
                    str(demos.meta.get("source", demos.name)))


# --------------------------------------------------------------------------- fitting
@dataclass(frozen=True)
class FitOptions:
    """The options of :meth:`ProMP.fit` that ``wbc fit`` exposes (docs/promp.md, "Learning").

    ``n_basis`` basis functions per dimension; ``width`` their width (centre
    spacings); ``ridge`` the per-demonstration least-squares regularisation;
    ``prior_scale`` (× each dimension's std) and ``prior_strength`` (pseudo-
    demonstrations) of the prior Σ₀ in Σ_w; ``shrinkage`` ρ of Σ_w towards
    ``shrinkage_target`` ("blocks": each dimension's own block, or "diagonal").
    The defaults are those of the tracking experiment's ProMPs (15 basis
    functions, ρ = 0.5 towards the blocks).
    """

    n_basis: int = 15
    width: float = 1.0
    ridge: float = 1e-8
    prior_scale: float = 0.01
    prior_strength: float = 1.0
    shrinkage: float = 0.5
    shrinkage_target: str = "blocks"


def fit_movement(m: Movement, options: FitOptions = FitOptions()) -> ProMP:
    """``ProMP.fit`` on ``m`` with ``options``, the dimensions' names kept (``ProMP.dim_names``).

    Refused with :class:`~wbc.errors.InputError`: fewer than
    :data:`MIN_DEMOS` demonstrations (one has no variability to learn), a
    demonstration with fewer than two samples (named by its label).  With
    fewer than five the :class:`~wbc.promp.PriorWarning` of ``ProMP.fit`` says
    how much of Σ_w is the prior.
    """
    if len(m.times) < MIN_DEMOS:
        raise InputError(f"{m.source}: {len(m.times)} demonstration(s) "
                         f"({', '.join(repr(s) for s in m.labels) or 'none'}); a ProMP learns the variability "
                         f"between demonstrations and needs at least {MIN_DEMOS} (five or more to learn more "
                         f"than its prior)")
    for label, t in zip(m.labels, m.times):
        if t.shape[0] < 2:
            raise InputError(f"{m.source}: demonstration {label!r} has {t.shape[0]} sample(s); need at least two")
    if options.n_basis < 2:
        raise InputError(f"n_basis must be >= 2, got {options.n_basis}")
    shortest = min(t.shape[0] for t in m.times)
    if options.n_basis > shortest:
        warnings.warn(f"{m.source}: {options.n_basis} basis functions for a demonstration of {shortest} samples: "
                      f"the ridge term ({options.ridge:g}) alone fixes the weights it cannot see", stacklevel=2)
    p = ProMP.fit(m.times, m.values, n_basis=options.n_basis, width=options.width, ridge=options.ridge,
                  prior_scale=options.prior_scale, prior_strength=options.prior_strength,
                  shrinkage=options.shrinkage, shrinkage_target=options.shrinkage_target, dim_names=m.names)
    p.info["source"] = m.source
    p.info["demo_labels"] = list(m.labels)
    return p


def select_options(m: Movement, options: FitOptions = FitOptions()) -> tuple[FitOptions, Any]:
    """``options`` with ``n_basis``, ``shrinkage`` and ``shrinkage_target`` chosen by rule P1 of
    docs/protocol.md (:func:`comparisons.experiments.protocol.choose_promp_settings`: the highest mean
    held-out log-likelihood of the demonstrations, leave-one-out for up to ten, 5-fold above, over the
    rule's grid), the other options kept in every candidate.  Returns the options and the
    :class:`wbc.promp.selection.Selection` (its ``rule`` says how).  Needs at least 3 demonstrations."""
    from .experiments.protocol import choose_promp_settings, p1_grid

    fixed = {"width": options.width, "ridge": options.ridge, "prior_scale": options.prior_scale,
             "prior_strength": options.prior_strength}
    sel = choose_promp_settings(m.times, m.values, [{**c, **fixed} for c in p1_grid()])
    best = sel.best
    return FitOptions(best["n_basis"], options.width, options.ridge, options.prior_scale, options.prior_strength,
                      best["shrinkage"], best["shrinkage_target"]), sel


def fit_file(path: str | os.PathLike, options: FitOptions = FitOptions(), *, channel: str | None = None,
             dims: Sequence[str] | None = None) -> ProMP:
    """A ProMP learned from the demonstrations in ``path`` (a ``.csv`` or ``.npz``; see the module docstring)."""
    return fit_movement(movement(load_demo_file(path), channel, dims), options)


def quiet_prior_warning(fn: Any, *args: Any, **kwargs: Any) -> tuple[Any, list[str]]:
    """``fn(*args, **kwargs)`` with the :class:`PriorWarning` caught; returns (result, its messages)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", PriorWarning)
        out = fn(*args, **kwargs)
    other = [w for w in caught if not issubclass(w.category, PriorWarning)]
    for w in other:
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return out, [str(w.message) for w in caught if issubclass(w.category, PriorWarning)]


# --------------------------------------------------------------------------- plotting
def plot_promp(p: ProMP, path: str | os.PathLike, *, demos: Movement | None = None, n_points: int = 200,
               title: str | None = None) -> Path:
    """A PNG of ``p``: per dimension, the mean ``μ_x(t)`` and the band ``μ ± 2σ`` (Eq. 2,
    ``σ² = diag Ψ_t Σ_w Ψ_tᵀ``) over ``[0, T]``; ``demos`` are drawn over it on the same phase
    (each demonstration's time mapped onto ``[0, T]``).  Headless (matplotlib's Agg backend)."""
    from .experiment import pyplot

    if demos is not None and len(demos.names) != p.n_dims:
        raise InputError(f"plot_promp: the demonstrations have {len(demos.names)} dimensions, the ProMP {p.n_dims}")
    plt = pyplot()
    t = np.linspace(0.0, p.duration, int(n_points))
    mean = p.mean(t)[:, : p.n_dims]
    std = np.sqrt(np.clip(np.diagonal(p.cov(t), axis1=1, axis2=2)[:, : p.n_dims], 0.0, None))
    d = p.n_dims
    fig, axes = plt.subplots(d, 1, figsize=(7, 1.9 * d + 0.8), sharex=True, squeeze=False)
    for j, ax in enumerate(axes[:, 0]):
        ax.fill_between(t, mean[:, j] - 2 * std[:, j], mean[:, j] + 2 * std[:, j], color="C0", alpha=0.25,
                        label="ProMP ±2σ")
        ax.plot(t, mean[:, j], color="C0", lw=2, label="ProMP mean")
        if demos is not None:
            for k, (td, xd) in enumerate(zip(demos.times, demos.values)):
                phase = (td - td[0]) / (td[-1] - td[0]) * p.duration
                ax.plot(phase, xd[:, j], color="k", lw=0.6, alpha=0.5, label="demonstrations" if k == 0 else None)
        ax.set_ylabel(p.dim_names[j])
        ax.grid(alpha=0.3)
    axes[0, 0].legend(loc="best", fontsize=8)
    axes[-1, 0].set_xlabel("t (s)")
    n = p.info.get("n_demos", "?")
    fig.suptitle(title or f"ProMP: {d} dimension(s), {p.basis.n_basis} basis functions, {n} demonstrations, "
                          f"T = {p.duration:.3g} s", fontsize=10)
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out


def summary(p: ProMP) -> str:
    """A few lines about ``p``: dimensions, basis, duration, σ range per dimension."""
    t = np.linspace(0.0, p.duration, 101)
    std = np.sqrt(np.clip(np.diagonal(p.cov(t), axis1=1, axis2=2)[:, : p.n_dims], 0.0, None))
    mean = p.mean(t)[:, : p.n_dims]
    lines = [f"ProMP: {p.n_dims} dimension(s), {p.basis.n_basis} basis functions, duration {p.duration:.4g} s, "
             f"{p.info.get('n_demos', '?')} demonstrations, shrinkage {p.info.get('shrinkage', 0)} "
             f"({p.info.get('shrinkage_target', '-')})"]
    for j, name in enumerate(p.dim_names):
        lines.append(f"  {name:<12} mean {mean[0, j]:+.4g} -> {mean[-1, j]:+.4g}, "
                     f"σ {std[:, j].min():.3g} .. {std[:, j].max():.3g}")
    return "\n".join(lines)
