"""The compiled cascade (``wbc._cascade``) against the numpy one, step for step.

Both apply Eq. 7–9 task after task; they differ in the order of the sums
only, so the results agree to rounding amplified by ``task_scale / λmin(S)``
of the worst step (``S = Σx + A Σq Aᵀ``; not cond(S): a 1-row task has
cond 1 however close to singular it is).  On a singular step (a hard task in
conflict with a hard task above) the compiled kernel stops and numpy's
pseudo-inverse goes on: on the deterministic cases below the two agree; on
random problems near the floor they need not, since the pseudo-inverse's
cut-off alone moves the result by O(1) under a one-ulp change of the prior
(found by review), so there only finiteness is required.
"""

import os

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from wbc import Gaussian, SoftConstraint
from wbc.errors import ConfigError
from wbc.gaussian import condition, task_scale
from wbc.solvers import cascade, make_solver
from wbc.solvers.damped import damped_constraints
from tests.solvers.test_properties import SETTINGS, problems

EPS = np.finfo(float).eps

needs_compiled = pytest.mark.skipif(cascade.COMPILED is None,
                                    reason="the compiled kernel is not in use here (not built, or WBC_KERNEL=numpy)")


def test_the_compiled_kernel_is_built_where_ci_requires_it() -> None:
    # .ci/run sets WBC_REQUIRE_COMPILED: the CI machine has a C compiler, so a build
    # that silently fell back to numpy must fail there rather than pass slowly.
    if os.environ.get("WBC_REQUIRE_COMPILED"):
        assert cascade.KERNEL == "compiled", "wbc._cascade did not build or import"
    else:
        assert cascade.KERNEL in ("compiled", "numpy")


def _both(name, prior, cs, **opts):
    c = make_solver(name, kernel="compiled", **opts).solve(prior, cs)
    p = make_solver(name, kernel="numpy", **opts).solve(prior, cs)
    return c, p


def _agree(c, p, tol, prior):
    # scales: of the mean, and of the prior's covariance (a result's covariance can be all rounding,
    # when hard tasks pin every direction)
    scale_m = max(1.0, np.abs(p.mean).max())
    scale_c = max(np.abs(prior.cov).max(), np.abs(p.cov).max())
    assert np.abs(c.mean - p.mean).max() <= tol * scale_m
    assert np.abs(c.cov - p.cov).max() <= tol * scale_c
    for dc, dp in zip(c.diagnostics, p.diagnostics, strict=True):
        assert dc.name == dp.name and dc.hard == dp.hard
        assert abs(dc.residual - dp.residual) <= tol * scale_m * 10
        if dp.condition_number < 1e8:  # far from the threshold (1e10): the flags must agree
            assert dc.incompatible == dp.incompatible
            if not dp.incompatible:  # (a singular step's condition number is of rounding residue)
                assert dc.condition_number == pytest.approx(dp.condition_number, rel=1e-6)


def _amplifier(prior, cs, covariance="marginal") -> float:
    """``max task_scale / λmin(S)`` over the steps of the numpy cascade (inf at a singular step)."""
    mean, cov = prior.mean, prior.cov
    ps = float(prior.cov.diagonal().max(initial=0.0))
    amp = 1.0
    for c in cs:
        lam = np.linalg.eigvalsh(c.cov + c.A @ cov @ c.A.T)[0] if c.rows else 1.0
        amp = max(amp, task_scale(c.A, c.cov, ps) / lam if lam > 0 else np.inf)
        mean, cov, _ = condition(mean, cov, c.A, c.b, c.cov, covariance)
    return amp


@st.composite
def sparse_problems(draw):
    """problems() with columns of A zeroed as a Jacobian's are off a task's chain: leading blocks,
    single columns, and whole blocks of four (the compiled kernel skips zero coefficients)."""
    prior, cs = draw(problems())
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    n = prior.dim
    out = []
    for c in cs:
        A = c.A.copy()
        kind = rng.integers(0, 3)
        if kind == 0:
            A[:, : rng.integers(1, n + 1)] = 0.0  # a leading block
        elif kind == 1:
            A[:, rng.random(n) < 0.5] = 0.0  # scattered columns
        out.append(SoftConstraint(A, c.b, c.cov, c.name))
    return prior, out


def _compare(prior, cs, name, **opts):
    c, p = _both(name, prior, cs, **opts)
    assert np.isfinite(c.mean).all() and np.isfinite(c.cov).all()
    if name == "damped":  # the cascade damped runs: Σq = I, Σx = λI
        prior_run, cs_run = Gaussian(prior.mean, np.eye(prior.dim)), damped_constraints(cs, opts["lam"])
    else:
        prior_run, cs_run = prior, cs
    amp = _amplifier(prior_run, cs_run, opts.get("covariance", "marginal"))
    if amp < 1e8:  # away from the floor (rcond 1e-12) and the pseudo-inverse's cut-off
        # the covariance's scale is the one the cascade ran on (damped: Σq = I, whatever the prior given)
        _agree(c, p, 100 * EPS * amp, prior_run)
    return amp


