"""Limits in the Bayesian backends (``bayes``, ``damped``) and in ``strict``: :mod:`wbc.solvers.limited`.

Stated tolerances:

* no limit active: the result is the unconstrained cascade's, bit for bit;
* ``bayes`` with ``covariance="posterior"`` under limits vs. ``qp`` under the same
  limits (the posterior's exponent is Eq. 13's objective): 1e-8 relative;
* the limited mode vs. a brute-force enumeration of active sets of
  ``min (x − μ)ᵀ Σ⁻¹ (x − μ)`` s.t. the limits: 1e-7 relative;
* graded ``Σx → 0`` (``Σx_1 = α²``, ``Σx_2 = α``) vs. ``hqp`` with
  ``weighting="prior"`` and the limits on top: the error falls like ``α``
  (measured: ×10 per decade of ``α``, from 1e-2 to 1e-4, on these problems).
  At ``α = 1e-5`` (``Σx_1 = 1e-10`` against a prior of ~1–20) the error stops
  falling at ~1e-5 relative: the rounding of the covariance form of the cascade
  (its spread is ~1e11).  With three graded tasks (``Σx_1 = α³``) the spread
  passes ``1/RANGE_RCOND`` = 1e14 near ``α = 1e-4``, and precise directions are
  taken for fixed ones (docs/solvers.md); ``qp``, in the precision form, still
  resolves them.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tests.helpers import random_problem, random_spd
from wbc import Gaussian, SoftConstraint, make_solver
from wbc.errors import ConfigError, InfeasibleError, UnknownNameError
from wbc.problem import Limits
from wbc.solvers import cascade as cascade_module
from wbc.solvers.limited import demand_met

pytestmark = pytest.mark.usefixtures("kernel")


def rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(a - b).max() / (1.0 + np.abs(b).max()))


def box(n: int, r: float) -> dict[str, np.ndarray]:
    return {"lb": -r * np.ones(n), "ub": r * np.ones(n)}


# --------------------------------------------------------------------------- no limit active


@pytest.mark.parametrize("name", ["bayes", "damped", "strict"])
@pytest.mark.parametrize("seed", range(5))
def test_no_active_limit_is_bit_for_bit_the_unlimited_solve(name: str, seed: int) -> None:
    rng = np.random.default_rng(seed)
    prior, cons = random_problem(rng, 6, [2, 3, 1], hard=[True, False, False])
    solver = make_solver(name)
    free = solver.solve(prior, cons)
    r = 10.0 * (1.0 + np.abs(free.mean).max())
    G = rng.standard_normal((2, 6))
    for kw in (box(6, r), {"G": G, "h": G @ free.mean + 1.0}, {"limits": Limits.checked(6, **box(6, r))}):
        lim = solver.solve(prior, cons, **kw)
        assert np.array_equal(lim.mean, free.mean)
        assert np.array_equal(lim.cov, free.cov)
        assert lim.diagnostics == free.diagnostics
        assert lim.limited == () and all(d.demand_met == 1.0 for d in lim.diagnostics)


# --------------------------------------------------------------------------- the posterior's mode is Eq. 13's optimum


def _limited_problem(data: st.DataObject) -> tuple[Gaussian, list[SoftConstraint], dict[str, np.ndarray]]:
    seed = data.draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    n = data.draw(st.integers(2, 7))
    k = data.draw(st.integers(1, 3))
    rows = [data.draw(st.integers(1, n)) for _ in range(k)]
    hard = [data.draw(st.booleans()) and sum(rows[: i + 1]) < n for i in range(k)]
    prior, cons = random_problem(rng, n, rows, hard=hard, eig=(0.05, 20.0))
    cons = [SoftConstraint(c.A, 5.0 * c.b, c.cov, name=c.name) for c in cons]  # demands the limits cut
    kw: dict[str, np.ndarray] = {}
    if data.draw(st.booleans()):
        kw.update(box(n, data.draw(st.floats(0.3, 3.0))))
    if data.draw(st.booleans()) or not kw:
        m = data.draw(st.integers(1, 3))
        kw["G"] = rng.standard_normal((m, n))
        kw["h"] = rng.uniform(0.1, 1.0, m)
    return prior, cons, kw


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_posterior_mode_under_limits_equals_qp(data: st.DataObject) -> None:
    prior, cons, kw = _limited_problem(data)
    q = make_solver("qp").solve(prior, cons, **kw)
    b = make_solver("bayes", covariance="posterior").solve(prior, cons, **kw)
    assert rel(b.mean, q.mean) < 1e-8
    assert b.incompatible == q.incompatible


@pytest.mark.parametrize("backend", ["daqp", "quadprog", "proxqp"])
def test_every_qp_backend_gives_the_same_mode(backend: str) -> None:
    rng = np.random.default_rng(2)
    prior, cons = random_problem(rng, 6, [3, 2], hard=[True, False])
    cons = [SoftConstraint(c.A, 10 * c.b, c.cov, name=c.name) for c in cons]
    kw = box(6, 0.5)
    ref = make_solver("bayes").solve(prior, cons, **kw)
    assert ref.info["active_limits"] > 0
    res = make_solver("bayes", backend=backend).solve(prior, cons, **kw)
    assert rel(res.mean, ref.mean) < 1e-7


# --------------------------------------------------------------------------- against brute force


def brute_force_mode(mu: np.ndarray, Sigma: np.ndarray, C: np.ndarray, d: np.ndarray) -> np.ndarray:
    """``argmin (x − μ)ᵀ Σ⁻¹ (x − μ)`` s.t. ``C x ≤ d`` by enumerating active sets (Σ positive definite).

    For an active set ``S``: ``x = μ − Σ C_Sᵀ λ``, ``C_S x = d_S``; kept when
    ``λ ≥ 0`` and every row holds.  The optimum is the unique KKT point.
    """
    best, best_val = None, np.inf
    m = C.shape[0]
    P = np.linalg.inv(Sigma)
    for k in range(0, min(m, mu.shape[0]) + 1):
        for S in itertools.combinations(range(m), k):
            S = list(S)
            if S:
                CS = C[S]
                K = CS @ Sigma @ CS.T
                if np.linalg.matrix_rank(K) < len(S):
                    continue
                lam = np.linalg.solve(K, CS @ mu - d[S])
                if (lam < -1e-10).any():
                    continue
                x = mu - Sigma @ CS.T @ lam
            else:
                x = mu.copy()
            if (C @ x - d <= 1e-9 * (1 + np.abs(d).max())).all():
                val = (x - mu) @ P @ (x - mu)
                if val < best_val:
                    best, best_val = x, val
    assert best is not None
    return best


@pytest.mark.parametrize("name", ["bayes", "damped"])
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_limited_mode_against_brute_force_active_sets(name: str, data: st.DataObject) -> None:
    seed = data.draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    n = data.draw(st.integers(2, 4))
    prior, cons = random_problem(rng, n, [data.draw(st.integers(1, n))], eig=(1e-3, 1e2))
    cons = [SoftConstraint(c.A, 5.0 * c.b, c.cov, name=c.name) for c in cons]
    solver = make_solver(name)
    free = solver.solve(prior, cons)
    r = data.draw(st.floats(0.1, 2.0))
    m = data.draw(st.integers(0, 2))
    G = rng.standard_normal((m, n))
    h = rng.uniform(0.0, 1.0, m)
    res = solver.solve(prior, cons, lb=-r * np.ones(n), ub=r * np.ones(n), G=G if m else None, h=h if m else None)
    C = np.concatenate([np.eye(n), -np.eye(n), G])
    d = np.concatenate([r * np.ones(n), r * np.ones(n), h])
    ref = brute_force_mode(free.mean, free.cov, C, d)
    assert rel(res.mean, ref) < 1e-7


# --------------------------------------------------------------------------- graded Σx → 0 tends to hqp


@pytest.mark.parametrize("covariance", ["posterior", "marginal"])
@pytest.mark.parametrize("seed", range(8))
def test_graded_tasks_tend_to_hqp_with_the_limits_on_top(covariance: str, seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    n = 7
    prior = Gaussian(rng.standard_normal(n), random_spd(rng, n, 0.1, 20.0))
    As = [rng.standard_normal((2, n)) for _ in range(2)]
    bs = [3.0 * rng.standard_normal(2) for _ in range(2)]
    kw = box(n, 1.0)
    hard = [SoftConstraint(A, b, np.zeros((2, 2)), name=f"t{i}") for i, (A, b) in enumerate(zip(As, bs))]
    ref = make_solver("hqp", weighting="prior").solve(prior, hard, **kw).mean
    errs = []
    for a in (1e-2, 1e-3, 1e-4):
        cons = [SoftConstraint(A, b, a ** (2 - i) * np.eye(2), name=f"t{i}") for i, (A, b) in enumerate(zip(As, bs))]
        errs.append(rel(make_solver("bayes", covariance=covariance).solve(prior, cons, **kw).mean, ref))
    # O(α): ten times smaller per decade (0.2 allows for the active set settling), and small at the end
    assert errs[2] <= 0.2 * errs[1] + 1e-10 and errs[1] <= 0.2 * errs[0] + 1e-10, errs
    assert errs[2] < 1e-3, errs


# --------------------------------------------------------------------------- the limits win


@pytest.mark.parametrize("name", ["bayes", "damped"])
def test_hard_task_against_the_limits_is_flagged_and_the_limits_hold(name: str) -> None:
    n = 4
    prior = Gaussian(np.zeros(n), np.eye(n))
    A = np.zeros((1, n))
    A[0, :2] = 1.0
    reach = SoftConstraint(A, [5.0], 0.0, name="reach")  # x0 + x1 = 5 against |x| ≤ 1
    soft = SoftConstraint(np.eye(n)[2:3], [0.5], 0.1, name="soft")
    res = make_solver(name).solve(prior, [reach, soft], **box(n, 1.0))
    assert np.isfinite(res.mean).all() and np.isfinite(res.cov).all()
    assert np.abs(res.mean).max() <= 1.0 + 1e-9
    assert res.mean[:2] == pytest.approx([1.0, 1.0], abs=1e-7)  # as close as the limits allow
    assert res.info["limits_win"] is True
    assert res.incompatible == ("reach",)
    assert res.diagnostics[0].residual == pytest.approx(3.0, abs=1e-6)
    # the soft task was reachable: it is met as the Gaussian says, not flagged
    assert "soft" not in res.incompatible and res.diagnostics[1].demand_met == pytest.approx(1.0, abs=1e-6)


def test_infeasible_limits_are_named() -> None:
    rng = np.random.default_rng(0)
    prior, cons = random_problem(rng, 3, [2])
    G = np.zeros((2, 3))
    G[0, 0], G[1, 0] = 1.0, -1.0  # x0 ≤ −1 and x0 ≥ 1
    cons = [SoftConstraint(c.A, 1e3 * c.b, c.cov, name=c.name) for c in cons]
    with pytest.raises(InfeasibleError) as err:
        make_solver("bayes").solve(prior, cons, G=G, h=[-1.0, -1.0])
    assert err.value.constraint_set == "inequalities"


# --------------------------------------------------------------------------- covariance and demand


def test_covariance_is_conditioned_on_the_active_limits() -> None:
    rng = np.random.default_rng(4)
    prior, cons = random_problem(rng, 5, [2])
    cons = [SoftConstraint(c.A, 5.0 * c.b, c.cov, name=c.name) for c in cons]
    res = make_solver("bayes").solve(prior, cons, **box(5, 0.5))
    free = make_solver("bayes").solve(prior, cons)
    act = np.isclose(np.abs(res.mean), 0.5, atol=1e-9)
    assert act.any() and not act.all()
    # exact observations of the active joints: no variance left there, the rest is Gaussian conditioning
    assert np.abs(res.cov[act]).max() < 1e-12
    S = free.cov
    C = np.eye(5)[act]
    ref = S - S @ C.T @ np.linalg.solve(C @ S @ C.T, C @ S)
    assert rel(res.cov, ref) < 1e-10
    assert np.linalg.eigvalsh(res.cov).min() > -1e-12


def test_unreachable_demand_is_flagged_with_how_much_was_met() -> None:
    n = 3
    prior = Gaussian(np.zeros(n), 10.0 * np.eye(n))
    far = SoftConstraint(np.eye(n)[:1], [1e3], 1e-4, name="far")  # asks 1000, the bound allows 1
    near = SoftConstraint(np.eye(n)[1:2], [0.5], 1e-4, name="near")
    res = make_solver("bayes").solve(prior, [far, near], **box(n, 1.0))
    d = {x.name: x for x in res.diagnostics}
    assert d["far"].limited and d["far"].demand_met == pytest.approx(1.0 / 1e3, rel=1e-3)
    assert not d["near"].limited and d["near"].demand_met == pytest.approx(1.0, abs=1e-9)
    assert res.limited == ("far",)
    assert "LIMITED" in res.status()
    # the unlimited condition number cannot see it
    assert not d["far"].incompatible
    assert d["far"].as_dict()["demand_met"] == d["far"].demand_met


def test_demand_met_formula() -> None:
    A = np.eye(2)
    assert demand_met(A, np.array([2.0, 0.0]), np.array([1.0, 5.0]), 1.0) == pytest.approx(0.5)
    assert demand_met(A, np.array([2.0, 0.0]), np.array([-1.0, 0.0]), 1.0) == 0.0
    assert demand_met(A, np.array([2.0, 0.0]), np.array([3.0, 0.0]), 1.0) == 1.0
    assert demand_met(A, np.zeros(2), np.array([3.0, 0.0]), 1.0) == 1.0  # nothing asked


# --------------------------------------------------------------------------- strict with limits


@pytest.mark.parametrize("weighting", ["identity", "prior"])
@pytest.mark.parametrize("seed", range(5))
def test_strict_with_limits_has_the_semantics_of_hqp(weighting: str, seed: int) -> None:
    rng = np.random.default_rng(seed)
    prior, cons = random_problem(rng, 6, [2, 2, 1], hard=[True, True, True])
    cons = [SoftConstraint(c.A, 4.0 * c.b, c.cov, name=c.name) for c in cons]
    kw = box(6, 0.6)
    res = make_solver("strict", weighting=weighting).solve(prior, cons, **kw)
    ref = make_solver("hqp", weighting=weighting).solve(prior, cons, **kw)
    assert np.array_equal(res.mean, ref.mean)
    assert res.incompatible == ref.incompatible
    assert res.info["hqp"] is True
    assert np.abs(res.mean).max() <= 0.6 * (1 + 1e-9)


# --------------------------------------------------------------------------- options


def test_limit_options_are_checked() -> None:
    with pytest.raises(ConfigError, match="demand_threshold"):
        make_solver("bayes", demand_threshold=2.0)
    with pytest.raises(UnknownNameError):
        make_solver("damped", backend="not-a-solver")
    with pytest.raises(ConfigError, match="residual_rtol"):
        make_solver("bayes", residual_rtol=-1.0)
    with pytest.raises(UnknownNameError):
        make_solver("strict", backend="not-a-solver")


@pytest.mark.parametrize("name", ["bayes", "damped", "qp", "strict", "hqp"])
def test_a_soft_task_with_a_zero_jacobian_row_and_a_demand_is_flagged(name: str) -> None:
    """S = Σx + J Σq Jᵀ is as well conditioned as Σx when J = 0: the condition number cannot see it."""
    prior = Gaussian(np.zeros(3), np.eye(3))
    A = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    asks = SoftConstraint(A, [0.5, 1.0], 1e-2 * np.eye(2), name="asks")
    quiet = SoftConstraint(A, [0.5, 0.0], 1e-2 * np.eye(2), name="quiet")
    assert make_solver(name).solve(prior, [asks]).incompatible == ("asks",)
    if name not in ("strict", "hqp"):  # those flag every rank-deficient task (a lost direction), asked or not
        assert make_solver(name).solve(prior, [quiet]).incompatible == ()


@pytest.mark.parametrize("kernel", ["compiled", "numpy"])
def test_a_hard_direction_kept_by_rounding_does_not_beat_the_limits(kernel: str) -> None:
    """Found by the property test above: a hard task fixes 2 of 3 directions, the box forbids its
    target, and the compiled cascade's posterior keeps 1.2e-13 λ_max of variance in a fixed direction
    (above ``RANGE_RCOND``): the limited mode moved along it (Mahalanobis distance 4.5e7) and broke the
    hard task (residual 3.5 where 1.95 is the least the limits allow).  The hard task's residual now
    sends the step to "the limits win", as ``qp`` and ``hqp`` decide."""
    if kernel == "compiled" and cascade_module.COMPILED is None:
        pytest.skip("the compiled kernel is not in use here")
    rng = np.random.default_rng(21)
    n, k = int(rng.integers(2, 8)), int(rng.integers(1, 4))
    rows = [int(rng.integers(1, n + 1)) for _ in range(k)]
    hard = [bool(rng.integers(2)) and sum(rows[: i + 1]) < n for i in range(k)]
    prior, cons = random_problem(rng, n, rows, hard=hard, eig=(0.05, 20.0))
    cons = [SoftConstraint(c.A, 5.0 * c.b, c.cov, name=c.name) for c in cons]
    assert rng.integers(2)
    kw = box(n, float(rng.uniform(0.3, 3)))
    assert (n, rows, hard) == (3, [2, 2, 2], [True, False, False])
    b = make_solver("bayes", covariance="posterior", kernel=kernel).solve(prior, cons, **kw)
    q = make_solver("qp").solve(prior, cons, **kw)
    assert b.info["limits_win"] and q.info["limits_win"]
    assert rel(b.mean, q.mean) < 1e-8
    assert b.diagnostics[0].residual == pytest.approx(q.diagnostics[0].residual, rel=1e-8)
