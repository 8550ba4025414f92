"""How likely a whole demonstration is under a ProMP: the held-out score that selects a ProMP's free choices.

A ProMP (Eq. 1–2) is a generative model of trajectories: weights
``w ~ N(μ_w, Σ_w)`` and, at the demonstration's samples ``t_1 … t_K`` mapped to
the phase ``z_k = (t_k − t_1) / (t_K − t_1)`` (as :meth:`ProMP.fit` maps them),
positions ``x_k = (I_d ⊗ φ(z_k)ᵀ) w + ε_k`` with independent observation noise
``ε_k ~ N(0, diag(σ²))`` (one variance per dimension).  Stacked dimension-major
(``X = [x_{·,1}; …; x_{·,d}]``, ``Φ = I_d ⊗ B``, ``B`` the ``K × n`` basis
matrix), the demonstration's marginal is

    X ~ N(Φ μ_w, S),   S = Φ Σ_w Φᵀ + N,   N = diag(σ²) ⊗ I_K,

and its log-likelihood ``−½ (rᵀ S⁻¹ r + log det S + d K log 2π)`` with
``r = X − Φ μ_w``.  ``S`` is ``dK × dK``; with ``Σ_w = L Lᵀ`` (any factor) and
``M = I + Lᵀ Φᵀ N⁻¹ Φ L`` (``dn × dn``) the matrix determinant lemma and the
Woodbury identity give it without forming ``S``:

    log det S  = log det N + log det M
    rᵀ S⁻¹ r   = rᵀ N⁻¹ r − vᵀ M⁻¹ v,   v = Lᵀ Φᵀ N⁻¹ r.

``σ²`` is a property of the data, not of the ProMP: :func:`residual_variance`
estimates it from the training demonstrations (the per-demonstration least
squares residual of :func:`wbc.promp.promp.demo_weights`).  Units: positions in
the demonstrations' units ``u``; the log-likelihood in nats, of a density in
``u^{-dK}`` (so it changes by ``−dK log s`` when the data are scaled by ``s``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from ..errors import InputError, ShapeError
from ..linalg import psd_sqrt
from ..validation import as_matrix, as_vector
from .basis import GaussianBasis
from .promp import ProMP

__all__ = ["log_likelihood", "residual_variance"]


def _phase_basis(basis: GaussianBasis, times: ArrayLike, what: str) -> np.ndarray:
    t = as_vector(times, what)
    if t.shape[0] < 2 or not (np.diff(t) > 0).all():
        raise InputError(f"{what} must hold at least two strictly increasing times (s)")
    return basis((t - t[0]) / (t[-1] - t[0]), 0)[0]  # (K, n)


def _demo(times: ArrayLike, demo: ArrayLike, d: int | None, what: str) -> np.ndarray:
    y = np.asarray(demo, dtype=float)
    if y.ndim == 1:
        y = y[:, None]
    y = as_matrix(y, what)
    if d is not None and y.shape[1] != d:
        raise ShapeError(f"{what} has {y.shape[1]} dimensions, the ProMP has {d}")
    if y.shape[0] != np.shape(times)[0]:
        raise ShapeError(f"{what} has {y.shape[0]} samples but its times have {np.shape(times)[0]}")
    return y


def _root(S: np.ndarray) -> np.ndarray:
    """A factor ``L`` with ``L Lᵀ = S``: Cholesky where ``S`` is positive definite (a fitted ``Σ_w``), the
    principal square root where it is only semi-definite (after a hard via-point)."""
    try:
        return np.linalg.cholesky(S)
    except np.linalg.LinAlgError:
        return psd_sqrt(S)


def residual_variance(times: Sequence[ArrayLike], demos: Sequence[ArrayLike], basis: GaussianBasis,
                      ridge: float = 1e-8) -> np.ndarray:
    """``σ²_j``, (d,): the mean squared residual per dimension of each demonstration's own least-squares fit
    ``W_i = (BᵀB + ridge·K_i·I)⁻¹ Bᵀ Y_i`` (the fit of :meth:`ProMP.fit`), pooled over all samples of all
    demonstrations — the observation noise of the model above, in the demonstrations' units squared."""
    if len(times) != len(demos) or not demos:
        raise ShapeError(f"got {len(times)} time arrays and {len(demos)} demonstrations; need as many, at least one")
    sq, count = None, 0
    for i, (t_i, y_i) in enumerate(zip(times, demos)):
        B = _phase_basis(basis, t_i, f"times[{i}]")
        Y = _demo(t_i, y_i, None if sq is None else sq.shape[0], f"demos[{i}]")
        W = np.linalg.solve(B.T @ B + ridge * B.shape[0] * np.eye(B.shape[1]), B.T @ Y)
        r2 = ((Y - B @ W) ** 2).sum(axis=0)
        sq = r2 if sq is None else sq + r2
        count += Y.shape[0]
    assert sq is not None
    return sq / count


def log_likelihood(promp: ProMP, times: ArrayLike, demo: ArrayLike, noise_var: ArrayLike) -> float:
    """``log N(X; Φ μ_w, Φ Σ_w Φᵀ + diag(σ²) ⊗ I_K)`` (nats) of one demonstration ``demo`` (K, d) sampled at
    ``times`` (K,) s (mapped to the ProMP's phase like :meth:`ProMP.fit` maps them), with observation noise
    ``noise_var`` = σ² (d,) (or a scalar for all dimensions), > 0, in the demonstration's units squared."""
    d, n = promp.n_dims, promp.basis.n_basis
    B = _phase_basis(promp.basis, times, "times")
    Y = _demo(times, demo, d, "demo")
    s2 = np.asarray(noise_var, dtype=float)
    s2 = np.full(d, float(s2)) if s2.ndim == 0 else as_vector(s2, "noise_var", d)
    if not (np.isfinite(s2).all() and (s2 > 0).all()):
        raise InputError(f"noise_var must be positive and finite per dimension, got {s2.tolist()}")
    K = B.shape[0]
    L = _root(np.asarray(promp.cov_w))                          # Σ_w = L Lᵀ
    r = (Y - B @ np.asarray(promp.mean_w).reshape(d, n).T).T    # (d, K): X − Φ μ_w, dimension-major
    Ninv = 1.0 / s2
    # Φᵀ N⁻¹ Φ is block-diagonal: σ_j⁻² BᵀB per dimension; Φᵀ N⁻¹ r stacks σ_j⁻² Bᵀ r_j.
    BtB = B.T @ B
    PtNP = np.kron(np.diag(Ninv), BtB)
    PtNr = ((r @ B) * Ninv[:, None]).reshape(-1)
    M = np.eye(d * n) + L.T @ PtNP @ L
    C = np.linalg.cholesky(0.5 * (M + M.T))
    u = np.linalg.solve(C, L.T @ PtNr)                         # C⁻¹ v, so vᵀ M⁻¹ v = uᵀ u
    quad = float((r ** 2 * Ninv[:, None]).sum() - u @ u)
    logdet = float(K * np.log(s2).sum() + 2.0 * np.log(np.diag(C)).sum())
    return -0.5 * (quad + logdet + d * K * np.log(2.0 * np.pi))
