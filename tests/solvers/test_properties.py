"""Property tests on random well- and ill-conditioned problems (hypothesis).

n from 2 to 40, 1 to 6 tasks of 1 to 6 rows, covariance eigenvalues from 1e-8
to 1e3, rank-deficient A, hard tasks.  Every backend must return finite
results and a PSD covariance; the equivalences hold within tolerances scaled
by the conditioning of the problem (stated in each test).
"""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from wbc import Gaussian, SoftConstraint
from wbc.solvers import make_solver
from tests.helpers import min_eig_rel

#: every test here on both kernels of the cascade (tests/conftest.py)
pytestmark = pytest.mark.usefixtures("kernel")


@st.composite
def problems(draw, allow_hard=True, max_n=40):
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    n = draw(st.integers(2, max_n))
    k = draw(st.integers(1, 6))
    lo = draw(st.sampled_from([1e-8, 1e-4, 1e-2, 1.0]))
    hi = draw(st.sampled_from([1.0, 10.0, 1e3]))

    def spd(d):
        Q, _ = np.linalg.qr(rng.standard_normal((d, d)))
        w = np.exp(rng.uniform(np.log(lo), np.log(max(hi, lo)), d))
        C = (Q * w) @ Q.T
        return 0.5 * (C + C.T)

    prior = Gaussian(rng.standard_normal(n), spd(n))
    cs = []
    for i in range(k):
        m = int(rng.integers(1, 7))
        A = rng.standard_normal((m, n))
        if m > 1 and rng.random() < 0.3:
            A[-1] = 2.0 * A[0]  # rank-deficient
        hard = allow_hard and rng.random() < 0.25
        cov = np.zeros((m, m)) if hard else spd(m)
        cs.append(SoftConstraint(A, rng.standard_normal(m), cov, f"t{i}"))
    return prior, cs


SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])


def psd_ok(C, scale, tol=1e-9):
    """PSD up to rounding: the smallest eigenvalue ≥ −tol · the problem's covariance scale."""
    w = np.linalg.eigvalsh(0.5 * (C + C.T))
    return w[0] >= -tol * max(scale, np.abs(C).max())


@SETTINGS
@given(problems())
def test_every_closed_form_backend_is_finite_and_psd(problem):
    prior, cs = problem
    for name, opts in [("bayes", {}), ("bayes", {"covariance": "posterior"}), ("damped", {"lam": 1e-3}),
                       ("strict", {}), ("strict", {"weighting": "prior"})]:
        res = make_solver(name, **opts).solve(prior, cs)
        assert np.isfinite(res.mean).all(), (name, opts)
        assert np.isfinite(res.cov).all(), (name, opts)
        scale = max(np.abs(prior.cov).max(), 1.0)
        # PSD up to the rounding of the worst solve: a task flagged incompatible (cond(S) past
        # 1e10, a direction nearly pinned by the hard tasks above) leaves eps·cond of noise
        # (seen: −4e-9 at cond 2.8e10, a random example, on main before and after the speed work).
        # cond is capped at 1e10 (tol ≤ 2.2e-5): singular steps report eigenvalue ratios up to 1e19,
        # which would let anything pass, and their pseudo-inverse path leaves no such noise.
        conds = [min(d.condition_number, 1e10) for d in res.diagnostics if np.isfinite(d.condition_number)]
        tol = max(1e-9, 10 * np.finfo(float).eps * max(conds, default=1.0))
        assert psd_ok(res.cov, scale, tol), (name, opts, min_eig_rel(res.cov))
        assert len(res.diagnostics) == len(cs)
        assert all(np.isfinite(d.residual) for d in res.diagnostics)


@SETTINGS
@given(problems(allow_hard=False, max_n=20))
def test_posterior_cascade_is_order_invariant(problem):
    """Posterior mode = single-step conditioning on all tasks, whatever the order.

    Tolerance: ``1e3 · κ · ε`` relative to the size of the mean, with ``κ`` the
    worst of the condition numbers met in either cascade and that of the prior
    covariance, and ``ε`` the machine epsilon (measured over 400 examples with
    the cascade's κ alone: at most ``40 κ ε`` but for priors far worse
    conditioned than their tasks, where hypothesis found 1300 κ ε).
    """
    prior, cs = problem
    solver = make_solver("bayes", covariance="posterior")
    a = solver.solve(prior, cs)
    b = solver.solve(prior, cs[::-1])
    cond = max([d.condition_number for d in a.diagnostics + b.diagnostics] + [np.linalg.cond(prior.cov)])
    scale = max(1.0, np.abs(a.mean).max())
    tol = (1e3 * cond * np.finfo(float).eps + 1e-12) * scale
    assert np.abs(a.mean - b.mean).max() <= tol, (np.abs(a.mean - b.mean).max(), cond)


@SETTINGS
@given(problems(max_n=20))
def test_strict_never_moves_a_higher_task(problem):
    """Every example, ill-conditioned top tasks included: the lower tasks act in the top task's null space,
    so its ``A q̈`` is the same with or without them."""
    prior, cs = problem
    solver = make_solver("strict")
    full = solver.solve(prior, cs)
    top = solver.solve(prior, cs[:1])
    c = cs[0]
    scale = max(1.0, np.abs(c.A).max() * np.abs(full.mean).max())
    assert np.abs(c.A @ full.mean - c.A @ top.mean).max() <= 1e-9 * scale


