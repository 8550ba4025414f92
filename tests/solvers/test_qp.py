"""Tests of the ``qp`` backend: Eq. 13 as one QP.

Stated tolerances (relative to the largest entry of the reference):

* unconstrained vs. ``bayes`` single-step posterior on well-conditioned problems:
  1e-8 for every backend (daqp, quadprog, proxqp, osqp);
* on random problems with covariance eigenvalues 1e-8..1e3 (hypothesis), against
  the minimizer computed in extended precision (``bayes`` itself loses accuracy
  there when ``Σx + A Σq Aᵀ`` is ill-conditioned): ``2e-8 (1 + 1/|x|∞) + 1e-15 ·
  cond(H) + 1e-16 · κ`` for every backend (``H`` the Hessian of Eq. 13, ``κ`` the
  largest condition number of ``Σq`` and the ``Σx``, which Eq. 13 inverts).
  proxqp used to get ``1e-11 · cond(H)``, which accepted its 0.158 error at
  cond(H) = 6.5e11; ``qp`` now checks optimality after every solve and falls back
  to the closed form, so one bound serves all (the review's case is
  ``test_ill_conditioned_near_hard_task_is_not_silently_wrong``);
* active bounds vs. a brute-force enumeration of active sets: 1e-8.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from wbc import Gaussian, SoftConstraint, make_solver
from wbc.errors import (
    ConfigError,
    CovarianceError,
    InfeasibleError,
    SolverFailedError,
    SolverNotInstalledError,
    UnknownNameError,
)
from wbc.solvers import qp_backends as qpmod

#: every test here on both kernels of the cascade (tests/conftest.py)
pytestmark = pytest.mark.usefixtures("kernel")

BACKENDS = ["daqp", "proxqp", "quadprog", "osqp"]


def installed(name: str) -> bool:
    try:
        qpmod.check_backend("qp", name)
    except SolverNotInstalledError:
        return False
    return True


backends = pytest.mark.parametrize("backend", [pytest.param(b, marks=pytest.mark.skipif(not installed(b), reason=f"{b} not installed")) for b in BACKENDS])


# --------------------------------------------------------------------------- problem generators


def spd(rng: np.random.Generator, k: int, lo: float = -1.0, hi: float = 1.0) -> np.ndarray:
    """A random SPD ``k × k`` matrix with eigenvalues log-spaced in ``[10^lo, 10^hi]``."""
    Q, _ = np.linalg.qr(rng.standard_normal((k, k)))
    w = np.logspace(lo, hi, k)[rng.permutation(k)]
    return (Q * w) @ Q.T


def random_problem(
    rng: np.random.Generator,
    n: int,
    k: int,
    rows: tuple[int, int] = (1, 6),
    lo: float = -1.0,
    hi: float = 1.0,
    rank_deficient: bool = False,
) -> tuple[Gaussian, list[SoftConstraint]]:
    """A prior over ``n`` joints and ``k`` soft tasks of ``rows`` rows each."""
    prior = Gaussian(rng.standard_normal(n), spd(rng, n, lo, hi))
    cons = []
    for i in range(k):
        m = int(rng.integers(rows[0], rows[1] + 1))
        A = rng.standard_normal((m, n))
        if rank_deficient and m > 1:
            A[-1] = 2.0 * A[0]
        cons.append(SoftConstraint(A, rng.standard_normal(m), spd(rng, m, lo, hi), name=f"task{i}"))
    return prior, cons


def rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-300))


def hessian(prior: Gaussian, cons: list[SoftConstraint]) -> tuple[np.ndarray, np.ndarray]:
    """``H`` and ``f`` of Eq. 13 (soft tasks only), built the slow, obvious way."""
    P = np.linalg.inv(prior.cov)
    H = P.copy()
    f = -P @ prior.mean
    for c in cons:
        W = np.linalg.inv(c.cov)
        H += c.A.T @ W @ c.A
        f -= c.A.T @ W @ c.b
    return H, f


def _solve_ld(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``A⁻¹ B`` by Gauss–Jordan elimination with partial pivoting in extended precision."""
    n = A.shape[0]
    M = np.concatenate([np.asarray(A, dtype=np.longdouble), np.asarray(B, dtype=np.longdouble).reshape(n, -1)], axis=1)
    for i in range(n):
        p = i + int(np.argmax(np.abs(M[i:, i])))
        M[[i, p]] = M[[p, i]]
        M[i] /= M[i, i]
        col = M[:, i].copy()
        col[i] = 0
        M -= np.outer(col, M[i])
    return M[:, n:]


