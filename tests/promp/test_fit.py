import warnings

import numpy as np
import pytest

from wbc.errors import InputError, NonFiniteError, ShapeError
from wbc.promp import PriorWarning, ProMP

from ._data import correlated_demos, quiet_fit


def test_shapes_and_psd():
    ts, ys = correlated_demos()
    p = ProMP.fit(ts, ys, n_basis=12)
    assert p.n_dims == 3 and p.mean_w.shape == (36,) and p.cov_w.shape == (36, 36)
    assert p.mean(0.3).shape == (6,) and p.cov(0.3).shape == (6, 6)
    assert p.mean(np.array([0.1, 0.2])).shape == (2, 6) and p.cov(np.array([0.1, 0.2])).shape == (2, 6, 6)
    assert np.linalg.eigvalsh(np.asarray(p.cov_w)).min() > 0  # the prior keeps it definite
    assert abs(p.duration - np.mean([t[-1] for t in ts])) < 1e-12


def test_mean_follows_demonstrations_at_equal_phase():
    ts, ys = correlated_demos(n=30, seed=3)
    p = ProMP.fit(ts, ys, n_basis=15)
    # average of the demos at phase 0.5 (each demo resampled at its own half-time)
    mid = np.mean([np.array([np.interp(0.5 * t[-1], t, y[:, j]) for j in range(3)]) for t, y in zip(ts, ys)], axis=0)
    np.testing.assert_allclose(p.mean(0.5 * p.duration)[:3], mid, atol=2e-3)


def test_velocities_are_per_second_not_per_phase():
    T = 2.0
    t = np.linspace(0, T, 400)
    ys = [np.sin(2 * np.pi * t / T)[:, None] * a for a in (0.9, 1.0, 1.1)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PriorWarning)
        p = ProMP.fit([t] * 3, ys, n_basis=25)
    tq = np.linspace(0.3, 1.7, 9)
    # (per unit phase they would be T = 2 times larger)
    np.testing.assert_allclose(p.mean(tq)[:, 1], 2 * np.pi / T * np.cos(2 * np.pi * tq / T), atol=0.05)
    # replayed at half the duration the velocity doubles
    q = p.retimed(T / 2)
    np.testing.assert_allclose(q.mean(tq / 2)[:, 1], 2 * p.mean(tq)[:, 1], rtol=1e-12)
    np.testing.assert_allclose(q.mean(tq / 2)[:, 0], p.mean(tq)[:, 0], rtol=1e-12)


def test_cross_correlation_learned():
    ts, ys = correlated_demos(n=200, seed=5)
    p = ProMP.fit(ts, ys, n_basis=10)
    # empirical covariance of the positions at phase 0.6 across demos
    X = np.array([[np.interp(0.6 * t[-1], t, y[:, j]) for j in range(3)] for t, y in zip(ts, ys)])
    emp = np.cov(X, rowvar=False)
    model = p.cov(0.6 * p.duration)[:3, :3]
    np.testing.assert_allclose(model, emp, rtol=0.05, atol=1e-3 * np.abs(emp).max())
    corr = emp[0, 1] / np.sqrt(emp[0, 0] * emp[1, 1])
    assert abs(corr) > 0.2  # the data really are cross-correlated


def test_sampling_statistics():
    p = quiet_fit(*correlated_demos(), n_basis=12)
    t = np.array([0.2, 0.7, 1.2])
    Y = p.sample(4000, t, rng=1, velocities=True)
    assert Y.shape == (4000, 3, 6)
    for i, ti in enumerate(t):
        sd = np.sqrt(np.diag(p.cov(ti)))
        np.testing.assert_array_less(np.abs(Y[:, i].mean(0) - p.mean(ti)), 5 * sd / np.sqrt(4000))
        np.testing.assert_allclose(Y[:, i].var(0), sd**2, rtol=0.1)


def test_caller_arrays_not_modified():
    ts, ys = correlated_demos(n=4)
    ts0 = [t.copy() for t in ts]
    ys0 = [y.copy() for y in ys]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PriorWarning)
        p = ProMP.fit(ts, ys, n_basis=8)
        p.condition(0.5, p.mean(0.5)[:3], 1e-4)
    for a, b in zip(ts + ys, ts0 + ys0):
        assert np.array_equal(a, b)


def test_single_demo_gives_prior_with_warning():
    t = np.linspace(0, 1, 100)
    y = np.stack([np.sin(t), np.cos(t)], 1)
    with pytest.warns(PriorWarning, match="prior"):
        p = ProMP.fit([t], [y], n_basis=10)
    ev = np.linalg.eigvalsh(np.asarray(p.cov_w))
    assert ev.min() > 0
    np.testing.assert_allclose(p.mean(0.5)[:2], [np.sin(0.5), np.cos(0.5)], atol=1e-3)


def test_one_dimensional_demos_accept_vectors():
    t = np.linspace(0, 1, 50)
    p = quiet_fit([t, t], [np.sin(t), 1.1 * np.sin(t)], n_basis=6)
    assert p.n_dims == 1


@pytest.mark.parametrize("bad, exc", [
    ("nan", NonFiniteError), ("inf", NonFiniteError), ("dims", ShapeError), ("short", InputError),
    ("len", ShapeError), ("count", ShapeError), ("order", InputError), ("empty", InputError)])
def test_bad_demonstrations(bad, exc):
    t = np.linspace(0, 1, 20)
    ys = [np.stack([t, t], 1), np.stack([t, 2 * t], 1)]
    ts = [t, t.copy()]
    if bad == "nan":
        ys[1] = ys[1].copy(); ys[1][3, 1] = np.nan
    elif bad == "inf":
        ts[0] = ts[0].copy(); ts[0][2] = np.inf
    elif bad == "dims":
        ys[1] = np.stack([t, t, t], 1)
    elif bad == "short":
        ts[1], ys[1] = t[:1], ys[1][:1]
    elif bad == "len":
        ys[1] = ys[1][:-1]
    elif bad == "count":
        ts = ts[:1]
    elif bad == "order":
        ts[1] = t[::-1].copy()
    elif bad == "empty":
        ts, ys = [], []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PriorWarning)
        with pytest.raises(exc) as e:
            ProMP.fit(ts, ys, n_basis=5)
    assert str(e.value)


def test_time_outside_range_is_an_error():
    p = quiet_fit(*correlated_demos(n=5), n_basis=8)
    with pytest.raises(InputError, match="outside"):
        p.mean(p.duration * 1.01)
    with pytest.raises(InputError, match="outside"):
        p.cov(-0.1)
