"""The rollout recorder: stacking, validation, an exact .npz round trip without pickle, old files, bad files."""

from __future__ import annotations

import json
import os
import zipfile
import zlib

import numpy as np
import pytest

import robots
from wbc.errors import FileFormatError, InputError, ShapeError
from wbc.recorder import FORMAT_VERSION, Recorder


def _rollout(n=20, nv=7):
    rng = np.random.default_rng(0)
    rec = Recorder(meta={"robot": "planar7", "solver": "bayes", "dt": 1e-3})
    for k in range(n):
        rec.append(
            t=k * 1e-3,
            q=rng.normal(size=nv),
            qd=rng.normal(size=nv),
            qdd=rng.normal(size=nv),
            u=rng.normal(size=nv),
            task_error={"ee": rng.normal(size=3), "posture": rng.normal(size=nv)},
            task_cov={"ee": np.eye(3) * k},
            diagnostics={"ee": {"cond": float(k), "incompatible": k % 2 == 0}, "solver": "daqp"},
        )
    return rec


def test_arrays_are_stacked_per_channel():
    rec = _rollout()
    a = rec.arrays()
    assert len(rec) == 20
    assert a["t"].shape == (20,) and a["q"].shape == (20, 7)
    assert a["task_cov/ee"].shape == (20, 3, 3) and a["task_cov/ee"][5, 0, 0] == 5
    assert a["diagnostics/ee/incompatible"].dtype == bool
    assert a["diagnostics/solver"][0] == "daqp"
    np.testing.assert_array_equal(rec["q"], a["q"])


def test_save_load_round_trip_is_exact_and_pickle_free(tmp_path):
    rec = _rollout()
    path = rec.save(tmp_path / "run.npz")
    data, meta = Recorder.load(path)
    ref = rec.arrays()
    assert list(data) == list(ref)  # recording order kept
    for k in ref:
        np.testing.assert_array_equal(data[k], ref[k])
        assert data[k].dtype == ref[k].dtype
        assert data[k].tobytes() == ref[k].tobytes()  # to the bit
    assert meta == {"robot": "planar7", "solver": "bayes", "dt": 1e-3}
    with np.load(path, allow_pickle=False) as z:  # readable with pickle disabled, documented entries
        assert str(z["format"]) == "wbc.recording" and int(z["version"]) == FORMAT_VERSION
        assert str(z["kind"]) == "rollout" and int(z["steps"]) == 20
        assert json.loads(str(z["channels"])) == list(ref)
        assert z["channel/q"].shape == (20, 7)
    with zipfile.ZipFile(path) as z:
        assert {i.compress_type for i in z.infolist()} == {zipfile.ZIP_DEFLATED}


def test_a_version_1_recording_still_loads(tmp_path):
    """The first recorder's layout: channels at the top level, __meta__ and __format_version__."""
    old = tmp_path / "v1.npz"
    q = np.random.default_rng(1).normal(size=(5, 3))
    np.savez_compressed(old, t=np.arange(5) * 1e-3, q=q, **{"diagnostics/cond": np.ones(5)},
                        __meta__=np.array(json.dumps({"robot": "planar7"})), __format_version__=np.array(1))
    data, meta = Recorder.load(old)
    assert meta == {"robot": "planar7"}
    assert set(data) == {"t", "q", "diagnostics/cond"}
    assert data["q"].tobytes() == q.tobytes()


def test_an_empty_recording_round_trips(tmp_path):
    data, meta = Recorder.load(Recorder(meta={"note": "nothing ran"}).save(tmp_path / "e.npz"))
    assert data == {} and meta == {"note": "nothing ran"}


def test_meta_must_be_json():
    with pytest.raises(InputError, match="JSON-serialisable"):
        Recorder(meta={"x": np.zeros(2)})


def test_channels_must_keep_shape_and_presence():
    rec = Recorder()
    rec.append(q=np.zeros(3), e=np.zeros(2))
    with pytest.raises(ShapeError, match="'q' at step 1"):
        rec.append(q=np.zeros(4), e=np.zeros(2))
    with pytest.raises(InputError, match="missing \\['e'\\]"):
        rec.append(q=np.zeros(3))
    with pytest.raises(InputError, match="new \\['x'\\]"):
        rec.append(q=np.zeros(3), e=np.zeros(2), x=1.0)
    assert len(rec) == 1  # failed appends leave no partial row
    with pytest.raises(InputError, match="numeric"):
        Recorder().append(q=object())


def test_load_rejects_foreign_and_corrupt_files(tmp_path):
    other = tmp_path / "other.npz"
    np.savez(other, q=np.zeros(3))
    with pytest.raises(FileFormatError, match="not a 'wbc.recording' file"):
        Recorder.load(other)
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(FileFormatError, match="bad.npz"):
        Recorder.load(bad)
    with pytest.raises(FileFormatError, match="no such file"):
        Recorder.load(tmp_path / "missing.npz")
    with pytest.raises(FileFormatError, match="is a directory"):
        Recorder.load(tmp_path)


