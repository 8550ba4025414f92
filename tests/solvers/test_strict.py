"""The strict hierarchy: null-space projection, Table I weightings, the Σx → 0 limit."""

import numpy as np
import pytest

from wbc import Gaussian, SoftConstraint
from wbc.errors import ConfigError
from wbc.solvers import make_solver
from tests.helpers import random_problem, random_spd

#: every test here on both kernels of the cascade (tests/conftest.py)
pytestmark = pytest.mark.usefixtures("kernel")


def weighting_cov(weighting, prior, M):
    return {"identity": np.eye(prior.dim), "mass": np.linalg.inv(M), "prior": prior.cov}[weighting]


@pytest.mark.parametrize("weighting", ["identity", "mass", "prior"])
def test_single_task_equals_table_I_pseudo_inverse(weighting):
    rng = np.random.default_rng(10)
    prior, cs = random_problem(rng, 7, [3], hard=[True])
    M = random_spd(rng, 7)
    kw = {"mass_matrix": M} if weighting == "mass" else {}
    res = make_solver("strict", weighting=weighting).solve(prior, cs, **kw)
    W = weighting_cov(weighting, prior, M)
    A, b = cs[0].A, cs[0].b
    Jd = W @ A.T @ np.linalg.inv(A @ W @ A.T)  # Table I rows 1–2 (and the prior-weighted one)
    expect = Jd @ b + (np.eye(7) - Jd @ A) @ prior.mean
    np.testing.assert_allclose(res.mean, expect, rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize("weighting", ["identity", "mass", "prior"])
def test_lower_tasks_never_change_higher_tasks(weighting):
    rng = np.random.default_rng(11)
    n = 12
    prior, cs = random_problem(rng, n, [3, 3, 2, 4])
    M = random_spd(rng, n)
    kw = {"mass_matrix": M} if weighting == "mass" else {}
    solver = make_solver("strict", weighting=weighting)
    for k in range(1, len(cs)):
        upper = solver.solve(prior, cs[:k], **kw).mean
        full = solver.solve(prior, cs, **kw).mean
        for c in cs[:k]:
            np.testing.assert_allclose(c.A @ full, c.A @ upper, atol=1e-9)


@pytest.mark.parametrize("weighting", ["identity", "mass", "prior"])
def test_bayes_converges_to_strict_as_alpha_goes_to_zero(weighting):
    """Sec. IV-A: Σx = αI, α → 0 hardens the Bayesian cascade into the strict hierarchy."""
    rng = np.random.default_rng(12)
    n = 10
    prior, cs = random_problem(rng, n, [3, 2, 3])
    M = random_spd(rng, n)
    kw = {"mass_matrix": M} if weighting == "mass" else {}
    strict = make_solver("strict", weighting=weighting).solve(prior, cs, **kw)
    Sq = weighting_cov(weighting, prior, M)
    errors = []
    alphas = [1e-1, 1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8]
    for alpha in alphas:
        soft = [SoftConstraint(c.A, c.b, alpha * np.eye(c.rows), c.name) for c in cs]
        bayes = make_solver("bayes").solve(Gaussian(prior.mean, Sq), soft)
        errors.append(np.abs(bayes.mean - strict.mean).max())
        np.testing.assert_array_less(np.abs(bayes.cov - strict.cov).max(), 1e3 * alpha + 1e-9)
    # Monotone, and linear in α: the error shrinks ~10× per decade.
    assert all(e2 < e1 for e1, e2 in zip(errors, errors[1:]))
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert np.all(ratios[2:] > 5) and errors[-1] < 1e-6 * max(1.0, np.abs(strict.mean).max())


def test_mass_weighting_needs_the_mass_matrix():
    rng = np.random.default_rng(13)
    prior, cs = random_problem(rng, 4, [2])
    with pytest.raises(ConfigError, match="mass_matrix"):
        make_solver("strict", weighting="mass").solve(prior, cs)
    with pytest.raises(ConfigError, match="mass_matrix"):
        make_solver("strict").solve(prior, cs, mass_matrix=np.eye(4))


def test_overdetermined_lower_task_is_flagged_and_upper_kept():
    rng = np.random.default_rng(14)
    n = 5
    prior, cs = random_problem(rng, n, [4, 3])  # 4 + 3 > 5: the second cannot be met
    res = make_solver("strict").solve(prior, cs)
    np.testing.assert_allclose(cs[0].A @ res.mean, cs[0].b, atol=1e-9)
    assert res.incompatible == ("t1",)
    assert np.isfinite(res.mean).all()


def test_singular_task_is_finite_and_flagged():
    n = 4
    A = np.zeros((2, n))
    A[0, 1] = 1.0
    A[1, 1] = 1.0  # two identical rows: rank 1, inconsistent targets
    c = SoftConstraint(A, [1.0, 3.0], 0.0, "sing")
    res = make_solver("strict").solve(Gaussian(np.zeros(n), np.eye(n)), [c])
    assert np.isfinite(res.mean).all()
    assert res.mean[1] == pytest.approx(2.0)  # least squares between the two rows
    assert res.diagnostics[0].incompatible


def test_strict_covariance_is_the_null_space_of_all_tasks():
    rng = np.random.default_rng(15)
    prior, cs = random_problem(rng, 8, [2, 3])
    res = make_solver("strict").solve(prior, cs)
    for c in cs:
        np.testing.assert_allclose(c.A @ res.cov, 0, atol=1e-10)
    assert np.linalg.matrix_rank(res.cov, tol=1e-9) == 8 - 5


def _one_zero_eigenvalue_problem(seed: int) -> tuple[Gaussian, SoftConstraint, np.ndarray]:
    """The review's t12: Σq = V diag(0, 1, …, 5) Vᵀ (the zero eigenvalue rounds to ±2e-16), one hard 2-row task."""
    rng = np.random.default_rng(seed)
    n = 6
    V, _ = np.linalg.qr(rng.standard_normal((n, n)))
    C = (V * np.arange(6.0)) @ V.T
    prior = Gaussian(rng.standard_normal(n), 0.5 * (C + C.T))
    c = SoftConstraint(rng.standard_normal((2, n)), rng.standard_normal(2), 0.0, "hand")
    return prior, c, V[:, 0]


def test_prior_weighting_with_one_zero_eigenvalue_stays_in_the_range():
    for seed in range(40):
        prior, c, v0 = _one_zero_eigenvalue_problem(seed)
        res = make_solver("strict", weighting="prior").solve(prior, [c])
        ref = make_solver("bayes").solve(prior, [c])  # hard task: bayes is the prior-weighted inverse
        assert abs(v0 @ (res.mean - prior.mean)) < 1e-9
        np.testing.assert_allclose(res.mean, ref.mean, atol=1e-8 * (1 + np.abs(ref.mean).max()))
        np.testing.assert_allclose(c.A @ res.mean, c.b, atol=1e-9)
        assert abs(v0 @ res.cov @ v0) < 1e-9


def test_covariance_range_root_drops_the_near_zero_eigenvalue():
    from wbc.linalg import range_root as covariance_range_root

    prior, _, v0 = _one_zero_eigenvalue_problem(1)
    L, V, w = covariance_range_root(prior.cov)
    assert L.shape == (6, 5) and V.shape == (6, 5) and w.shape == (5,)
    np.testing.assert_allclose(L @ L.T, prior.cov, atol=1e-12)
    assert np.abs(v0 @ V).max() < 1e-12


def _nearly_dependent(eps: float) -> tuple[Gaussian, list[SoftConstraint]]:
    prior = Gaussian(np.zeros(3), np.diag([1.0, 2.0, 3.0]))
    a = np.array([[1.0, 1.3, 0.2]])
    clash = SoftConstraint(0.7 * a + np.array([[0.0, eps, 0.0]]), [5.0], 0.0, "clash")
    return prior, [SoftConstraint(a, [1.0], 0.0, "top"), clash]


@pytest.mark.parametrize("weighting", ["identity", "prior"])
def test_nearly_dependent_hard_task_is_dropped_and_flagged(weighting):
    """The review's t20: only 1e-7 of the lower task survives the projection: dropped, flagged (as bayes)."""
    prior, cs = _nearly_dependent(1e-7)
    res = make_solver("strict", weighting=weighting).solve(prior, cs)
    assert res.incompatible == ("clash",)
    assert np.abs(res.mean).max() < 1.0  # was 5.4e7, unflagged
    np.testing.assert_allclose(cs[0].A @ res.mean, cs[0].b, atol=1e-12)
    if weighting == "prior":
        ref = make_solver("bayes").solve(prior, cs)
        assert ref.incompatible == ("clash",)
        np.testing.assert_allclose(res.mean, ref.mean, atol=1e-10)


def test_near_singularity_above_the_tolerance_keeps_the_classic_large_acceleration():
    """1e-4 of the lower task survives: met exactly, with the large q̈ of the undamped inverse."""
    prior, cs = _nearly_dependent(1e-4)
    res = make_solver("strict").solve(prior, cs)
    assert res.incompatible == ()
    assert np.abs(res.mean).max() > 1e4
    for c in cs:
        np.testing.assert_allclose(c.A @ res.mean, c.b, atol=1e-9)


def test_task_without_rows_is_not_incompatible():
    rng = np.random.default_rng(16)
    prior, cs = random_problem(rng, 4, [2])
    empty = SoftConstraint(np.zeros((0, 4)), np.zeros(0), np.zeros((0, 0)), "empty")
    for weighting in ("identity", "prior"):
        res = make_solver("strict", weighting=weighting).solve(prior, [empty] + cs)
        d = res.diagnostics[0]
        assert not d.incompatible and d.condition_number == 1.0
    assert not make_solver("bayes").solve(prior, [empty] + cs).diagnostics[0].incompatible


def test_diagnostics_are_lazy():
    rng = np.random.default_rng(17)
    prior, cs = random_problem(rng, 7, [3, 3], hard=[True, True])
    res = make_solver("strict").solve(prior, cs)
    assert callable(res._diagnostics)
    assert len(res.diagnostics) == 2 and not callable(res._diagnostics)


def test_kept_directions_are_a_prefix():
    from wbc.solvers.hierarchy import kept_directions

    # the projection collapsed the large direction, the small one is intact: both dropped
    assert not kept_directions(np.array([1e-7, 1e-7]), np.array([1.0, 1e-7]), 1e-10, 1e-6).any()
    assert kept_directions(np.array([1.0, 1e-3]), np.array([1.0, 1e-3]), 1e-10, 1e-6).all()
    assert list(kept_directions(np.array([1.0, 1e-11]), np.array([1.0, 1e-3]), 1e-10, 1e-6)) == [True, False]
