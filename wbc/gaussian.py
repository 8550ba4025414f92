"""Gaussians over joint accelerations and the one conditioning step of Eq. 7–9.

Every combination of tasks over joint accelerations goes through
:func:`condition_augmented`: the recursive cascade of the ``bayes`` backend
applies it once per task, the single-step solution (``qp``'s closed form and
covariance) once to all tasks stacked, the ``damped`` backend with
substituted covariances.  The one other copy of its non-singular step is
``wbc/_cascade.c``, the compiled kernel of the cascade, held to this one by
``tests/solvers/test_compiled_kernel.py``.

Conditioning a ProMP's weights on via-points (:meth:`wbc.promp.ProMP.condition_on`)
is the same Gaussian conditioning written on ``(μ_w, Σ_w)`` with its own
factorization (a Cholesky solve, an eigenvalue pseudo-inverse when ``S`` is
singular); routing it through :func:`condition` changes the experiments'
figures at the level of rounding only (up to 5e-8 relative, docs/promp.md) and
is not done, so that their figures stay reproducible to the bit.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike
from scipy.linalg import lapack

from .linalg import psd_sqrt
from .validation import FLOAT64 as _F64, as_covariance, as_vector

_dpotrf, _dpotrs, _dposv, _dtrtrs, _dpocon, _dlange = (lapack.dpotrf, lapack.dpotrs, lapack.dposv, lapack.dtrtrs,
                                                       lapack.dpocon, lapack.dlange)

_dot = np.dot

CovarianceMode = Literal["marginal", "posterior"]
COVARIANCE_MODES: tuple[str, ...] = ("marginal", "posterior")


class Gaussian:
    """``N(mean, cov)`` over an ``n``-vector.

    Two ways to build one:

    * ``Gaussian(mean, cov)`` validates everything: ``mean`` is ``(n,)`` and
      finite; ``cov`` is a finite, symmetric positive semi-definite ``(n, n)``
      matrix (a 1-D array is taken as its diagonal, a scalar as ``s * I``).
      The caller's own writeable arrays are copied, so the Gaussian never
      changes under it.
    * :meth:`from_validated` is the hot-loop path for a task's per-step result
      (cheap checks, no copies; see there).

    Units are those of the vector (rad/s² for ``q̈``).
    """

    __slots__ = ("mean", "cov")

    def __init__(self, mean: ArrayLike, cov: ArrayLike):
        m = as_vector(mean, "Gaussian mean")
        c = as_covariance(cov, "Gaussian cov", m.shape[0])
        self.mean = m.copy() if m is mean and m.flags.writeable else m
        self.cov = c.copy() if c is cov and c.flags.writeable else c

    @classmethod
    def from_validated(cls, mean: np.ndarray, cov: np.ndarray) -> "Gaussian":
        """The hot-loop constructor: a mean computed this step, a covariance validated before.

        The caller promises that ``cov`` is a symmetric PSD matrix it validated
        (a task's constant covariance, a ProMP controller's precomputed Σ_u, a
        combination the library computed); it is not checked again.  The arrays
        are not copied.  Checked, with a few attribute reads and one dot
        product: that both are float64 ndarrays, their shapes, and that ``mean``
        is finite (``μ·μ``, where a NaN or inf from a gain or a target shows
        up).  Anything else goes through the full validation of the constructor,
        which names what is wrong (entries beyond ~1e154, whose square
        overflows, take that path too and pass it).
        """
        if (mean.__class__ is np.ndarray and cov.__class__ is np.ndarray and (mean.dtype is _F64 or mean.dtype == _F64)
                and (cov.dtype is _F64 or cov.dtype == _F64) and mean.ndim == 1):
            n = mean.shape[0]
            if cov.shape == (n, n) and math.isfinite(mean.dot(mean)):
                g = cls.__new__(cls)
                g.mean = mean
                g.cov = cov
                return g
        return cls(mean, cov)

    @property
    def dim(self) -> int:
        return self.mean.shape[0]

    def sample(self, rng: np.random.Generator, size: int | None = None) -> np.ndarray:
        """Draw from the Gaussian, ``μ + Σ^{1/2} z`` (works for singular covariances; see
        :func:`wbc.linalg.psd_sqrt`)."""
        z = rng.standard_normal((self.dim,) if size is None else (size, self.dim))
        return self.mean + z @ psd_sqrt(self.cov)  # the root is symmetric

    def __repr__(self) -> str:
        return f"Gaussian(dim={self.dim})"


class ConditioningStep:
    """What one conditioning step saw: for diagnostics of Sec. III-C.

    ``condition_number`` is the 1-norm condition number of
    ``S = Σx + A Σq Aᵀ`` (LAPACK's estimate from the Cholesky factor, or the
    exact eigenvalue ratio when ``S`` is singular), computed when first read
    (a control loop that never reads it does not pay for it); ``singular``
    says that the factorization failed (or a pivot fell below the floor) and
    a pseudo-inverse was used.  A step of the compiled kernel holds ``S`` and
    ``L`` packed in one bytes object (:meth:`packed`) until then.
    """

    __slots__ = ("_cond", "_S", "_L", "singular", "_deferred")

    def __init__(self, cond: float | None, singular: bool, S: np.ndarray | None = None, L: np.ndarray | None = None,
                 deferred: tuple | None = None):
        self._cond, self.singular, self._S, self._L = cond, singular, S, L
        self._deferred = deferred  # (L, A Σ_q, G, marginal): the covariance update finish() applies

    def finish(self, X: np.ndarray) -> None:
        """Apply the covariance update that ``defer_covariance=True`` left out (once; no-op otherwise)."""
        if self._deferred is None:
            return
        L, T, G, marginal = self._deferred
        self._deferred = None
        n = X.shape[0]
        if marginal:
            K, _ = _dpotrs(L, T, lower=1)  # S⁻¹ A Σ_q
            X[:, :n] -= _dot(K.T, _dot(G, K))
        else:
            W, _ = _dtrtrs(L, T, lower=1)  # L⁻¹ A Σ_q
            X[:, :n] -= _dot(W.T, W)

    @classmethod
    def packed(cls, SL: bytes) -> "ConditioningStep":
        """A step of the compiled kernel (``wbc._cascade``): ``S`` then ``L``, (m, m) each, row-major float64."""
        return cls(None, False, SL)

    @property
    def condition_number(self) -> float:
        if self._cond is None:
            S, L = self._S, self._L
            if L is None:  # packed(): unpack S and L
                m = math.isqrt(len(S) // 16)
                S, L = np.frombuffer(S).reshape(2, m, m)
            rc, info = _dpocon(L, _dlange("1", S), uplo="L")
            self._cond = 1.0 / rc if info == 0 and rc > 0.0 else np.inf
            self._S = self._L = None
        return self._cond

    def __repr__(self) -> str:
        return f"ConditioningStep(condition_number={self.condition_number:.3g}, singular={self.singular})"


def condition_augmented(
    X: np.ndarray,
    A: np.ndarray,
    b: np.ndarray,
    Sigma_x: np.ndarray,
    marginal: bool = True,
    rcond: float = 1e-12,
    floor: float = 0.0,
    defer_covariance: bool = False,
) -> ConditioningStep:
    """One step of the Bayesian task combination, Eq. 7–9, in place on ``X = [Σ_q | μ_q]``.

    With the prior ``q̈ ~ N(μ_q, Σ_q)`` and the task ``A q̈ ≈ b`` whose ``b`` has
    covariance ``Σ_x``:

    * Eq. 9, the Bayesian generalized inverse: ``J† = Σ_q Aᵀ S⁻¹``, ``S = Σ_x + A Σ_q Aᵀ``
    * Eq. 7, the mean: ``μ' = J† b + (I − J† A) μ_q = μ_q + J† (b − A μ_q)``
    * Eq. 8 (``marginal=True``): ``Σ' = (I − J† A) Σ_q + J† Σ_x J†ᵀ``;
      otherwise ``Σ' = (I − J† A) Σ_q`` (plain Gaussian conditioning, whose
      recursion equals conditioning on all tasks at once).

    ``b = ẍ − J̇ q̇`` for a task-space controller (Sec. IV).

    Computed with the Cholesky factor ``S = L Lᵀ`` and ``r = b − A μ_q``.
    Posterior: ``W = L⁻¹ A Σ_q``, ``u = L⁻¹ r``, ``μ' = μ_q + Wᵀ u``,
    ``Σ' = Σ_q − Wᵀ W``.  Marginal: with ``K = S⁻¹ A Σ_q = J†ᵀ`` and
    ``G = A Σ_q Aᵀ = S − Σ_x``, Eq. 8 is ``Σ_q − Kᵀ S K + Kᵀ Σ_x K = Σ_q − Kᵀ G K``.
    Keeping mean and covariance side by side in ``X`` (n, n+1) makes either
    update one product, ``X ← X − Wᵀ [W | −u]`` or ``X ← X − Kᵀ [G K | −r]``.  When ``S`` is singular
    (a hard task with a singular Jacobian, or in conflict with a hard task
    above) the pseudo-inverse of ``S`` is used and the answer stays finite.
    ``floor`` is an absolute eigenvalue floor for ``S`` (the caller's scale of
    the task before any conditioning, times ``rcond``): a pivot of the Cholesky
    factor below it counts as singular, so that rounding (a ``1e-17`` left of
    a direction a hard task above removed) is never inverted into a huge gain
    — which a 1-row task, whose condition number is always 1, would not show.
    ``defer_covariance=True`` updates the mean only (``μ' = μ_q + (A Σ_q)ᵀ S⁻¹ r``,
    the same number) and leaves ``Σ_q`` in ``X``; the returned step's
    :meth:`ConditioningStep.finish` applies the covariance update later — for
    the last task of a cascade, whose covariance a controller commanding the
    mean never reads (on the pseudo-inverse path the update is never deferred).
    Arrays are trusted (validated by :class:`SoftConstraint` / :class:`Gaussian`).
    """
    n = X.shape[0]
    m = A.shape[0]
    if m == 0:
        return ConditioningStep(1.0, False)
    # np.dot rather than @: the same BLAS product with less call overhead on these small arrays
    T = _dot(A, X)  # [A Σ_q | A μ_q]
    G = _dot(T[:, :n], A.T)  # A Σ_q Aᵀ
    S = G + Sigma_x
    T[:, n] -= b  # A μ_q − b = −r
    if marginal or defer_covariance:
        # factor and solve in one LAPACK call (dposv = dpotrf + dpotrs); the pivots are checked after
        # K = S⁻¹ [A Σ_q | −r]  (or only −S⁻¹ r for the mean)
        L, K, info = _dposv(S, T[:, n] if defer_covariance else T, lower=1)
    else:
        L, info = _dpotrf(S, lower=1)
    if info == 0 and (floor <= 0.0 or min(L.diagonal().tolist()) ** 2 > floor):  # (a list is cheaper for small m)
        if defer_covariance:
            X[:, n] -= _dot(T[:, :n].T, K)
            return ConditioningStep(None, False, S, L, (L, T[:, :n], G, marginal))
        # the covariance part of these products is the one ConditioningStep.finish applies,
        # fused here with the mean's in a single product
        if marginal:
            # Σ' = Σ_q − Kᵀ G K,  μ' = μ_q + Kᵀ r
            R = _dot(G, K)
            R[:, n] = T[:, n]
            X -= _dot(K[:, :n].T, R)
        else:
            # W = L⁻¹ [A Σ_q | −r];  Σ' = Σ_q − Wᵀ W,  μ' = μ_q + Wᵀ u
            Wa, _ = _dtrtrs(L, T, lower=1)
            X -= _dot(Wa[:, :n].T, Wa)
        return ConditioningStep(None, False, S, L)
    # Pseudo-inverse: eigenvalues of S below rcond·λ_max (or the floor) are discarded.
    w, v = np.linalg.eigh(0.5 * (S + S.T))
    wmax = float(w[-1])
    keep = w > max(rcond * wmax, floor, np.finfo(float).tiny)
    inv = np.where(keep, 1.0 / np.where(keep, w, 1.0), 0.0)
    K = (v * inv) @ (v.T @ T)  # [S⁺ A Σ_q | −S⁺ r]
    AS = T[:, :n]
    upd = AS.T @ K  # [Σ Aᵀ S⁺ A Σ | −J† r]
    if marginal:
        upd[:, :n] -= K[:, :n].T @ Sigma_x @ K[:, :n]
    X -= upd
    wmin = float(w[0])
    cond = np.inf if wmin <= 0.0 or wmax <= 0.0 else wmax / wmin
    return ConditioningStep(cond, True)


def task_scale(A: np.ndarray, Sigma_x: np.ndarray, prior_scale: float) -> float:
    """A bound on the size of ``Σx + A Σq Aᵀ`` before conditioning: ``|A|_F² max diag Σq + tr Σx``.

    ``prior_scale`` is ``max diag Σq`` of the prior the cascade started from.
    """
    return float(np.vdot(A, A) * prior_scale + Sigma_x.trace())


def augment(mean: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """``X = [Σ | μ]``, the working array of :func:`condition_augmented`."""
    n = mean.shape[0]
    X = np.empty((n, n + 1))
    X[:, :n] = cov
    X[:, n] = mean
    return X


def split(X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(μ, Σ)`` from ``X = [Σ | μ]``, with ``Σ`` symmetrized."""
    n = X.shape[0]
    cov = X[:, :n]
    return X[:, n].copy(), 0.5 * (cov + cov.T)


def condition(
    prior_mean: np.ndarray,
    prior_cov: np.ndarray,
    A: np.ndarray,
    b: np.ndarray,
    Sigma_x: np.ndarray,
    covariance: CovarianceMode = "marginal",
    rcond: float = 1e-12,
) -> tuple[np.ndarray, np.ndarray, ConditioningStep]:
    """One step of Eq. 7–9 on ``(μ_q, Σ_q)``; see :func:`condition_augmented`.

    Returns ``(μ', Σ', step)``.
    """
    X = augment(prior_mean, prior_cov)
    floor = rcond * task_scale(A, Sigma_x, float(prior_cov.diagonal().max(initial=0.0)))
    step = condition_augmented(X, A, b, Sigma_x, covariance == "marginal", rcond, floor)
    mean, cov = split(X)
    return mean, cov, step