@needs_compiled
@SETTINGS
@given(problems(), st.sampled_from(["marginal", "posterior"]))
def test_compiled_equals_numpy_on_random_problems(problem, covariance):
    _compare(*problem, "bayes", covariance=covariance)


@needs_compiled
@SETTINGS
@given(sparse_problems(), st.sampled_from(["marginal", "posterior"]))
def test_compiled_equals_numpy_with_zero_columns(problem, covariance):
    _compare(*problem, "bayes", covariance=covariance)


@needs_compiled
@SETTINGS
@given(problems())
def test_compiled_equals_numpy_under_damping(problem):
    _compare(*problem, "damped", lam=1e-3)


@needs_compiled
def test_zero_leading_columns_as_off_chain_joints() -> None:
    # the first two columns zero, the next two not: a block of four is not all zero
    rng = np.random.default_rng(7)
    n = 9
    prior = Gaussian(rng.standard_normal(n), np.diag(rng.uniform(0.5, 2.0, n)))
    A = rng.standard_normal((3, n))
    A[:, :2] = 0.0
    cs = [SoftConstraint(A, rng.standard_normal(3), 1e-2 * np.eye(3), "hand")]
    c, p = _both("bayes", prior, cs)
    _agree(c, p, 1e-13, prior)


@needs_compiled
def test_singular_first_task_under_a_large_prior() -> None:
    # the floor scales with max diag Σq: a hard task whose rows repeat is singular under Σq = 1e6 I
    n = 5
    prior = Gaussian(np.arange(n, dtype=float), 1e6 * np.eye(n))
    a = np.array([1.0, 2.0, 0.0, -1.0, 0.5])
    cs = [SoftConstraint(np.vstack([a, a]), [1.0, 1.0], np.zeros((2, 2)), "repeated"),
          SoftConstraint(np.eye(n)[:2], [0.3, -0.2], 1e-2 * np.eye(2), "soft")]
    c, p = _both("bayes", prior, cs)
    assert p.diagnostics[0].incompatible and c.diagnostics[0].incompatible
    _agree(c, p, 1e-12, prior)
    assert a @ c.mean == pytest.approx(1.0, rel=1e-9)


@needs_compiled
def test_a_hard_row_that_nearly_repeats_one_above_meets_the_floor_in_both_kernels() -> None:
    # the second hard row differs from the first by 1e-7: what is left of it after the first is
    # rounding-sized (pivot ~1e-14 of the task's scale), positive, and only the floor calls it singular
    rng = np.random.default_rng(9)
    n = 7
    prior = Gaussian(rng.standard_normal(n), np.eye(n))
    a = rng.standard_normal(n)
    cs = [SoftConstraint(a[None], [1.0], [[0.0]], "first"),
          SoftConstraint((a + 1e-7 * rng.standard_normal(n))[None], [1.5], [[0.0]], "nearly the same")]
    c, p = _both("bayes", prior, cs)
    assert [d.incompatible for d in p.diagnostics] == [False, True]
    _agree(c, p, 1e-12, prior)
    assert np.abs(c.mean).max() < 10.0  # not the 1e7 of inverting the rounding


@needs_compiled
def test_the_floor_counts_the_task_covariance() -> None:
    # a tiny Jacobian (|A|² Σq ~ 1e-14) with a hard second row and a unit first one: tr Σx sets the
    # floor, under which the hard row's pivot (~1e-14) is singular; without tr Σx it would be inverted
    rng = np.random.default_rng(10)
    n = 6
    prior = Gaussian(rng.standard_normal(n), np.eye(n))
    cs = [SoftConstraint(1e-7 * rng.standard_normal((2, n)), [0.2, 0.4], np.diag([1.0, 0.0]), "tiny")]
    c, p = _both("bayes", prior, cs)
    assert p.diagnostics[0].incompatible
    _agree(c, p, 1e-12, prior)
    assert np.abs(c.mean - prior.mean).max() < 1e-6


@needs_compiled
def test_the_kernel_reports_the_prior_scale_the_floor_uses() -> None:
    rng = np.random.default_rng(8)
    n = 6
    B = rng.standard_normal((n, n))
    cov = B @ B.T + 3.0 * np.eye(n)
    cs = [SoftConstraint(rng.standard_normal((2, n)), [0.1, 0.2], np.eye(2), "t")]
    done, prior_scale, packed = cascade.COMPILED.run(np.empty((n, n + 1)), np.zeros(n), cov, cs, True, 1e-12)
    assert done == 1 and len(packed) == 1
    assert prior_scale == cov.diagonal().max()


