"""The project's dense linear algebra on symmetric matrices: roots, pseudo-inverses, inverses.

One function per operation, shared by the Gaussian algebra, the solver
backends and the ProMPs (block-diagonal stacking is ``scipy.linalg.block_diag``).
Every function takes a symmetric matrix and says whether it symmetrizes it
first; cut-offs are relative to the largest eigenvalue unless said otherwise.

=========================  =================================================================
:func:`psd_sqrt`           ``C^{1/2}``, the principal square root (to sample with)
:func:`psd_clip`           ``V max(Λ, 0) Vᵀ`` and ``Λ``: the nearest PSD matrix, always rebuilt
:func:`psd_part`           ``C`` itself when it is PSD, else :func:`psd_clip`
:func:`pinv_psd`           ``C⁺`` by eigenvalues, those at or below ``rcond · λ_max`` dropped
:func:`range_root`         ``L = V diag(√w)`` on the numerical range of ``C`` (``L Lᵀ = C`` there)
:func:`spd_inverse`        ``C⁻¹ = L⁻ᵀ L⁻¹`` of a positive-definite ``C = L Lᵀ``
:func:`inverse_from_cholesky` the same from ``L``
:func:`spd_inverse_root`   ``R⁻ᵀ`` with ``R⁻ᵀ R⁻¹ = C⁻¹`` for ``C = R Rᵀ`` (a root of the inverse)
=========================  =================================================================

Failures that mean bad input (a matrix that should be positive definite and
is not) raise :class:`wbc.errors.CovarianceError` naming ``what``.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import lapack, solve_triangular

from .errors import CovarianceError

_dpotrf, _dtrtri, _dpocon, _dlange = lapack.dpotrf, lapack.dtrtri, lapack.dpocon, lapack.dlange
_TINY = np.finfo(float).tiny

#: Eigenvalues of a PSD matrix at or below this fraction of the largest are outside its range.
RANGE_RTOL = 1e-12


def sym(C: np.ndarray) -> np.ndarray:
    """``(C + Cᵀ) / 2``, exactly symmetric."""
    return 0.5 * (C + C.T)


def psd_sqrt(C: np.ndarray) -> np.ndarray:
    """The principal square root ``C^{1/2} = V diag(√λ) Vᵀ`` of a symmetric PSD ``C`` (symmetrized
    first; negative rounding in ``λ`` clipped to 0; the result exactly symmetric).

    The root to sample with, ``x = μ + C^{1/2} z``: unlike ``V diag(√λ)``, it does
    not depend on the signs LAPACK gives the eigenvectors, nor on the basis it
    picks inside a (nearly) repeated eigenvalue — both of which flip under
    changes of ``C`` at the level of rounding — so that a sample is a
    continuous function of ``C`` for fixed ``z`` (``tests/comparisons/test_tracking.py``
    pins a figure that moved under a 1e-15 change of the data with the other root).
    """
    w, v = np.linalg.eigh(sym(C))
    R = (v * np.sqrt(np.clip(w, 0.0, None))) @ v.T
    return sym(R)


def psd_clip(C: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(V max(Λ, 0) Vᵀ, Λ)`` for a symmetric ``C = V Λ Vᵀ`` (``C`` not symmetrized here; the result
    exactly symmetric: a product ``(V Λ) Vᵀ`` is symmetric only to rounding, and which entries differ
    depends on the BLAS and the CPU).

    Always rebuilt from the eigen-decomposition, so the result is PSD to
    rounding even where ``C`` was; ``Λ`` (ascending) tells how much was clipped.
    """
    w, V = np.linalg.eigh(C)
    return sym((V * np.clip(w, 0, None)) @ V.T), w


def psd_part(C: np.ndarray) -> np.ndarray:
    """The symmetric PSD part of ``C``: ``(C + Cᵀ)/2`` itself when its eigenvalues are all ≥ 0, else
    with the negative ones set to 0."""
    S = sym(C)
    w, V = np.linalg.eigh(S)
    if w[0] >= 0:
        return S
    return sym((V * np.clip(w, 0, None)) @ V.T)


