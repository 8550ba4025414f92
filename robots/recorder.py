"""A recorder of a whole rollout: per-step arrays, saved to ``.npz`` without pickle.

::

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
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from wbc.errors import FileFormatError, InputError, ShapeError

#: Version of the file layout written by :meth:`Recorder.save`.
FORMAT_VERSION = 1
_META_KEY = "__meta__"
_VERSION_KEY = "__format_version__"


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
        json.dumps(self.meta)  # fail early on non-serialisable metadata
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
            from wbc.errors import UnknownNameError

            raise UnknownNameError("recorder channel", name, self._rows)
        return np.stack(self._rows[name])

    def save(self, path: str | os.PathLike) -> Path:
        """Write every channel and ``meta`` to an ``.npz`` (compressed, no pickled objects)."""
        p = Path(path)
        data = self.arrays()
        for reserved in (_META_KEY, _VERSION_KEY):
            if reserved in data:
                raise InputError(f"channel name {reserved!r} is reserved")
        data[_META_KEY] = np.array(json.dumps(self.meta))
        data[_VERSION_KEY] = np.array(FORMAT_VERSION)
        with open(p, "wb") as f:
            np.savez_compressed(f, **data)
        return p

    @staticmethod
    def load(path: str | os.PathLike) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Read a file written by :meth:`save`: ``(arrays, meta)``; never unpickles."""
        p = Path(path)
        try:
            with np.load(p, allow_pickle=False) as z:
                data = {k: z[k] for k in z.files}
        except FileNotFoundError:
            raise FileFormatError(p, "no such file") from None
        except (ValueError, OSError, EOFError) as e:
            raise FileFormatError(p, f"not a recorder .npz file: {e}") from None
        if _VERSION_KEY not in data or _META_KEY not in data:
            raise FileFormatError(p, "not written by robots.Recorder (no format version / meta)")
        version = int(data.pop(_VERSION_KEY))
        if version > FORMAT_VERSION:
            raise FileFormatError(p, f"format version {version} is newer than this reader ({FORMAT_VERSION})")
        meta = json.loads(str(data.pop(_META_KEY)))
        return data, meta
