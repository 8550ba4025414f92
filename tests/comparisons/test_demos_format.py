"""The demonstration file format (probprio-demos v1): round trips, old files, every defect named."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from comparisons.demos.format import DemoSet, load_demos, save_demos
from wbc.errors import FileFormatError, InputError


def _demos() -> DemoSet:
    rng = np.random.default_rng(3)
    ts = [np.linspace(0.0, 1.0, 5), np.linspace(0.0, 1.3, 7)]
    return DemoSet("reach", ts, {"q": [rng.normal(size=(5, 2)), rng.normal(size=(7, 2))],
                                 "ee": [rng.normal(size=(5, 3)), rng.normal(size=(7, 3))]},
                   {"generator": "test", "seed": 3})


def _same(a: DemoSet, b: DemoSet) -> None:
    assert a.name == b.name and a.meta == b.meta and list(a.channels) == list(b.channels)
    for x, y in zip(a.times, b.times):
        assert x.tobytes() == y.tobytes()
    for ch in a.channels:
        for x, y in zip(a.channels[ch], b.channels[ch]):
            assert x.shape == y.shape and x.tobytes() == y.tobytes()


def test_round_trip_is_exact_to_the_bit(tmp_path):
    d = _demos()
    save_demos(d, tmp_path / "d.npz")
    back = load_demos(tmp_path / "d.npz")
    _same(DemoSet(d.name, d.times, {ch: d.channels[ch] for ch in sorted(d.channels)}, d.meta), back)
    with np.load(tmp_path / "d.npz", allow_pickle=False) as z:
        assert str(z["format"]) == "probprio-demos" and int(z["version"]) == 1 and str(z["kind"]) == "demos"
        assert int(z["count"]) == 2 and json.loads(str(z["channels"])) == ["ee", "q"]


def test_an_empty_set_round_trips(tmp_path):
    save_demos(DemoSet("none", [], {}), tmp_path / "e.npz")
    assert len(load_demos(tmp_path / "e.npz")) == 0


def _old_writer(d: DemoSet, path) -> None:
    """The layout of the first writer: no 'kind' entry, np.savez."""
    arrays = {"format": np.array("probprio-demos"), "version": np.array(1), "name": np.array(d.name),
              "meta": np.array(json.dumps(d.meta)), "channels": np.array(json.dumps(sorted(d.channels))),
              "count": np.array(len(d))}
    for i, t in enumerate(d.times):
        arrays[f"demo{i}/t"] = np.asarray(t, dtype=float)
        for ch, arrs in d.channels.items():
            arrays[f"demo{i}/{ch}"] = np.asarray(arrs[i], dtype=float)
    np.savez(path, **arrays)


def test_files_of_the_first_writer_still_load(tmp_path):
    d = _demos()
    _old_writer(d, tmp_path / "old.npz")
    _same(DemoSet(d.name, d.times, {ch: d.channels[ch] for ch in sorted(d.channels)}, d.meta),
          load_demos(tmp_path / "old.npz"))


def _rewrite(path, **changes):
    with np.load(path, allow_pickle=False) as z:
        entries = {k: z[k] for k in z.files}
    entries.update(changes)
    np.savez(path, **{k: v for k, v in entries.items() if v is not None})


@pytest.mark.parametrize("change, message", [
    ({"version": None}, "has no 'version' entry"),
    ({"version": np.array(1.5)}, "entry 'version' must be an integer"),
    ({"version": np.array("1")}, "entry 'version' must be an integer"),
    ({"version": np.array(0)}, "entry 'version' is 0"),
    ({"version": np.array(-1)}, "entry 'version' is -1"),
    ({"version": np.array(2)}, "format version 2 is newer"),
    ({"format": np.array("wbc.promp")}, "format is 'wbc.promp'"),
    ({"kind": np.array("promp")}, "holds a 'promp', expected a 'demos'"),
    ({"count": np.array(-1)}, "entry 'count' is -1, must be >= 0"),
    ({"count": np.array(1.5)}, "entry 'count' must be an integer"),
    ({"count": np.array(3)}, "missing entry 'demo2/t'"),
    ({"count": np.array(1)}, "not demonstrations 0..0"),
    ({"count": None}, "missing entry 'count'"),
    ({"demo1/q": None}, "missing entry 'demo1/q'"),
    ({"demo0/q": np.full((5, 2), np.nan)}, "entry 'demo0/q' holds NaN or inf"),
    ({"demo1/ee": np.full((7, 3), np.inf)}, "entry 'demo1/ee' holds NaN or inf"),
    ({"demo1/t": np.array([0, 0.2, np.inf, 0.5, 0.6, 0.7, 0.8])}, "entry 'demo1/t' holds NaN or inf"),
    ({"demo1/t": np.array([0, 0.2, 0.4, 0.3, 0.6, 0.7, 0.8])}, "entry 'demo1/t' is not strictly increasing"),
    ({"demo1/t": np.array([0, 0.2, 0.2, 0.3, 0.6, 0.7, 0.8])}, "entry 'demo1/t' is not strictly increasing"),
    ({"demo0/t": np.zeros((5, 1))}, "entry 'demo0/t' has shape \\(5, 1\\)"),
    ({"demo0/q": np.ones((4, 2))}, "entry 'demo0/q' has shape \\(4, 2\\), expected \\(5, any\\)"),
    ({"demo0/q": np.ones(5)}, "entry 'demo0/q' has shape \\(5,\\)"),
    ({"meta": np.array("{bad")}, "entry 'meta' is not valid JSON"),
    ({"meta": np.array("[]")}, "entry 'meta' must hold a JSON dict"),
    ({"channels": np.array("[q")}, "entry 'channels' is not valid JSON"),
    ({"channels": np.array('["q", 3]')}, "entry 'channels': channel names must be"),
    ({"name": np.array(3)}, "entry 'name' must be text"),
])
def test_load_refuses_a_bad_file_naming_the_file_and_the_entry(tmp_path, change, message):
    path = tmp_path / "d.npz"
    save_demos(_demos(), path)
    _rewrite(path, **change)
    with pytest.raises(FileFormatError, match="d.npz: .*" + message):
        load_demos(path)


def test_unreadable_files_are_file_format_errors(tmp_path):
    with pytest.raises(FileFormatError, match="no such file"):
        load_demos(tmp_path / "missing.npz")
    path = tmp_path / "t.npz"
    save_demos(_demos(), path)
    raw = path.read_bytes()
    path.write_bytes(raw[: len(raw) // 2])
    with pytest.raises(FileFormatError, match="t.npz: is not an .npz archive"):
        load_demos(path)


def test_save_is_atomic(tmp_path, monkeypatch):
    path = tmp_path / "d.npz"
    save_demos(_demos(), path)
    before = path.read_bytes()

    def boom(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError, match="disk full"):
        save_demos(_demos().subset([0]), path)
    assert path.read_bytes() == before and os.listdir(tmp_path) == ["d.npz"]


def test_save_refuses_metadata_that_json_cannot_hold(tmp_path):
    d = _demos()
    d.meta["array"] = np.zeros(2)
    with pytest.raises(InputError, match="meta must be JSON-serialisable"):
        save_demos(d, tmp_path / "d.npz")
    assert os.listdir(tmp_path) == []


T = np.array([0.0, 0.5, 1.0])


@pytest.mark.parametrize("times, channels, message", [
    ([np.array([0.0, 1.0, 0.5])], {"q": [np.zeros((3, 1))]}, "times\\[0\\] is not strictly increasing"),
    ([np.array([0.0, 0.0, 0.5])], {"q": [np.zeros((3, 1))]}, "times\\[0\\] is not strictly increasing"),
    ([np.array([0.0, np.nan, 1.0])], {"q": [np.zeros((3, 1))]}, "times\\[0\\] holds NaN"),
    ([T[None]], {"q": [np.zeros((3, 1))]}, "times\\[0\\] must be a 1-D array"),
    ([np.zeros(0)], {}, "times\\[0\\] has no samples"),
    ([T], {"q": [np.full((3, 1), np.inf)]}, "demo 0 channel 'q' holds NaN or inf"),
    ([T], {"q": [np.zeros(3)]}, "demo 0 channel 'q' must be a 2-D array"),
    ([T], {"q": [np.zeros((2, 1))]}, "demo 0 channel 'q' has 2 samples, times 3"),
    ([T], {"q": []}, "channel 'q' has 0 demos, times has 1"),
    ([T], {"t": [np.zeros((3, 1))]}, "'t' is the times' entry"),
    ([T], {"a/b": [np.zeros((3, 1))]}, "without '/'"),
    ([T], {"q": [np.array([["a"], ["b"], ["c"]])]}, "must be an array of numbers"),
])
def test_a_demo_set_built_in_memory_is_checked(times, channels, message):
    with pytest.raises(InputError, match="demo set 'x': .*" + message):
        DemoSet("x", times, channels)


def test_a_demo_set_keeps_float_arrays_without_copying():
    t, q = np.linspace(0, 1, 4), np.ones((4, 2))
    d = DemoSet("x", [t], {"q": [q]})
    assert d.times[0] is t and d.channels["q"][0] is q
    d = DemoSet("x", [[0, 1, 2]], {"q": [[[1], [2], [3]]]})
    assert d.times[0].dtype == np.float64 and d.channels["q"][0].shape == (3, 1)
