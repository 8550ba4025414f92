"""Files of ProMPs and of named libraries of ProMPs: format ``wbc.promp``.

Version 1, an ``.npz`` archive with the common header of :mod:`wbc.npzfile`
(``format`` = ``"wbc.promp"``, ``version`` = 1, ``kind``) and these entries:

==========================  ====================================================
``kind``                    ``"promp"`` (one primitive) or ``"library"``
``names``                   (library only) 1-D text, the primitives' names, in order
``<p>/n_basis``             int >= 2, basis functions per dimension
``<p>/width``               float > 0, basis width (centre spacings)
``<p>/n_dims``              int >= 1, ``d``
``<p>/duration``            float > 0, nominal duration in seconds
``<p>/mean_w``              (d n,) float64, the weight mean of Eq. 1
``<p>/cov_w``               (d n, d n) float64, the weight covariance of Eq. 1
``<p>/info``                JSON text (an object): provenance (demonstrations, prior, via-points);
                            its optional key ``dim_names`` (a list of ``d`` distinct
                            non-empty strings) names the dimensions (``ProMP.dim_names``)
==========================  ====================================================

``<p>`` is ``promp`` for a single primitive and ``p<i>`` for the ``i``-th of a
library.  A ProMP writes and reads its own entries (:meth:`ProMP.to_entries`,
:meth:`ProMP.from_entries`, :meth:`ProMP.save`, :meth:`ProMP.load`); this
module adds the library and the function forms.  Floats are stored as float64
bits, so the round trip is exact.  Writes are atomic, and a missing,
truncated, corrupt, wrong-kind or newer-version file raises
:class:`wbc.errors.FileFormatError` naming the file and the problem
(docs/files.md).
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Mapping

import numpy as np

from .. import npzfile
from ..errors import InputError, UnknownNameError
from .promp import FORMAT_NAME, FORMAT_VERSION, ProMP

__all__ = ["FORMAT_NAME", "FORMAT_VERSION", "ProMPLibrary", "load_library", "load_promp", "save_library",
           "save_promp"]


def save_promp(p: ProMP, path: str | os.PathLike) -> None:
    """Write one ProMP to ``path`` (kind ``promp``, atomic); the same as ``p.save(path)``."""
    if not isinstance(p, ProMP):
        raise InputError(f"save_promp needs a ProMP, got {type(p).__name__}")
    p.save(path)


def load_promp(path: str | os.PathLike) -> ProMP:
    """Read a ProMP written by :func:`save_promp`; the same as ``ProMP.load(path)``."""
    return ProMP.load(path)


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
    """Write a named library (any mapping name → ProMP) to ``path`` (kind ``library``, atomic)."""
    names = list(lib)
    entries = {"names": np.asarray(names, dtype=str) if names else np.zeros(0, dtype="<U1")}
    for i, name in enumerate(names):
        if not isinstance(name, str) or not name:
            raise InputError(f"a primitive's name must be a non-empty string, got {name!r}")
        if not isinstance(lib[name], ProMP):
            raise InputError(f"library entry {name!r} must be a ProMP, got {type(lib[name]).__name__}")
        entries.update(lib[name].to_entries(f"p{i}"))
    npzfile.write(path, npzfile.Header(FORMAT_NAME, FORMAT_VERSION, "library"), entries)


def load_library(path: str | os.PathLike) -> ProMPLibrary:
    """Read a library written by :func:`save_library`."""
    archive = npzfile.read(path, FORMAT_NAME, FORMAT_VERSION, "library")
    names = archive.texts("names")
    if len(set(names)) != len(names):
        raise archive.error(f"entry 'names' repeats a name: {names}")
    if "" in names:
        raise archive.error("entry 'names' holds an empty name")
    return ProMPLibrary({name: ProMP.from_entries(archive, f"p{i}") for i, name in enumerate(names)})
