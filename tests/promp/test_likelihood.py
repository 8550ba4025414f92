"""The trajectory likelihood of a ProMP: against the dense Gaussian, and what it is for (held-out selection)."""

import numpy as np
import pytest
from scipy.stats import multivariate_normal

from wbc.errors import InputError, ShapeError
from wbc.promp import GaussianBasis, ProMP
from wbc.promp.likelihood import log_likelihood, residual_variance


def _demos(rng, n, K=60, noise=0.02):
    """n noisy 2-D demonstrations of a family of curves with random amplitude, of different durations."""
    out_t, out_y = [], []
    for _ in range(n):
        T = 1.0 + 0.3 * rng.random()
        t = np.linspace(0.0, T, K)
        z = t / T
        a, b = 1.0 + 0.2 * rng.standard_normal(2)
        y = np.c_[a * np.sin(2 * np.pi * z), b * z ** 2] + noise * rng.standard_normal((K, 2))
        out_t.append(t)
        out_y.append(y)
    return out_t, out_y


def _dense(p, t, y, s2):
    """The same density built literally: X ~ N(Φ μ_w, Φ Σ_w Φᵀ + diag(σ²) ⊗ I), dimension-major."""
    B = p.basis((t - t[0]) / (t[-1] - t[0]), 0)[0]
    Phi = np.kron(np.eye(p.n_dims), B)
    S = Phi @ p.cov_w @ Phi.T + np.kron(np.diag(s2), np.eye(len(t)))
    return multivariate_normal(Phi @ p.mean_w, S).logpdf(y.T.reshape(-1))


def test_matches_the_dense_gaussian_density():
    rng = np.random.default_rng(0)
    ts, ys = _demos(rng, 8)
    p = ProMP.fit(ts[:7], ys[:7], n_basis=9)
    s2 = residual_variance(ts[:7], ys[:7], p.basis)
    for t, y in ((ts[7], ys[7]), (ts[0][::3], ys[0][::3])):
        assert log_likelihood(p, t, y, s2) == pytest.approx(_dense(p, t, y, s2), rel=1e-10, abs=1e-8)


def test_a_conditioned_promp_with_a_rank_deficient_covariance_still_matches():
    """Σ_w after a hard via-point is singular: the Woodbury form needs no Σ_w⁻¹."""
    rng = np.random.default_rng(1)
    ts, ys = _demos(rng, 6)
    p = ProMP.fit(ts, ys, n_basis=7).condition(0.5, [0.0, 0.3], 0.0)
    t, y = ts[2], ys[2]
    assert log_likelihood(p, t, y, [1e-3, 2e-3]) == pytest.approx(_dense(p, t, y, np.array([1e-3, 2e-3])), rel=1e-8)


def test_residual_variance_recovers_the_noise_of_the_data():
    """White noise of σ = 0.02 on smooth curves that 12 basis functions represent: σ² within 25 %
    (60 samples × 20 demonstrations, minus 12 fitted weights each: the estimate is biased low by 12/60)."""
    rng = np.random.default_rng(2)
    ts, ys = _demos(rng, 20, noise=0.02)
    s2 = residual_variance(ts, ys, GaussianBasis(12))
    assert np.all(np.abs(s2 / 0.02 ** 2 * 60 / 48 - 1.0) < 0.25)


def test_held_out_likelihood_prefers_the_basis_the_data_need():
    """Too few basis functions cannot represent a full sine period; the held-out likelihood says so."""
    rng = np.random.default_rng(3)
    ts, ys = _demos(rng, 8)
    scores = {}
    for n in (3, 10):
        p = ProMP.fit(ts[:7], ys[:7], n_basis=n)
        scores[n] = log_likelihood(p, ts[7], ys[7], residual_variance(ts[:7], ys[:7], p.basis))
    assert scores[10] > scores[3] + 50


def test_bad_input_is_named():
    rng = np.random.default_rng(4)
    ts, ys = _demos(rng, 6)
    p = ProMP.fit(ts, ys, n_basis=5)
    with pytest.raises(InputError, match="noise_var"):
        log_likelihood(p, ts[0], ys[0], [0.0, 1.0])
    with pytest.raises(ShapeError, match="dimensions"):
        log_likelihood(p, ts[0], ys[0][:, :1], 1.0)
    with pytest.raises(InputError, match="increasing"):
        log_likelihood(p, ts[0][::-1], ys[0], 1.0)