def pinv_psd(C: np.ndarray, rcond: float) -> np.ndarray:
    """Pseudo-inverse of a symmetric PSD ``C`` (not symmetrized here) through its eigenvalues:
    those at or below ``rcond · max(λ_max, 0)`` are dropped; all dropped gives zeros."""
    w, V = np.linalg.eigh(C)
    keep = w > rcond * max(w[-1], 0.0)
    if not keep.any():
        return np.zeros_like(C)
    return (V[:, keep] / w[keep]) @ V[:, keep].T


def range_root(C: np.ndarray, rcond: float = RANGE_RTOL) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(L, V, w)``: ``L = V diag(√w)`` with ``L Lᵀ = C`` on the numerical range of a PSD ``C``.

    By eigen-decomposition of ``(C + Cᵀ)/2``, always: eigenvalues at or below
    ``rcond · λ_max`` are dropped, so ``V`` (n × r, orthonormal) spans the range
    and ``w`` holds the kept eigenvalues.  (A Cholesky factor of a PSD matrix
    whose zero eigenvalue rounds to ``+2e-16`` would succeed and hide the null
    space.)
    """
    w, V = np.linalg.eigh(sym(C))
    wmax = float(w[-1]) if w.size else 0.0
    keep = w > rcond * max(wmax, _TINY)
    Vr, wr = V[:, keep], w[keep]
    return Vr * np.sqrt(wr), Vr, wr


def well_conditioned_root(C: np.ndarray, rcond: float) -> np.ndarray | None:
    """The Cholesky factor ``L`` (``L Lᵀ = C``, lower) of a symmetric ``C`` whose reciprocal condition
    number (LAPACK's 1-norm estimate) is above ``rcond``; None otherwise (not positive definite, or too
    close to singular for its null space to be told from rounding: use :func:`range_root`).  A few µs
    where an eigen-decomposition takes tens."""
    L, info = _dpotrf(C, lower=1, clean=1)
    if info != 0:
        return None
    rc, info_c = _dpocon(L, _dlange("1", C), uplo="L")
    if info_c != 0 or not rc > rcond:
        return None
    return L


def spd_inverse(C: np.ndarray, what: str, hint: str = "") -> np.ndarray:
    """``C⁻¹ = L⁻ᵀ L⁻¹`` of a positive-definite ``C = L Lᵀ``; :class:`CovarianceError` naming ``what``
    (and the ``hint``) when the factorization fails."""
    L, info = _dpotrf(C, lower=1, clean=1)
    if info != 0:
        raise CovarianceError(f"{what} is not positive definite" + (f"; {hint}" if hint else ""))
    return inverse_from_cholesky(L, what, hint)


def inverse_from_cholesky(L: np.ndarray, what: str, hint: str = "") -> np.ndarray:
    """``C⁻¹ = L⁻ᵀ L⁻¹`` from the lower Cholesky factor ``C = L Lᵀ`` (LAPACK's ``dpotrf``, ``clean=1``):
    :func:`spd_inverse`'s second half, for a caller that factored ``C`` already; :class:`CovarianceError`
    naming ``what`` when ``L`` is singular."""
    Li, info = _dtrtri(L, lower=1)
    if info != 0:  # pragma: no cover - dpotrf succeeded
        raise CovarianceError(f"{what} is singular" + (f"; {hint}" if hint else ""))
    return Li.T @ Li


def spd_inverse_root(C: np.ndarray, what: str) -> np.ndarray:
    """``L = R⁻ᵀ`` with ``L Lᵀ = C⁻¹`` for a positive-definite ``C = R Rᵀ`` (Cholesky); :class:`CovarianceError`
    naming ``what`` when ``C`` is not positive definite."""
    try:
        R = np.linalg.cholesky(C)
    except np.linalg.LinAlgError:
        raise CovarianceError(f"{what} is not positive definite") from None
    return solve_triangular(R, np.eye(C.shape[0]), lower=True).T


def eigh_floored(C: np.ndarray, rcond: float) -> tuple[np.ndarray, np.ndarray]:
    """``(w, V)`` with ``C = V diag(λ) Vᵀ`` (not symmetrized here; batched over leading axes) and
    ``w = max(λ, rcond · max(λ_max, 1e-300))``: the eigenvalues of a PSD ``C`` raised to a floor
    relative to the largest, so that ``V diag(w) Vᵀ`` is positive definite (a likelihood under a
    covariance with zero-variance directions is then small there, not zero)."""
    w, V = np.linalg.eigh(C)
    return np.maximum(w, rcond * np.maximum(w[..., -1:], 1e-300)), V
