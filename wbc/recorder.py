"""A recorder of a whole rollout: per-step arrays, saved to ``.npz`` without pickle.

The :class:`Recorder` is the ``Sink`` that :func:`wbc.loop.run` appends every
control step to, once the plant has applied it (:func:`wbc.loop.record_step`:
``t``, ``q``, ``qd``, ``qdd``, the commanded torque ``u`` of Eq. 14 and the
torque the plant really applied, ``u_applied`` — they differ where the plant
clips — the task errors, covariances and diagnostics).  By hand::

    rec = Recorder(meta={"robot": "planar7", "solver": "bayes"})
    for k in range(T):
        ...
        rec.append(t=plant.t, q=q, qd=qd, qdd=qdd, u=u,
                   ee_error=e, ee_cov=S,                     # any named array
                   diagnostics={"cond": 12.0, "incompatible": False})   # a (nested) dict
    data = rec.arrays()          # {"t": (T,), "q": (T, nq), "ee_cov": (T, 3, 3),
                                 #  "diagnostics/cond": (T,), ...}
    rec.save("run.npz"); data, meta = Recorder.load("run.npz")

Every channel is stacked along a first axis of length T.  Dict values are
flattened into channels named ``"parent/child"``.  Each channel must keep its
shape and kind over the whole rollout (:class:`wbc.errors.ShapeError`
otherwise) and must appear in every step (a missing or extra channel raises,
so rows never silently misalign).  ``meta`` holds JSON-serialisable run
information (stored as a JSON string, read back as a dict).

File format ``wbc.recording`` (docs/files.md), written atomically and
compressed, with the common header of :mod:`wbc.npzfile` (``kind`` =
``"rollout"``):

=====================  =========================================================
``version``            2 (this code writes 2 and reads 1 and 2)
``meta``               JSON text (an object), the run information
``steps``              int >= 0, ``T``
``channels``           JSON text (a list), the channel names in recording order
``channel/<name>``     ``(T, *shape)`` array of numbers, booleans or text
=====================  =========================================================

Version 1 (the first recorder) had no common header: the channels at the top
level beside ``__meta__`` (JSON text) and ``__format_version__`` (= 1).  Such
files still load.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from . import npzfile
from .errors import InputError, ShapeError, UnknownNameError

FORMAT_NAME = "wbc.recording"
#: Version of the file layout written by :meth:`Recorder.save`.
FORMAT_VERSION = 2
KIND = "rollout"
#: The two entries that mark a version-1 recording (no common header).
_V1_META, _V1_VERSION = "__meta__", "__format_version__"
_CHANNEL = "channel/"


def _flatten(prefix: str, value: Any, out: dict[str, Any]) -> None:
    if isinstance(value, Mapping):
        for k, v in value.items():
            if not isinstance(k, str) or "/" in k or not k:
                raise InputError(f"recorder keys must be non-empty strings without '/', got {k!r} in {prefix!r}")
            _flatten(f"{prefix}/{k}" if prefix else k, v, out)
    else:
        out[prefix] = value


class Recorder:
    """Collects named per-step arrays of a rollout (see the module docstring)."""

    def __init__(self, meta: Mapping[str, Any] | None = None):
        self.meta: dict[str, Any] = dict(meta or {})
        try:
            json.dumps(self.meta)  # fail early on metadata that cannot be saved
        except (TypeError, ValueError) as e:
            raise InputError(f"recorder meta must be JSON-serialisable: {e}") from None
        self._rows: dict[str, list[np.ndarray]] = {}
        self._shapes: dict[str, tuple[tuple[int, ...], str]] = {}
        self._n = 0

    def __len__(self) -> int:
        return self._n

    @property
    def channels(self) -> tuple[str, ...]:
        """Names of the recorded channels, in first-seen order."""
        return tuple(self._rows)

    def append(self, **values: Any) -> None:
        """Record one step; every value is an array-like (or a dict of them)."""
        flat: dict[str, Any] = {}
        for k, v in values.items():
            _flatten(k, v, flat)
        if self._n and set(flat) != set(self._rows):
            missing = sorted(set(self._rows) - set(flat))
            extra = sorted(set(flat) - set(self._rows))
            raise InputError(f"step {self._n}: channels differ from the first step (missing {missing}, new {extra})")
        arrays = {}
        for k, v in flat.items():
            a = np.array(v)
            if a.dtype == object:
                raise InputError(f"channel {k!r} is not a numeric/boolean/string array: {type(v).__name__}")
            kind = a.dtype.kind
            if k in self._shapes:
                shape, k0 = self._shapes[k]
                if a.shape != shape or (kind in "US") != (k0 in "US"):
                    raise ShapeError(f"channel {k!r} at step {self._n}: shape {a.shape} {a.dtype}, first step {shape} ({k0})")
            arrays[k] = a
        for k, a in arrays.items():
            if k not in self._shapes:
                self._shapes[k] = (a.shape, a.dtype.kind)
                self._rows[k] = []
            self._rows[k].append(a)
        self._n += 1

    def arrays(self) -> dict[str, np.ndarray]:
        """Every channel stacked: ``{name: (T, *shape)}`` (fresh arrays)."""
        shapes = self._shapes
        return {
            k: (np.stack(v) if v else np.zeros((0, *shapes[k][0])))
            for k, v in self._rows.items()
        }

    def __getitem__(self, name: str) -> np.ndarray:
        if name not in self._rows:
            raise UnknownNameError("recorder channel", name, self._rows)
        return np.stack(self._rows[name])

    def save(self, path: str | os.PathLike) -> Path:
        """Write every channel and ``meta`` to ``path`` (format ``wbc.recording`` v2, compressed, atomic)."""
        data = self.arrays()
        entries: dict[str, Any] = {"meta": np.asarray(json.dumps(self.meta)), "steps": np.asarray(self._n),
                                   "channels": np.asarray(json.dumps(list(data)))}
        entries.update({_CHANNEL + name: a for name, a in data.items()})
        return npzfile.write(path, npzfile.Header(FORMAT_NAME, FORMAT_VERSION, KIND), entries, compress=True)

    @staticmethod
    def load(path: str | os.PathLike) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Read a file written by :meth:`save` (or a version-1 recording): ``(arrays, meta)``.

        Never unpickles; every failure is a :class:`~wbc.errors.FileFormatError`
        naming the file and the problem.
        """
        archive = npzfile.open_archive(path)
        if "format" not in archive and _V1_VERSION in archive:
            return _load_v1(archive)
        archive.check_header(FORMAT_NAME, FORMAT_VERSION, KIND)
        meta = archive.json("meta", dict)
        steps = archive.integer("steps", minimum=0)
        names = archive.json("channels", list)
        if not all(isinstance(n, str) and n for n in names) or len(set(names)) != len(names):
            raise archive.error(f"entry 'channels' must list distinct non-empty names, got {names}")
        data = {name: _channel(archive, _CHANNEL + name, steps) for name in names}
        stray = sorted(n for n in archive.names if n.startswith(_CHANNEL) and n[len(_CHANNEL):] not in data)
        if stray:
            raise archive.error(f"entries {stray} are not listed in 'channels'")
        return data, meta


def _channel(archive: npzfile.Archive, name: str, steps: int) -> np.ndarray:
    """A channel entry: an array of numbers, booleans or text whose first axis has ``steps`` rows."""
    a = archive.array(name)
    if a.dtype.kind not in "biufcUS":
        raise archive.error(f"entry {name!r} must hold numbers, booleans or text, got dtype {a.dtype}")
    if a.ndim == 0 or a.shape[0] != steps:
        raise archive.error(f"entry {name!r} has shape {a.shape}, expected {steps} steps on its first axis")
    return a


def _load_v1(archive: npzfile.Archive) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """A version-1 recording: channels at the top level, ``__meta__`` and ``__format_version__``."""
    version = archive.integer(_V1_VERSION)
    if version != 1:
        raise archive.error(f"entry {_V1_VERSION!r} is {version}; a recording without a 'format' entry "
                            f"has version 1")
    meta = archive.json(_V1_META, dict)
    names = [n for n in archive.names if n not in (_V1_META, _V1_VERSION)]
    steps = archive.array(names[0]).shape[0] if names and archive.array(names[0]).ndim else 0
    return {name: _channel(archive, name, steps) for name in names}, meta
