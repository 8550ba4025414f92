"""Figures of the ProMP module (matplotlib, written to a file; no display needed)."""

from __future__ import annotations

import os

import numpy as np

from .promp import ProMP
from .robust import RobustController

__all__ = ["robust_tracking_figure"]


def robust_tracking_figure(promp: ProMP, path: str | os.PathLike, *, dt: float = 5e-3, offset_sigma: float = 4.0,
                           dim: int = 0) -> dict:
    """Plain vs robust (Eq. 10–12) controller started ``offset_sigma`` σ off the mean.

    Draws, for position ``dim``, the ProMP's mean with its 2σ and 3σ bands and
    the deterministic closed-loop trajectories of both controllers from the
    same start; a second panel shows γ (Eq. 11) along the robust rollout.
    Returns the times at which each first re-enters the 2σ band (NaN: never).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ctrl = promp.controller(dt)
    robust = RobustController(ctrl)
    t = ctrl.times
    mu = promp.mean(t)
    sd = np.sqrt(np.einsum("tii->ti", promp.cov(t)))
    d = promp.n_dims
    y0 = mu[0].copy()
    y0[:d] += offset_sigma * sd[0, :d]
    plain, _ = ctrl.propagate(mean0=y0, cov0=np.zeros((2 * d, 2 * d)))
    rob = robust.rollout(1, y0=y0, noise=False)[0]
    gam = np.array([float(robust.gamma(ti, yi)) for ti, yi in zip(t, rob)])

    def reentry(Y):
        inside = (np.abs(Y[:, :d] - mu[:, :d]) <= 2 * sd[:, :d]).all(axis=1)
        idx = np.flatnonzero(inside)
        return float(t[idx[0]]) if idx.size else float("nan")

    fig, (ax, axg) = plt.subplots(2, 1, figsize=(7, 5), sharex=True, height_ratios=(3, 1))
    for k, a in ((3, 0.12), (2, 0.22)):
        ax.fill_between(t, mu[:, dim] - k * sd[:, dim], mu[:, dim] + k * sd[:, dim], color="C0", alpha=a,
                        lw=0, label=f"ProMP ±{k}σ")
    ax.plot(t, mu[:, dim], color="C0", lw=1, label="ProMP mean")
    ax.plot(t, plain[:, dim], color="0.4", lw=1.5, ls="--", label="plain controller (Eq. 3)")
    ax.plot(t, rob[:, dim], color="C2", lw=1.5, label="robust tracking (Eq. 10–12)")
    ax.set_ylabel(f"x[{dim}]")
    ax.legend(loc="best", fontsize=8)
    ax.set_title(f"Start {offset_sigma:g}σ off the mean, dt = {dt * 1e3:g} ms")
    axg.plot(t, gam, color="C2")
    axg.set_ylabel("γ (Eq. 11)")
    axg.set_xlabel("t [s]")
    axg.set_ylim(-0.05, 1.05)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return {"plain_reentry_s": reentry(plain), "robust_reentry_s": reentry(rob)}