def exact_mean(prior: Gaussian, cons: list[SoftConstraint]) -> np.ndarray:
    """The minimizer of Eq. 13 (soft tasks) in extended precision: the reference for ill-conditioned problems."""
    n = prior.dim
    ld = np.longdouble
    P = _solve_ld(prior.cov, np.eye(n))
    H = P.copy()
    f = P @ np.asarray(prior.mean, dtype=ld)
    for c in cons:
        W = _solve_ld(c.cov, np.eye(c.rows))
        A = np.asarray(c.A, dtype=ld)
        H += A.T @ W @ A
        f += A.T @ W @ np.asarray(c.b, dtype=ld)
    return _solve_ld(H, f)[:, 0].astype(float)


def brute_force_box_qp(H: np.ndarray, f: np.ndarray, lb: np.ndarray, ub: np.ndarray) -> np.ndarray:
    """``argmin ½xᵀHx + fᵀx`` on ``lb ≤ x ≤ ub`` by enumerating every active set (small n only)."""
    n = f.shape[0]
    best, best_val = None, np.inf
    for pattern in itertools.product((0, 1, 2), repeat=n):  # free, at lb, at ub
        fixed = np.array([p != 0 for p in pattern])
        x = np.zeros(n)
        x[fixed] = np.where(np.array(pattern)[fixed] == 1, lb[fixed], ub[fixed])
        free = ~fixed
        if free.any():
            x[free] = np.linalg.solve(H[np.ix_(free, free)], -(f[free] + H[np.ix_(free, fixed)] @ x[fixed]))
        if (x < lb - 1e-12).any() or (x > ub + 1e-12).any():
            continue
        val = 0.5 * x @ H @ x + f @ x
        if val < best_val:
            best, best_val = x, val
    assert best is not None
    return best


# --------------------------------------------------------------------------- equivalence with bayes


@backends
@pytest.mark.parametrize("seed", range(4))
def test_unconstrained_equals_bayes_posterior(backend: str, seed: int) -> None:
    rng = np.random.default_rng(seed)
    prior, cons = random_problem(rng, n=int(rng.integers(3, 33)), k=int(rng.integers(1, 5)))
    ref = make_solver("bayes", covariance="posterior").solve(prior, cons)
    res = make_solver("qp", backend=backend).solve(prior, cons)
    assert rel(res.mean, ref.mean) < 1e-8
    assert rel(res.cov, ref.cov) < 1e-8
    assert res.solver == "qp" and res.info["backend"] == backend
    # the backend's own solution, not the closed-form fallback: the comparison is not vacuous
    assert "fallback" not in res.info


def reviewer_case_118() -> tuple[Gaussian, list[SoftConstraint]]:
    """The review's seed-1 trial 118: a near-hard soft task (Σx ≈ 1e-9) gives cond(H) = 6.5e11.

    daqp dropped a direction of H (scaled below its zero_tol) and reported optimal with an
    error of 1.29, proxqp stopped 0.158 off, quadprog 5.7e-6 off, osqp found nothing.
    """
    rng = np.random.default_rng(1)
    for _ in range(119):
        n = int(rng.integers(2, 13))
        d = np.exp(rng.uniform(np.log(1e-3), np.log(1e2), n))
        mu = rng.standard_normal(n)
        A1, b1 = rng.standard_normal((1, n)), rng.standard_normal(1)
        A2, b2 = rng.standard_normal((2, n)), rng.standard_normal(2)
    prior = Gaussian(mu, np.diag(d))
    return prior, [SoftConstraint(A1, b1, [[1.0]], "soft"), SoftConstraint(A2, b2, np.diag([1e-9, 4e-10]), "near_hard")]


@backends
def test_ill_conditioned_near_hard_task_is_not_silently_wrong(backend: str) -> None:
    prior, cons = reviewer_case_118()
    H, _ = hessian(prior, cons)
    assert np.linalg.cond(H) > 1e11
    ref = make_solver("bayes", covariance="posterior").solve(prior, cons)
    assert rel(ref.mean, exact_mean(prior, cons)) < 1e-9
    res = make_solver("qp", backend=backend).solve(prior, cons)
    assert rel(res.mean, ref.mean) < 1e-8
    # with limits that stay inactive the answer is the same (or the solve fails loudly)
    res = make_solver("qp", backend=backend).solve(prior, cons, lb=-1e3, ub=1e3)
    assert rel(res.mean, ref.mean) < 1e-8


