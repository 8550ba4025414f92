"""Gaussians over joint accelerations and the one conditioning step of Eq. 7–9.

Everything Bayesian in the project goes through :func:`condition`: the
recursive cascade of the ``bayes`` backend applies it once per task, the
single-step solution applies it once to all tasks stacked, the ``damped``
backend applies it with substituted covariances.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike
from scipy.linalg import lapack

from .validation import as_covariance, as_vector

CovarianceMode = Literal["marginal", "posterior"]
COVARIANCE_MODES: tuple[str, ...] = ("marginal", "posterior")


class Gaussian:
    """``N(mean, cov)`` over an ``n``-vector; validated on construction.

    ``mean`` is ``(n,)``; ``cov`` is a symmetric positive semi-definite
    ``(n, n)`` matrix (a 1-D array is taken as its diagonal, a scalar as
    ``s * I``).  Units are those of the vector (rad/s² for ``q̈``).
    """

    __slots__ = ("mean", "cov")

    def __init__(self, mean: ArrayLike, cov: ArrayLike):
        self.mean = as_vector(mean, "Gaussian mean")
        self.cov = as_covariance(cov, "Gaussian cov", self.mean.shape[0])

    @classmethod
    def _trusted(cls, mean: np.ndarray, cov: np.ndarray) -> "Gaussian":
        """Build without validation, for results the library computed itself."""
        g = cls.__new__(cls)
        g.mean = mean
        g.cov = cov
        return g

    @property
    def dim(self) -> int:
        return self.mean.shape[0]

    def sample(self, rng: np.random.Generator, size: int | None = None) -> np.ndarray:
        """Draw from the Gaussian (works for singular covariances)."""
        w, v = np.linalg.eigh(self.cov)
        root = v * np.sqrt(np.clip(w, 0.0, None))
        z = rng.standard_normal((self.dim,) if size is None else (size, self.dim))
        return self.mean + z @ root.T

    def __repr__(self) -> str:
        return f"Gaussian(dim={self.dim})"


@dataclass(frozen=True, slots=True)
class ConditioningStep:
    """What one conditioning step saw: for diagnostics of Sec. III-C.

    ``condition_number`` is the 1-norm condition number of
    ``S = Σx + A Σq Aᵀ`` (LAPACK's estimate from the Cholesky factor, or the
    exact eigenvalue ratio when ``S`` is singular); ``singular`` says that the
    Cholesky factorization failed and a pseudo-inverse was used.
    """

    condition_number: float
    singular: bool


def _inverse_times(S: np.ndarray, B: np.ndarray, rcond: float) -> tuple[np.ndarray, ConditioningStep]:
    """``S⁻¹ B`` for symmetric PSD ``S``, and the condition of ``S``.

    Cholesky when ``S`` is positive definite (the common case, cheap); otherwise
    the pseudo-inverse through the eigenvalues, discarding those below
    ``rcond * λ_max`` — a singular ``S`` (a hard task with a singular Jacobian,
    or a hard task in conflict with a hard task above it) still gives a finite
    answer, the least-squares one.
    """
    m = S.shape[0]
    if m == 0:
        return B.copy(), ConditioningStep(1.0, False)
    c, info = lapack.dpotrf(S, lower=True, clean=False, overwrite_a=False)
    if info == 0:
        anorm = float(np.abs(S).sum(axis=0).max())
        rc, info2 = lapack.dpocon(c, anorm, lower=True)
        x, info3 = lapack.dpotrs(c, B, lower=True)
        if info2 == 0 and info3 == 0 and rc > 0.0 and np.isfinite(x).all():
            return x, ConditioningStep(1.0 / rc, False)
    w, v = np.linalg.eigh(S)
    wmax = float(w[-1]) if w.size else 0.0
    keep = w > rcond * max(wmax, np.finfo(float).tiny)
    inv = np.where(keep, 1.0 / np.where(keep, w, 1.0), 0.0)
    x = (v * inv) @ (v.T @ B)
    wmin = float(w[0])
    cond = np.inf if wmin <= 0.0 or wmax <= 0.0 else wmax / wmin
    return x, ConditioningStep(cond, True)


def condition(
    prior_mean: np.ndarray,
    prior_cov: np.ndarray,
    A: np.ndarray,
    b: np.ndarray,
    Sigma_x: np.ndarray,
    covariance: CovarianceMode = "marginal",
    rcond: float = 1e-12,
) -> tuple[np.ndarray, np.ndarray, ConditioningStep]:
    """One step of the Bayesian task combination, Eq. 7–9.

    With the prior ``q̈ ~ N(μ_q, Σ_q)`` and the task ``A q̈ ≈ b`` whose ``b`` has
    covariance ``Σ_x``:

    * Eq. 9, the Bayesian generalized inverse: ``J† = Σ_q Aᵀ (Σ_x + A Σ_q Aᵀ)⁻¹``
    * Eq. 7, the mean: ``μ' = J† b + (I − J† A) μ_q = μ_q + J† (b − A μ_q)``
    * Eq. 8, ``covariance="marginal"``: ``Σ' = (I − J† A) Σ_q + J† Σ_x J†ᵀ``;
      ``covariance="posterior"``: ``Σ' = (I − J† A) Σ_q`` (plain Gaussian
      conditioning, whose recursion equals conditioning on all tasks at once).

    ``b = ẍ − J̇ q̇`` for a task-space controller (Sec. IV).  Arrays are
    trusted (validated by :class:`SoftConstraint` / :class:`Gaussian`).
    Returns ``(μ', Σ', step)``.
    """
    AS = A @ prior_cov  # (m, n) = A Σ_q
    S = AS @ A.T
    S += Sigma_x
    S = 0.5 * (S + S.T)
    # K = S⁻¹ A Σ_q, so that J† = Kᵀ (Σ_q symmetric, S symmetric).
    K, step = _inverse_times(S, AS, rcond)
    mean = prior_mean + K.T @ (b - A @ prior_mean)
    cov = prior_cov - AS.T @ K
    if covariance == "marginal":
        cov += K.T @ Sigma_x @ K
    cov = 0.5 * (cov + cov.T)
    return mean, cov, step
