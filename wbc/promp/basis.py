"""Normalized Gaussian basis functions over a phase, with analytic derivatives.

A movement of duration ``T`` seconds is indexed by the phase ``z = t / T`` in
``[0, 1]``.  The ``n`` basis functions are normalized Gaussians

    b_i(z) = exp(-(z - c_i)² / (2 h²)),   φ_i(z) = b_i(z) / Σ_j b_j(z),

with centres ``c_i`` evenly spaced on ``[0, 1]`` and width
``h = width / (n - 1)`` (in phase units).  Their derivatives with respect to
the phase are analytic (quotient rule, ``S = Σ_j b_j``):

    b_i'  = -(z - c_i) / h² · b_i
    b_i'' = ((z - c_i)² / h⁴ - 1 / h²) · b_i
    φ_i'  = b_i' / S - b_i S' / S²
    φ_i'' = b_i'' / S - 2 b_i' S' / S² - b_i S'' / S² + 2 b_i S'² / S³

and with respect to time ``dφ/dt = φ' / T``, ``d²φ/dt² = φ'' / T²`` — so every
velocity this package returns is per second, not per unit phase.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ..errors import ConfigError


@dataclass(frozen=True)
class GaussianBasis:
    """``n_basis`` normalized Gaussians on the phase ``[0, 1]``.

    ``width`` is the standard deviation of each Gaussian in units of the
    spacing between centres (default 1.0: neighbours overlap at one σ).
    """

    n_basis: int
    width: float = 1.0

    def __post_init__(self) -> None:
        if not isinstance(self.n_basis, (int, np.integer)) or isinstance(self.n_basis, bool) or self.n_basis < 2:
            raise ConfigError(f"n_basis must be an integer >= 2, got {self.n_basis!r}")
        if not (np.isfinite(self.width) and self.width > 0):
            raise ConfigError(f"basis width must be a positive finite number, got {self.width!r}")

    @property
    def centers(self) -> np.ndarray:
        return np.linspace(0.0, 1.0, int(self.n_basis))

    @property
    def h(self) -> float:
        """Standard deviation of each Gaussian, in phase units."""
        return float(self.width) / (int(self.n_basis) - 1)

    def __call__(self, z: ArrayLike, order: int = 0) -> np.ndarray:
        """φ and its phase derivatives at phases ``z``.

        Returns an array of shape ``(order + 1, len(z), n_basis)``: index 0 is
        ``φ``, 1 is ``dφ/dz``, 2 is ``d²φ/dz²`` (``order`` at most 2).
        """
        if order not in (0, 1, 2):
            raise ConfigError(f"order must be 0, 1 or 2, got {order!r}")
        z = np.atleast_1d(np.asarray(z, dtype=float))
        h2 = self.h**2
        diff = z[:, None] - self.centers[None, :]
        # Shift the exponent by its maximum per row (the normalization cancels
        # it): no underflow to 0/0 even far outside [0, 1].
        expo = -0.5 * diff**2 / h2
        b = np.exp(expo - expo.max(axis=1, keepdims=True))
        S = b.sum(axis=1, keepdims=True)
        phi = b / S
        out = [phi]
        if order >= 1:
            db = -diff / h2 * b
            dS = db.sum(axis=1, keepdims=True)
            out.append(db / S - b * dS / S**2)
            if order >= 2:
                ddb = (diff**2 / h2**2 - 1.0 / h2) * b
                ddS = ddb.sum(axis=1, keepdims=True)
                out.append(ddb / S - 2.0 * db * dS / S**2 - b * ddS / S**2 + 2.0 * b * dS**2 / S**3)
        return np.stack(out)

    def in_time(self, t: ArrayLike, duration: float, order: int = 1) -> np.ndarray:
        """φ and its *time* derivatives at times ``t`` (s) of a movement of ``duration`` s.

        Shape ``(order + 1, len(t), n_basis)``; index ``k`` is ``d^kφ/dt^k``
        in 1/s^k.
        """
        t = np.atleast_1d(np.asarray(t, dtype=float))
        out = self(t / duration, order)
        for k in range(1, order + 1):
            out[k] /= duration**k
        return out
