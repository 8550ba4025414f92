"""Held-out likelihood and cross-validated settings of a ProMP (wbc.promp.selection)."""

import numpy as np
import pytest
from scipy.stats import multivariate_normal

from wbc.errors import ConfigError, InputError, ShapeError
from wbc.promp import GaussianBasis, ProMP
from wbc.promp.selection import _score_points, cross_validate, log_likelihood, residual_variance


def _true_promp(n_basis: int = 8, d: int = 2, seed: int = 0) -> ProMP:
    rng = np.random.default_rng(seed)
    nw = d * n_basis
    A = rng.standard_normal((nw, nw)) * 0.3
    return ProMP(GaussianBasis(n_basis), d, 1.5, rng.standard_normal(nw), A @ A.T + 1e-3 * np.eye(nw))


def _demos(p: ProMP, n: int, noise: float, seed: int, T: int = 120):
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, p.duration, T)
    Y = p.sample(n, t, rng)
    return [t] * n, [y + noise * rng.standard_normal(y.shape) for y in Y]


def test_log_likelihood_is_the_gaussian_density_built_from_psi():
    """The density against scipy's, with the mean and covariance built from ``ProMP.psi`` (time-major rows,
    reordered) — an independent path to the same numbers."""
    p = _true_promp()
    times, demos = _demos(p, 1, 0.01, seed=1)
    t, y = times[0], demos[0]
    noise = np.array([1e-4, 4e-4])
    idx = _score_points(t, 30)
    Psi = p.psi(t[idx])[:, : p.n_dims, :]  # (k, d, d n)
    H = np.transpose(Psi, (1, 0, 2)).reshape(-1, p.n_weights)  # dimension-major
    C = H @ p.cov_w @ H.T + np.diag(np.repeat(noise, idx.size))
    ref = multivariate_normal(H @ p.mean_w, C).logpdf(y[idx].T.reshape(-1))
    assert log_likelihood(p, t, y, noise, n_points=30) == pytest.approx(ref, rel=1e-10, abs=1e-8)


def test_residual_variance_recovers_the_observation_noise():
    """Data in the basis' span plus white noise σ: the pooled residual variance is σ² (1 − n/T) in expectation."""
    p = _true_promp(n_basis=8, d=2)
    sigma = 0.02
    times, demos = _demos(p, 10, sigma, seed=2, T=200)
    v = residual_variance(times, demos, p.basis)
    assert v == pytest.approx(sigma**2 * (1 - 8 / 200), rel=0.1)


def test_cross_validation_recovers_the_generating_basis():
    """Demonstrations drawn from an 8-basis ProMP, all candidates shrunk alike: 3 basis functions cannot represent
    them, 12 over-fit; 8 is chosen.  Measured (seed 3): −33, 246 and 233 nats per demonstration."""
    p = _true_promp(n_basis=8, d=2)
    times, demos = _demos(p, 12, 0.01, seed=3)
    sel = cross_validate(times, demos, [{"n_basis": n, "shrinkage": 0.5} for n in (3, 8, 12)], folds=4)
    by_n = {row["n_basis"]: row["mean"] for row in sel.table()}
    assert sel.best["n_basis"] == 8
    assert by_n[8] > by_n[3] + 100.0 and by_n[8] > by_n[12]
    assert sel.folds == 4 and "4-fold" in sel.rule


def test_an_unregularised_covariance_loses_to_the_mean_of_a_cruder_basis():
    """With 9 training demonstrations over 16 weights, the plain fit's Σ_w is nearly singular: held-out
    demonstrations leave its span and score far below even an under-fitting 3-basis model.  This is why
    the protocol chooses the basis and the regularisation together (docs/protocol.md)."""
    p = _true_promp(n_basis=8, d=2)
    times, demos = _demos(p, 12, 0.01, seed=3)
    sel = cross_validate(times, demos, [{"n_basis": 3}, {"n_basis": 8}], folds=4)
    assert sel.best == {"n_basis": 3}


def test_cross_validation_penalises_an_overconfident_covariance():
    """With 5 demonstrations a plain sample covariance (no prior, no shrinkage) is rank-deficient: the held-out
    demonstrations fall outside it, and a regularised fit scores higher."""
    p = _true_promp(n_basis=8, d=2, seed=4)
    times, demos = _demos(p, 5, 0.005, seed=5)
    sel = cross_validate(times, demos, [{"n_basis": 8, "prior_strength": 0.0},
                                        {"n_basis": 8, "prior_strength": 1.0, "shrinkage": 0.5}])
    assert sel.best == {"n_basis": 8, "prior_strength": 1.0, "shrinkage": 0.5}
    assert sel.folds == 5 and "leave-one-out" in sel.rule