@backends
def test_wrong_point_with_active_limits_raises(backend: str) -> None:
    """With an active limit there is no closed form: a non-optimal point must raise, not be returned."""
    rng = np.random.default_rng(3)
    prior, cons = random_problem(rng, n=4, k=2, rows=(2, 2))
    solver = make_solver("qp", backend=backend)
    good = solver.solve(prior, cons, ub=prior.mean.min() - 0.5)
    assert good.info["active_limits"] > 0 and "fallback" not in good.info
    real = solver._backend.solve

    def perturbed(d: qpmod.QPData, feasible: bool = False) -> tuple[np.ndarray | None, str]:
        x, status = real(d, feasible)
        free = x < d.ub - 1e-3  # move along a free direction: still feasible, no longer optimal
        x = x.copy()
        x[np.argmax(free)] -= 0.1
        return x, status

    solver._backend.solve = perturbed  # type: ignore[method-assign]
    with pytest.raises(SolverFailedError, match="not optimal"):
        solver.solve(prior, cons, ub=prior.mean.min() - 0.5)


@backends
def test_nearly_dependent_hard_tasks_flag_the_lower_one(backend: str) -> None:
    """The review's t20: a hard task 0.7·a + 1e-7·e₂ under a hard a: dropped and flagged, as bayes does."""
    prior = Gaussian(np.zeros(3), np.diag([1.0, 2.0, 3.0]))
    a = np.array([[1.0, 1.3, 0.2]])
    cons = [SoftConstraint(a, [1.0], 0.0, "top"), SoftConstraint(0.7 * a + np.array([[0.0, 1e-7, 0.0]]), [5.0], 0.0, "clash")]
    ref = make_solver("bayes").solve(prior, cons)
    assert ref.incompatible == ("clash",) and np.abs(ref.mean).max() < 1.0
    res = make_solver("qp", backend=backend).solve(prior, cons)
    assert rel(res.mean, ref.mean) < 1e-7
    assert res.incompatible == ("clash",)
    assert res.diagnostics[0].residual < 1e-7 and res.diagnostics[1].residual > 1.0


def test_task_without_rows_is_not_incompatible() -> None:
    rng = np.random.default_rng(8)
    prior, cons = random_problem(rng, n=4, k=1)
    empty = SoftConstraint(np.zeros((0, 4)), np.zeros(0), np.zeros((0, 0)), "empty")
    for name in ("qp", "bayes"):
        res = make_solver(name).solve(prior, [empty] + cons)
        assert not res.diagnostics[0].incompatible and res.diagnostics[0].condition_number == 1.0


def test_no_tasks_returns_prior() -> None:
    rng = np.random.default_rng(5)
    prior = Gaussian(rng.standard_normal(4), spd(rng, 4))
    res = make_solver("qp").solve(prior, [])
    assert rel(res.mean, prior.mean) < 1e-12
    assert rel(res.cov, prior.cov) < 1e-12
    assert res.diagnostics == ()


def test_diagnostics_match_bayes_cascade() -> None:
    rng = np.random.default_rng(11)
    prior, cons = random_problem(rng, n=12, k=4)
    ref = make_solver("bayes", covariance="posterior").solve(prior, cons)
    res = make_solver("qp").solve(prior, cons)
    assert [d.name for d in res.diagnostics] == [c.name for c in cons]
    for d, r in zip(res.diagnostics, ref.diagnostics):
        assert d.condition_number == pytest.approx(r.condition_number, rel=1e-9)
        assert d.residual == pytest.approx(r.residual, rel=1e-7, abs=1e-10)
        assert d.incompatible == r.incompatible is False
    low = make_solver("qp", cond_threshold=1.0 + 1e-9).solve(prior, cons)
    assert all(d.incompatible for d in low.diagnostics if d.condition_number > 1.0 + 1e-9)


# --------------------------------------------------------------------------- hard tasks and singular Σx


