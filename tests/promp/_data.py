"""Demonstration generators shared by the ProMP tests (no robots)."""

from __future__ import annotations

import warnings

import numpy as np

from wbc.promp import ProMP


def correlated_demos(n: int = 12, d: int = 3, seed: int = 1, T0: float = 1.5, amp: float = 0.3):
    """``n`` demonstrations of ``d`` cross-correlated dimensions.

    Five shared random factors drive every dimension through a fixed mixing
    matrix (so the dimensions are correlated); durations vary by ±15 % and
    lengths between 150 and 400 samples.
    """
    rng = np.random.default_rng(seed)
    L = rng.normal(size=(d, 5)) * amp
    ts, ys = [], []
    for _ in range(n):
        T = T0 * (1 + 0.15 * rng.uniform(-1, 1))
        t = np.linspace(0, T, int(rng.integers(150, 400)))
        s = t / T
        z = rng.normal(size=5)
        g = np.stack([np.sin(np.pi * s), np.sin(2 * np.pi * s), s, s**2, np.full_like(s, 0.3)], 1)
        base = np.stack([(j + 1) * 0.5 * (1 - np.cos(np.pi * s)) for j in range(d)], 1)
        ts.append(t)
        ys.append(base + g @ (L * z).T)
    return ts, ys


def fast_demos(n: int = 20, d: int = 3, seed: int = 0):
    """A fast mean (a full sine per second) with a narrow spread: the plant's
    trapezoid defect is a few % of σ at 10 ms here."""
    rng = np.random.default_rng(seed)
    L = rng.normal(size=(d, 4)) * 0.2
    ts, ys = [], []
    for _ in range(n):
        T = 1.0 * (1 + 0.1 * rng.uniform(-1, 1))
        t = np.linspace(0, T, int(200 * T))
        s = t / T
        z = rng.normal(size=4)
        g = np.stack([np.sin(np.pi * s), np.sin(2 * np.pi * s), s**2, s * (1 - s)], 1)
        base = np.stack([np.sin(2 * np.pi * s + j) for j in range(d)], 1)
        ts.append(t)
        ys.append(base + g @ (L * z).T)
    return ts, ys


def correlated_promp(**kw) -> ProMP:
    ts, ys = correlated_demos(**kw)
    return ProMP.fit(ts, ys, n_basis=15)


def via_promp(p: ProMP, t: float = 0.9, k_sigma: float = 2.0, var: float = 1e-4) -> ProMP:
    """``p`` conditioned at ``t`` on positions ``k_sigma`` σ off its mean."""
    d = p.n_dims
    sd = np.sqrt(np.diag(p.cov(t))[:d])
    return p.condition(t, p.mean(t)[:d] + k_sigma * sd, var * np.eye(d))


def quiet_fit(*args, **kw) -> ProMP:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return ProMP.fit(*args, **kw)
