"""Robust trajectory-distribution tracking (Sec. III-D, Eq. 10–12).

When another task pushes the state away from the demonstrated distribution,
the exact gains of :class:`~wbc.promp.controller.ProMPController` (which
have positive velocity feedback wherever the variance grows) amplify the
offset.  The paper's remedy adapts the controller's belief about the mean:

* Eq. 11: ``γ(y) = (1 + exp(-log p(y; θ) / β - α))⁻¹`` — a sigmoid of the
  log-likelihood of the observed state under ``N(μ_y(t), Σ_y(t))``;
* Eq. 10: ``μ̃ = γ μ^demo + (1 - γ) y`` — the belief slides to the state;
* Eq. 12: ``dμ̃/dt = [μ_ẋ^demo; K^SC (μ^demo - μ̃) + μ_ẍ^demo]`` — the
  belief's acceleration is pulled back to the demonstrated mean by ``K^SC``.

The controller law with the adapted belief, ``ẍ = K (y - μ̃) + μ̃̈``
(Eq. 3 written about its mean), is therefore

    ẍ = γ K (y - μ) + (1 - γ) K^SC (μ - y) + μ_ẍ,     Σ_u unchanged,

with ``μ``, ``μ_ẍ`` the plain controller's nominal mean state and mean
acceleration on its grid.  ``γ = 1`` gives the plain controller exactly;
``γ = 0`` a PD law ``K^SC`` around the demonstrated mean.  (Only the
acceleration row of Eq. 12 enters the law: the velocity row of the belief
is not used by the plant's input.)

``log p`` by default is taken relative to its peak, ``log p(y) - log p(μ) =
-r²/2`` with ``r`` the Mahalanobis distance (``normalised=True``), so that
``α`` and ``β`` do not depend on the units or on ``t``; ``normalised=False``
uses the full Gaussian log-density of Eq. 11 literally.  The default
``β = 1``, ``α = χ²_{2d}(0.999)/2`` puts γ = ½ at the 99.9 % contour of the
state distribution.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike
from scipy.stats import chi2

from ..errors import ConfigError
from ..linalg import eigh_floored
from ..validation import as_matrix
from .controller import ProMPController, sample_closed_loop

__all__ = ["RobustController"]


class RobustController:
    """Eq. 10–12 around a :class:`ProMPController`.

    Parameters
    ----------
    controller : ProMPController
    alpha, beta : float, optional
        The open parameters of Eq. 11 (defaults in the module docstring).
    K_sc : (d, 2d) array or (kp, kd), optional
        The feedback gains of Eq. 12 (1/s², 1/s); a pair means
        ``[kp I, kd I]``.  Default ``(100, 20)`` (critically damped, 10 rad/s).
    normalised : bool
        Use ``log p`` relative to its peak (default) or the literal log-density.
    rcond : float
        Eigenvalues of ``Σ_y(t)`` below ``rcond · λ_max`` are raised to it for
        the likelihood (a state off a zero-variance direction is then far
        outside, not infinitely outside).

    As a policy (docs/promp.md, "Controllers as policies"): ``gains(t, y)``
    depends on the state through γ; ``Σ_u`` is the wrapped controller's.
    """

    state_dependent = True       #: ``gains(t, y)``: γ of Eq. 11 depends on the state
    covariance_validated = True  #: ``Σ_u`` is the wrapped controller's, PSD by construction

    def __init__(self, controller: ProMPController, *, alpha: float | None = None, beta: float = 1.0,
                 K_sc: ArrayLike | tuple[float, float] = (100.0, 20.0), normalised: bool = True,
                 rcond: float = 1e-10):
        if not isinstance(controller, ProMPController):
            raise ConfigError(f"RobustController wraps a ProMPController, got {type(controller).__name__}")
        d = controller.n_dims
        if not (np.isfinite(beta) and beta > 0):
            raise ConfigError(f"beta must be > 0, got {beta!r}")
        if alpha is None:
            alpha = 0.5 * float(chi2.ppf(0.999, 2 * d)) / beta if normalised else 0.0
        if not np.isfinite(alpha):
            raise ConfigError(f"alpha must be finite, got {alpha!r}")
        if isinstance(K_sc, tuple) and len(K_sc) == 2 and np.ndim(K_sc[0]) == 0:
            K_sc = np.hstack([float(K_sc[0]) * np.eye(d), float(K_sc[1]) * np.eye(d)])
        self.K_sc = as_matrix(K_sc, "K_sc", d, 2 * d).copy()
        self.controller = controller
        self.alpha, self.beta = float(alpha), float(beta)
        self.normalised = bool(normalised)
        self.rcond = float(rcond)
        # Per grid step: a whitening factor L_k with L_kᵀ Σ_k L_k = I on the kept
        # eigen-directions, and log det(2π Σ_k), so γ costs one small mat-vec.
        w, V = eigh_floored(controller.promp.cov(controller.times[:-1]), rcond)
        self._white = V / np.sqrt(w)[:, None, :]               # (N, 2d, 2d)
        self._whiteT = np.ascontiguousarray(np.swapaxes(self._white, 1, 2))
        self._logdet = np.log(2 * np.pi * w).sum(axis=1)        # (N,)
        self._mean = controller.ref_mean[:-1]
        self._acc = controller.mean_acc

    def with_promp(self, promp) -> RobustController:
        """Robust tracking with this one's ``alpha``, ``beta``, ``K_sc``, ``normalised`` and ``rcond`` around
        the controller of another ProMP (:meth:`ProMPController.with_promp`): what wrapping
        ``promp.controller(dt, ...)`` from scratch gives."""
        return RobustController(self.controller.with_promp(promp), alpha=self.alpha, beta=self.beta, K_sc=self.K_sc,
                                normalised=self.normalised, rcond=self.rcond)

    @property
    def promp(self):
        """The ProMP whose controller this wraps."""
        return self.controller.promp

    @property
    def n_dims(self) -> int:
        return self.controller.n_dims

    @property
    def dt(self) -> float:
        return self.controller.dt

    def log_likelihood(self, t: float, y: ArrayLike) -> np.ndarray:
        """``log p(y; θ)`` of Eq. 11 at the grid step of ``t`` (relative to its peak if normalised);
        ``y`` may be ``(2d,)`` or ``(n, 2d)``."""
        return self._log_likelihood(self.controller.index(t), np.asarray(y, dtype=float))

    def _log_likelihood(self, i: int, y: np.ndarray) -> np.ndarray:
        z = (y - self._mean[i]) @ self._white[i]
        ll = -0.5 * (z * z).sum(axis=-1)
        return ll if self.normalised else ll - 0.5 * self._logdet[i]

    def gamma(self, t: float, y: ArrayLike) -> np.ndarray:
        """Eq. 11: ``γ = (1 + exp(-log p(y)/β - α))⁻¹`` in [0, 1]."""
        return self._gamma(self.controller.index(t), np.asarray(y, dtype=float))

    def _gamma(self, i: int, y: np.ndarray) -> np.ndarray:
        zz = self._log_likelihood(i, y) / self.beta + self.alpha
        return 0.5 * (1.0 + np.tanh(0.5 * zz))  # the logistic sigmoid, overflow-free

    def gains(self, t: float, y: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The law at state ``y`` written as ``ẍ ~ N(K_eff y + k_eff, Σ_u)``.

        ``K_eff = γ K - (1 - γ) K^SC``, ``k_eff = μ_ẍ - K_eff μ`` (Eq. 10–12).
        """
        c = self.controller
        i = c.index(t)
        g = float(self._gamma(i, np.asarray(y, dtype=float)))
        K_eff = g * c.K[i] - (1.0 - g) * self.K_sc
        return K_eff, self._acc[i] - K_eff @ self._mean[i], c.Sigma_u[i]

    def acceleration(self, t: float, y: ArrayLike) -> np.ndarray:
        """Mean acceleration of the robust law; ``y`` may be ``(2d,)`` or a batch ``(n, 2d)``."""
        c = self.controller
        i = c.index(t)
        y = np.asarray(y, dtype=float)
        m = self._mean[i]
        if y.ndim == 1:  # the per-control-step path: no batching overhead
            z = self._whiteT[i] @ (y - m)
            ll = -0.5 * float(z @ z) if self.normalised else -0.5 * float(z @ z) - 0.5 * self._logdet[i]
            g = 0.5 * (1.0 + math.tanh(0.5 * (ll / self.beta + self.alpha)))   # Eq. 11
        else:
            g = np.asarray(self.gamma(t, y))[:, None]
        mu_tilde = g * m + (1.0 - g) * y                                 # Eq. 10
        mu_acc = (m - mu_tilde) @ self.K_sc.T + self._acc[i]             # Eq. 12, acceleration row
        return (y - mu_tilde) @ c.K[i].T + mu_acc                        # Eq. 3 about the belief μ̃

    def rollout(self, n: int, rng: np.random.Generator | int | None = None, y0: ArrayLike | None = None,
                disturbance: ArrayLike | None = None, noise: bool = True) -> np.ndarray:
        """``n`` closed-loop trajectories of the robust law, ``(n, N+1, 2d)``: see
        :func:`wbc.promp.controller.sample_closed_loop`; ``noise=False`` gives the deterministic
        (mean-law) trajectory of each start."""
        c = self.controller
        return sample_closed_loop(c, lambda i, y: self.acceleration(c.times[i], y), n, rng, y0, disturbance, noise)
