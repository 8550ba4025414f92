"""Files of ProMPs and of named libraries of ProMPs: a documented, versioned format.

Format ``wbc.promp``, version 1: a NumPy ``.npz`` archive (a zip of ``.npy``
arrays) read with ``allow_pickle=False`` — no pickle anywhere.  Keys:

==========================  ====================================================
``format``                  the string ``"wbc.promp"``
``version``                 integer format version (this code writes 1, reads ≤ 1)
``kind``                    ``"promp"`` (one primitive) or ``"library"``
``names``                   (library only) the primitives' names, in order
``<p>/n_basis``             int, basis functions per dimension
``<p>/width``               float, basis width (centre spacings)
``<p>/n_dims``              int, ``d``
``<p>/duration``            float, nominal duration in seconds
``<p>/mean_w``              (d n,) float64, the weight mean of Eq. 1
``<p>/cov_w``               (d n, d n) float64, the weight covariance of Eq. 1
``<p>/info``                JSON text: provenance (demonstrations, prior, via-points)
==========================  ====================================================

``<p>`` is ``promp`` for a single primitive and ``p<i>`` for the ``i``-th of a
library.  Floats are stored as float64 bits, so the round trip is exact.
Files are written atomically: to a temporary file in the same directory,
flushed and ``fsync``-ed, then moved over the target with ``os.replace``.  A
truncated, corrupt or newer-version file raises
:class:`wbc.errors.FileFormatError` naming the file and the problem.
"""

from __future__ import annotations

import io as _io
import json
import os
import tempfile
import zipfile
from collections.abc import Iterator, Mapping
from pathlib import Path

import numpy as np

from ..errors import FileFormatError, InputError, UnknownNameError, WbcError
from .basis import GaussianBasis
from .promp import ProMP

FORMAT_NAME = "wbc.promp"
FORMAT_VERSION = 1

__all__ = ["FORMAT_NAME", "FORMAT_VERSION", "ProMPLibrary", "load_library", "load_promp", "save_library",
           "save_promp"]


def _arrays_of(p: ProMP, prefix: str) -> dict[str, np.ndarray]:
    return {
        f"{prefix}/n_basis": np.asarray(p.basis.n_basis, dtype=np.int64),
        f"{prefix}/width": np.asarray(p.basis.width, dtype=np.float64),
        f"{prefix}/n_dims": np.asarray(p.n_dims, dtype=np.int64),
        f"{prefix}/duration": np.asarray(p.duration, dtype=np.float64),
        f"{prefix}/mean_w": np.asarray(p.mean_w, dtype=np.float64),
        f"{prefix}/cov_w": np.asarray(p.cov_w, dtype=np.float64),
        f"{prefix}/info": np.asarray(json.dumps(p.info, sort_keys=True)),
    }


def _write_atomic(path: str | os.PathLike, arrays: dict[str, np.ndarray]) -> None:
    path = Path(path)
    buf = _io.BytesIO()
    np.savez(buf, **arrays)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent or ".")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(buf.getvalue())
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def _header(kind: str) -> dict[str, np.ndarray]:
    return {"format": np.asarray(FORMAT_NAME), "version": np.asarray(FORMAT_VERSION, dtype=np.int64),
            "kind": np.asarray(kind)}


def save_promp(p: ProMP, path: str | os.PathLike) -> None:
    """Write one ProMP to ``path`` (format ``wbc.promp`` v1, atomic)."""
    if not isinstance(p, ProMP):
        raise InputError(f"save_promp needs a ProMP, got {type(p).__name__}")
    _write_atomic(path, {**_header("promp"), **_arrays_of(p, "promp")})


def _read(path: str | os.PathLike, kind: str) -> dict[str, np.ndarray]:
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError) as e:
        raise FileFormatError(path, f"not a readable {FORMAT_NAME} archive (truncated or corrupt?): {e}") from e
    if not isinstance(data, dict) or "format" not in data:
        raise FileFormatError(path, f"not a {FORMAT_NAME} file: no 'format' entry")
    if str(data["format"]) != FORMAT_NAME:
        raise FileFormatError(path, f"format is {str(data['format'])!r}, expected {FORMAT_NAME!r}")
    try:
        version = int(data["version"])
    except (KeyError, TypeError, ValueError) as e:
        raise FileFormatError(path, "missing or malformed 'version' entry") from e
    if version > FORMAT_VERSION:
        raise FileFormatError(path, f"format version {version} is newer than this code reads "
                                    f"(≤ {FORMAT_VERSION}); upgrade wbc")
    if version < 1:
        raise FileFormatError(path, f"invalid format version {version}")
    got = str(data.get("kind", ""))
    if got != kind:
        raise FileFormatError(path, f"holds a {got!r}, expected a {kind!r}")
    return data


