"""Eq. 2's moments from Ψ's Kronecker structure equal the dense products ``Ψ_t μ_w``, ``Ψ_t Σ_w Ψ_sᵀ``."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from wbc.errors import ShapeError
from wbc.promp import GaussianBasis, ProMP


def _promp(d: int, n: int, seed: int, cond: float) -> ProMP:
    rng = np.random.default_rng(seed)
    Q, _ = np.linalg.qr(rng.standard_normal((d * n, d * n)))
    W = (Q * np.geomspace(1.0, 1.0 / cond, d * n)) @ Q.T
    return ProMP._trusted(GaussianBasis(n), d, 1.7, rng.standard_normal(d * n), 0.5 * (W + W.T), {})


@settings(max_examples=30, deadline=None)
@given(d=st.integers(1, 6), n=st.integers(2, 12), seed=st.integers(0, 2**16), cond=st.sampled_from([1.0, 1e4, 1e10]),
       k=st.integers(1, 9))
def test_structured_moments_equal_the_dense_products(d, n, seed, cond, k):
    p = _promp(d, n, seed, cond)
    t = np.random.default_rng(seed + 1).uniform(0.0, 1.7, k)
    s = np.random.default_rng(seed + 2).uniform(0.0, 1.7, k)
    Pt, Ps = p.psi(t), p.psi(s)
    W = np.asarray(p.cov_w)
    scale = np.abs(W).max()
    np.testing.assert_allclose(p.mean(t), Pt @ p.mean_w, rtol=0, atol=1e-13 * max(1.0, np.abs(p.mean_w).max()))
    np.testing.assert_allclose(p.cross_cov(t, s), Pt @ W @ np.swapaxes(Ps, 1, 2), rtol=0, atol=1e-13 * scale)
    dense = Pt @ W @ np.swapaxes(Pt, 1, 2)
    S = p.cov(t)
    np.testing.assert_allclose(S, 0.5 * (dense + np.swapaxes(dense, 1, 2)), rtol=0, atol=1e-13 * scale)
    assert np.array_equal(S, np.swapaxes(S, 1, 2))


def test_chunks_do_not_change_the_result(monkeypatch):
    """A long grid crosses several time chunks; one chunk per time gives the same numbers."""
    p = _promp(4, 7, 3, 1e3)
    t = np.linspace(0.0, 1.7, 301)
    whole = p.cov(t)
    monkeypatch.setattr(ProMP, "_chunk", lambda self: 1)
    np.testing.assert_allclose(p.cov(t), whole, rtol=0, atol=1e-15 * np.abs(whole).max())


def test_scalar_times_give_single_moments():
    p = _promp(3, 5, 0, 10.0)
    assert p.mean(0.4).shape == (6,)
    assert p.cov(0.4).shape == (6, 6)
    assert p.cross_cov(0.4, 0.9).shape == (6, 6)
    np.testing.assert_array_equal(p.cov(0.4), p.cov(np.array([0.4]))[0])


def test_cross_cov_needs_equal_lengths():
    p = _promp(2, 4, 0, 1.0)
    with pytest.raises(ShapeError, match="same length"):
        p.cross_cov(np.array([0.1, 0.2]), np.array([0.3]))