@needs_compiled
def test_a_constraint_that_changes_the_list_while_read_cannot_crash_the_kernel() -> None:
    """Reading ``A`` may run Python code: the kernel works on its own tuple of the constraints."""

    class Shrinking(SoftConstraint):
        __slots__ = ()

        @property
        def A(self):
            cs.clear()  # drops the list's references to every other constraint
            cs.extend([None] * 1000)  # and reallocates its item array
            return np.ones((1, 3))

    e = Shrinking.__new__(Shrinking)
    e.b, e.cov, e.name, e._hard = np.ones(1), np.eye(1), "shrinking", None
    cs = [e] + [SoftConstraint(np.full((2, 3), 0.5), [1.0, 2.0], np.eye(2), f"t{i}") for i in range(5)]
    own = list(cs)
    done, _, _ = cascade.COMPILED.run(np.empty((3, 4)), np.zeros(3), np.eye(3), cs, True, 1e-12)
    assert done == len(own)


@needs_compiled
def test_conflicting_hard_tasks_go_to_numpys_pseudo_inverse() -> None:
    rng = np.random.default_rng(3)
    n = 6
    prior = Gaussian(rng.standard_normal(n), np.eye(n))
    a = rng.standard_normal(n)
    cs = [SoftConstraint(a[None], [1.0], [[0.0]], "first"),
          SoftConstraint(rng.standard_normal((2, n)), [0.5, -0.2], 1e-2 * np.eye(2), "soft"),
          SoftConstraint(2.0 * a[None], [5.0], [[0.0]], "conflict"),  # 2 a q̈ = 5 against a q̈ = 1
          SoftConstraint(rng.standard_normal((1, n)), [0.3], [[1e-3]], "after")]
    c, p = _both("bayes", prior, cs)
    assert [d.incompatible for d in p.diagnostics] == [False, False, True, False]
    _agree(c, p, 1e-12, prior)
    assert (cs[0].A @ c.mean)[0] == pytest.approx(1.0, abs=1e-12)  # the first hard task holds


@needs_compiled
def test_strided_and_fortran_arrays_read_as_numpy_reads_them() -> None:
    rng = np.random.default_rng(4)
    n = 9
    B = rng.standard_normal((n, n))
    cov = np.asfortranarray(B @ B.T / n + np.eye(n))
    big = rng.standard_normal((n, 2 * n))
    mean = rng.standard_normal(2 * n)[::2]  # a strided vector
    A1 = np.asfortranarray(rng.standard_normal((3, n)))
    A2 = big[:2, ::2]  # strided columns
    C2 = np.asfortranarray(np.array([[2.0, 0.3], [0.3, 1.0]]))
    prior = Gaussian(mean, cov)
    cs = [SoftConstraint(A1, rng.standard_normal(3), 0.1 * np.eye(3), "f"),
          SoftConstraint(A2, rng.standard_normal(6)[::3], C2, "s")]
    c, p = _both("bayes", prior, cs)
    _agree(c, p, 1e-13, prior)


@needs_compiled
def test_no_tasks_returns_the_prior() -> None:
    prior = Gaussian(np.arange(3.0), np.diag([1.0, 2.0, 3.0]))
    c, p = _both("bayes", prior, [])
    assert np.array_equal(c.mean, prior.mean) and np.array_equal(c.cov, prior.cov)


def test_kernel_option_is_checked(monkeypatch) -> None:
    with pytest.raises(ConfigError, match="kernel must be one of"):
        make_solver("bayes", kernel="fortran")
    monkeypatch.setattr(cascade, "COMPILED", None)
    with pytest.raises(ConfigError, match="kernel='compiled' is not available"):
        make_solver("damped", kernel="compiled")
    make_solver("bayes", kernel="auto")  # falls back to numpy


def test_the_compiled_kernel_rejects_what_it_cannot_read() -> None:
    if cascade.COMPILED is None:
        pytest.skip("the compiled kernel is not in use here (not built, or WBC_KERNEL=numpy)")
    run = cascade.COMPILED.run
    n = 3
    mean, cov = np.zeros(n), np.eye(n)
    c = SoftConstraint(np.ones((1, n)), [1.0], [[1.0]])
    with pytest.raises(ValueError, match="C-contiguous"):
        run(np.empty((n, n + 1), order="F"), mean, cov, [c], True, 1e-12)
    with pytest.raises(ValueError, match="disagree on n"):
        run(np.empty((n, n + 1)), np.zeros(n + 1), cov, [c], True, 1e-12)
    with pytest.raises(TypeError, match="float64"):
        run(np.empty((n, n + 1)), mean.astype(np.float32), cov, [c], True, 1e-12)
    bad = SoftConstraint(np.ones((1, n + 1)), [1.0], [[1.0]])
    with pytest.raises(ValueError, match="constraint 0 has inconsistent shapes"):
        run(np.empty((n, n + 1)), mean, cov, [bad], True, 1e-12)
    with pytest.raises(AttributeError):
        run(np.empty((n, n + 1)), mean, cov, [object()], True, 1e-12)
