"""Versioned ``.npz`` files: atomic writes, checked reads, typed entries.

The project's three file formats — ProMPs (:mod:`wbc.promp.io`), recorded
rollouts (:mod:`wbc.recorder`) and demonstration sets
(:mod:`comparisons.demos.format`) — are NumPy ``.npz`` archives: a zip whose
members are ``<entry>.npy`` arrays.  Each starts with the same header of three
entries (see docs/files.md):

=============  =======================================================
``format``     0-d text, the format's name (e.g. ``"wbc.promp"``)
``version``    0-d integer >= 1, the layout's version within the format
``kind``       0-d text, what the file holds (e.g. ``"promp"``, ``"library"``)
=============  =======================================================

Writing (:func:`write`) goes to a temporary file in the target's directory
(created with the process's umask, like any new file), is flushed and
``fsync``-ed, and is moved over the target with :func:`os.replace`: a reader
sees the previous file or the new one, never a mixture; a failure removes the
temporary file and leaves the previous file untouched.  Errors of the
operating system while writing (disk full, no such directory) propagate as the
:class:`OSError` it raised.

Reading (:func:`read`, or :func:`open_archive` and
:meth:`Archive.check_header`) loads every member with ``allow_pickle=False``
and turns every failure — a missing file, a directory, no permission, a
truncated or corrupt zip, a bad zlib stream, a member that is not an array, a
malformed or foreign header, a version < 1 or newer than the reader — into
:class:`wbc.errors.FileFormatError` naming the file and what is wrong.  The
typed getters of :class:`Archive` (:meth:`~Archive.integer`,
:meth:`~Archive.number`, :meth:`~Archive.text`, :meth:`~Archive.json`,
:meth:`~Archive.floats`) do the same for the content, naming the entry.
Float arrays are stored as their float64 bits: a round trip is exact.
"""

from __future__ import annotations

import io
import json
import os
import secrets
import zipfile
from collections.abc import Mapping, Sequence
from contextlib import suppress
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.lib import format as npy

from .errors import FileFormatError, InputError, reading_file

#: The entries of the common header, in the order they are written.
HEADER_ENTRIES = ("format", "version", "kind")

__all__ = ["HEADER_ENTRIES", "Archive", "Header", "open_archive", "read", "write"]


@dataclass(frozen=True)
class Header:
    """The common header: format name, integer version (>= 1), kind of content."""

    format: str
    version: int
    kind: str

    def __post_init__(self) -> None:
        for name in ("format", "kind"):
            value = getattr(self, name)
            if not isinstance(value, str) or not value:
                raise InputError(f"file header: {name} must be a non-empty string, got {value!r}")
        if not isinstance(self.version, (int, np.integer)) or isinstance(self.version, bool) or self.version < 1:
            raise InputError(f"file header: version must be an integer >= 1, got {self.version!r}")

    def entries(self) -> dict[str, np.ndarray]:
        return {"format": np.asarray(self.format), "version": np.asarray(self.version, dtype=np.int64),
                "kind": np.asarray(self.kind)}


def _as_path(path: str | os.PathLike) -> Path:
    if not isinstance(path, (str, os.PathLike)):
        raise InputError(f"a file path must be a str or os.PathLike, got {type(path).__name__}")
    return Path(path)


