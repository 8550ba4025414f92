"""Policies written the way a user would: duck-typed, nothing from wbc.promp."""

import numpy as np


class ConstantPolicy:
    """ẍ ~ N(K y + k, Σ) with fixed gains: a stand-in for a ProMP controller (``gains(t)`` only)."""

    def __init__(self, d, rng):
        self.n_dims = d
        self.K = rng.standard_normal((d, 2 * d))
        self.k = rng.standard_normal(d)
        self.S = np.eye(d) * 0.1

    def gains(self, t):
        return self.K, self.k, self.S
