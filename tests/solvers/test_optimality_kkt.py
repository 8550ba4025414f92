"""The KKT certificate of ``qp``'s check with active inequality rows (wbc.solvers.optimality).

One solve of ``[H Aᵀ; A 0]`` stands in for the SVD and eigen-decomposition when it certifies the point;
these tests hold the two together and check that a wrong point still raises on both paths.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from wbc import Gaussian, SoftConstraint, make_solver
from wbc.errors import SolverFailedError
from wbc.solvers import optimality
from wbc.solvers.optimality import _kkt_certificate


def _newton_step_on_null_space(H: np.ndarray, A: np.ndarray, g: np.ndarray) -> np.ndarray:
    """``Z (Zᵀ H Z)⁻¹ Zᵀ g`` with ``Z`` an orthonormal basis of ``null(A)`` (the decomposition's step)."""
    _, _, Vt = np.linalg.svd(A, full_matrices=True)
    Z = Vt[A.shape[0]:].T
    return Z @ np.linalg.solve(Z.T @ H @ Z, Z.T @ g)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(2, 14), k=st.integers(1, 13), cond=st.floats(0.0, 8.0))
def test_the_certificate_measures_the_decomposition_s_newton_step(seed: int, n: int, k: int, cond: float) -> None:
    """On random SPD ``H`` (condition up to 1e8) and full-rank ``A``, the step the certificate measures is
    the null-space Newton step, to rounding."""
    rng = np.random.default_rng(seed)
    k = min(k, n - 1)
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    H = (Q * np.logspace(0.0, cond, n)) @ Q.T
    H = 0.5 * (H + H.T)
    A = rng.standard_normal((k, n))
    g = rng.standard_normal(n)
    step = _kkt_certificate(H, A, g, k, np.inf, np.inf)  # every tolerance open: only the measure
    ref = float(np.abs(_newton_step_on_null_space(H, A, g)).max())
    assert step is not None
    assert step == pytest.approx(ref, rel=1e-13 * 10.0 ** cond, abs=1e-14 * float(np.abs(g).max()))


def test_the_certificate_declines_what_it_cannot_certify() -> None:
    rng = np.random.default_rng(4)
    n = 5
    H = np.eye(n)
    A = rng.standard_normal((2, n))
    g = A.T @ np.array([-1.0, -2.0])  # g + Aᵀ μ = 0 with μ = (1, 2): optimal, the limits push
    assert _kkt_certificate(H, A, g, 0, 1.0, 1e-8) == pytest.approx(0.0, abs=1e-14)
    assert _kkt_certificate(H, A, -g, 0, 1.0, 1e-8) is None  # μ = (−1, −2): the limits pull
    assert _kkt_certificate(H, A, -g, 2, 1.0, 1e-8) is not None  # as equalities the sign is free
    assert _kkt_certificate(H, A, g + 1e-3 * rng.standard_normal(n), 0, 1.0, 1e-8) is None  # not stationary
    assert _kkt_certificate(H, np.concatenate([A, A[:1]]), g, 0, 1.0, 1e-8) is None  # a repeated row: K singular
    assert _kkt_certificate(H, rng.standard_normal((n, n)), g, 0, 1.0, 1e-8) is None  # k = n: no null space


def _box_and_plane_problem(rng: np.random.Generator) -> tuple[Gaussian, list[SoftConstraint], np.ndarray, np.ndarray]:
    n = 6
    prior = Gaussian(rng.standard_normal(n), np.diag(rng.uniform(0.5, 2.0, n)))
    cons = [SoftConstraint(rng.standard_normal((2, n)), rng.standard_normal(2), 0.3 * np.eye(2), "task")]
    G = rng.standard_normal((3, n))
    free = make_solver("bayes", covariance="posterior").solve(prior, cons).mean
    h = G @ free - np.array([0.5, 0.3, -10.0])  # the first two rows cut the free optimum off, the third is slack
    return prior, cons, G, h


@pytest.mark.parametrize("certificate", [True, False])
def test_with_active_rows_the_optimum_passes_and_a_wrong_point_raises(certificate: bool, monkeypatch) -> None:
    """Both paths: the backend's optimum with two active inequality rows is returned as it is; a feasible
    point moved off it along the active rows' null space raises 'not optimal'."""
    if not certificate:
        monkeypatch.setattr(optimality, "_kkt_certificate", lambda *a: None)
    rng = np.random.default_rng(11)
    prior, cons, G, h = _box_and_plane_problem(rng)
    solver = make_solver("qp", backend="daqp")
    good = solver.solve(prior, cons, G=G, h=h)
    assert good.info["active_limits"] == 2 and "fallback" not in good.info
    assert good.info["optimality_step"] < 1e-9
    real = solver._backend.solve
    _, _, Vt = np.linalg.svd(G[:2])
    along = Vt[2]  # in the null space of the active rows: stays on them, feasible for a small move

    def moved(d, feasible=False):
        x, status = real(d, feasible)
        return x + 0.05 * along, status

    solver._backend.solve = moved  # type: ignore[method-assign]
    with pytest.raises(SolverFailedError, match="not optimal"):
        solver.solve(prior, cons, G=G, h=h)


@pytest.mark.parametrize("certificate", [True, False])
def test_a_point_held_on_a_row_that_pulls_raises(certificate: bool, monkeypatch) -> None:
    """A backend that returns the projection of the optimum onto a row the optimum does not touch: the
    point is stationary on that row's null space, but the row's multiplier is negative."""
    if not certificate:
        monkeypatch.setattr(optimality, "_kkt_certificate", lambda *a: None)
    rng = np.random.default_rng(12)
    prior, cons, G, h = _box_and_plane_problem(rng)
    a = G[2:]
    solver = make_solver("qp", backend="daqp")
    xo = solver.solve(prior, cons, G=a, h=h[2:]).mean  # the slack row alone: inactive at the optimum
    H = np.linalg.inv(prior.cov) + cons[0].A.T @ np.linalg.inv(cons[0].cov) @ cons[0].A
    # the minimiser on the plane a x = h: x = xo + H⁻¹aᵀ t, t from a x = h
    Hi_a = np.linalg.solve(H, a[0])
    on_plane = xo + Hi_a * ((h[2] - a[0] @ xo) / (a[0] @ Hi_a))
    solver._backend.solve = lambda d, feasible=False: (on_plane.copy(), "optimal")  # type: ignore[method-assign]
    with pytest.raises(SolverFailedError, match="multiplier"):
        solver.solve(prior, cons, G=a, h=h[2:])
