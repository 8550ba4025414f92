"""The demonstration file format ``probprio-demos``: how recordings come in.

A :class:`DemoSet` is a named list of demonstrations, each with its times
``(T_i,)`` in seconds and one or more named channels ``(T_i, d)`` (e.g.
``"q"`` joint positions in rad, ``"ee"`` end-effector positions in m).
Lengths and durations may differ between demonstrations.  To bring your own
recordings in, build a :class:`DemoSet` from your arrays and
:func:`save_demos` it, or write the file below with any tool that writes
``.npz`` (NumPy's ``np.savez``).

Version 1, an ``.npz`` archive with the common header of :mod:`wbc.npzfile`
(docs/files.md) and these entries; every text entry is a 0-d string array,
nothing is pickled:

=====================  =========================================================
``format``             ``"probprio-demos"``
``version``            integer, 1
``kind``               ``"demos"`` (files written before the common header have none)
``name``               text, the task's name
``meta``               JSON text (an object): provenance, generator parameters
``channels``           JSON text (a list of names), the channels of every demonstration
``count``              integer >= 0, the number ``N`` of demonstrations
``demo<i>/t``          ``(T_i,)`` float, seconds, finite and strictly increasing
``demo<i>/<channel>``  ``(T_i, d)`` float, finite, one row per time
=====================  =========================================================

for ``i = 0 … N-1``.  :func:`load_demos` checks all of it and raises
:class:`wbc.errors.FileFormatError` naming the file and the entry; a
:class:`DemoSet` built in memory is checked the same way and raises
:class:`wbc.errors.InputError`.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from wbc import npzfile
from wbc.errors import InputError
from wbc.validation import as_matrix, as_vector

FORMAT = "probprio-demos"
VERSION = 1
KIND = "demos"


def _times_problem(t: np.ndarray) -> str | None:
    """What is wrong with a finite 1-D time array, or None."""
    if t.shape[0] == 0:
        return "has no samples"
    steps = np.diff(t)
    if (steps <= 0).any():
        k = int(np.argmax(steps <= 0))
        return f"is not strictly increasing (sample {k + 1}: {t[k + 1]!r} s after {t[k]!r} s)"
    return None


def _channel_name_problem(ch: object) -> str | None:
    if not isinstance(ch, str) or not ch or "/" in ch:
        return f"channel names must be non-empty strings without '/', got {ch!r}"
    if ch == "t":
        return "'t' is the times' entry, not a channel name"
    return None


@dataclass
class DemoSet:
    """Demonstrations of one task: ``times[i]`` (T_i,) s, ``channels[name][i]`` (T_i, d).

    Times are finite and strictly increasing; every channel is a finite 2-D
    array with one row per time (:class:`~wbc.errors.InputError` otherwise).
    Arrays are kept as float64 (without a copy when they already are).
    """

    name: str
    times: list[np.ndarray]
    channels: dict[str, list[np.ndarray]]
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        where = f"demo set {self.name!r}"
        if not isinstance(self.name, str):
            raise InputError(f"{where}: the name must be a string")
        self.times = [as_vector(t, f"{where}: times[{i}]") for i, t in enumerate(self.times)]
        for i, t in enumerate(self.times):
            if problem := _times_problem(t):
                raise InputError(f"{where}: times[{i}] {problem}")
        n = len(self.times)
        channels = {}
        for ch, arrs in self.channels.items():
            if problem := _channel_name_problem(ch):
                raise InputError(f"{where}: {problem}")
            if len(arrs) != n:
                raise InputError(f"{where}: channel {ch!r} has {len(arrs)} demos, times has {n}")
            channels[ch] = [as_matrix(a, f"{where}: demo {i} channel {ch!r}") for i, a in enumerate(arrs)]
            for i, (t, a) in enumerate(zip(self.times, channels[ch])):
                if a.shape[0] != t.shape[0]:
                    raise InputError(f"{where}: demo {i} channel {ch!r} has {a.shape[0]} samples, times {t.shape[0]}")
        self.channels = channels

    def __len__(self) -> int:
        return len(self.times)

    def subset(self, idx: list[int]) -> "DemoSet":
        return DemoSet(self.name, [self.times[i] for i in idx], {k: [v[i] for i in idx] for k, v in self.channels.items()},
                       dict(self.meta))


def save_demos(demos: DemoSet, path: str | os.PathLike) -> None:
    """Write ``demos`` to ``path`` (format ``probprio-demos`` v1, atomic)."""
    if not isinstance(demos, DemoSet):
        raise InputError(f"save_demos needs a DemoSet, got {type(demos).__name__}")
    try:
        meta = json.dumps(demos.meta)
    except (TypeError, ValueError) as e:
        raise InputError(f"demo set {demos.name!r}: meta must be JSON-serialisable: {e}") from None
    entries: dict[str, np.ndarray] = {
        "name": np.array(demos.name),
        "meta": np.array(meta),
        "channels": np.array(json.dumps(sorted(demos.channels))),
        "count": np.array(len(demos)),
    }
    for i, t in enumerate(demos.times):
        entries[f"demo{i}/t"] = np.asarray(t, dtype=float)
        for ch, arrs in demos.channels.items():
            entries[f"demo{i}/{ch}"] = np.asarray(arrs[i], dtype=float)
    npzfile.write(path, npzfile.Header(FORMAT, VERSION, KIND), entries)


def load_demos(path: str | os.PathLike) -> DemoSet:
    """Read a file of the format above; every problem is a :class:`~wbc.errors.FileFormatError`
    naming the file and the entry."""
    archive = npzfile.read(path, FORMAT, VERSION, KIND, kind_required=False)
    name = archive.text("name")
    meta = archive.json("meta", dict)
    channels = archive.json("channels", list)
    for ch in channels:
        if problem := _channel_name_problem(ch):
            raise archive.error(f"entry 'channels': {problem}")
    n = archive.integer("count", minimum=0)
    times, chans = [], {ch: [] for ch in channels}
    for i in range(n):
        t = archive.floats(f"demo{i}/t", (None,))
        if problem := _times_problem(t):
            raise archive.error(f"entry 'demo{i}/t' {problem}")
        times.append(t)
        for ch in channels:
            a = archive.floats(f"demo{i}/{ch}", (t.shape[0], None))
            chans[ch].append(a)
    expected = {f"demo{i}/{e}" for i in range(n) for e in ("t", *channels)}
    stray = sorted(e for e in archive.names if e.startswith("demo") and e not in expected)
    if stray:
        raise archive.error(f"entries {stray[:5]} are not demonstrations 0..{n - 1} of channels {channels} "
                            f"(entry 'count' is {n})")
    return DemoSet(name, times, chans, meta)
