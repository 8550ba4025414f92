"""placo as an external backend of Eq. 13 agrees with qp and bayes (posterior)."""

import numpy as np
import pytest

from comparisons.peers import register_peers
from tests.helpers import random_problem
from wbc import make_solver

register_peers()


@pytest.mark.parametrize("seed", range(5))
def test_placo_equals_single_step_conditioning(seed):
    rng = np.random.default_rng(seed)
    prior, cs = random_problem(rng, int(rng.integers(3, 15)), [2, 3, 1])
    ref = make_solver("bayes", covariance="posterior").solve(prior, cs)
    res = make_solver("placo").solve(prior, cs)
    np.testing.assert_allclose(res.mean, ref.mean, rtol=1e-6, atol=1e-6)


def test_placo_hard_tasks_and_bounds_match_qp():
    rng = np.random.default_rng(9)
    prior, cs = random_problem(rng, 8, [2, 2], hard=[True, False])
    lb = -0.5 * np.ones(8)  # active: the free solution reaches 1.12
    ub = 0.5 * np.ones(8)
    a = make_solver("placo").solve(prior, cs, lb=lb, ub=ub)
    b = make_solver("qp", backend="daqp").solve(prior, cs, lb=lb, ub=ub)
    np.testing.assert_allclose(a.mean, b.mean, atol=1e-6)
    assert (a.mean <= ub + 1e-9).all() and (a.mean >= lb - 1e-9).all()