@SETTINGS
@given(problems(), st.booleans())
def test_deferred_last_covariance_update_equals_the_eager_one(problem, marginal):
    """defer_covariance=True gives the same mean at once and, after finish(), the same covariance
    (the cascade defers its last task's covariance update until the covariance is read)."""
    from wbc.gaussian import augment, condition_augmented, task_scale

    prior, cs = problem
    scale = float(prior.cov.diagonal().max())
    for c in cs:
        floor = 1e-12 * task_scale(c.A, c.cov, scale)
        Xe, Xd = augment(prior.mean, prior.cov), augment(prior.mean, prior.cov)
        se = condition_augmented(Xe, c.A, c.b, c.cov, marginal, 1e-12, floor)
        sd = condition_augmented(Xd, c.A, c.b, c.cov, marginal, 1e-12, floor, defer_covariance=True)
        assert se.singular == sd.singular
        if se.singular:  # the pseudo-inverse path is never deferred: the same numbers
            sd.finish(Xd)
            np.testing.assert_array_equal(Xd, Xe)
            continue
        # the two orders of operations agree to the rounding of a solve with S, eps·cond(S)
        size = max(1.0, np.abs(Xe).max()) * max(1e-9, 10 * np.finfo(float).eps * se.condition_number)
        np.testing.assert_allclose(Xd[:, -1], Xe[:, -1], rtol=0, atol=size)
        sd.finish(Xd)
        sd.finish(Xd)  # a second call changes nothing
        np.testing.assert_allclose(Xd, Xe, rtol=0, atol=size)


@SETTINGS
@given(problems())
def test_bayes_result_covariance_read_late_equals_the_cascade_read_at_once(problem):
    prior, cs = problem
    solver = make_solver("bayes")
    a, b = solver.solve(prior, cs), solver.solve(prior, cs)
    cov_first = a.cov  # read before the diagnostics
    _ = b.diagnostics
    assert np.array_equal(a.mean, b.mean)
    np.testing.assert_array_equal(cov_first, b.cov)
    assert cov_first is a.cov  # computed once


@SETTINGS
@given(st.integers(0, 2**32 - 1), st.integers(1, 20), st.sampled_from([0.0, 1e-15, 1e-12, 1e-6]))
def test_psd_sqrt_is_the_continuous_root_samples_are_drawn_with(seed, n, gap):
    """C^{1/2} is symmetric, squares to C, and moves by at most ‖ΔC‖^{1/2} (operator norm) — so a sample
    μ + C^{1/2} z cannot jump when C changes by rounding, whatever signs and bases eigh picks
    (``gap`` makes eigenvalues repeated or nearly so; some are zero: singular C)."""
    from wbc.linalg import psd_sqrt

    rng = np.random.default_rng(seed)
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    w = np.repeat(rng.uniform(0.0, 2.0, (n + 1) // 2), 2)[:n] + gap * np.arange(n)
    w[rng.random(n) < 0.2] = 0.0
    C = (Q * w) @ Q.T
    R = psd_sqrt(C)
    np.testing.assert_array_equal(R, R.T)
    np.testing.assert_allclose(R @ R, 0.5 * (C + C.T), atol=1e-12 * max(1.0, w.max()))
    E = rng.standard_normal((n, n)) * 1e-15
    E = E + E.T
    dR = np.linalg.norm(psd_sqrt(C + E) - R, 2)
    assert dR <= 2.0 * np.sqrt(np.linalg.norm(E, 2)) + 1e-12, dR


def test_gaussian_samples_do_not_jump_when_the_covariance_moves_by_rounding():
    """The failure the tracking experiment showed: eigh's eigenvector signs flip under a change of the
    covariance at the level of rounding (here 1e-18 on a ProMP-like covariance: a tight block of positions,
    a loose one of velocities); samples drawn with C^{1/2} do not move, samples drawn with V·√Λ jump."""
    rng = np.random.default_rng(5)
    B = rng.standard_normal((14, 30))
    C = B @ B.T * 1e-4
    C[:7] *= 1e-2
    C[:, :7] *= 1e-2
    z = np.random.default_rng(1).standard_normal(14)
    jumps_eigh = 0
    for k in range(20):
        E = 1e-18 * np.random.default_rng(k).standard_normal((14, 14))
        C1 = C + E + E.T
        a = Gaussian(np.zeros(14), C).sample(np.random.default_rng(1))
        b = Gaussian(np.zeros(14), C1).sample(np.random.default_rng(1))
        assert np.abs(a - b).max() < 1e-12
        (w0, v0), (w1, v1) = np.linalg.eigh(C), np.linalg.eigh(C1)
        old_a, old_b = (v0 * np.sqrt(np.clip(w0, 0, None))) @ z, (v1 * np.sqrt(np.clip(w1, 0, None))) @ z
        jumps_eigh += int(np.abs(old_a - old_b).max() > 1e-6)
    assert jumps_eigh > 0  # the root this replaced does jump on this covariance