def test_ties_go_to_the_earlier_candidate():
    p = _true_promp()
    times, demos = _demos(p, 4, 0.01, seed=6)
    sel = cross_validate(times, demos, [{"n_basis": 6}, {"n_basis": 6}])
    assert sel.best == {"n_basis": 6} and sel.scores[0][1] == sel.scores[1][1]


def test_bad_input_is_named():
    p = _true_promp()
    times, demos = _demos(p, 4, 0.01, seed=7)
    with pytest.raises(InputError, match="at least 3"):
        cross_validate(times[:2], demos[:2], [{"n_basis": 5}])
    with pytest.raises(ConfigError, match="folds"):
        cross_validate(times, demos, [{"n_basis": 5}], folds=9)
    with pytest.raises(InputError, match="no candidate"):
        cross_validate(times, demos, [])
    with pytest.raises(ShapeError):
        cross_validate(times[:3], demos, [{"n_basis": 5}])
    bad = demos[0].copy()
    bad[3, 1] = np.nan
    with pytest.raises(InputError, match="NaN"):
        log_likelihood(p, times[0], bad, 1e-4)
    with pytest.raises(InputError, match="noise_var"):
        log_likelihood(p, times[0], demos[0], 0.0)
    with pytest.raises(ShapeError):
        log_likelihood(p, times[0], demos[0][:, :1], 1e-4)



def _old_cross_validation_scores(times, demos, candidates, K):
    """The implementation before the shared path, literally: per candidate and fold a ``ProMP.fit`` of the
    training fold, its residual noise, and each held-out demonstration's ``log_likelihood``."""
    import warnings

    from wbc.promp import PriorWarning

    N = len(demos)
    out = []
    for cand in candidates:
        per = np.empty(N)
        for f in range(K):
            train = [i for i in range(N) if i % K != f]
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", PriorWarning)
                p = ProMP.fit([times[i] for i in train], [demos[i] for i in train], **cand)
            noise = residual_variance([times[i] for i in train], [demos[i] for i in train], p.basis,
                                      float(cand.get("ridge", 1e-8)))
            for i in range(N):
                if i % K == f:
                    per[i] = log_likelihood(p, times[i], demos[i], noise)
        out.append(per)
    return out


@pytest.mark.parametrize("folds", [None, 3])
def test_the_shared_computation_gives_the_old_scores(folds):
    """cross_validate shares the weights, noise and basis matrices across candidates and folds and evaluates the
    density in its structured form; its scores equal the old per-candidate, per-fold fits' to 1e-9 relative, on
    demonstrations of unequal lengths and durations and a grid that varies every keyword the shared path takes
    (measured: 1.2e-12 relative at most)."""
    rng = np.random.default_rng(11)
    p = _true_promp(n_basis=7, d=3, seed=11)
    times, demos = [], []
    for T in rng.integers(60, 140, size=7):
        t = np.sort(rng.uniform(0.0, 1.0 + rng.uniform(0, 0.5), T))
        t = np.unique(t)
        y = p.sample(1, np.linspace(0.0, p.duration, t.size), rng)[0]
        times.append(t)
        demos.append(y + 0.01 * rng.standard_normal(y.shape))
    grid = [{"n_basis": 5}, {"n_basis": 8, "shrinkage": 0.5, "shrinkage_target": "diagonal"},
            {"n_basis": 8, "shrinkage": 0.75, "shrinkage_target": "blocks", "prior_strength": 2.0},
            {"n_basis": 6, "width": 1.5, "ridge": 1e-6, "prior_scale": 0.05, "shrinkage": 0.25}]
    sel = cross_validate(times, demos, grid, folds=folds)
    ref = _old_cross_validation_scores(times, demos, grid, len(demos) if folds is None else folds)
    for (cand, mean, per), old, g in zip(sel.scores, ref, grid):
        assert cand == g
        np.testing.assert_allclose(per, old, rtol=1e-9, atol=0)
        assert mean == pytest.approx(old.mean(), rel=1e-9)
    # a fitting function of the caller's own takes the per-fold path, with the same numbers for ProMP.fit
    generic = cross_validate(times, demos, grid, folds=folds, fit=lambda t, y, **kw: ProMP.fit(t, y, **kw))
    for a, b in zip(sel.scores, generic.scores):
        np.testing.assert_allclose(a[2], b[2], rtol=1e-9, atol=0)
