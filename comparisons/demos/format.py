"""The demonstration file format: ``.npz`` without pickle, versioned.

A :class:`DemoSet` is a named list of demonstrations, each with its times
``(T_i,)`` in seconds and one or more named channels ``(T_i, d)`` (e.g.
``"q"`` joint positions in rad, ``"ee"`` end-effector positions in m).
Lengths and durations may differ between demonstrations.

Layout: keys ``format`` (= "probprio-demos"), ``version`` (int), ``meta``
(a JSON string), and per demonstration ``i``: ``demo{i}/t`` and
``demo{i}/{channel}``.  Written atomically (temporary file, then rename).
"""

from __future__ import annotations

import json
import os
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from wbc.errors import FileFormatError, InputError

FORMAT = "probprio-demos"
VERSION = 1


@dataclass
class DemoSet:
    """Demonstrations of one task: ``times[i]`` (T_i,), ``channels[name][i]`` (T_i, d)."""

    name: str
    times: list[np.ndarray]
    channels: dict[str, list[np.ndarray]]
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = len(self.times)
        for ch, arrs in self.channels.items():
            if len(arrs) != n:
                raise InputError(f"demo set {self.name!r}: channel {ch!r} has {len(arrs)} demos, times has {n}")
            for i, (t, a) in enumerate(zip(self.times, arrs)):
                if a.shape[0] != t.shape[0]:
                    raise InputError(f"demo set {self.name!r}: demo {i} channel {ch!r} has {a.shape[0]} samples, times {t.shape[0]}")

    def __len__(self) -> int:
        return len(self.times)

    def subset(self, idx: list[int]) -> "DemoSet":
        return DemoSet(self.name, [self.times[i] for i in idx], {k: [v[i] for i in idx] for k, v in self.channels.items()},
                       dict(self.meta))


def save_demos(demos: DemoSet, path: str | os.PathLike) -> None:
    arrays: dict[str, np.ndarray] = {
        "format": np.array(FORMAT),
        "version": np.array(VERSION),
        "name": np.array(demos.name),
        "meta": np.array(json.dumps(demos.meta)),
        "channels": np.array(json.dumps(sorted(demos.channels))),
        "count": np.array(len(demos)),
    }
    for i, t in enumerate(demos.times):
        arrays[f"demo{i}/t"] = np.asarray(t, dtype=float)
        for ch, arrs in demos.channels.items():
            arrays[f"demo{i}/{ch}"] = np.asarray(arrs[i], dtype=float)
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez(f, **arrays)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def load_demos(path: str | os.PathLike) -> DemoSet:
    try:
        with np.load(path, allow_pickle=False) as data:
            d = {k: data[k] for k in data.files}
    except FileNotFoundError:
        raise FileFormatError(path, "no such file") from None
    except (zipfile.BadZipFile, ValueError, OSError, EOFError) as e:
        raise FileFormatError(path, f"not a readable demonstration file (truncated or corrupt): {e}") from None
    if str(d.get("format", "")) != FORMAT:
        raise FileFormatError(path, f"not a demonstration file (format {str(d.get('format', 'missing'))!r})")
    version = int(d["version"])
    if version > VERSION:
        raise FileFormatError(path, f"format version {version} is newer than this library's {VERSION}; upgrade")
    try:
        channels = json.loads(str(d["channels"]))
        n = int(d["count"])
        times = [d[f"demo{i}/t"] for i in range(n)]
        chans = {ch: [d[f"demo{i}/{ch}"] for i in range(n)] for ch in channels}
        return DemoSet(str(d["name"]), times, chans, json.loads(str(d["meta"])))
    except KeyError as e:
        raise FileFormatError(path, f"missing entry {e}") from None
