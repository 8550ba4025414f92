import numpy as np
import pytest

from wbc.errors import InputError
from wbc.promp import ProMPMixture


def _bimodal(n=24, seed=0):
    """Going round an obstacle left (y > 0) or right (y < 0)."""
    rng = np.random.default_rng(seed)
    ts, ys, side = [], [], []
    for i in range(n):
        s = 1.0 if i % 2 else -1.0
        t = np.linspace(0, 1.0 + 0.1 * rng.uniform(), 150)
        z = t / t[-1]
        x = z + 0.02 * rng.normal() * np.sin(np.pi * z)
        y = s * (0.5 + 0.05 * rng.normal()) * np.sin(np.pi * z)
        ts.append(t)
        ys.append(np.stack([x, y], 1))
        side.append(s)
    return ts, ys, np.array(side)


def test_recovers_both_modes():
    ts, ys, side = _bimodal()
    m = ProMPMixture.fit(ts, ys, n_components=2, n_basis=10)
    np.testing.assert_allclose(sorted(m.weights), [0.5, 0.5], atol=1e-6)
    mid = sorted(c.mean(0.5 * c.duration)[1] for c in m.components)
    np.testing.assert_allclose(mid, [-0.5, 0.5], atol=0.03)
    # the single Gaussian would put the mean between the modes, the mixture's moments agree
    assert abs(m.mean(0.5 * m.duration)[1]) < 0.05
    assert m.cov(0.5 * m.duration)[1, 1] > 0.2
    R = m.responsibilities(ts, ys)
    lab = np.argmax(R, axis=1)
    assert len(set(lab[side > 0])) == 1 and len(set(lab[side < 0])) == 1 and lab[side > 0][0] != lab[side < 0][0]


def test_conditioning_selects_a_mode():
    ts, ys, _ = _bimodal()
    m = ProMPMixture.fit(ts, ys, n_components=2, n_basis=10)
    T = m.duration
    q = m.condition(0.3 * T, [0.45 * np.sin(0.3 * np.pi)], 1e-4, dims=[1])
    assert q.weights.max() > 0.999
    best = q.components[int(np.argmax(q.weights))]
    assert best.mean(0.5 * T)[1] > 0.4
    S = q.sample(50, np.array([0.5 * T]), rng=1)
    assert S.shape == (50, 1, 2) and (S[:, 0, 1] > 0).mean() > 0.95


def test_mixture_errors():
    ts, ys, _ = _bimodal(n=4)
    with pytest.raises(InputError):
        ProMPMixture.fit(ts, ys, n_components=5, n_basis=6)
    with pytest.raises(InputError):
        ProMPMixture([], [])