def test_a_truncated_recording_is_a_file_format_error(tmp_path):
    path = _rollout().save(tmp_path / "t.npz")
    raw = path.read_bytes()
    path.write_bytes(raw[: len(raw) // 2])
    with pytest.raises(FileFormatError, match="t.npz: is not an .npz archive"):
        Recorder.load(path)


def _member_data_offset(path, member):
    with zipfile.ZipFile(path) as z:
        info = z.getinfo(member)
    raw = path.read_bytes()
    name_len, extra_len = int.from_bytes(raw[info.header_offset + 26:info.header_offset + 28], "little"), \
        int.from_bytes(raw[info.header_offset + 28:info.header_offset + 30], "little")
    return info.header_offset + 30 + name_len + extra_len


def test_a_flipped_byte_in_a_compressed_member_is_a_file_format_error(tmp_path):
    path = _rollout().save(tmp_path / "z.npz")
    raw = bytearray(path.read_bytes())
    # The first byte of a deflate stream holds the block type; 0b11 (0x06 after the final bit) is invalid.
    raw[_member_data_offset(path, "channel/q.npy")] = 0x07
    path.write_bytes(bytes(raw))
    with zipfile.ZipFile(path) as z, pytest.raises(zlib.error):  # the premise: zipfile lets zlib.error out
        z.read("channel/q.npy")
    with pytest.raises(FileFormatError, match="entry 'channel/q' cannot be read.*error"):
        Recorder.load(path)


def test_invalid_json_meta_is_a_file_format_error(tmp_path):
    v1 = tmp_path / "v1.npz"
    np.savez(v1, q=np.zeros((2, 3)), __meta__=np.array("{not json"), __format_version__=np.array(1))
    with pytest.raises(FileFormatError, match="v1.npz: entry '__meta__' is not valid JSON"):
        Recorder.load(v1)
    path = _rollout().save(tmp_path / "v2.npz")
    with np.load(path, allow_pickle=False) as z:
        entries = {k: z[k] for k in z.files}
    np.savez(path, **{**entries, "meta": np.array("[1, 2")})
    with pytest.raises(FileFormatError, match="v2.npz: entry 'meta' is not valid JSON"):
        Recorder.load(path)


@pytest.mark.parametrize("change, message", [
    ({"steps": np.array(19)}, "'channel/t' has shape \\(20,\\), expected 19 steps"),
    ({"steps": np.array(-1)}, "'steps' is -1, must be >= 0"),
    ({"channels": np.array('["q", "nope"]')}, "missing entry 'channel/nope'"),
    ({"channels": np.array('["q"]')}, "not listed in 'channels'"),
    ({"version": np.array(FORMAT_VERSION + 1)}, "newer than this code reads"),
    ({"kind": np.array("promp")}, "holds a 'promp', expected a 'rollout'"),
])
def test_inconsistent_recordings_are_refused(tmp_path, change, message):
    path = _rollout().save(tmp_path / "r.npz")
    with np.load(path, allow_pickle=False) as z:
        entries = {k: z[k] for k in z.files}
    np.savez(path, **{**entries, **change})
    with pytest.raises(FileFormatError, match=message):
        Recorder.load(path)


def test_save_is_atomic(tmp_path, monkeypatch):
    """A failure in the middle of a save leaves the previous file intact and no temporary file."""
    path = _rollout().save(tmp_path / "a.npz")
    before = path.read_bytes()
    calls = []

    def write_array_then_fail(*args, **kwargs):
        calls.append(1)
        if len(calls) == 5:
            raise OSError("disk full")
        return real(*args, **kwargs)

    real = np.lib.format.write_array
    monkeypatch.setattr(np.lib.format, "write_array", write_array_then_fail)
    with pytest.raises(OSError, match="disk full"):
        _rollout(n=3).save(path)
    assert len(calls) == 5  # it failed half-way through the members
    assert path.read_bytes() == before
    assert os.listdir(tmp_path) == ["a.npz"]


def test_records_a_plant_rollout(tmp_path):
    r = robots.load("planar7")
    rec = Recorder(meta={"robot": r.name})
    with robots.KinematicPlant(r) as p:
        p.reset(np.zeros(7))
        for _ in range(10):
            p.step_acceleration(np.ones(7))
            rec.append(t=p.t, q=p.q, qd=p.qd, qdd=p.qdd, ee=r.frame_position(p.q, "ee"))
    data, meta = Recorder.load(rec.save(tmp_path / "r.npz"))
    np.testing.assert_allclose(data["t"], np.arange(1, 11) * 1e-3)
    np.testing.assert_allclose(data["qd"][-1], 10 * 1e-3)
    assert meta["robot"] == "planar7"


from hypothesis import given, settings, strategies as st  # noqa: E402
from hypothesis.extra import numpy as hnp  # noqa: E402

_channel = st.one_of(
    hnp.arrays(np.float64, hnp.array_shapes(min_dims=0, max_dims=3, max_side=4), elements=st.floats(allow_nan=True)),
    hnp.arrays(np.int64, hnp.array_shapes(min_dims=0, max_dims=2, max_side=3)),
    hnp.arrays(np.bool_, hnp.array_shapes(min_dims=0, max_dims=2, max_side=3)),
)


@settings(max_examples=30, deadline=None)
@given(first=st.dictionaries(st.sampled_from(["a", "b", "c", "d"]), _channel, min_size=1), steps=st.integers(1, 4))
def test_round_trip_property(tmp_path_factory, first, steps):
    rec = Recorder(meta={"n": steps})
    for k in range(steps):
        rec.append(**{name: np.roll(v, k) if v.ndim else v for name, v in first.items()})
    path = rec.save(tmp_path_factory.mktemp("rec") / "p.npz")
    data, meta = Recorder.load(path)
    assert meta == {"n": steps}
    for name, arr in rec.arrays().items():
        assert data[name].shape == (steps, *first[name].shape)
        np.testing.assert_array_equal(data[name], arr)
