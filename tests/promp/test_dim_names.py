"""A ProMP's per-dimension names: given to fit, kept by conditioning and retiming, saved exactly, checked on load."""

from __future__ import annotations

import json

import numpy as np
import pytest

from wbc import npzfile
from wbc.errors import FileFormatError, InputError
from wbc.promp import ProMP, ProMPLibrary


def demos(n: int = 6, d: int = 3, seed: int = 0):
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 1, 30)
    return [t] * n, [np.column_stack([rng.normal(j, 0.1) * np.sin(np.pi * t) for j in range(d)]) for _ in range(n)]


def test_names_are_kept_through_fit_condition_retime_and_a_file(tmp_path):
    p = ProMP.fit(*demos(), n_basis=6, dim_names=["x", "y", "z"])
    assert p.dim_names == ("x", "y", "z")
    q = p.condition(0.5, [0.1, 0.2, 0.3], 1e-4).retimed(2.0)
    assert q.dim_names == ("x", "y", "z")
    p.save(tmp_path / "p.npz")
    back = ProMP.load(tmp_path / "p.npz")
    assert back == p and back.dim_names == p.dim_names
    lib = ProMPLibrary({"reach": p})
    lib.save(tmp_path / "lib.npz")
    assert ProMPLibrary.load(tmp_path / "lib.npz")["reach"].dim_names == ("x", "y", "z")


def test_without_names_the_default_is_x0_to_xd_and_the_file_is_unchanged():
    p = ProMP.fit(*demos(d=2), n_basis=5)
    assert p.dim_names == ("x0", "x1")
    assert "dim_names" not in json.loads(str(p.to_entries()["promp/info"]))


@pytest.mark.parametrize("names, match", [
    (["x", "y"], "2 names for 3 dimensions"),
    (["x", "x", "z"], r"repeat: \['x'\]"),
    (["x", "", "z"], "non-empty string"),
    ("xyz", "must be a list of 3 strings"),
    (3, "must be a list of 3 strings"),
    ([1, 2, 3], "non-empty string, got 1"),
])
def test_bad_names_are_refused(names, match):
    with pytest.raises(InputError, match=match):
        ProMP.fit(*demos(), n_basis=5, dim_names=names)


def test_a_file_with_bad_names_is_refused_naming_the_entry(tmp_path):
    p = ProMP.fit(*demos(), n_basis=5, dim_names=["x", "y", "z"])
    entries = p.to_entries()
    info = json.loads(str(entries["promp/info"]))
    info["dim_names"] = ["x", "y"]
    entries["promp/info"] = np.asarray(json.dumps(info))
    npzfile.write(tmp_path / "bad.npz", npzfile.Header("wbc.promp", 1, "promp"), entries)
    with pytest.raises(FileFormatError, match="promp: ProMP info: dim_names has 2 names for 3 dimensions"):
        ProMP.load(tmp_path / "bad.npz")


def test_names_may_come_as_a_numpy_array_of_text():
    p = ProMP.fit(*demos(d=2), n_basis=5, dim_names=np.array(["a", "b"]))
    assert p.dim_names == ("a", "b") and all(type(n) is str for n in p.dim_names)
