"""Held-out likelihood and cross-validated settings of a ProMP (wbc.promp.selection)."""

import numpy as np
import pytest
from scipy.stats import multivariate_normal

from wbc.errors import ConfigError, InputError, ShapeError
from wbc.promp import GaussianBasis, ProMP
from wbc.promp.selection import N_POINTS, _score_points, cross_validate, log_likelihood, residual_variance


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



def _old_cross_validation_scores(times, demos, candidates, K, n_points=N_POINTS):
    """The implementation before the shared path, literally: per candidate and fold a ``ProMP.fit`` of the
    training fold, its residual noise, and each held-out demonstration's ``log_likelihood`` (at
    ``n_points`` scored phases)."""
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
                    per[i] = log_likelihood(p, times[i], demos[i], noise, n_points)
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


# ---------------------------------------------------------------------------------------------------------------
# The structured density (cross_validate's fast path) against the old per-fold form and against exact arithmetic.

def _old_scores_at(times, demos, candidates, K, n_points):
    """:func:`_old_cross_validation_scores` at ``n_points`` scored phases (the literal per-fold implementation)."""
    return _old_cross_validation_scores(times, demos, candidates, K, n_points)


def _random_problem(rng, d, n_true, N, same_grid, noise, T=60):
    """``N`` demonstrations of a random ``n_true``-basis ProMP over ``d`` dimensions plus white noise; one shared
    time grid or each its own (lengths 20–100, durations 0.5–2 s, random offsets)."""
    nw = d * n_true
    A = rng.standard_normal((nw, nw)) * 0.3
    p = ProMP(GaussianBasis(n_true), d, 1.0, rng.standard_normal(nw), A @ A.T + 1e-3 * np.eye(nw))
    times, demos = [], []
    for _ in range(N):
        t = np.linspace(0.0, 1.0, T) if same_grid else np.unique(np.sort(rng.uniform(0, 2, int(rng.integers(20, 100)))))
        y = p.sample(1, np.linspace(0.0, 1.0, t.size), rng)[0]
        times.append(t)
        demos.append(y + noise * rng.standard_normal(y.shape))
    return times, demos


try:
    from hypothesis import given, settings as hsettings, strategies as st
except ImportError:  # pragma: no cover - hypothesis is in the test extras
    given = None

if given is not None:
    _candidate = st.fixed_dictionaries({
        "n_basis": st.integers(2, 9), "shrinkage": st.one_of(st.sampled_from([0.0, 1.0]), st.floats(0.0, 1.0)),
        "shrinkage_target": st.sampled_from(["diagonal", "blocks"]), "prior_strength": st.floats(0.5, 5.0),
        "prior_scale": st.floats(0.01, 0.2), "width": st.sampled_from([1.0, 1.25]),
        "ridge": st.sampled_from([1e-8, 1e-6])})

    @hsettings(max_examples=15, deadline=None)
    @given(seed=st.integers(0, 2**31), d=st.integers(1, 3), n_true=st.integers(3, 7), N=st.integers(3, 7),
           fold_frac=st.floats(0.0, 1.0), same_grid=st.booleans(), noise=st.sampled_from([1e-2, 1e-1]),
           candidates=st.lists(_candidate, min_size=1, max_size=4), n_points=st.sampled_from([50, 8]))
    def test_the_structured_density_gives_the_old_scores_on_well_conditioned_problems(
            seed, d, n_true, N, fold_frac, same_grid, noise, candidates, n_points):
        """Random ProMPs, fold counts, shared or own time grids, scored points below and above the basis count, and
        candidates varying every keyword the fast path takes: every held-out score equals the old per-fold fit's
        to 1e-9 relative.  "Well-conditioned": noise of 1–10 % of the data and basis widths ≤ 1.25 (measured over
        180 random problems of this kind before the test was written: 5e-11 relative at most; with noise 1e-3 and
        width 1.5 both forms lose digits and differ by up to 1e-8 — the exact-arithmetic test below says which
        one is right)."""
        rng = np.random.default_rng(seed)
        times, demos = _random_problem(rng, d, n_true, N, same_grid, noise)
        K = 2 + int(fold_frac * (N - 2))
        sel = cross_validate(times, demos, candidates, folds=K, n_points=n_points)
        for (cand, mean, per), old in zip(sel.scores, _old_scores_at(times, demos, candidates, K, n_points)):
            np.testing.assert_allclose(per, old, rtol=1e-9, atol=0)