# ----------------------------------------------------------------------- writing
def write(path: str | os.PathLike, header: Header, entries: Mapping[str, Any], *, compress: bool = False) -> Path:
    """Write ``header`` and ``entries`` to ``path`` as an ``.npz`` archive, atomically.

    ``entries`` maps names (non-empty strings, not a header entry's) to
    array-likes of numbers, booleans or text; nothing is pickled (an object
    array raises :class:`~wbc.errors.InputError`).  ``compress`` deflates the
    members.  Returns ``path`` as a :class:`~pathlib.Path`.
    """
    p = _as_path(path)
    if p.name in ("", ".", ".."):
        raise InputError(f"{p}: a file to write needs a file name")
    arrays = header.entries()
    for name, value in entries.items():
        if not isinstance(name, str) or not name:
            raise InputError(f"{p}: entry names must be non-empty strings, got {name!r}")
        if name in arrays:
            raise InputError(f"{p}: entry name {name!r} is reserved for the file header")
        a = np.asarray(value)
        if a.dtype.hasobject:
            raise InputError(f"{p}: entry {name!r} is an object array ({type(value).__name__}); "
                             f"only numbers, booleans and text are stored (no pickle)")
        arrays[name] = a
    method = zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED
    tmp = p.with_name(f".{p.name}.{secrets.token_hex(6)}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0), 0o666)
    try:
        with os.fdopen(fd, "wb") as f:
            with zipfile.ZipFile(f, "w", compression=method, allowZip64=True) as zf:
                for name, a in arrays.items():
                    with zf.open(f"{name}.npy", "w", force_zip64=True) as member:
                        npy.write_array(member, a, allow_pickle=False)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, p)
    except BaseException:
        with suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    _fsync_directory(p.parent)
    return p


