"""The Bayesian cascade (Eq. 7–9) against independent formulas."""

from itertools import permutations

import numpy as np
import pytest

from wbc import Gaussian, SoftConstraint
from wbc.gaussian import condition
from wbc.solvers import make_solver
from tests.helpers import information_form, random_problem

#: every test here on both kernels of the cascade (tests/conftest.py)
pytestmark = pytest.mark.usefixtures("kernel")


def naive_step(mu, Sq, A, b, Sx, marginal):
    """Eq. 7–9 written literally with an explicit inverse."""
    Jd = Sq @ A.T @ np.linalg.inv(Sx + A @ Sq @ A.T)  # Eq. 9
    N = np.eye(len(mu)) - Jd @ A
    mean = Jd @ b + N @ mu  # Eq. 7
    cov = N @ Sq + (Jd @ Sx @ Jd.T if marginal else 0)  # Eq. 8
    return mean, cov


@pytest.mark.parametrize("mode", ["marginal", "posterior"])
def test_cascade_equals_literal_equations(mode):
    rng = np.random.default_rng(1)
    prior, cs = random_problem(rng, 9, [3, 2, 4])
    res = make_solver("bayes", covariance=mode).solve(prior, cs)
    mu, S = prior.mean, prior.cov
    for c in cs:
        mu, S = naive_step(mu, S, c.A, c.b, c.cov, mode == "marginal")
    np.testing.assert_allclose(res.mean, mu, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(res.cov, S, rtol=1e-10, atol=1e-10)


def test_posterior_equals_single_step_in_any_order():
    rng = np.random.default_rng(2)
    prior, cs = random_problem(rng, 8, [2, 3, 1, 2])
    ref_mean, ref_cov = information_form(prior, cs)
    solver = make_solver("bayes", covariance="posterior")
    for order in permutations(range(len(cs))):
        res = solver.solve(prior, [cs[i] for i in order])
        np.testing.assert_allclose(res.mean, ref_mean, rtol=1e-9, atol=1e-10)
        np.testing.assert_allclose(res.cov, ref_cov, rtol=1e-9, atol=1e-10)


def test_marginal_depends_on_order_but_not_for_one_task():
    """Eq. 8 is not plain conditioning: with several tasks the order matters."""
    rng = np.random.default_rng(3)
    prior, cs = random_problem(rng, 6, [2, 2])
    s = make_solver("bayes")
    a = s.solve(prior, cs)
    b = s.solve(prior, cs[::-1])
    assert np.abs(a.mean - b.mean).max() > 1e-6
    # One task: marginal covariance = posterior covariance + J† Σx J†ᵀ.
    post = make_solver("bayes", covariance="posterior").solve(prior, cs[:1])
    marg = s.solve(prior, cs[:1])
    np.testing.assert_allclose(post.mean, marg.mean, atol=1e-12)
    c = cs[0]
    Jd = prior.cov @ c.A.T @ np.linalg.inv(c.cov + c.A @ prior.cov @ c.A.T)
    np.testing.assert_allclose(marg.cov - post.cov, Jd @ c.cov @ Jd.T, atol=1e-10)


def test_marginal_covariance_is_the_spread_over_the_task_distribution():
    """Eq. 6: integrating the posterior over ẍ ~ N(μx, Σx) (Monte Carlo) gives Eq. 8."""
    rng = np.random.default_rng(4)
    prior, cs = random_problem(rng, 4, [2])
    c = cs[0]
    res = make_solver("bayes").solve(prior, cs)
    # Posterior mean as a function of the observed task value, posterior cov constant.
    xs = rng.multivariate_normal(c.b, c.cov, size=200_000)
    Jd = prior.cov @ c.A.T @ np.linalg.inv(c.cov + c.A @ prior.cov @ c.A.T)
    means = prior.mean + (xs - c.A @ prior.mean) @ Jd.T
    post_cov = (np.eye(4) - Jd @ c.A) @ prior.cov
    mc_cov = np.cov(means.T) + post_cov
    np.testing.assert_allclose(mc_cov, res.cov, atol=0.02 * np.abs(res.cov).max())


def test_condition_function_matches_solver_single_step():
    rng = np.random.default_rng(5)
    prior, cs = random_problem(rng, 5, [3])
    c = cs[0]
    mean, cov, step = condition(prior.mean, prior.cov, c.A, c.b, c.cov)
    res = make_solver("bayes").solve(prior, cs)
    np.testing.assert_allclose(mean, res.mean)
    np.testing.assert_allclose(cov, res.cov)
    S = c.cov + c.A @ prior.cov @ c.A.T
    assert step.condition_number == pytest.approx(np.linalg.cond(S, 1), rel=0.5)


def test_hard_task_is_met_exactly_and_the_prior_fills_the_null_space():
    rng = np.random.default_rng(6)
    prior, cs = random_problem(rng, 7, [3], hard=[True])
    res = make_solver("bayes").solve(prior, cs)
    np.testing.assert_allclose(cs[0].A @ res.mean, cs[0].b, atol=1e-10)
    # The covariance has no spread along the constrained directions.
    np.testing.assert_allclose(cs[0].A @ res.cov @ cs[0].A.T, 0, atol=1e-10)
    assert res.diagnostics[0].incompatible is False


def test_singular_hard_task_is_finite_and_flagged():
    """A singular Jacobian with a hard task: S is singular, the answer stays finite."""
    n = 5
    A = np.zeros((2, n))
    A[0, 0] = 1.0
    A[1, 0] = 2.0  # rank 1
    c = SoftConstraint(A, [1.0, 2.0], np.zeros((2, 2)), name="singular")
    prior = Gaussian(np.zeros(n), np.eye(n))
    res = make_solver("bayes").solve(prior, [c])
    assert np.isfinite(res.mean).all() and np.isfinite(res.cov).all()
    np.testing.assert_allclose(A @ res.mean, [1.0, 2.0], atol=1e-9)  # consistent: still met
    d = res.diagnostics[0]
    assert d.incompatible and d.name == "singular"
    assert d.condition_number > 1e10


def test_conflicting_hard_tasks_flag_the_lower_one_by_name():
    n = 3
    prior = Gaussian(np.zeros(n), np.eye(n))
    top = SoftConstraint(np.eye(n)[:2], [1.0, 0.0], np.zeros((2, 2)), "top")
    clash = SoftConstraint(np.eye(n)[:1], [5.0], np.zeros((1, 1)), "clash")
    res = make_solver("bayes").solve(prior, [top, clash])
    assert np.isfinite(res.mean).all()
    np.testing.assert_allclose(res.mean[:2], [1.0, 0.0], atol=1e-9)  # the top task wins
    assert res.incompatible == ("clash",)
    assert "INCOMPATIBLE" in res.status() and "clash" in res.status()


def test_cond_threshold_is_configurable():
    rng = np.random.default_rng(7)
    prior, cs = random_problem(rng, 4, [2])
    cond = make_solver("bayes").solve(prior, cs).diagnostics[0].condition_number
    assert not make_solver("bayes", cond_threshold=cond * 2).solve(prior, cs).diagnostics[0].incompatible
    assert make_solver("bayes", cond_threshold=cond / 2).solve(prior, cs).diagnostics[0].incompatible


def test_low_variance_task_dominates_high_variance_prior():
    """Priority is accuracy: as Σx shrinks relative to Σq the task is met more exactly."""
    n = 4
    prior = Gaussian(np.zeros(n), np.eye(n))
    A = np.ones((1, n))
    errs = []
    for s in [10.0, 1.0, 0.1, 0.01]:
        res = make_solver("bayes").solve(prior, [SoftConstraint(A, [1.0], [[s]])])
        errs.append(abs(float((A @ res.mean)[0] - 1.0)))
    assert all(e1 > e2 for e1, e2 in zip(errs, errs[1:]))
    # Analytic: A μ = 4 / (4 + s)
    assert errs[0] == pytest.approx(1 - 4 / 14)


def test_inputs_are_not_modified():
    rng = np.random.default_rng(8)
    prior, cs = random_problem(rng, 6, [2, 3])
    snap = [prior.mean.copy(), prior.cov.copy()] + [x.copy() for c in cs for x in (c.A, c.b, c.cov)]
    make_solver("bayes").solve(prior, cs)
    after = [prior.mean, prior.cov] + [x for c in cs for x in (c.A, c.b, c.cov)]
    for a, b in zip(snap, after):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("k", [0.3, 0.7, 1.7])
def test_a_one_row_hard_task_in_conflict_is_flagged_not_inverted(k):
    """A 1-row S has condition number 1: the conflict must be caught by its size, not its conditioning.

    The second row differs from a multiple of the first by 1e-7: what is left
    of it after the first task is ~1e-14, and without a floor on the pivot it
    was inverted into accelerations of ~5e7 (measured).
    """
    prior = Gaussian(np.zeros(3), np.diag([1.0, 2.0, 3.0]))
    a = np.array([[1.0, 1.3, 0.2]])
    top = SoftConstraint(a, [1.0], 0.0, "top")
    clash = SoftConstraint(k * a + np.array([[0.0, 1e-7, 0.0]]), [5.0], 0.0, "clash")
    res = make_solver("bayes").solve(prior, [top, clash])
    assert res.incompatible == ("clash",)
    assert np.abs(res.mean).max() < 10
    np.testing.assert_allclose(a @ res.mean, [1.0], atol=1e-9)


def test_hardening_conflicting_tasks_needs_graded_variances():
    """Sec. IV-A, precisely: Σx → 0 recovers the strict hierarchy for conflicting tasks only if
    the higher task hardens faster (α² above α); a uniform αI keeps a weighted compromise.

    n = 2: the top task wants q̈₀ = 1; the lower 2-row task wants q̈₀ ± q̈₁ = 0, which
    conflicts with it.  strict keeps the top task exact.
    """
    prior = Gaussian(np.zeros(2), np.eye(2))
    top_A, low_A = np.array([[1.0, 0.0]]), np.array([[1.0, 1.0], [1.0, -1.0]])
    strict = make_solver("strict").solve(prior, [SoftConstraint(top_A, [1.0], 0.0), SoftConstraint(low_A, [0.0, 0.0], 0.0)])
    assert (top_A @ strict.mean)[0] == pytest.approx(1.0)
    for alpha in (1e-4, 1e-6, 1e-8):
        graded = make_solver("bayes").solve(prior, [SoftConstraint(top_A, [1.0], alpha**2), SoftConstraint(low_A, [0.0, 0.0], alpha * np.eye(2))])
        uniform = make_solver("bayes").solve(prior, [SoftConstraint(top_A, [1.0], alpha), SoftConstraint(low_A, [0.0, 0.0], alpha * np.eye(2))])
        assert abs((top_A @ graded.mean)[0] - 1.0) < 10 * alpha
        assert abs((top_A @ uniform.mean)[0] - 1.0) > 0.5  # the compromise does not vanish


def test_the_kernel_fixture_selects_the_kernel_every_backend_gets(kernel):
    """The parametrization is real: under "numpy" a default-built backend runs the numpy kernel."""
    from wbc.solvers import cascade

    for name in ("bayes", "damped", "qp"):
        got = make_solver(name)._compiled
        assert got is (None if kernel == "numpy" else cascade.COMPILED)