def _exact_log_density(W_train, scale, nv, Phi, y_k, *, prior_scale=0.01, prior_strength=1.0, shrinkage=0.0,
                       shrinkage_target="blocks"):
    """The held-out log density of the module docstring in exact rational arithmetic from float64 inputs: the
    training weights ``W_train`` (as ``demo_weights`` gives them), the data scale, the noise σ², the basis rows
    ``Phi`` at the scored phases and the positions ``y_k``.  Σ_w as ``weight_distribution`` defines it, the
    dense ``(d k) × (d k)`` covariance ``H Σ_w Hᵀ + diag(σ²) ⊗ I_k`` and Gaussian elimination (no square root):
    ``log det`` from the exact pivots, ``rᵀ C⁻¹ r`` exact; only the final logarithms and sum are floating point."""
    import math
    from fractions import Fraction as Fr

    m, dn = W_train.shape
    k, n = Phi.shape
    d = dn // n
    Wf = [[Fr(float(x)) for x in row] for row in W_train]
    mu = [sum(Wf[i][a] for i in range(m)) / m for a in range(dn)]
    X = [[Wf[i][a] - mu[a] for i in range(m)] for a in range(dn)]
    kappa, rho = Fr(float(prior_strength)), Fr(float(shrinkage))
    c = 1 / (m - 1 + kappa)
    s2 = [Fr(float(prior_scale * scale[j])) ** 2 for j in range(d)]
    S = [[c * sum(X[a][i] * X[b][i] for i in range(m)) + (c * kappa * s2[a // n] if a == b else 0)
          for b in range(dn)] for a in range(dn)]
    if rho:
        keep = (lambda a, b: a // n == b // n) if shrinkage_target == "blocks" else (lambda a, b: a == b)
        S = [[S[a][b] if keep(a, b) else (1 - rho) * S[a][b] for b in range(dn)] for a in range(dn)]
    P = [[Fr(float(x)) for x in row] for row in Phi]
    dk = d * k
    C = [[Fr(0)] * dk for _ in range(dk)]
    for j in range(d):
        for l in range(d):
            PS = [[sum(P[t][a] * S[j * n + a][l * n + b] for a in range(n)) for b in range(n)] for t in range(k)]
            for t in range(k):
                for u in range(k):
                    C[j * k + t][l * k + u] = sum(PS[t][b] * P[u][b] for b in range(n))
        for t in range(k):
            C[j * k + t][j * k + t] += Fr(float(nv[j]))
    r = [Fr(float(y_k[t, j])) - sum(P[t][a] * mu[j * n + a] for a in range(n)) for j in range(d) for t in range(k)]
    A = [row[:] + [r[i]] for i, row in enumerate(C)]
    pivots = []
    for j in range(dk):
        pivots.append(A[j][j])
        for i in range(j + 1, dk):
            if A[i][j]:
                f = A[i][j] / A[j][j]
                A[i] = [a - f * b if col >= j else a for col, (a, b) in enumerate(zip(A[i], A[j]))]
    quad = sum(A[j][dk] * A[j][dk] / pivots[j] for j in range(dk))
    det = math.prod(pivots)
    logdet = math.log(det.numerator) - math.log(det.denominator)
    return -0.5 * (float(quad) + logdet + dk * math.log(2 * math.pi))


def _exact_scores(times, demos, cand, K, n_points):
    """Every held-out score of ``cand`` by :func:`_exact_log_density`, with the weights, data scale and noise of
    each training fold as the library computes them in floating point."""
    from wbc.promp.promp import data_scale, demo_weights

    N = len(demos)
    basis = GaussianBasis(cand["n_basis"], cand.get("width", 1.0))
    kw = {k: v for k, v in cand.items() if k not in ("n_basis", "width", "ridge")}
    per = np.empty(N)
    for f in range(K):
        train = [i for i in range(N) if i % K != f]
        W = demo_weights([times[i] for i in train], [demos[i] for i in train], basis)[0]
        scale = data_scale(np.concatenate([demos[i] for i in train]))
        nv = residual_variance([times[i] for i in train], [demos[i] for i in train], basis)
        for i in range(N):
            if i % K == f:
                idx = _score_points(times[i], n_points)
                Phi = basis((times[i][idx] - times[i][0]) / (times[i][-1] - times[i][0]), 0)[0]
                per[i] = _exact_log_density(W, scale, nv, Phi, demos[i][idx], **kw)
    return per


def _ill_conditioned(kind):
    """Small problems (2 dimensions, 4 demonstrations, 6 scored phases) of five kinds of ill-conditioning."""
    rng = np.random.default_rng({"in the span": 1, "constant dimension": 2, "singular": 3, "tiny prior": 4,
                                 "wide basis": 5}[kind])
    noise = {"in the span": 0.0, "wide basis": 1e-4}.get(kind, 1e-2)
    times, demos = _random_problem(rng, 2, 4, 4, kind != "wide basis", noise, T=40)
    if kind == "constant dimension":
        for y in demos:
            y[:, 0] = 0.7  # noise at its floor (1e-6 · 0.7)² there, the other dimension ordinary
    cands = {"in the span": [{"n_basis": 4, "shrinkage": 0.5, "shrinkage_target": "diagonal"}, {"n_basis": 5}],
             "constant dimension": [{"n_basis": 4, "prior_strength": 5.0, "prior_scale": 0.001},
                                    {"n_basis": 3, "shrinkage": 0.9, "shrinkage_target": "blocks"}],
             "singular": [{"n_basis": 4, "prior_strength": 0.0}, {"n_basis": 3, "prior_strength": 0.0}],
             "tiny prior": [{"n_basis": 4, "prior_strength": 1e-10, "prior_scale": 1e-6, "shrinkage": 0.3}],
             "wide basis": [{"n_basis": 5, "width": 2.5, "shrinkage": 0.5}]}[kind]
    return times, demos, cands


@pytest.mark.parametrize("kind", ["in the span", "constant dimension", "singular", "tiny prior", "wide basis"])
def test_the_structured_density_is_exact_where_the_old_form_loses_digits(kind):
    """On ill-conditioned problems the two floating-point forms can differ by more than rounding, so the reference
    is exact arithmetic (:func:`_exact_log_density`, from the same float64 weights, scale and noise): the
    structured form is within 1e-9 of it relative to the score, or to ``d k`` nats where the score is smaller
    (a score near 0 is the difference of terms of that order: here ``k log σ²`` is −170 nats per dimension).
    The floor was set after seeing 4.4e-9 nats on a score of 3.8 nats (a constant dimension, where the old form
    is off by the same 4.3e-9); elsewhere the structured form was within 2e-12 relative.  Measured on these
    problems when the test was written, the old (d n)-sized form was off the exact density by up to 9.3e-4
    relative where the data lie in the basis' span (noise at its floor; the structured form 1.9e-13), and on a
    random constant-dimension problem of the same kind by 2.7e-2 (45.65 against 46.91 nats): where the two
    forms differ, the old one is wrong."""
    times, demos, cands = _ill_conditioned(kind)
    K = len(demos)
    d, k = demos[0].shape[1], 6
    sel = cross_validate(times, demos, cands, folds=K, n_points=k)
    for (cand, _, per) in sel.scores:
        exact = _exact_scores(times, demos, cand, K, k)
        assert (np.abs(per - exact) <= 1e-9 * np.maximum(np.abs(exact), d * k)).all(), (cand, per - exact)


def test_where_the_structured_form_cannot_factor_the_general_form_scores(monkeypatch):
    """A block ``σ²_j I + R D_ρj Rᵀ`` that is not numerically positive definite (a LinAlgError in the structured
    form) sends cross_validate to the per-fold fits: the same selection as ``fit=`` a function of one's own."""
    import wbc.promp.selection as sel_mod

    p = _true_promp(n_basis=6, d=2, seed=9)
    times, demos = _demos(p, 5, 0.01, seed=9)
    grid = [{"n_basis": 6, "shrinkage": 0.5}, {"n_basis": 4}]

    def fail(*args, **kwargs):
        raise np.linalg.LinAlgError("not positive definite")

    monkeypatch.setattr(sel_mod, "_structured_densities", fail)
    a = cross_validate(times, demos, grid)
    b = cross_validate(times, demos, grid, fit=lambda t, y, **kw: ProMP.fit(t, y, **kw))
    assert a.best == b.best
    for (_, m, per), (_, mb, perb) in zip(a.scores, b.scores):
        assert m == mb and np.array_equal(per, perb)
