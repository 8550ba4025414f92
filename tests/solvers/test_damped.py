"""Damped least squares: the Bayesian cascade with Σq = I, Σx = λI."""

import numpy as np
import pytest

from wbc import Gaussian, SoftConstraint
from wbc.solvers import make_solver
from tests.helpers import random_problem

#: every test here on both kernels of the cascade (tests/conftest.py)
pytestmark = pytest.mark.usefixtures("kernel")


@pytest.mark.parametrize("lam", [1e-4, 1e-2, 1.0])
def test_damped_equals_bayes_with_substituted_covariances(lam):
    rng = np.random.default_rng(20)
    prior, cs = random_problem(rng, 9, [3, 2, 3], hard=[False, True, False])
    res = make_solver("damped", lam=lam).solve(prior, cs)
    subst = [SoftConstraint(c.A, c.b, 0.0 if c.hard else lam * np.eye(c.rows), c.name) for c in cs]
    ref = make_solver("bayes").solve(Gaussian(prior.mean, np.eye(9)), subst)
    np.testing.assert_allclose(res.mean, ref.mean, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(res.cov, ref.cov, rtol=1e-12, atol=1e-12)


def test_damped_single_task_is_the_classic_dls_formula():
    rng = np.random.default_rng(21)
    n, m, lam = 7, 3, 0.05
    J = rng.standard_normal((m, n))
    xdd = rng.standard_normal(m)
    q0 = rng.standard_normal(n)
    res = make_solver("damped", lam=lam).solve(Gaussian(q0, np.eye(n)), [SoftConstraint(J, xdd, np.eye(m))])
    Jd = J.T @ np.linalg.inv(J @ J.T + lam * np.eye(m))  # Jᵀ(JJᵀ + λI)⁻¹
    np.testing.assert_allclose(res.mean, Jd @ xdd + (np.eye(n) - Jd @ J) @ q0, atol=1e-12)


def test_damping_stays_finite_at_a_singularity_where_strict_explodes():
    """The reason for λI (Sec. IV-A): near a singular Jacobian the undamped inverse blows up."""
    n = 3
    eps = 1e-7
    J = np.array([[1.0, 0.0, 0.0], [1.0, eps, 0.0]])  # nearly rank 1
    c = SoftConstraint(J, [0.0, 1.0], 0.0, "near_singular")
    prior = Gaussian(np.zeros(n), np.eye(n))
    strict = make_solver("strict").solve(prior, [c])
    soft = SoftConstraint(J, [0.0, 1.0], np.eye(2), "near_singular")
    damped = make_solver("damped", lam=1e-2).solve(prior, [soft])
    assert np.abs(strict.mean).max() > 1e6
    assert np.abs(damped.mean).max() < 100
