"""The rollout recorder: stacking, validation, an exact .npz round trip without pickle."""

from __future__ import annotations

import numpy as np
import pytest

import robots
from robots import Recorder
from wbc.errors import FileFormatError, InputError, ShapeError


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
    assert set(data) == set(ref)
    for k in ref:
        np.testing.assert_array_equal(data[k], ref[k])
        assert data[k].dtype == ref[k].dtype
    assert meta == {"robot": "planar7", "solver": "bayes", "dt": 1e-3}
    with np.load(path, allow_pickle=False) as z:  # readable with pickle disabled
        assert "q" in z.files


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
    with pytest.raises(FileFormatError, match="not written by robots.Recorder"):
        Recorder.load(other)
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(FileFormatError, match="bad.npz"):
        Recorder.load(bad)
    with pytest.raises(FileFormatError, match="no such file"):
        Recorder.load(tmp_path / "missing.npz")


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