@backends
def test_hard_tasks_become_equalities(backend: str) -> None:
    rng = np.random.default_rng(3)
    prior, cons = random_problem(rng, n=10, k=2)
    hard = SoftConstraint(rng.standard_normal((3, 10)), rng.standard_normal(3), np.zeros((3, 3)), name="contact")
    cons = [hard] + cons
    ref = make_solver("bayes", covariance="posterior").solve(prior, cons)
    res = make_solver("qp", backend=backend).solve(prior, cons)
    assert np.linalg.norm(hard.A @ res.mean - hard.b) < 1e-8
    assert rel(res.mean, ref.mean) < 1e-7
    assert rel(res.cov, ref.cov) < 1e-8
    d = res.diagnostics[0]
    assert d.hard and not d.incompatible and d.residual < 1e-8


@backends
def test_dependent_hard_rows_are_compressed(backend: str) -> None:
    rng = np.random.default_rng(4)
    prior, cons = random_problem(rng, n=8, k=1)
    A = rng.standard_normal((2, 8))
    A = np.vstack([A, A[0] + A[1]])  # rank 2, consistent right-hand side
    b = rng.standard_normal(2)
    b = np.append(b, b[0] + b[1])
    h1 = SoftConstraint(A, b, 0.0, name="h1")
    h2 = SoftConstraint(A[:1], b[:1], 0.0, name="h1-again")  # duplicates a row of h1
    res = make_solver("qp", backend=backend).solve(prior, [h1, h2] + cons)
    ref = make_solver("bayes", covariance="posterior").solve(prior, [h1, h2] + cons)
    assert np.linalg.norm(A @ res.mean - b) < 1e-8
    assert rel(res.mean, ref.mean) < 1e-7


def test_singular_task_covariance_is_split() -> None:
    rng = np.random.default_rng(6)
    n = 9
    prior, cons = random_problem(rng, n=n, k=1)
    V, _ = np.linalg.qr(rng.standard_normal((4, 4)))
    Sx = (V[:, :2] * [0.5, 2.0]) @ V[:, :2].T  # rank 2 of 4: two exact directions
    c = SoftConstraint(rng.standard_normal((4, n)), rng.standard_normal(4), Sx, name="half-hard")
    res = make_solver("qp").solve(prior, [c] + cons)
    ref = make_solver("bayes", covariance="posterior").solve(prior, [c] + cons)
    assert rel(res.mean, ref.mean) < 1e-7
    assert rel(res.cov, ref.cov) < 1e-7
    exact = V[:, 2:].T
    assert np.abs(exact @ (c.A @ res.mean - c.b)).max() < 1e-8


@backends
def test_conflicting_hard_tasks_flag_the_lower_one(backend: str) -> None:
    """Contradicting hard tasks: the higher one is met, the lower one flagged with its residual (as bayes)."""
    rng = np.random.default_rng(7)
    prior, _ = random_problem(rng, n=5, k=0)
    a = rng.standard_normal((1, 5))
    h1 = SoftConstraint(a, [1.0], 0.0, name="left")
    h2 = SoftConstraint(2 * a, [5.0], 0.0, name="right")
    res = make_solver("qp", backend=backend).solve(prior, [h1, h2])
    ref = make_solver("bayes", covariance="posterior").solve(prior, [h1, h2])
    assert rel(res.mean, ref.mean) < 1e-8
    assert res.incompatible == ref.incompatible == ("right",)
    assert res.diagnostics[0].residual < 1e-7 and res.diagnostics[1].residual > 1.0


def test_singular_prior_is_rejected() -> None:
    prior = Gaussian(np.zeros(3), np.diag([1.0, 1.0, 0.0]))
    c = SoftConstraint(np.eye(3), np.ones(3), np.eye(3))
    with pytest.raises(CovarianceError, match="bayes"):
        make_solver("qp").solve(prior, [c])


# --------------------------------------------------------------------------- bounds and inequalities


