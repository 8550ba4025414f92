"""ProMP files (format wbc.promp v1): exact round trips, files of the old writer, every defect a FileFormatError."""

import ast
import json
import os
import stat
import zipfile
from pathlib import Path

import numpy as np
import pytest

from wbc.errors import FileFormatError, UnknownNameError
import wbc.promp.promp
from wbc.promp import ProMP, ProMPLibrary, load_library, load_promp, save_library
from wbc.promp.io import FORMAT_VERSION

from ._data import correlated_promp, via_promp


@pytest.fixture(scope="module")
def p():
    return correlated_promp()


def test_exact_round_trip(tmp_path, p):
    q = via_promp(p)
    for obj in (p, q, p.retimed(2.5)):
        path = tmp_path / "prim.npz"
        obj.save(path)
        r = ProMP.load(path)
        assert r == obj
        assert np.array_equal(r.mean_w, obj.mean_w) and np.array_equal(r.cov_w, obj.cov_w)
        assert r.duration == obj.duration and r.basis == obj.basis
        assert r.info == json.loads(json.dumps(obj.info))
        np.testing.assert_array_equal(r.cov(0.7), obj.cov(0.7))


def test_no_pickle_and_documented_keys(tmp_path, p):
    path = tmp_path / "x.promp"
    p.save(path)  # any suffix; the format is in the content
    with np.load(path, allow_pickle=False) as z:
        assert str(z["format"]) == "wbc.promp" and int(z["version"]) == FORMAT_VERSION
        assert {"promp/mean_w", "promp/cov_w", "promp/n_basis", "promp/duration"} <= set(z.files)
    assert not any(n.startswith(".x.promp") for n in os.listdir(tmp_path))  # no temp file left


def test_library_round_trip(tmp_path, p):
    lib = ProMPLibrary({"reach": p, "reach_via": via_promp(p)})
    path = tmp_path / "lib.npz"
    lib.save(path)
    back = load_library(path)
    assert list(back) == ["reach", "reach_via"]
    assert back["reach"] == p and back["reach_via"] == lib["reach_via"]
    with pytest.raises(UnknownNameError, match="reach"):
        back["grasp"]
    with pytest.raises(FileFormatError, match="expected a 'promp'"):
        ProMP.load(path)


def test_truncated_file(tmp_path, p):
    path = tmp_path / "t.npz"
    p.save(path)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(FileFormatError) as e:
        ProMP.load(path)
    assert str(path) in str(e.value) and "truncated or corrupt" in str(e.value)


def test_corrupt_file(tmp_path):
    path = tmp_path / "c.npz"
    path.write_bytes(b"this is not a zip archive at all" * 10)
    with pytest.raises(FileFormatError, match=str(path)):
        ProMP.load(path)