def _promp_from(path, data: dict[str, np.ndarray], prefix: str) -> ProMP:
    def get(name: str) -> np.ndarray:
        key = f"{prefix}/{name}"
        if key not in data:
            raise FileFormatError(path, f"missing entry {key!r}")
        return data[key]

    try:
        n_basis = int(get("n_basis"))
        width = float(get("width"))
        n_dims = int(get("n_dims"))
        duration = float(get("duration"))
        mean_w = np.array(get("mean_w"), dtype=np.float64)
        cov_w = np.array(get("cov_w"), dtype=np.float64)
        info = json.loads(str(get("info")))
        nw = n_basis * n_dims
        if mean_w.shape != (nw,) or cov_w.shape != (nw, nw):
            raise FileFormatError(path, f"{prefix}: mean_w {mean_w.shape} / cov_w {cov_w.shape} do not match "
                                        f"n_dims={n_dims} × n_basis={n_basis}")
        return ProMP(GaussianBasis(n_basis, width), n_dims, duration, mean_w, cov_w, info)
    except FileFormatError:
        raise
    except (WbcError, TypeError, ValueError, json.JSONDecodeError) as e:
        raise FileFormatError(path, f"{prefix}: invalid content: {e}") from e


def load_promp(path: str | os.PathLike) -> ProMP:
    """Read a ProMP written by :func:`save_promp`."""
    return _promp_from(path, _read(path, "promp"), "promp")


class ProMPLibrary(Mapping[str, ProMP]):
    """A named, ordered collection of ProMPs, saved and loaded as one file."""

    def __init__(self, primitives: Mapping[str, ProMP] | None = None):
        self._p: dict[str, ProMP] = {}
        for name, p in (primitives or {}).items():
            self.add(name, p)

    def add(self, name: str, p: ProMP) -> None:
        if not isinstance(name, str) or not name:
            raise InputError(f"a primitive's name must be a non-empty string, got {name!r}")
        if not isinstance(p, ProMP):
            raise InputError(f"library entry {name!r} must be a ProMP, got {type(p).__name__}")
        self._p[name] = p

    def __getitem__(self, name: str) -> ProMP:
        try:
            return self._p[name]
        except KeyError:
            raise UnknownNameError("primitive", name, self._p) from None

    def __iter__(self) -> Iterator[str]:
        return iter(self._p)

    def __len__(self) -> int:
        return len(self._p)

    def save(self, path: str | os.PathLike) -> None:
        save_library(self, path)

    @classmethod
    def load(cls, path: str | os.PathLike) -> "ProMPLibrary":
        return load_library(path)

    def __repr__(self) -> str:
        return f"ProMPLibrary({list(self._p)})"


def save_library(lib: Mapping[str, ProMP], path: str | os.PathLike) -> None:
    """Write a named library (any mapping name → ProMP) to ``path`` (atomic)."""
    names = list(lib)
    arrays = {**_header("library"), "names": np.asarray(names, dtype=str) if names else np.zeros(0, dtype="<U1")}
    for i, name in enumerate(names):
        if not isinstance(lib[name], ProMP):
            raise InputError(f"library entry {name!r} must be a ProMP, got {type(lib[name]).__name__}")
        arrays.update(_arrays_of(lib[name], f"p{i}"))
    _write_atomic(path, arrays)


def load_library(path: str | os.PathLike) -> ProMPLibrary:
    """Read a library written by :func:`save_library`."""
    data = _read(path, "library")
    if "names" not in data:
        raise FileFormatError(path, "missing entry 'names'")
    names = [str(n) for n in np.atleast_1d(data["names"])]
    if len(set(names)) != len(names):
        raise FileFormatError(path, f"repeated primitive names: {names}")
    return ProMPLibrary({name: _promp_from(path, data, f"p{i}") for i, name in enumerate(names)})
