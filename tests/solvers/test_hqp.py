"""Tests of the ``hqp`` backend: a lexicographic hierarchy of QPs with limits.

Stated tolerances (relative to the largest entry of the reference):

* no active inequality vs. ``strict`` with the same weighting: 1e-6 on
  well-conditioned problems for every backend (measured ~1e-14 with daqp and
  quadprog, ~1e-9 with proxqp and osqp); on random problems with covariance
  eigenvalues 1e-8..1e3 (hypothesis) ``1e-6 + 1e-15 · κ`` with ``κ`` the largest
  level-Hessian condition number ``info["level_conditions"]`` (normal equations),
  and the covariance to ``1e-9 + 1e-15 · cond(Σ_w)``;
* top task under an active bound vs. bounded least squares (scipy ``lsq_linear``,
  BVLS): its optimal residual to 1e-7 relative.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.optimize import lsq_linear, minimize

from tests.solvers.test_qp import BACKENDS, installed, problems, random_problem, rel, spd
from wbc import Gaussian, SoftConstraint, make_solver
from wbc.errors import ConfigError, InfeasibleError, UnknownNameError

#: every test here on both kernels of the cascade (tests/conftest.py)
pytestmark = pytest.mark.usefixtures("kernel")

WEIGHTINGS = ["identity", "mass", "prior"]

backends = pytest.mark.parametrize(
    "backend", [pytest.param(b, marks=pytest.mark.skipif(not installed(b), reason=f"{b} not installed")) for b in BACKENDS]
)


def per_step(weighting: str, n: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
    return {"mass_matrix": spd(rng, n, -1.0, 1.0)} if weighting == "mass" else {}


# --------------------------------------------------------------------------- equivalence with strict


@backends
@pytest.mark.parametrize("weighting", WEIGHTINGS)
@pytest.mark.parametrize("shortcut", [True, False])
def test_equals_strict_without_active_limits(backend: str, weighting: str, shortcut: bool) -> None:
    for seed in range(3):
        rng = np.random.default_rng(seed)
        n = int(rng.integers(4, 25))
        prior, cons = random_problem(rng, n=n, k=int(rng.integers(1, 5)), rank_deficient=bool(seed % 2))
        kw = per_step(weighting, n, rng)
        ref = make_solver("strict", weighting=weighting).solve(prior, cons, **kw)
        solver = make_solver("hqp", backend=backend, weighting=weighting, shortcut=shortcut)
        res = solver.solve(prior, cons, lb=-1e4, ub=1e4, **kw)  # far away: inactive
        assert rel(res.mean, ref.mean) < 1e-6
        assert rel(res.cov, ref.cov) < 1e-9
        assert (res.info["qp_calls"] == 0) == shortcut
        for d, r in zip(res.diagnostics, ref.diagnostics):
            assert d.name == r.name and d.incompatible == r.incompatible
            if weighting == "identity":  # otherwise strict's cond is of the weighted A L P
                assert d.condition_number == pytest.approx(r.condition_number, rel=1e-8)


def test_equals_strict_without_limits_and_singular_prior() -> None:
    rng = np.random.default_rng(30)
    n = 8
    V, _ = np.linalg.qr(rng.standard_normal((n, n)))
    cov = (V[:, :5] * np.logspace(-1, 1, 5)) @ V[:, :5].T  # rank 5
    prior = Gaussian(rng.standard_normal(n), cov)
    _, cons = random_problem(rng, n=n, k=2, rows=(2, 2))
    ref = make_solver("strict", weighting="prior").solve(prior, cons)
    for shortcut in (True, False):
        res = make_solver("hqp", weighting="prior", shortcut=shortcut).solve(prior, cons)
        assert rel(res.mean, ref.mean) < 1e-8
        assert rel(res.cov, ref.cov) < 1e-9


def test_no_tasks_returns_prior_mean() -> None:
    rng = np.random.default_rng(31)
    prior = Gaussian(rng.standard_normal(5), spd(rng, 5))
    res = make_solver("hqp", shortcut=False).solve(prior, [])
    assert rel(res.mean, prior.mean) < 1e-10
    assert res.diagnostics == ()


# --------------------------------------------------------------------------- active limits


def _bounded_problem(seed: int) -> tuple[Gaussian, list[SoftConstraint], np.ndarray, np.ndarray]:
    """Three tasks on 8 joints; the top one wants more than the bounds allow."""
    rng = np.random.default_rng(seed)
    n = 8
    prior, cons = random_problem(rng, n=n, k=3, rows=(2, 3))
    top = cons[0]
    cons[0] = SoftConstraint(top.A, top.b * 0 + 20.0 * np.sign(rng.standard_normal(top.rows)), top.cov, name=top.name)
    lb, ub = -np.ones(n), np.ones(n)
    return prior, cons, lb, ub


@backends
@pytest.mark.parametrize("weighting", WEIGHTINGS)
@pytest.mark.parametrize("seed", range(2))
def test_active_bounds_keep_top_task_optimal(backend: str, weighting: str, seed: int) -> None:
    prior, cons, lb, ub = _bounded_problem(seed)
    kw = per_step(weighting, prior.dim, np.random.default_rng(seed))
    res = make_solver("hqp", backend=backend, weighting=weighting).solve(prior, cons, lb=lb, ub=ub, **kw)
    x = res.mean
    assert (x >= lb - 1e-8).all() and (x <= ub + 1e-8).all()
    top = cons[0]
    best = lsq_linear(top.A, top.b, bounds=(lb, ub), method="bvls", tol=1e-14)
    assert np.linalg.norm(top.A @ x - top.b) == pytest.approx(np.linalg.norm(best.fun), rel=1e-7)
    assert res.diagnostics[0].incompatible  # 20 m/s² cannot be reached inside |q̈| ≤ 1
    assert res.info["qp_calls"] >= 1
    # the second level: optimal given the first level's A q̈ and the bounds (checked by SLSQP)
    a1 = top.A @ x
    sec = cons[1]
    sol = minimize(
        lambda y: float(np.sum((sec.A @ y - sec.b) ** 2)),
        np.clip(x, lb, ub),
        jac=lambda y: 2 * sec.A.T @ (sec.A @ y - sec.b),
        constraints=[{"type": "eq", "fun": lambda y: top.A @ y - a1, "jac": lambda y: top.A}],
        bounds=list(zip(lb, ub)),
        method="SLSQP",
        options={"ftol": 1e-14, "maxiter": 500},
    )
    assert np.linalg.norm(sec.A @ x - sec.b) <= np.sqrt(sol.fun) * (1 + 1e-5) + 1e-7


@pytest.mark.parametrize("weighting", WEIGHTINGS)
def test_lower_task_never_changes_higher_task(weighting: str) -> None:
    prior, cons, lb, ub = _bounded_problem(3)
    kw = per_step(weighting, prior.dim, np.random.default_rng(3))
    solver = make_solver("hqp", weighting=weighting)
    for limits in ({}, {"lb": lb, "ub": ub}):
        x1 = solver.solve(prior, cons[:1], **limits, **kw).mean
        x2 = solver.solve(prior, cons[:2], **limits, **kw).mean
        x3 = solver.solve(prior, cons, **limits, **kw).mean
        a = cons[0].A
        assert rel(a @ x2, a @ x1) < 1e-7 and rel(a @ x3, a @ x1) < 1e-7
        a = cons[1].A
        assert rel(a @ x3, a @ x2) < 1e-7


def test_inequalities_are_respected() -> None:
    rng = np.random.default_rng(40)
    n = 10
    prior, cons = random_problem(rng, n=n, k=3)
    free = make_solver("strict").solve(prior, cons).mean
    G = rng.standard_normal((4, n))
    h = G @ free - 0.5
    for weighting in WEIGHTINGS:
        kw = per_step(weighting, n, rng)
        ref = make_solver("hqp", weighting=weighting, backend="quadprog").solve(prior, cons, G=G, h=h, **kw)
        res = make_solver("hqp", weighting=weighting).solve(prior, cons, G=G, h=h, **kw)
        assert (G @ res.mean <= h + 1e-8).all()
        assert rel(res.mean, ref.mean) < 1e-5


@backends
def test_infeasible_limits_are_named(backend: str) -> None:
    rng = np.random.default_rng(41)
    n = 4
    prior, cons = random_problem(rng, n=n, k=2)
    solver = make_solver("hqp", backend=backend)
    with pytest.raises(InfeasibleError) as err:
        solver.solve(prior, cons, lb=np.ones(n), ub=np.zeros(n))
    assert err.value.constraint_set == "bounds"
    G = np.zeros((2, n))
    G[0, 0], G[1, 0] = 1.0, -1.0
    with pytest.raises(InfeasibleError) as err:
        solver.solve(prior, cons, G=G, h=[-1.0, -1.0])
    assert err.value.constraint_set == "inequalities"
    G2 = np.zeros((1, n))
    G2[0, :2] = -1.0
    with pytest.raises(InfeasibleError) as err:
        solver.solve(prior, cons, lb=-np.ones(n), ub=np.ones(n), G=G2, h=[-3.0])
    assert err.value.constraint_set == "bounds + inequalities"


def test_conflicting_tasks_flag_the_lower_one() -> None:
    rng = np.random.default_rng(42)
    prior, cons = random_problem(rng, n=6, k=1, rows=(2, 2))
    c = cons[0]
    clash = SoftConstraint(c.A, c.b + 1.0, c.cov, name="clash")
    res = make_solver("hqp").solve(prior, [c, clash])
    d0, d1 = res.diagnostics
    assert not d0.incompatible and d0.residual < 1e-9
    assert d1.incompatible and d1.residual > 0.5 and d1.condition_number == np.inf
    assert res.incompatible == ("clash",)


# --------------------------------------------------------------------------- options and errors


def test_mass_weighting_needs_mass_matrix() -> None:
    rng = np.random.default_rng(43)
    prior, cons = random_problem(rng, n=3, k=1)
    with pytest.raises(ConfigError, match="mass_matrix"):
        make_solver("hqp", weighting="mass").solve(prior, cons)
    with pytest.raises(ConfigError, match="mass_matrix"):
        make_solver("hqp").solve(prior, cons, mass_matrix=np.eye(3))


def test_options_are_checked() -> None:
    with pytest.raises(UnknownNameError) as err:
        make_solver("hqp", backend="nope")
    for b in BACKENDS:
        assert b in str(err.value)
    with pytest.raises(ConfigError) as err2:
        make_solver("hqp", weightin="mass")
    for key in ("backend", "weighting", "regularization", "shortcut"):
        assert key in str(err2.value)
    with pytest.raises(ConfigError, match="weighting"):
        make_solver("hqp", weighting="inertia")
    with pytest.raises(ConfigError, match="regularization"):
        make_solver("hqp", regularization=0.0)
    with pytest.raises(ConfigError, match="shortcut"):
        make_solver("hqp", shortcut="yes")
    rng = np.random.default_rng(44)
    prior, cons = random_problem(rng, n=3, k=1)
    with pytest.raises(ConfigError, match="lb, ub, G, h, limits, mass_matrix"):
        make_solver("hqp").solve(prior, cons, qd=np.zeros(3))


# --------------------------------------------------------------------------- properties


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(
    problem=problems(),
    weighting=st.sampled_from(WEIGHTINGS),
    backend=st.sampled_from(["daqp", "quadprog"]),
    seed=st.integers(0, 1000),
)
def test_property_equals_strict(problem: tuple[Gaussian, list[SoftConstraint]], weighting: str, backend: str, seed: int) -> None:
    prior, cons = problem
    kw = per_step(weighting, prior.dim, np.random.default_rng(seed))
    ref = make_solver("strict", weighting=weighting).solve(prior, cons, **kw)
    res = make_solver("hqp", weighting=weighting, backend=backend, shortcut=False).solve(prior, cons, **kw)
    assert np.isfinite(res.mean).all() and np.isfinite(res.cov).all()
    w = np.linalg.eigvalsh(res.cov)
    assert w[0] >= -1e-9 * max(w[-1], 1e-300)
    # Near a rank loss the two may truncate differently: strict drops singular values of
    # A L P relative to ||A L|| (weighted), hqp those of A N relative to ||A|| (joint space).
    # Compare the means only where both keep the same ranks.
    same_ranks = all(np.isinf(d.condition_number) == np.isinf(r.condition_number) for d, r in zip(res.diagnostics, ref.diagnostics))
    kappa = max([*res.info["level_conditions"], *(r.condition_number for r in ref.diagnostics if np.isfinite(r.condition_number)), 1.0])
    if same_ranks:
        assert rel(res.mean, ref.mean) < 1e-6 + 1e-15 * kappa
    # hqp forms W = Σ_w⁻¹ where strict works with the root of Σ_w: cond(Σ_w) enters the covariance
    cond_w = {"identity": 1.0, "mass": np.linalg.cond(kw.get("mass_matrix", np.eye(1))), "prior": np.linalg.cond(prior.cov)}
    if same_ranks:
        assert rel(res.cov, ref.cov) < 1e-9 + 1e-15 * cond_w[weighting]


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(problem=problems(), weighting=st.sampled_from(WEIGHTINGS), width=st.floats(0.05, 2.0))
def test_property_bounds_respected(problem: tuple[Gaussian, list[SoftConstraint]], weighting: str, width: float) -> None:
    prior, cons = problem
    n = prior.dim
    rng = np.random.default_rng(n)
    kw = per_step(weighting, n, rng)
    lb, ub = -width * np.ones(n), width * np.ones(n)
    res = make_solver("hqp", weighting=weighting).solve(prior, cons, lb=lb, ub=ub, **kw)
    x = res.mean
    assert np.isfinite(x).all() and np.isfinite(res.cov).all()
    tol = 1e-7 * (1.0 + np.abs(x).max())
    assert (x >= lb - tol).all() and (x <= ub + tol).all()
    # the top task is optimal under the bounds (bounded least squares)
    top = cons[0]
    best = lsq_linear(top.A, top.b, bounds=(lb, ub), method="bvls", tol=1e-14)
    r_best = float(np.linalg.norm(best.fun))
    assert np.linalg.norm(top.A @ x - top.b) <= r_best + 1e-5 * (1.0 + r_best)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(
    problem=problems(),
    weighting=st.sampled_from(WEIGHTINGS),
    backend=st.sampled_from(["daqp", "quadprog"]),
    width=st.floats(0.05, 2.0),
    n_ineq=st.integers(0, 4),
)
def test_property_lower_levels_never_move_higher_ones(
    problem: tuple[Gaussian, list[SoftConstraint]], weighting: str, backend: str, width: float, n_ineq: int
) -> None:
    prior, cons = problem
    n = prior.dim
    rng = np.random.default_rng(n + n_ineq)
    kw = per_step(weighting, n, rng)
    lb, ub = -width * np.ones(n), width * np.ones(n)
    G = h = None
    if n_ineq:
        G = rng.standard_normal((n_ineq, n))
        h = rng.uniform(0.0, 1.0, n_ineq)  # q̈ = 0 is feasible
    solver = make_solver("hqp", weighting=weighting, backend=backend)
    full = solver.solve(prior, cons, lb=lb, ub=ub, G=G, h=h, **kw)
    x = full.mean
    assert np.isfinite(x).all() and np.isfinite(full.cov).all()
    tol = 1e-7 * (1.0 + np.abs(x).max())
    assert (x >= lb - tol).all() and (x <= ub + tol).all()
    if G is not None:
        assert (G @ x <= h + tol * (1.0 + np.abs(G).sum(axis=1))).all()
    for k in range(1, len(cons)):
        part = solver.solve(prior, cons[:k], lb=lb, ub=ub, G=G, h=h, **kw).mean
        for c in cons[:k]:
            ax, ap = c.A @ x, c.A @ part
            assert np.abs(ax - ap).max() <= 1e-6 * (1.0 + np.abs(ap).max())


def test_failed_lower_level_keeps_the_levels_above() -> None:
    """A backend failing below level 1 leaves q̈ of the levels above (reported, never NaN)."""
    prior, cons, lb, ub = _bounded_problem(5)
    solver = make_solver("hqp", shortcut=False)
    ref = solver.solve(prior, cons[:1], lb=lb, ub=ub)
    real = solver._backend.solve

    def flaky(d, feasible=False):  # type: ignore[no-untyped-def]
        return (None, "forced failure") if feasible else real(d, feasible)

    solver._backend.solve = flaky  # type: ignore[method-assign]
    res = solver.solve(prior, cons, lb=lb, ub=ub)
    assert np.isfinite(res.mean).all()
    assert (res.mean >= lb - 1e-9).all() and (res.mean <= ub + 1e-9).all()
    assert len(res.info["fallback_levels"]) == 2  # tasks 2 and 3; 9 rows on 8 joints leave no prior level
    assert "forced failure" in res.info["fallback_levels"][0]
    top = cons[0]
    assert rel(top.A @ res.mean, top.A @ ref.mean) < 1e-9
    assert "task0" in res.status()


# --------------------------------------------------------------------------- review cases


def test_prior_weighting_with_one_zero_eigenvalue_equals_strict() -> None:
    """The review's t12/t14: Σq with one zero eigenvalue (rounding to +2e-16, so Cholesky succeeds)."""
    from tests.solvers.test_strict import _one_zero_eigenvalue_problem

    for seed in range(40):
        prior, c, v0 = _one_zero_eigenvalue_problem(seed)
        ref = make_solver("strict", weighting="prior").solve(prior, [c])
        for shortcut in (True, False):
            res = make_solver("hqp", weighting="prior", shortcut=shortcut).solve(prior, [c])
            assert rel(res.mean, ref.mean) < 1e-8
            assert abs(v0 @ (res.mean - prior.mean)) < 1e-8
            assert rel(res.cov, ref.cov) < 1e-9


@pytest.mark.parametrize("weighting", ["identity", "prior"])
def test_nearly_dependent_hard_task_is_dropped_and_flagged(weighting: str) -> None:
    """The review's t20: as strict (and bayes), not a 5.4e7 acceleration."""
    from tests.solvers.test_strict import _nearly_dependent

    prior, cons = _nearly_dependent(1e-7)
    ref = make_solver("strict", weighting=weighting).solve(prior, cons)
    res = make_solver("hqp", weighting=weighting).solve(prior, cons)
    assert res.incompatible == ref.incompatible == ("clash",)
    assert rel(res.mean, ref.mean) < 1e-10
    if weighting == "prior":
        assert rel(res.mean, make_solver("bayes").solve(prior, cons).mean) < 1e-10


def test_task_without_rows_is_not_incompatible() -> None:
    rng = np.random.default_rng(33)
    prior, cons = random_problem(rng, n=4, k=1)
    empty = SoftConstraint(np.zeros((0, 4)), np.zeros(0), np.zeros((0, 0)), "empty")
    res = make_solver("hqp").solve(prior, [empty] + cons)
    assert not res.diagnostics[0].incompatible and res.diagnostics[0].condition_number == 1.0
