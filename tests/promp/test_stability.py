"""Closed-loop behaviour off the distribution: robust tracking (Eq. 10–12)
and the explicit stabilisation options (docs/promp.md, "Off the distribution")."""

import numpy as np
import pytest

from wbc.errors import ConfigError
from wbc.promp import RobustController, Stabilisation

from ._data import correlated_promp

DT = 5e-3


@pytest.fixture(scope="module")
def setup():
    p = correlated_promp()
    c = p.controller(DT)
    mu = p.mean(c.times)
    sd = np.sqrt(np.einsum("tii->ti", p.cov(c.times)))
    return p, c, RobustController(c), mu, sd


def _dev(Y, mu, sd, d=3):
    """Largest position offset in σ units, per step."""
    return (np.abs(Y[..., :d] - mu[:, :d]) / sd[:, :d]).max(-1)


def test_inside_the_distribution_it_is_the_plain_controller(setup):
    p, c, r, mu, sd = setup
    rng = np.random.default_rng(3)
    for t in (0.0, 0.4, 0.9, 1.3):
        i = c.index(t)
        w, V = np.linalg.eigh(p.cov(c.times[i]))
        Y = p.mean(c.times[i]) + rng.standard_normal((400, 6)) @ (V * np.sqrt(np.clip(w, 0, None))).T
        g = r.gamma(t, Y)
        assert np.median(g) > 0.999 and np.quantile(g, 0.05) > 0.98
        y = Y[np.argmax(g)]
        K, k, Su = c.gains(t)
        Kr, kr, Sur = r.gains(t, y)
        # the difference is exactly (1 - γ)(K^SC + K)(μ - y): below 1e-3 of the command here
        gam = float(r.gamma(t, y))
        e = c.ref_mean[i] - y
        np.testing.assert_allclose(Kr @ y + kr - (K @ y + k), (1 - gam) * (r.K_sc + K) @ e, atol=1e-9)
        np.testing.assert_allclose(r.acceleration(t, y), Kr @ y + kr, atol=1e-9)
        assert np.abs(Kr @ y + kr - (K @ y + k)).max() < 1e-3 * (1 + np.abs(K @ y + k).max())
        np.testing.assert_array_equal(Sur, Su)


def test_gamma_is_eq_11(setup):
    p, c, r, mu, sd = setup
    t, y = 0.5, c.ref_mean[100] + 0.3
    ll = r.log_likelihood(t, y)
    assert np.isclose(r.gamma(t, y), 1.0 / (1.0 + np.exp(-ll / r.beta - r.alpha)))
    # the literal density version differs by the normalisation only
    lit = RobustController(c, normalised=False, alpha=0.0)
    i = c.index(t)
    S = p.cov(c.times[i])
    e = y - c.ref_mean[i]
    expected = -0.5 * e @ np.linalg.solve(S, e) - 0.5 * np.linalg.slogdet(2 * np.pi * S)[1]
    np.testing.assert_allclose(lit.log_likelihood(t, y), expected, rtol=1e-6)


def test_robust_returns_from_outside_3_sigma_where_plain_does_not(setup):
    p, c, r, mu, sd = setup
    rng = np.random.default_rng(0)
    for _ in range(4):
        y0 = mu[0].copy()
        y0[:3] += rng.choice([-1.0, 1.0], size=3) * rng.uniform(3.5, 5.0, size=3) * sd[0, :3]
        plain, _ = c.propagate(mean0=y0, cov0=np.zeros((6, 6)))
        robust = r.rollout(1, y0=y0, noise=False)[0]
        dp, dr = _dev(plain, mu, sd), _dev(robust, mu, sd)
        assert dp[0] > 3 and dr[0] > 3
        inside_r = np.flatnonzero(dr <= 2.0)
        assert inside_r.size and (dr[inside_r[0]:] <= 2.0).all()       # back inside 2σ, and stays
        assert c.times[inside_r[0]] < 0.15
        inside_p = np.flatnonzero(dp <= 2.0)
        assert inside_p.size == 0 or c.times[inside_p[0]] > c.times[inside_r[0]]
        assert (dp > 2.0).sum() > 2 * (dr > 2.0).sum()                   # plain: outside far longer