@backends
@pytest.mark.parametrize("seed", range(3))
def test_active_bounds_match_brute_force(backend: str, seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    n = 5
    prior, cons = random_problem(rng, n=n, k=2, rows=(1, 3))
    free = make_solver("bayes", covariance="posterior").solve(prior, cons).mean
    lb = free - rng.uniform(0.05, 0.5, n)
    ub = free + rng.uniform(0.05, 0.5, n)
    push = rng.permutation(n)[:2]  # make two bounds bind
    lb[push[0]] = free[push[0]] + 0.3
    ub[push[0]] = lb[push[0]] + 1.0
    ub[push[1]] = free[push[1]] - 0.2
    lb[push[1]] = ub[push[1]] - 1.0
    H, f = hessian(prior, cons)
    expect = brute_force_box_qp(H, f, lb, ub)
    res = make_solver("qp", backend=backend).solve(prior, cons, lb=lb, ub=ub)
    assert (res.mean >= lb - 1e-9).all() and (res.mean <= ub + 1e-9).all()
    assert rel(res.mean, expect) < 1e-7
    assert res.info["active_limits"] >= 1


@backends
def test_inequalities_respected_and_agree_across_backends(backend: str) -> None:
    rng = np.random.default_rng(21)
    n = 20
    prior, cons = random_problem(rng, n=n, k=3)
    free = make_solver("bayes", covariance="posterior").solve(prior, cons).mean
    G = rng.standard_normal((6, n))
    h = G @ free - rng.uniform(0.1, 1.0, 6)  # every row violated by the free optimum
    lb = np.full(n, -np.inf)
    lb[:3] = free[:3] + 0.05
    ref = make_solver("qp", backend="daqp").solve(prior, cons, lb=lb, G=G, h=h)
    res = make_solver("qp", backend=backend).solve(prior, cons, lb=lb, G=G, h=h)
    assert (G @ res.mean <= h + 1e-8).all()
    assert (res.mean[:3] >= lb[:3] - 1e-8).all()
    assert rel(res.mean, ref.mean) < 1e-6
    # the KKT conditions at daqp's answer: stationarity with nonnegative multipliers
    Hm, fm = hessian(prior, cons)
    x = ref.mean
    act_g = np.abs(G @ x - h) < 1e-8
    act_b = np.abs(x - lb) < 1e-8
    J = np.vstack([G[act_g], -np.eye(n)[act_b]])
    lam, *_ = np.linalg.lstsq(J.T, -(Hm @ x + fm), rcond=None)
    assert np.abs(Hm @ x + fm + J.T @ lam).max() < 1e-6 * np.abs(fm).max()
    assert (lam > -1e-6).all()


def test_inactive_limits_change_nothing() -> None:
    rng = np.random.default_rng(8)
    prior, cons = random_problem(rng, n=7, k=2)
    ref = make_solver("bayes", covariance="posterior").solve(prior, cons)
    res = make_solver("qp").solve(prior, cons, lb=-1e3, ub=1e3, G=np.ones((1, 7)), h=[1e4])
    assert rel(res.mean, ref.mean) < 1e-8
    assert res.info["active_limits"] == 0


@backends
def test_infeasible_sets_are_named(backend: str) -> None:
    rng = np.random.default_rng(9)
    n = 4
    prior, cons = random_problem(rng, n=n, k=1)
    solver = make_solver("qp", backend=backend)
    # bounds alone
    with pytest.raises(InfeasibleError) as err:
        solver.solve(prior, cons, lb=np.ones(n), ub=np.zeros(n))
    assert err.value.constraint_set == "bounds"
    # inequalities alone: x0 ≤ −1 and −x0 ≤ −1
    G = np.zeros((2, n))
    G[0, 0], G[1, 0] = 1.0, -1.0
    with pytest.raises(InfeasibleError) as err:
        solver.solve(prior, cons, G=G, h=[-1.0, -1.0])
    assert err.value.constraint_set == "inequalities"
    # bounds and inequalities: x0 + x1 ≥ 3 with |x| ≤ 1
    G2 = -np.ones((1, n))
    G2[0, 2:] = 0.0
    with pytest.raises(InfeasibleError) as err:
        solver.solve(prior, cons, lb=-np.ones(n), ub=np.ones(n), G=G2, h=[-3.0])
    assert err.value.constraint_set == "bounds + inequalities"


@backends
def test_hard_task_against_limits_the_limits_win(backend: str) -> None:
    """A hard x0 = 5 against x0 ≤ 1 (as bounds, or as an inequality): no exception, x0 = 1 and the
    hard task flagged incompatible with its residual 4 — as hqp and the limited bayes do."""
    rng = np.random.default_rng(9)
    n = 4
    prior, cons = random_problem(rng, n=n, k=1)
    solver = make_solver("qp", backend=backend)
    hard = SoftConstraint(np.eye(n)[:1], [5.0], 0.0, name="pin")
    for kw in ({"lb": -np.ones(n), "ub": np.ones(n)}, {"G": np.eye(n)[:1], "h": [1.0]}):
        res = solver.solve(prior, [hard] + cons, **kw)
        assert np.isfinite(res.mean).all()
        assert res.mean[0] == pytest.approx(1.0, abs=1e-7)
        assert res.info["limits_win"] is True
        assert res.incompatible[:1] == ("pin",)
        assert res.diagnostics[0].residual == pytest.approx(4.0, abs=1e-6)
        # the rest is Eq. 13 with x0 held at 1: the same as qp with x0 = 1 as the hard task
        held = SoftConstraint(np.eye(n)[:1], [res.mean[0]], 0.0, name="pin")
        ref = solver.solve(prior, [held] + cons, **kw)
        assert rel(res.mean, ref.mean) < 1e-6


# --------------------------------------------------------------------------- options and errors


def test_unknown_backend_lists_valid_ones() -> None:
    with pytest.raises(UnknownNameError) as err:
        make_solver("qp", backend="gurobi-ish")
    msg = str(err.value)
    for b in BACKENDS:
        assert b in msg
    assert isinstance(err.value, ConfigError)


def test_unknown_option_lists_valid_ones() -> None:
    with pytest.raises(ConfigError) as err:
        make_solver("qp", backnd="daqp")
    for key in ("backend", "cond_threshold", "eq_rtol", "tolerance", "max_iter"):
        assert key in str(err.value)


def test_bad_option_values() -> None:
    with pytest.raises(ConfigError, match="tolerance"):
        make_solver("qp", tolerance=-1.0)
    with pytest.raises(ConfigError, match="max_iter"):
        make_solver("qp", max_iter=0)
    with pytest.raises(ConfigError, match="cond_threshold"):
        make_solver("qp", cond_threshold=0.5)


def test_unknown_per_step_keyword() -> None:
    rng = np.random.default_rng(1)
    prior, cons = random_problem(rng, n=3, k=1)
    with pytest.raises(ConfigError, match="mass_matrix"):
        make_solver("qp").solve(prior, cons, mass_matrix=np.eye(3))


def test_known_but_missing_backend(monkeypatch: pytest.MonkeyPatch) -> None:
    real = qpmod.importlib.import_module

    def fake(name: str, *a: object) -> object:
        if name == "osqp":
            raise ImportError("no osqp here")
        return real(name, *a)

    monkeypatch.setattr(qpmod.importlib, "import_module", fake)
    with pytest.raises(SolverNotInstalledError, match="osqp"):
        make_solver("qp", backend="osqp")


def test_proxqp_workspace_is_reused_and_rebuilt() -> None:
    if not installed("proxqp"):
        pytest.skip("proxqp not installed")
    rng = np.random.default_rng(12)
    solver = make_solver("qp", backend="proxqp")
    bayes = make_solver("bayes", covariance="posterior")
    for n in (6, 6, 9, 9, 6):
        prior, cons = random_problem(rng, n=n, k=2, rows=(2, 2))
        res = solver.solve(prior, cons, lb=-1e3, ub=1e3)
        assert rel(res.mean, bayes.solve(prior, cons).mean) < 1e-8


def test_result_is_never_nan_on_failure() -> None:
    """A backend that fails raises a named error instead of returning NaN."""
    rng = np.random.default_rng(13)
    prior, cons = random_problem(rng, n=3, k=1)
    solver = make_solver("qp")
    solver._backend.solve = lambda d: (None, "forced failure")  # type: ignore[method-assign]
    with pytest.raises(SolverFailedError) as err:
        solver.solve(prior, cons, lb=-1e3, ub=1e3)
    assert "forced failure" in str(err.value)
    # without limits the closed form is the optimum: returned, and said so
    res = solver.solve(prior, cons)
    assert res.info["fallback"] == "closed_form" and "forced failure" in res.info["status"]
    assert rel(res.mean, make_solver("bayes", covariance="posterior").solve(prior, cons).mean) < 1e-10


# --------------------------------------------------------------------------- properties


@st.composite
def problems(draw: st.DrawFn) -> tuple[Gaussian, list[SoftConstraint]]:
    seed = draw(st.integers(0, 2**32 - 1))
    n = draw(st.integers(2, 40))
    k = draw(st.integers(1, 6))
    lo = draw(st.floats(-8.0, 3.0))
    hi = draw(st.floats(lo, 3.0))
    rank_def = draw(st.booleans())
    return random_problem(np.random.default_rng(seed), n, k, (1, 6), lo, hi, rank_def)


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(problem=problems(), backend=st.sampled_from(["daqp", "quadprog", "proxqp"]))
def test_property_random_problems(problem: tuple[Gaussian, list[SoftConstraint]], backend: str) -> None:
    prior, cons = problem
    res = make_solver("qp", backend=backend).solve(prior, cons)
    assert np.isfinite(res.mean).all() and np.isfinite(res.cov).all()
    w = np.linalg.eigvalsh(res.cov)
    assert w[0] >= -1e-9 * max(w[-1], 1e-300)
    H, _ = hessian(prior, cons)
    # Eq. 13 inverts every Σx and Σq: their conditioning enters even when H is well conditioned
    data_cond = max([np.linalg.cond(prior.cov)] + [np.linalg.cond(c.cov) for c in cons])
    # every backend to the same bound: a QP point that is not optimal is replaced by the closed form
    # (1e-11 · cond(H) for proxqp, as before, accepted its 0.158 error at cond(H) = 6.5e11)
    ref = exact_mean(prior, cons)
    tol = 2e-8 * (1.0 + 1.0 / np.abs(ref).max()) + 1e-15 * np.linalg.cond(H) + 1e-16 * data_cond
    assert rel(res.mean, ref) < tol
    for d in res.diagnostics:
        assert np.isfinite(d.residual)


@settings(max_examples=100, deadline=None)
@given(problem=problems(), width=st.floats(0.01, 1.0))
def test_property_bounds_respected(problem: tuple[Gaussian, list[SoftConstraint]], width: float) -> None:
    prior, cons = problem
    n = prior.dim
    rng = np.random.default_rng(n)
    center = prior.mean + rng.uniform(-1.0, 1.0, n)
    lb, ub = center - width, center + width
    res = make_solver("qp").solve(prior, cons, lb=lb, ub=ub)
    scale = 1e-9 * (1.0 + np.abs(res.mean).max())
    assert (res.mean >= lb - scale).all() and (res.mean <= ub + scale).all()
    assert np.isfinite(res.cov).all()


def conditioned_mean_ld(prior: Gaussian, cons: list[SoftConstraint]) -> tuple[np.ndarray, float]:
    """Single-step conditioning ``μ + Σq Aᵀ S⁻¹ (b − A μ)``, ``S = Σx + A Σq Aᵀ``, in extended precision.

    Independent of Eq. 13's form and exact for hard and singular ``Σx``; returns the mean and ``cond(S)``.
    """
    ld = np.longdouble
    A = np.concatenate([c.A for c in cons]).astype(ld)
    b = np.concatenate([c.b for c in cons]).astype(ld)
    m = A.shape[0]
    Sx = np.zeros((m, m), dtype=ld)
    i = 0
    for c in cons:
        Sx[i : i + c.rows, i : i + c.rows] = c.cov
        i += c.rows
    Sq = prior.cov.astype(ld)
    mu = prior.mean.astype(ld)
    S = Sx + A @ Sq @ A.T
    u = _solve_ld(S, b - A @ mu)[:, 0]
    return (mu + Sq @ A.T @ u).astype(float), float(np.linalg.cond(S.astype(float)))


@st.composite
def problems_with_exact_tasks(draw: st.DrawFn) -> tuple[Gaussian, list[SoftConstraint]]:
    """Random problems where some tasks are hard and some have a singular, nonzero Σx."""
    seed = draw(st.integers(0, 2**32 - 1))
    n = draw(st.integers(3, 30))
    k = draw(st.integers(1, 5))
    lo = draw(st.floats(-4.0, 2.0))
    hi = draw(st.floats(lo, 2.0))
    rng = np.random.default_rng(seed)
    prior, cons = random_problem(rng, n, k, (1, 4), lo, hi)
    budget = n - 1  # exact rows must stay independent and fewer than n
    out = []
    for c in cons:
        kind = draw(st.sampled_from(["soft", "hard", "singular"]))
        if kind == "hard" and c.rows <= budget:
            budget -= c.rows
            out.append(SoftConstraint(c.A, c.b, 0.0, name=c.name))
        elif kind == "singular" and c.rows >= 2 and budget >= 1:
            w, V = np.linalg.eigh(c.cov)
            w[0] = 0.0  # one exact direction
            budget -= 1
            out.append(SoftConstraint(c.A, c.b, (V * w) @ V.T, name=c.name))
        else:
            out.append(c)
    return prior, out


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(problem=problems_with_exact_tasks(), backend=st.sampled_from(["daqp", "quadprog", "proxqp"]))
def test_property_hard_and_singular_tasks(problem: tuple[Gaussian, list[SoftConstraint]], backend: str) -> None:
    prior, cons = problem
    res = make_solver("qp", backend=backend).solve(prior, cons)
    assert np.isfinite(res.mean).all() and np.isfinite(res.cov).all()
    w = np.linalg.eigvalsh(res.cov)
    assert w[0] >= -1e-9 * max(w[-1], 1e-300)
    expect, cond_s = conditioned_mean_ld(prior, cons)
    H, _ = hessian(prior, [c for c in cons if np.linalg.matrix_rank(c.cov) == c.rows])
    kappa = max(np.linalg.cond(H), cond_s)
    assert rel(res.mean, expect) < 2e-8 * (1.0 + 1.0 / np.abs(expect).max()) + 1e-14 * kappa
    for c, d in zip(cons, res.diagnostics):
        if c.hard:
            assert d.residual <= 1e-7 * (1.0 + np.abs(c.b).max() + np.abs(c.A).max() * np.abs(res.mean).max())
            assert not d.incompatible or d.condition_number > 1e10


@backends
def test_tiny_task_covariance_relative_to_the_prior_spread_is_exact(backend: str) -> None:
    """A 1-row task with Σx = 1e-20 (far below rounding of its spread under the prior) is an equality."""
    rng = np.random.default_rng(21)
    prior, cons = random_problem(rng, n=6, k=2, rows=(2, 2))
    tiny = SoftConstraint(rng.standard_normal((1, 6)), [0.7], [[1e-20]], "tiny")
    hard = SoftConstraint(tiny.A, tiny.b, 0.0, "tiny")
    ref = make_solver("bayes", covariance="posterior").solve(prior, [hard] + cons)
    res = make_solver("qp", backend=backend).solve(prior, [tiny] + cons)
    assert rel(res.mean, ref.mean) < 1e-8
    assert res.diagnostics[0].residual < 1e-8


@pytest.mark.parametrize("backend", ["daqp", "quadprog", "proxqp", "osqp"])
def test_read_only_task_arrays_are_accepted_by_every_backend(backend):
    """A task may hand over read-only arrays (shared constants); no QP backend may refuse them."""
    rng = np.random.default_rng(3)
    A = rng.standard_normal((3, 7))
    b = rng.standard_normal(3)
    for arr in (A, b):
        arr.flags.writeable = False
    prior = Gaussian(np.zeros(7), np.eye(7))
    hard = SoftConstraint(A, b, np.zeros((3, 3)), "hard")
    res = make_solver("qp", backend=backend).solve(prior, [hard], lb=-np.full(7, 50.0), ub=np.full(7, 50.0))
    np.testing.assert_allclose(A @ res.mean, b, atol=1e-6)


@pytest.mark.parametrize("backend", [b for b in BACKENDS if installed(b)])
def test_infinite_bounds_and_a_zero_hard_row_are_no_constraints(backend):
    """All-infinite bounds, and a hard task with A = 0, leave the problem unconstrained (quadprog raised
    IndexError on the empty constraint matrix); the zero task is flagged as singular, as by ``bayes``."""
    prior = Gaussian(np.zeros(3), np.eye(3))
    c = SoftConstraint(np.eye(3)[:2], [1.0, 2.0], 1e-2 * np.eye(2), "t")
    free = make_solver("qp", backend=backend).solve(prior, [c]).mean
    solver = make_solver("qp", backend=backend)
    np.testing.assert_allclose(solver.solve(prior, [c], lb=-np.inf, ub=np.inf).mean, free, atol=1e-7)
    np.testing.assert_allclose(solver.solve(prior, [c], lb=np.full(3, -np.inf), ub=np.full(3, np.inf)).mean, free,
                               atol=1e-7)
    zero = SoftConstraint(np.zeros((1, 3)), [0.0], [[0.0]], "zero")
    res = solver.solve(prior, [zero, c])
    np.testing.assert_allclose(res.mean, free, atol=1e-7)
    assert res.incompatible == ("zero",) == make_solver("bayes").solve(prior, [zero, c]).incompatible
    unmeetable = SoftConstraint(np.zeros((1, 3)), [1.0], [[0.0]], "unmeetable")
    res = solver.solve(prior, [unmeetable, c])
    np.testing.assert_allclose(res.mean, free, atol=1e-7)
    assert res.incompatible == ("unmeetable",)
