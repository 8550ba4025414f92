"""A mixture of ProMPs: a Gaussian mixture over the weights (Eq. 1 with several modes).

``p(w) = Σ_c π_c N(w | μ_c, Σ_c)`` for multi-modal demonstrations (e.g. going
left or right around an obstacle).  Fitted by expectation–maximization on the
per-demonstration weights, with the same prior as :meth:`ProMP.fit` added to
every component's scatter, ``Σ_c = (S_c + κ Σ_0) / (N_c + κ)``, so that a
component with few demonstrations keeps a positive-definite covariance.
Conditioning is exact: each component is conditioned and the mixing weights
are multiplied by the component's likelihood of the via-point.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike
from scipy.special import logsumexp

from ..errors import ConfigError, InputError
from ..linalg import eigh_floored, sym
from .basis import GaussianBasis
from .promp import ProMP, ViaPoint, data_scale, demo_weights, stack_via_points

__all__ = ["ProMPMixture"]


def _logpdf(X: np.ndarray, mean: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """Gaussian log-density of the rows of ``X`` (Cholesky; cov must be PD)."""
    L = np.linalg.cholesky(cov)
    z = np.linalg.solve(L, (X - mean).T)
    return -0.5 * (z * z).sum(axis=0) - np.log(np.diag(L)).sum() - 0.5 * X.shape[1] * np.log(2 * np.pi)


class ProMPMixture:
    """``Σ_c π_c`` ProMP_c with a shared basis, dimension count and duration."""

    def __init__(self, components: Sequence[ProMP], weights: ArrayLike):
        if len(components) == 0:
            raise InputError("a mixture needs at least one component")
        c0 = components[0]
        for c in components:
            if not isinstance(c, ProMP):
                raise InputError(f"mixture components must be ProMPs, got {type(c).__name__}")
            if (c.basis, c.n_dims, c.duration) != (c0.basis, c0.n_dims, c0.duration):
                raise InputError("mixture components must share basis, n_dims and duration")
        w = np.asarray(weights, dtype=float)
        if w.shape != (len(components),) or not np.isfinite(w).all() or (w < 0).any() or w.sum() <= 0:
            raise InputError(f"mixture weights must be {len(components)} non-negative numbers, got {weights!r}")
        self.components = list(components)
        self.weights = w / w.sum()

    @classmethod
    def fit(cls, times: Sequence[ArrayLike], demos: Sequence[ArrayLike], n_components: int, n_basis: int = 15, *,
            width: float = 1.0, ridge: float = 1e-8, prior_scale: float = 0.01, prior_strength: float = 1.0,
            n_iter: int = 100, tol: float = 1e-8, rng: np.random.Generator | int | None = 0) -> "ProMPMixture":
        """EM on the per-demonstration weights; initialised by k-means++ seeding (seeded ``rng``)."""
        if int(n_components) < 1:
            raise ConfigError(f"n_components must be >= 1, got {n_components!r}")
        if not (prior_strength > 0 and np.isfinite(prior_strength)):
            raise ConfigError("a mixture needs prior_strength > 0 (a component may hold a single demonstration)")
        basis = GaussianBasis(int(n_basis), float(width))
        W, durations, stacked = demo_weights(times, demos, basis, ridge)
        N, d, n = W.shape[0], stacked.shape[1], basis.n_basis
        C = int(n_components)
        if C > N:
            raise InputError(f"{C} components need at least {C} demonstrations, got {N}")
        rng = np.random.default_rng(rng)
        Sigma0 = np.kron(np.diag((prior_scale * data_scale(stacked)) ** 2), np.eye(n))
        # k-means++ seeding of the responsibilities
        centres = [W[rng.integers(N)]]
        for _ in range(1, C):
            d2 = np.min([((W - c) ** 2).sum(axis=1) for c in centres], axis=0)
            centres.append(W[rng.choice(N, p=d2 / d2.sum())] if d2.sum() > 0 else W[rng.integers(N)])
        lab = np.argmin([((W - c) ** 2).sum(axis=1) for c in centres], axis=0)
        R = np.eye(C)[lab]
        prev = -np.inf
        for _ in range(int(n_iter)):
            Nc = R.sum(axis=0)
            pis = (Nc + 1e-12) / (N + C * 1e-12)
            means = (R.T @ W) / np.maximum(Nc, 1e-300)[:, None]
            covs = []
            for c in range(C):
                X = W - means[c]
                S = (R[:, c, None] * X).T @ X
                covs.append(sym((S + prior_strength * Sigma0) / (Nc[c] + prior_strength)))
            logp = np.stack([np.log(pis[c]) + _logpdf(W, means[c], covs[c]) for c in range(C)], axis=1)
            ll = float(logsumexp(logp, axis=1).sum())
            R = np.exp(logp - logsumexp(logp, axis=1, keepdims=True))
            if abs(ll - prev) <= tol * max(1.0, abs(ll)):
                break
            prev = ll
        T = float(np.mean(durations))
        comps = [ProMP(basis, d, T, means[c], covs[c], {"n_demos": N, "component": c, "mixture": C})
                 for c in range(C)]
        return cls(comps, pis)

    @property
    def n_dims(self) -> int:
        return self.components[0].n_dims

    @property
    def duration(self) -> float:
        return self.components[0].duration

    def mean(self, t: ArrayLike) -> np.ndarray:
        """Mean of the state mixture at ``t`` (moment matched), ``(2d,)`` or ``(len(t), 2d)``."""
        return sum(w * c.mean(t) for w, c in zip(self.weights, self.components))

    def cov(self, t: ArrayLike) -> np.ndarray:
        """Covariance of the state mixture at ``t`` (law of total covariance)."""
        m = self.mean(t)
        out = 0.0
        for w, c in zip(self.weights, self.components):
            dm = c.mean(t) - m
            out = out + w * (c.cov(t) + dm[..., :, None] * dm[..., None, :])
        return out

    def sample(self, n_samples: int, t: ArrayLike, rng: np.random.Generator | int | None = None,
               velocities: bool = False) -> np.ndarray:
        """Trajectories: a component drawn by its weight, then a ProMP sample."""
        rng = np.random.default_rng(rng)
        idx = rng.choice(len(self.components), size=int(n_samples), p=self.weights)
        out = None
        for c in range(len(self.components)):
            sel = np.flatnonzero(idx == c)
            if sel.size == 0:
                continue
            Y = self.components[c].sample(sel.size, t, rng, velocities)
            if out is None:
                out = np.empty((int(n_samples),) + Y.shape[1:])
            out[sel] = Y
        return out

    def condition(self, t: float, y: ArrayLike, cov: ArrayLike = 0.0, dims: Sequence[int] | None = None) -> "ProMPMixture":
        """Condition every component; reweight by each component's likelihood of the via-point."""
        vp = self.components[0].via_point(t, y, cov, dims)
        return self.condition_on([vp])

    def condition_on(self, via_points: Sequence[ViaPoint]) -> "ProMPMixture":
        """Condition every component on the via-points (:meth:`ProMP.condition_on`) and reweight it by
        its likelihood of them, ``π_c ∝ π_c N(y; H μ_c, H Σ_c Hᵀ + R)`` (``H, y, R`` of
        :func:`~wbc.promp.promp.stack_via_points`; eigenvalues floored at 1e-12 of the largest)."""
        logw = np.log(self.weights)
        comps = []
        for c, comp in enumerate(self.components):
            H, y, Rv = stack_via_points(comp, via_points)
            w, V = eigh_floored(sym(H @ np.asarray(comp.cov_w) @ H.T + Rv), 1e-12)
            r = V.T @ (y - H @ comp.mean_w)
            logw[c] += -0.5 * float((r * r / w).sum()) - 0.5 * float(np.log(2 * np.pi * w).sum())
            comps.append(comp.condition_on(via_points))
        return ProMPMixture(comps, np.exp(logw - logsumexp(logw)))

    def responsibilities(self, times: Sequence[ArrayLike], demos: Sequence[ArrayLike]) -> np.ndarray:
        """``p(component | demonstration)`` for new demonstrations, ``(N, C)``."""
        c0 = self.components[0]
        W, _, _ = demo_weights(times, demos, c0.basis, float(c0.info.get("ridge", 1e-8)))
        logp = np.stack([np.log(self.weights[c]) + _logpdf(W, comp.mean_w, np.asarray(comp.cov_w))
                         for c, comp in enumerate(self.components)], axis=1)
        return np.exp(logp - logsumexp(logp, axis=1, keepdims=True))

    def __repr__(self) -> str:
        return f"ProMPMixture(components={len(self.components)}, weights={np.round(self.weights, 3).tolist()})"