def _rewrite(src, dst, **changes):
    with np.load(src, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    arrays.update(changes)
    for k, v in list(arrays.items()):
        if v is None:
            del arrays[k]
    np.savez(dst, **arrays)


def _old_writer_arrays(p: ProMP, prefix: str) -> dict:
    """The entries exactly as the first writer of wbc.promp v1 laid them out (np.savez)."""
    return {
        f"{prefix}/n_basis": np.asarray(p.basis.n_basis, dtype=np.int64),
        f"{prefix}/width": np.asarray(p.basis.width, dtype=np.float64),
        f"{prefix}/n_dims": np.asarray(p.n_dims, dtype=np.int64),
        f"{prefix}/duration": np.asarray(p.duration, dtype=np.float64),
        f"{prefix}/mean_w": np.asarray(p.mean_w, dtype=np.float64),
        f"{prefix}/cov_w": np.asarray(p.cov_w, dtype=np.float64),
        f"{prefix}/info": np.asarray(json.dumps(p.info, sort_keys=True)),
    }


def _old_header(kind: str) -> dict:
    return {"format": np.asarray("wbc.promp"), "version": np.asarray(1, dtype=np.int64), "kind": np.asarray(kind)}


def test_files_of_the_first_writer_still_load_to_the_bit(tmp_path, p):
    q = via_promp(p)
    old = tmp_path / "old.npz"
    np.savez(old, **_old_header("promp"), **_old_writer_arrays(q, "promp"))
    r = ProMP.load(old)
    assert r == q and r.mean_w.tobytes() == q.mean_w.tobytes() and r.cov_w.tobytes() == q.cov_w.tobytes()
    lib = tmp_path / "oldlib.npz"
    np.savez(lib, **_old_header("library"), names=np.asarray(["a", "b"], dtype=str),
             **_old_writer_arrays(p, "p0"), **_old_writer_arrays(q, "p1"))
    back = load_library(lib)
    assert list(back) == ["a", "b"] and back["a"] == p and back["b"] == q


def test_an_empty_library_round_trips(tmp_path):
    save_library({}, tmp_path / "e.npz")
    assert len(load_library(tmp_path / "e.npz")) == 0


def test_a_missing_file_is_a_file_format_error(tmp_path):
    for load in (load_promp, ProMP.load, load_library):
        with pytest.raises(FileFormatError, match="nope.npz: no such file"):
            load(tmp_path / "nope.npz")
    with pytest.raises(FileFormatError, match="is a directory"):
        ProMP.load(tmp_path)


def test_future_version_and_bad_content(tmp_path, p):
    src = tmp_path / "ok.npz"
    p.save(src)
    fut = tmp_path / "future.npz"
    _rewrite(src, fut, version=np.asarray(FORMAT_VERSION + 1))
    with pytest.raises(FileFormatError, match="newer"):
        ProMP.load(fut)
    for bad in (np.asarray(0), np.asarray(-3), np.asarray(1.0), np.asarray(True), np.asarray("1")):
        _rewrite(src, fut, version=bad)
        with pytest.raises(FileFormatError, match="'version'"):
            ProMP.load(fut)
    other = tmp_path / "other.npz"
    _rewrite(src, other, format=np.asarray("something.else"))
    with pytest.raises(FileFormatError, match="format is"):
        ProMP.load(other)
    miss = tmp_path / "miss.npz"
    _rewrite(src, miss, **{"promp/cov_w": None})
    with pytest.raises(FileFormatError, match="missing entry 'promp/cov_w'"):
        ProMP.load(miss)
    shape = tmp_path / "shape.npz"
    _rewrite(src, shape, **{"promp/mean_w": np.zeros(3)})
    with pytest.raises(FileFormatError, match="'promp/mean_w' has shape \\(3,\\), expected \\(45,\\)"):
        ProMP.load(shape)
    nonpsd = tmp_path / "nonpsd.npz"
    n = p.n_weights
    _rewrite(src, nonpsd, **{"promp/cov_w": -np.eye(n)})
    with pytest.raises(FileFormatError, match="positive semi-definite"):
        ProMP.load(nonpsd)
    nan = tmp_path / "nan.npz"
    _rewrite(src, nan, **{"promp/mean_w": np.full(n, np.nan)})
    with pytest.raises(FileFormatError, match="'promp/mean_w' holds NaN"):
        ProMP.load(nan)
    for entry, value, message in [("n_basis", np.asarray(1), ">= 2"), ("duration", np.asarray(-1.0), "> 0"),
                                  ("width", np.asarray(np.inf), "finite"), ("n_dims", np.asarray(3.0), "integer"),
                                  ("info", np.asarray("{oops"), "not valid JSON"),
                                  ("info", np.asarray("[1]"), "JSON dict")]:
        _rewrite(src, nan, **{f"promp/{entry}": value})
        with pytest.raises(FileFormatError, match=f"'promp/{entry}'.*{message}"):
            ProMP.load(nan)
    pick = tmp_path / "pickle.npz"
    _rewrite(src, pick, **{"promp/info": np.array([{"a": 1}], dtype=object)})
    with pytest.raises(FileFormatError, match="'promp/info' cannot be read"):
        ProMP.load(pick)


def test_library_names_are_checked(tmp_path, p):
    src = tmp_path / "lib.npz"
    ProMPLibrary({"a": p, "b": p}).save(src)
    bad = tmp_path / "bad.npz"
    _rewrite(src, bad, names=np.asarray(["a", "a"]))
    with pytest.raises(FileFormatError, match="repeats"):
        load_library(bad)
    _rewrite(src, bad, names=np.asarray(["a", "b", "c"]))
    with pytest.raises(FileFormatError, match="missing entry 'p2/"):
        load_library(bad)
    _rewrite(src, bad, names=np.asarray(3))
    with pytest.raises(FileFormatError, match="'names' must be a 1-D array of text"):
        load_library(bad)


def test_promp_does_not_import_its_io_module():
    """ProMP.save / ProMP.load work on wbc.npzfile directly: io.py imports promp.py, never the reverse."""
    tree = ast.parse(Path(wbc.promp.promp.__file__).read_text())
    imported = [(node.module or "") for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)]
    imported += [a.name for node in ast.walk(tree) if isinstance(node, ast.Import) for a in node.names]
    assert not [m for m in imported if m in ("io", "wbc.promp.io") or m.endswith("promp.io")], imported


def test_a_new_file_gets_the_usual_permissions(tmp_path, p):
    old = os.umask(0o022)
    try:
        p.save(tmp_path / "p.npz")
    finally:
        os.umask(old)
    assert stat.S_IMODE(os.stat(tmp_path / "p.npz").st_mode) == 0o644


def test_write_is_atomic(tmp_path, p, monkeypatch):
    """A failure while writing leaves the previous file intact and no temp file."""
    path = tmp_path / "a.npz"
    p.save(path)
    before = path.read_bytes()

    def boom(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError, match="disk full"):
        via_promp(p).save(path)
    assert path.read_bytes() == before
    assert os.listdir(tmp_path) == ["a.npz"]
    assert zipfile.is_zipfile(path)
