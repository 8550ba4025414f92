"""Where a run's files go, and how they are written (see docs/experiments.md, "Where results go").

* Without ``--out``, every run gets a new directory
  ``results/<experiment>/<YYYYmmdd-HHMMSS>/`` (``-2``, ``-3`` … when that
  second is taken; ``all`` for ``wbc compare all``), and
  ``results/<experiment>/latest`` links to the newest one (a symlink; a text
  file ``latest.txt`` naming it where symlinks are not allowed).  Typing the
  same command twice keeps both runs.
* ``--out DIR`` writes into ``DIR``, which must be absent or empty: an
  occupied directory is refused unless ``--overwrite`` is given (then files
  of the same name are replaced and the others left as they are).  The
  same holds for ``--json FILE``.
* The target is checked (created and written to) before anything runs, and
  every file is written atomically: to a temporary name beside it, then
  renamed, so that a reader never sees half a file.

The checks (:func:`out_problem`, :func:`file_problem`) need only the standard
library, so that the command line runs them before its heavy imports.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

#: The default root of the run directories.
RESULTS = Path("results")
_UMASK = os.umask(0)
os.umask(_UMASK)  # read once: files are written with the mode a plain open() would give them


def _probe(directory: Path, what: str) -> str | None:
    """Create ``directory`` if needed and write (then remove) a file in it; what went wrong, or None."""
    try:
        directory.mkdir(parents=True, exist_ok=True)
        fd, name = tempfile.mkstemp(prefix=".probe-", dir=directory)
        os.close(fd)
        os.unlink(name)
    except OSError as e:
        return f"{what} {directory} is not a writable directory: {e.strerror or e}"
    return None


def out_problem(path: str | Path, overwrite: bool = False) -> str | None:
    """What is wrong with ``--out path`` (it must be absent or empty, or ``overwrite``, and writable), or None."""
    out = Path(path)
    if out.exists() and not out.is_dir():
        return f"--out {out} is a file, not a directory"
    if out.is_dir() and not overwrite and any(out.iterdir()):
        return (f"--out {out} already holds files (earlier results?); choose a new directory, "
                "or pass --overwrite to replace the files of the same name")
    return _probe(out, "--out")


def file_problem(path: str | Path, overwrite: bool = False, what: str = "--json") -> str | None:
    """What is wrong with ``--json path`` (it must be absent, or ``overwrite``, in a writable directory), or None."""
    target = Path(path)
    if target.is_dir():
        return f"{what} {target} is a directory, not a file"
    if target.exists() and not overwrite:
        return f"{what} {target} exists; choose a new file, or pass --overwrite to replace it"
    return _probe(target.parent, f"the directory of {what}")


def _refuse(problem: str | None) -> None:
    if problem is not None:
        from wbc.errors import ConfigError

        raise ConfigError(problem)


def prepare_out(path: str | Path, overwrite: bool = False) -> Path:
    """``--out``, checked (:func:`out_problem`; ``ConfigError`` otherwise) and created; returns it as a Path."""
    _refuse(out_problem(path, overwrite))
    return Path(path)


def prepare_file(path: str | Path, overwrite: bool = False, what: str = "--json") -> Path:
    """``--json``, checked (:func:`file_problem`; ``ConfigError`` otherwise); returns it as a Path."""
    _refuse(file_problem(path, overwrite, what))
    return Path(path)


def new_run_dir(name: str, root: str | Path = RESULTS, now: float | None = None) -> Path:
    """A new ``root/name/<YYYYmmdd-HHMMSS>[-k]`` (created, never an existing one), linked as ``root/name/latest``."""
    base = Path(root) / name
    _refuse(_probe(base, "the results directory"))
    stamp = time.strftime("%Y%m%d-%H%M%S", time.localtime(now))
    for k in range(1, 1000):
        run = base / (stamp if k == 1 else f"{stamp}-{k}")
        try:
            run.mkdir()
        except FileExistsError:
            continue
        _link_latest(base, run.name)
        return run
    _refuse(f"{base}: no free run directory for {stamp}")  # pragma: no cover - 999 runs in one second
    raise AssertionError


def _link_latest(base: Path, target: str) -> None:
    """Point ``base/latest`` at ``target`` (replaced atomically), or name it in ``base/latest.txt``."""
    tmp = base / f".latest-{os.getpid()}"
    try:
        if tmp.is_symlink():
            tmp.unlink()
        tmp.symlink_to(target, target_is_directory=True)
        os.replace(tmp, base / "latest")
    except OSError:
        write_atomic(base / "latest.txt", target + "\n")


def latest(name: str, root: str | Path = RESULTS) -> Path | None:
    """The newest run directory of ``name`` (``root/name/latest``), or None."""
    base = Path(root) / name
    if (base / "latest").is_dir():
        return (base / "latest").resolve()
    if (base / "latest.txt").is_file():
        return base / (base / "latest.txt").read_text().strip()
    return None


def write_atomic(path: str | Path, data: str | bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same directory, renamed over it."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, 0o666 & ~_UMASK)
        with os.fdopen(fd, "wb") as f:
            f.write(data.encode() if isinstance(data, str) else data)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
