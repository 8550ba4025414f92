"""Shrinkage of Σ_w towards its diagonal (ProMP.fit(shrinkage=ρ))."""

import numpy as np
import pytest

from wbc.errors import ConfigError
from wbc.promp import ProMP


def demos(rng, n=6, d=2):
    t = np.linspace(0, 1, 60)
    return [t] * n, [np.stack([np.sin(3 * t + rng.normal()) * (1 + 0.2 * rng.normal()) for _ in range(d)], 1) for _ in range(n)]


def test_shrinkage_keeps_the_diagonal_and_scales_the_rest():
    rng = np.random.default_rng(0)
    ts, ys = demos(rng)
    p0 = ProMP.fit(ts, ys, n_basis=8)
    p = ProMP.fit(ts, ys, n_basis=8, shrinkage=0.3, shrinkage_target="diagonal")
    C0, C = np.asarray(p0.cov_w), np.asarray(p.cov_w)
    np.testing.assert_allclose(np.diag(C), np.diag(C0))
    off = ~np.eye(C.shape[0], dtype=bool)
    np.testing.assert_allclose(C[off], 0.7 * C0[off])
    np.testing.assert_array_equal(p.mean_w, p0.mean_w)
    assert np.linalg.eigvalsh(C)[0] > 0
    # A rank-deficient scatter becomes better conditioned.
    assert np.linalg.cond(C) < np.linalg.cond(C0)


def test_shrinkage_out_of_range_is_rejected():
    rng = np.random.default_rng(1)
    ts, ys = demos(rng)
    with pytest.raises(ConfigError, match="shrinkage"):
        ProMP.fit(ts, ys, n_basis=5, shrinkage=1.5)


def test_block_shrinkage_keeps_each_dimension_and_damps_the_cross_terms():
    rng = np.random.default_rng(2)
    ts, ys = demos(rng, d=3)
    p0 = ProMP.fit(ts, ys, n_basis=6)
    p = ProMP.fit(ts, ys, n_basis=6, shrinkage=0.4)
    C0, C = np.asarray(p0.cov_w), np.asarray(p.cov_w)
    for j in range(3):
        blk = slice(6 * j, 6 * (j + 1))
        np.testing.assert_allclose(C[blk, blk], C0[blk, blk])
    np.testing.assert_allclose(C[:6, 6:12], 0.6 * C0[:6, 6:12])
    t = np.linspace(0, 1, 25)
    # Each dimension's marginal variance over time is unchanged.
    np.testing.assert_allclose(np.diagonal(p.cov(t), axis1=1, axis2=2), np.diagonal(p0.cov(t), axis1=1, axis2=2),
                               rtol=1e-10)
    with pytest.raises(ConfigError, match="shrinkage_target"):
        ProMP.fit(ts, ys, n_basis=6, shrinkage=0.4, shrinkage_target="rows")
