"""Is the point a QP backend returned optimal?  The check behind ``qp``'s results.

A backend can report "optimal" for a point that is not: daqp drops directions
of an ill-conditioned ``H`` below its ``zero_tol``, proxqp stops early.  After
every solve of Eq. 13 the Newton step ``Σ (H q̈ + f)`` is measured on the
active set (:func:`verified_optimum`): without active inequalities a step
above :data:`OPTIMALITY_RTOL` (relative to ``1 + |q̈|∞``) means the closed
form is returned instead; with active inequalities the KKT conditions —
stationarity on the null space of the equalities and active limits, and the
signs of the multipliers where they are unique — are checked and
:class:`~wbc.errors.SolverFailedError` raised when they fail.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from scipy.linalg import lapack

from ..errors import SolverFailedError
from ..kernels import LIMITS
from ..problem import Limits
from .qp_backends import FEAS_RTOL

_dpotrf, _dpotrs, _dpocon, _dlange = lapack.dpotrf, lapack.dpotrs, lapack.dpocon, lapack.dlange

#: Relative size (to ``1 + |q̈|∞``) of the Newton step ``Σ (H q̈ + f)`` above which a QP solution
#: without active inequalities is not trusted and replaced by the closed form.
OPTIMALITY_RTOL = 1e-8


def verified_optimum(
    x: np.ndarray,
    H: np.ndarray,
    f: np.ndarray,
    E: np.ndarray | None,
    newton: Callable[[np.ndarray], np.ndarray],
    limits: Limits,
    info: dict[str, Any],
    backend: str,
    closed_form: Callable[[], np.ndarray],
) -> np.ndarray:
    """Check that the backend's ``x`` is optimal, not only feasible; return the point to use.

    A backend may drop a direction of an ill-conditioned ``H`` (daqp below its
    ``zero_tol``) or stop early (proxqp) and still report "optimal".  The
    gradient ``g = H x + f`` is tiny along such a direction, so it is
    measured by the Newton step it implies.  Without active inequalities:
    ``δ = Σ g = newton(g)`` with ``Σ`` the posterior covariance (``H⁻¹`` restricted to the
    null space of the equalities), ``x − δ`` the optimum to ``eps · cond(H)``;
    when ``|δ|∞ > OPTIMALITY_RTOL (1 + |x|∞)`` the closed form — the single-step
    conditioning of ``bayes`` with ``covariance="posterior"``, which works
    with ``Σx + A Σq Aᵀ`` instead of the ill-conditioned ``H`` — is returned
    with ``info["fallback"] = "closed_form"``, or
    :class:`SolverFailedError` raised if it breaks a limit.  With active
    inequalities: the Newton step on the null space of the equalities and
    active limits, and the signs of their multipliers (when unique), or
    :class:`SolverFailedError`.

    ``closed_form()`` returns the closed-form optimum (called only when needed); ``info``
    receives ``optimality_step`` and, on a fallback, ``fallback`` and an amended ``status``.
    """
    xmax = 1.0 + float(np.abs(x).max(initial=0.0))
    # the limits active at x (as active_count counts them)
    tol = 1e-7 * xmax
    at_lb = None if limits.lb is None else x - limits.lb <= tol
    at_ub = None if limits.ub is None else limits.ub - x <= tol
    G_active = limits.G is not None and bool(
        (limits.h - limits.G @ x <= tol * (1.0 + float(np.abs(limits.h).max(initial=0.0)))).any()
    )
    if not (G_active or (at_lb is not None and at_lb.any()) or (at_ub is not None and at_ub.any())):
        delta = newton(H @ x + f)
        err = float(np.abs(delta).max(initial=0.0))
        info["optimality_step"] = err
        if err <= OPTIMALITY_RTOL * xmax:
            return x
        xc = closed_form()
        if limits.violation(xc) > FEAS_RTOL * (1.0 + float(np.abs(xc).max(initial=0.0))):
            raise SolverFailedError(
                f"solver 'qp': backend {backend!r} reported {info['status']!r} but its point is not optimal "
                f"(Newton step {err:.3g}), and the closed-form optimum breaks a limit; try another backend"
            )
        info["fallback"] = "closed_form"
        info["status"] = f"{info['status']}, not optimal (Newton step {err:.3g}): closed form used"
        return xc
    g = H @ x + f
    noise_eps = 100.0 * np.finfo(float).eps
    gscale = float(np.abs(g).max(initial=0.0)) + float(np.abs(f).max(initial=0.0)) + 1.0
    if E is None and not G_active:
        # only bounds active: the reduced problem is H on the free joints (no SVD needed)
        at_lb = np.zeros(x.shape, bool) if at_lb is None else at_lb
        at_ub = np.zeros(x.shape, bool) if at_ub is None else at_ub
        free = ~(at_lb | at_ub)
        err, kappa = 0.0, 1.0
        if free.any():
            Hf = H[free][:, free]
            Lf, inf_ = _dpotrf(Hf, lower=1, clean=1)
            if inf_ == 0:
                step, _ = _dpotrs(Lf, g[free], lower=1)
                err = float(np.abs(step).max(initial=0.0))
                if err > OPTIMALITY_RTOL * xmax:  # the rounding allowance, only when needed
                    rc, inf_c = _dpocon(Lf, _dlange("1", Hf), uplo="L")
                    kappa = 1.0 / rc if inf_c == 0 and rc > 0 else np.inf
        info["optimality_step"] = err
        _check_stationary(backend, info["status"], err, kappa, (OPTIMALITY_RTOL + noise_eps * kappa) * xmax)
        # multipliers: x_i ≤ ub_i active: λ = −g_i ≥ 0; x_i ≥ lb_i: λ = g_i ≥ 0 (both: an equality)
        lam = np.concatenate([g[at_lb & ~at_ub], -g[at_ub & ~at_lb]])
        _check_multipliers(backend, info["status"], lam, gscale, "bound")
        return x
    # active inequalities (general): KKT on the null space of the equalities and active limits
    active = active_rows(limits, x)
    A_all = E if active is None else (active if E is None else np.concatenate([E, active]))
    step = _kkt_certificate(H, A_all, g, 0 if E is None else E.shape[0], gscale, OPTIMALITY_RTOL * xmax)
    if step is not None:
        info["optimality_step"] = step
        return x
    U, sv, Vt = np.linalg.svd(A_all, full_matrices=True)
    rank = int((sv > 1e-10 * max(float(sv[0]) if sv.size else 0.0, np.finfo(float).tiny)).sum())
    Z = Vt[rank:].T
    err = 0.0
    kappa = 1.0
    if Z.shape[1]:
        Hr = Z.T @ H @ Z
        w, V = np.linalg.eigh(0.5 * (Hr + Hr.T))
        if w[0] > 0:
            kappa = float(w[-1] / w[0])
            delta = Z @ (V @ ((V.T @ (Z.T @ g)) / w))
            err = float(np.abs(delta).max(initial=0.0))
    info["optimality_step"] = err
    _check_stationary(backend, info["status"], err, kappa, (OPTIMALITY_RTOL + noise_eps * kappa) * xmax)
    if rank == A_all.shape[0]:  # unique multipliers: the active limits must push, not pull
        # KKT: g + A_allᵀ μ = 0  ⇒  μ = −(A_allᵀ)⁺ g, with (A_allᵀ)⁺ = U S⁻¹ Vᵀ
        mu = -(U[:, :rank] @ ((Vt[:rank] @ g) / sv[:rank]))
        _check_multipliers(backend, info["status"], mu[0 if E is None else E.shape[0]:], gscale, "limit")
    return x


def _kkt_certificate(H: np.ndarray, A: np.ndarray, g: np.ndarray, n_eq: int, gscale: float,
                     tol: float) -> float | None:
    """The Newton step on the active set if one KKT solve certifies ``x`` optimal, else None.

    Solves ``[H Aᵀ; A 0] [δ; ν] = [g; 0]`` (``A`` the equalities then the active limits, ``g = H x + f``):
    ``δ = Z (Zᵀ H Z)⁻¹ Zᵀ g`` is the Newton step on the null space ``Z`` of ``A`` — the quantity the
    decomposition below measures — and ``μ = −ν`` multipliers with ``g + Aᵀ μ = H δ``.  ``|δ|∞ ≤ tol``
    with the limits' ``μ ≥ −1e-6 gscale`` is the KKT certificate of a convex QP (any such ``μ`` will do, so
    it holds where the multipliers are not unique); a solve that is singular, inexact or does not certify
    returns None and the decomposition decides (one ``(n + k)²`` solve instead of an SVD and an
    eigen-decomposition: the active-set case of every step of a QP with active limits).
    """
    n, k = H.shape[0], A.shape[0]
    if k >= n:
        return None
    K = np.zeros((n + k, n + k))
    K[:n, :n] = H
    K[:n, n:] = A.T
    K[n:, :n] = A
    rhs = np.zeros(n + k)
    rhs[:n] = g
    try:
        z = np.linalg.solve(K, rhs)
    except np.linalg.LinAlgError:
        return None
    delta = z[:n]
    err = float(np.abs(delta).max())
    if not err <= tol:  # also NaN
        return None
    r = K @ z - rhs  # a backward-stable solve leaves a small residual; a near-singular K need not
    if float(np.abs(r).max()) > 1e-9 * (gscale + float(np.abs(K).max()) * float(np.abs(z).max())):
        return None
    mu = -z[n + n_eq:]
    if mu.size and float(mu.min()) < -1e-6 * gscale:
        return None
    return err


def _check_stationary(backend: str, status: str, err: float, kappa: float, tol: float) -> None:
    """:class:`SolverFailedError` when the Newton step ``err`` on the active set exceeds ``tol``."""
    if err > tol:
        raise SolverFailedError(
            f"solver 'qp': backend {backend!r} reported {status!r} but its point is not optimal on its "
            f"active set: the KKT stationarity (Newton) step is {err:.3g} (reduced Hessian condition "
            f"{kappa:.3g}); try another backend"
        )


def _check_multipliers(backend: str, status: str, lam: np.ndarray, gscale: float, what: str) -> None:
    """:class:`SolverFailedError` when an active ``what`` (bound, limit) pulls: a multiplier below ``−1e-6 gscale``."""
    if lam.size and float(lam.min()) < -1e-6 * gscale:
        raise SolverFailedError(
            f"solver 'qp': backend {backend!r} reported {status!r} but its point is not optimal: "
            f"an active {what} has multiplier {float(lam.min()):.3g} < 0 (releasing it lowers the cost); "
            "try another backend"
        )


_NONE = np.zeros(0, dtype=np.intp)


def active_rows(limits: Limits, x: np.ndarray, rtol: float = 1e-7) -> np.ndarray | None:
    """The outward normals ``a`` (``aᵀ q̈ ≤ d``) of the limits active at ``x`` (as :func:`active_count`), or None."""
    n = x.shape[0]
    tol = rtol * (1.0 + float(abs(x).max(initial=0.0)))
    lo = np.flatnonzero(x - limits.lb <= tol) if limits.lb is not None else _NONE
    hi = np.flatnonzero(limits.ub - x <= tol) if limits.ub is not None else _NONE
    g = None
    if limits.G is not None:
        act = limits.h - limits.G @ x <= tol * (1.0 + float(abs(limits.h).max(initial=0.0)))
        if act.any():
            g = limits.G[act]
    k = lo.shape[0] + hi.shape[0]
    if k == 0:
        return g
    rows = np.zeros((k, n))
    rows[np.arange(lo.shape[0]), lo] = -1.0
    rows[np.arange(lo.shape[0], k), hi] = 1.0
    return rows if g is None else np.concatenate([rows, g])


def active_count(limits: Limits, x: np.ndarray, rtol: float = 1e-7) -> int:
    """Number of limits active (within a relative ``rtol``) at ``x`` (the comparisons in C on the compiled
    kernel, ``wbc._limits``: the same count as :func:`active_count_numpy`)."""
    kernel = LIMITS
    if kernel is not None and x.__class__ is np.ndarray and x.ndim == 1:
        G = limits.G
        try:
            return kernel.active_count(x, limits.lb, limits.ub, None if G is None else G @ x,
                                       limits.h if G is not None else None, rtol)
        except (TypeError, ValueError):  # not 1-D float64 arrays: numpy's way, as before the kernel
            pass
    return active_count_numpy(limits, x, rtol)


def active_count_numpy(limits: Limits, x: np.ndarray, rtol: float = 1e-7) -> int:
    """:func:`active_count` in numpy (the reference of the compiled kernel)."""
    k = 0
    tol = rtol * (1.0 + float(np.abs(x).max(initial=0.0)))
    if limits.lb is not None:
        k += int(np.sum(x - limits.lb <= tol))
    if limits.ub is not None:
        k += int(np.sum(limits.ub - x <= tol))
    if limits.G is not None:
        k += int(np.sum(limits.h - limits.G @ x <= tol * (1.0 + float(np.abs(limits.h).max(initial=0.0)))))
    return k
