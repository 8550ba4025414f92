import json
import os
import zipfile

import numpy as np
import pytest

from wbc.errors import FileFormatError, UnknownNameError
from wbc.promp import ProMP, ProMPLibrary, load_library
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


def test_future_version_and_bad_content(tmp_path, p):
    src = tmp_path / "ok.npz"
    p.save(src)
    fut = tmp_path / "future.npz"
    _rewrite(src, fut, version=np.asarray(FORMAT_VERSION + 1))
    with pytest.raises(FileFormatError, match="newer"):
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
    with pytest.raises(FileFormatError, match="do not match"):
        ProMP.load(shape)
    nonpsd = tmp_path / "nonpsd.npz"
    n = p.n_weights
    _rewrite(src, nonpsd, **{"promp/cov_w": -np.eye(n)})
    with pytest.raises(FileFormatError, match="positive semi-definite"):
        ProMP.load(nonpsd)
    pick = tmp_path / "pickle.npz"
    _rewrite(src, pick, **{"promp/info": np.array([{"a": 1}], dtype=object)})
    with pytest.raises(FileFormatError):
        ProMP.load(pick)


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