def _fsync_directory(directory: Path) -> None:
    """Make the rename durable (POSIX); some file systems refuse ``fsync`` on a directory."""
    if os.name != "posix":
        return
    with suppress(OSError):
        fd = os.open(directory, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


# ----------------------------------------------------------------------- reading
def open_archive(path: str | os.PathLike) -> "Archive":
    """Every entry of the ``.npz`` archive at ``path``, unchecked header (see :func:`read`)."""
    p = _as_path(path)
    with reading_file(p), open(p, "rb") as f:
        raw = f.read()
    try:
        zf = zipfile.ZipFile(io.BytesIO(raw))
    except zipfile.BadZipFile as e:
        raise FileFormatError(p, f"is not an .npz archive (truncated or corrupt?): {e}") from e
    entries: dict[str, np.ndarray] = {}
    with zf:
        for info in zf.infolist():
            name = info.filename
            if not name.endswith(".npy"):
                raise FileFormatError(p, f"member {name!r} is not an .npy array")
            name = name[: -len(".npy")]
            # Any exception here is a defect of the file: a bad CRC or zip structure
            # (BadZipFile), a bad deflate stream (zlib.error), a short member
            # (EOFError), an .npy header that is malformed or asks for pickle
            # (ValueError), an unsupported compression or an encryption
            # (NotImplementedError, RuntimeError), an absurd shape (MemoryError).
            try:
                entries[name] = npy.read_array(io.BytesIO(zf.read(info)), allow_pickle=False)
            except Exception as e:  # noqa: BLE001 - every defect becomes a FileFormatError
                raise FileFormatError(p, f"entry {name!r} cannot be read (truncated or corrupt?): "
                                         f"{type(e).__name__}: {e}") from e
    return Archive(p, entries)


def read(path: str | os.PathLike, format: str, version: int, kind: str, *, kind_required: bool = True) -> "Archive":
    """Open ``path`` and check its header: format ``format``, version in ``1..version``, kind ``kind``
    (see :meth:`Archive.check_header`)."""
    archive = open_archive(path)
    archive.check_header(format, version, kind, kind_required=kind_required)
    return archive


def _describe(a: np.ndarray) -> str:
    return f"a {a.dtype} array of shape {a.shape}"


class Archive:
    """The entries of one ``.npz`` file and checked, typed access to them.

    Every getter raises :class:`~wbc.errors.FileFormatError` naming the file
    and the entry when the entry is missing or not what it should be.
    """

    def __init__(self, path: Path, entries: dict[str, np.ndarray]):
        self.path = path
        self.entries = entries
        self.header: Header | None = None

    def __contains__(self, name: object) -> bool:
        return name in self.entries

    @property
    def names(self) -> tuple[str, ...]:
        """Entry names in the order they are stored."""
        return tuple(self.entries)

    def error(self, problem: str) -> FileFormatError:
        """A :class:`~wbc.errors.FileFormatError` about this file (to raise)."""
        return FileFormatError(self.path, problem)

    # ----------------------------------------------------------------- header
    def check_header(self, format: str, version: int, kind: str, *, kind_required: bool = True) -> Header:
        """Check the common header against a reader of ``format`` up to ``version`` expecting ``kind``.

        ``kind_required=False`` accepts a file without a ``kind`` entry (as
        ``kind``): layouts written before the common header had none.
        """
        if "format" not in self:
            raise self.error(f"not a {format!r} file: it has no 'format' entry")
        got = self.text("format")
        if got != format:
            raise self.error(f"format is {got!r}, expected {format!r}")
        if "version" not in self:
            raise self.error("has no 'version' entry")
        v = self.integer("version")
        if v < 1:
            raise self.error(f"entry 'version' is {v}; format versions start at 1")
        if v > version:
            raise self.error(f"format version {v} is newer than this code reads (<= {version}); "
                             f"upgrade probprio-wbc")
        if "kind" in self or kind_required:
            got_kind = self.text("kind")
            if got_kind != kind:
                raise self.error(f"holds a {got_kind!r}, expected a {kind!r}")
        self.header = Header(format, v, kind)
        return self.header

    # ---------------------------------------------------------------- entries
    def array(self, name: str) -> np.ndarray:
        """The entry ``name`` as stored."""
        try:
            return self.entries[name]
        except KeyError:
            raise self.error(f"missing entry {name!r}") from None

    def _scalar(self, name: str, kinds: str, what: str) -> np.ndarray:
        a = self.array(name)
        if a.ndim != 0 or a.dtype.kind not in kinds:
            raise self.error(f"entry {name!r} must be {what}, got {_describe(a)}")
        return a

    def integer(self, name: str, *, minimum: int | None = None) -> int:
        """A 0-d integer entry (booleans and floats are refused), at least ``minimum``."""
        value = int(self._scalar(name, "iu", "an integer"))
        if minimum is not None and value < minimum:
            raise self.error(f"entry {name!r} is {value}, must be >= {minimum}")
        return value

    def number(self, name: str, *, positive: bool = False) -> float:
        """A 0-d finite real entry (integer or float), ``> 0`` if ``positive``."""
        value = float(self._scalar(name, "iuf", "a number"))
        if not np.isfinite(value):
            raise self.error(f"entry {name!r} is {value}, must be finite")
        if positive and not value > 0:
            raise self.error(f"entry {name!r} is {value}, must be > 0")
        return value

    def text(self, name: str) -> str:
        """A 0-d text entry."""
        return str(self._scalar(name, "U", "text"))

    def texts(self, name: str) -> list[str]:
        """A 1-D text entry as a list of strings."""
        a = self.array(name)
        if a.ndim != 1 or (a.dtype.kind != "U" and a.size):
            raise self.error(f"entry {name!r} must be a 1-D array of text, got {_describe(a)}")
        return [str(s) for s in a]

    def json(self, name: str, expect: type | None = None) -> Any:
        """A 0-d text entry parsed as JSON; ``expect`` (e.g. ``dict``) is the type the value must have."""
        try:
            value = json.loads(self.text(name))
        except json.JSONDecodeError as e:
            raise self.error(f"entry {name!r} is not valid JSON: {e}") from None
        if expect is not None and not isinstance(value, expect):
            raise self.error(f"entry {name!r} must hold a JSON {expect.__name__}, got {type(value).__name__}")
        return value

    def floats(self, name: str, shape: Sequence[int | None]) -> np.ndarray:
        """A finite real array of ``shape`` (``None``: any length on that axis), as float64."""
        a = self.array(name)
        want = tuple(shape)
        if a.dtype.kind not in "iuf":
            raise self.error(f"entry {name!r} must be an array of real numbers, got {_describe(a)}")
        if a.ndim != len(want) or any(w is not None and s != w for s, w in zip(a.shape, want)):
            expected = "(" + ", ".join("any" if w is None else str(w) for w in want) + ("," if len(want) == 1 else "") + ")"
            raise self.error(f"entry {name!r} has shape {a.shape}, expected {expected}")
        a = a.astype(np.float64, copy=False)
        if not np.isfinite(a).all():
            first = tuple(int(i) for i in np.argwhere(~np.isfinite(a))[0])
            raise self.error(f"entry {name!r} holds NaN or inf (first at index {first})")
        return a
