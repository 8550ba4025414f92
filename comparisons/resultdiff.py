"""``wbc diff A B``: two runs' figures compared key by key, their timing aside.

The check behind "the same JSON" wherever the docs claim it: a run on Ray against the process pool
(docs/cluster.md), a run before and after a change that must keep every figure (issue 15), a run on
another machine.  ``A`` and ``B`` are two result JSON files, or two directories of them (``wbc compare
all --out DIR``: every ``*.json`` but the ``*.incomplete.json`` markers, paired by file name).

Two values are the same when they are equal and of the same JSON type (``1`` and ``1.0`` differ: the
written files would), NaN equal to NaN (``json`` writes it as ``NaN``), ``-0.0`` not equal to ``0.0``.  The top-level keys in ``ignore``
(default :data:`IGNORED`: ``timing``, the wall and trial seconds, the workers and the executor) are left
out.  Each side also gets a digest, the SHA-256 of its canonical form (sorted keys, the ignored keys
removed), so that a run can be checked against a digest written down from an earlier one without its file.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from wbc.errors import InputError

#: The top-level keys of a result that differ from run to run by design.
IGNORED: tuple[str, ...] = ("timing",)
_MISSING = object()


def load(path: str | Path) -> dict[str, Any]:
    """``{file name: parsed JSON}`` of a result file, or of every result file in a directory
    (``*.incomplete.json`` markers left out).  ``InputError`` for a missing path, an empty directory or a
    file that is not JSON."""
    p = Path(path)
    if p.is_dir():
        files = sorted(f for f in p.glob("*.json") if not f.name.endswith(".incomplete.json"))
        if not files:
            raise InputError(f"{p}: no result JSON in this directory")
    elif p.is_file():
        files = [p]
    else:
        raise InputError(f"{p}: no such file or directory")
    out: dict[str, Any] = {}
    for f in files:
        try:
            out[f.name] = json.loads(f.read_text())
        except (UnicodeDecodeError, json.JSONDecodeError) as e:
            raise InputError(f"{f}: not a JSON file ({e})") from None
        except OSError as e:
            raise InputError(f"{f}: cannot be read ({e.strerror or e})") from None
    return out


def _kind(v: Any) -> str:
    """The JSON type of a parsed value (bool before int: ``True == 1`` in Python)."""
    for t, name in ((bool, "bool"), (int, "int"), (float, "float"), (str, "str"), (list, "list"), (dict, "object")):
        if isinstance(v, t):
            return name
    return "null" if v is None else type(v).__name__


def differences(a: Any, b: Any, path: str = "", ignore: Sequence[str] = IGNORED) -> Iterator[str]:
    """Each place where ``a`` and ``b`` differ, as ``"path: what"`` (``ignore``: top-level keys left out)."""
    ka, kb = _kind(a), _kind(b)
    if ka != kb:
        yield f"{path or '/'}: {ka} {_short(a)} against {kb} {_short(b)}"
    elif ka == "object":
        for k in sorted(set(a) | set(b)):
            if not path and k in ignore:
                continue
            if k not in b:
                yield f"{path}/{k}: only in the first"
            elif k not in a:
                yield f"{path}/{k}: only in the second"
            else:
                yield from differences(a[k], b[k], f"{path}/{k}", ignore)
    elif ka == "list":
        if len(a) != len(b):
            yield f"{path or '/'}: {len(a)} items against {len(b)}"
        else:
            for i, (x, y) in enumerate(zip(a, b)):
                yield from differences(x, y, f"{path}[{i}]", ignore)
    elif ka == "float" and not _same_float(a, b) or ka != "float" and a != b:
        yield f"{path or '/'}: {_short(a)} against {_short(b)}"


def _same_float(a: float, b: float) -> bool:
    """The same written number: equal with the same sign (``-0.0`` is not ``0.0``), or both NaN."""
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return a == b and math.copysign(1.0, a) == math.copysign(1.0, b)


def _short(v: Any) -> str:
    text = json.dumps(v)
    return text if len(text) <= 60 else text[:57] + "..."


def digest(data: Any, ignore: Sequence[str] = IGNORED) -> str:
    """SHA-256 (hex) of the canonical JSON of ``data`` without its top-level ``ignore`` keys."""
    if isinstance(data, dict):
        data = {k: v for k, v in data.items() if k not in ignore}
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest()


def compare(a: str | Path, b: str | Path, ignore: Sequence[str] = IGNORED, show: int = 20) -> tuple[bool, str]:
    """``(same, report)``: whether every result of ``a`` equals ``b``'s (:func:`differences`), and a
    Markdown-free text report, one line per file with its digests and up to ``show`` differences."""
    if Path(a).is_dir() != Path(b).is_dir() and Path(a).exists() and Path(b).exists():
        raise InputError(f"compare a file with a file and a directory with a directory: {a}, {b}")
    da, db = load(a), load(b)
    if Path(a).is_dir():
        pairs = [(n, da.get(n, _MISSING), db.get(n, _MISSING)) for n in sorted(set(da) | set(db))]
    else:
        (na, x), (_, y) = next(iter(da.items())), next(iter(db.items()))
        pairs = [(na, x, y)]
    lines: list[str] = []
    same = True
    for name, x, y in pairs:
        if x is _MISSING or y is _MISSING:
            lines.append(f"{name}: only in {'the first' if y is _MISSING else 'the second'}")
            same = False
            continue
        diffs = list(differences(x, y, ignore=ignore))
        aside = ", ".join(ignore) or "nothing"
        if diffs:
            same = False
            lines.append(f"{name}: {len(diffs)} difference{'s' * (len(diffs) != 1)} ({aside} aside); digests "
                         f"{digest(x, ignore)} {digest(y, ignore)}")
            lines += [f"  {d}" for d in diffs[:show]]
            if len(diffs) > show:
                lines.append(f"  ... and {len(diffs) - show} more")
        else:
            ga, gb = digest(x, ignore), digest(y, ignore)  # equal but where a key order differs: both shown
            lines.append(f"{name}: identical ({aside} aside); digest {ga}" + ("" if ga == gb else f" {gb}"))
    return same, "\n".join(lines)
