"""The compiled cascade (``wbc._cascade``) against the numpy one, step for step.

Both apply Eq. 7–9 task after task; they differ in the order of the sums
only, so the results agree to rounding amplified by the conditioning of the
``S = Σx + A Σq Aᵀ`` of each step.  On a singular step (a hard task in
conflict with a hard task above) the compiled kernel stops and numpy's
pseudo-inverse goes on: the two must then agree too.
"""

import os

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from wbc import Gaussian, SoftConstraint
from wbc.errors import ConfigError
from wbc.solvers import bayes, make_solver
from tests.solvers.test_properties import SETTINGS, problems

needs_compiled = pytest.mark.skipif(bayes.COMPILED is None,
                                    reason="the compiled kernel is not in use here (not built, or WBC_KERNEL=numpy)")


def test_the_compiled_kernel_is_built_where_ci_requires_it() -> None:
    # .ci/run sets WBC_REQUIRE_COMPILED: the CI machine has a C compiler, so a build
    # that silently fell back to numpy must fail there rather than pass slowly.
    if os.environ.get("WBC_REQUIRE_COMPILED"):
        assert bayes.KERNEL == "compiled", "wbc._cascade did not build or import"
    else:
        assert bayes.KERNEL in ("compiled", "numpy")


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


def _tolerance(p) -> float:
    """Rounding amplified by the worst step's conditioning (both kernels pick the same path)."""
    cond = max([d.condition_number for d in p.diagnostics if np.isfinite(d.condition_number)] + [1.0])
    return 1e-13 * min(cond, 1e10) * 10


@needs_compiled
@SETTINGS
@given(problems(), st.sampled_from(["marginal", "posterior"]))
def test_compiled_equals_numpy_on_random_problems(problem, covariance):
    prior, cs = problem
    c, p = _both("bayes", prior, cs, covariance=covariance)
    _agree(c, p, _tolerance(p), prior)


@needs_compiled
@SETTINGS
@given(problems())
def test_compiled_equals_numpy_under_damping(problem):
    prior, cs = problem
    c, p = _both("damped", prior, cs, lam=1e-3)
    _agree(c, p, _tolerance(p), prior)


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
    monkeypatch.setattr(bayes, "COMPILED", None)
    with pytest.raises(ConfigError, match="kernel='compiled' is not available"):
        make_solver("damped", kernel="compiled")
    make_solver("bayes", kernel="auto")  # falls back to numpy


def test_the_compiled_kernel_rejects_what_it_cannot_read() -> None:
    if bayes.COMPILED is None:
        pytest.skip("the compiled kernel is not in use here (not built, or WBC_KERNEL=numpy)")
    run = bayes.COMPILED.run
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