def test_bounded_and_returns_under_a_persistent_disturbance(setup):
    p, c, r, mu, sd = setup
    N = c.n_steps
    pulse = np.zeros((N, 3))
    window = (c.times[:-1] >= 0.3) & (c.times[:-1] < 0.8)
    pulse[window, 0] = 8.0                        # another task pushing for 0.5 s
    constant = np.zeros((N, 3))
    constant[:, 1] = -3.0                         # and one pushing all the time
    for dist in (pulse, constant):
        plain, _ = c.propagate(disturbance=dist)
        robust = r.rollout(1, y0=mu[0], disturbance=dist, noise=False)[0]
        dp, dr = _dev(plain, mu, sd), _dev(robust, mu, sd)
        assert dr.max() < 3.0 and np.isfinite(robust).all()
        assert dp.max() > 10.0                    # the exact gains amplify the push
    after = c.times >= 1.1
    robust = r.rollout(1, y0=mu[0], disturbance=pulse, noise=False)[0]
    assert _dev(robust, mu, sd)[after].max() < 1.0  # back within its distribution once the push stops


def test_noisy_rollouts_from_off_the_distribution_return(setup):
    p, c, r, mu, sd = setup
    y0 = mu[0].copy()
    y0[:3] += 4 * sd[0, :3]
    Y = r.rollout(300, rng=5, y0=y0)
    frac_inside = (np.abs(Y[:, -1, :3] - mu[-1, :3]) <= 2 * sd[-1, :3]).all(-1).mean()
    assert frac_inside > 0.8
    assert np.isfinite(Y).all() and np.abs(Y).max() < 100


def test_sigma_floor_tames_the_gains_and_keeps_the_mean(setup):
    p, c, r, mu, sd = setup
    exact = c.gain_report()
    st = p.controller(DT, stabilisation=Stabilisation(sigma_floor=(0.01, 0.05)))
    rep = st.gain_report()
    assert rep.frac_positive_velocity_feedback < 0.5 * exact.frac_positive_velocity_feedback
    err = st.reproduction_error()
    assert err["mean"] < 1e-3                     # the mean stays reproduced
    assert 1e-3 < err["var"] < 0.5                # the covariance pays, visibly but boundedly


def test_damping_only_removes_positive_feedback(setup):
    p, c, r, mu, sd = setup
    st = p.controller(DT, stabilisation=Stabilisation(damping_only=True, kp_limit=400.0, kd_limit=60.0))
    rep = st.gain_report()
    assert rep.frac_positive_velocity_feedback == 0.0
    d = 3
    assert max(np.linalg.norm(K[:, :d], 2) for K in st.K) <= 400.0 + 1e-9
    assert max(np.linalg.norm(K[:, d:], 2) for K in st.K) <= 60.0 + 1e-9
    assert st.reproduction_error()["mean"] < 1e-3
    # from 4σ off, damping alone is not enough (the limited loop is too soft
    # where the ProMP is wide), with the σ floor as well the loop comes back
    y0 = mu[0].copy()
    y0[:3] += 4 * sd[0, :3]
    m, _ = st.propagate(mean0=y0, cov0=np.zeros((6, 6)))
    assert _dev(m, mu, sd)[st.times >= 0.5].max() > 2.0
    both = p.controller(DT, stabilisation=Stabilisation(sigma_floor=(0.01, 0.05), damping_only=True))
    m, _ = both.propagate(mean0=y0, cov0=np.zeros((6, 6)))
    assert _dev(m, mu, sd)[st.times >= 0.5].max() < 2.0
    # and stabilisation is off unless asked for
    assert not c.stabilisation.active
    np.testing.assert_array_equal(c.K, c.K_exact)


@pytest.mark.parametrize("kw", [{"kp_limit": -1.0}, {"kd_limit": 0.0}, {"sigma_floor": (0.1,)},
                                {"sigma_floor": (-0.1, 0.1)}])
def test_bad_stabilisation(kw):
    with pytest.raises(ConfigError):
        Stabilisation(**kw)


def test_bad_robust_options(setup):
    p, c, r, mu, sd = setup
    with pytest.raises(ConfigError):
        RobustController(c, beta=0.0)
    with pytest.raises(ConfigError):
        RobustController(p)
