"""``wbc bench promp``: speed of fitting, conditioning and one control step.

Workload: 10 demonstrations × 1,000 steps × 7 dimensions, 20 basis
functions per dimension.  Timed: ``ProMP.fit``; ``condition`` on the 7
positions at mid-movement; one control step, ``gains(t)`` and the robust
term (``RobustController.acceleration``).  The fit and the conditioning are
compared in the same run against ``movement-primitives`` 0.9.1 on the same
data (if installed): its per-demonstration regularized least squares
``ProMP.weights`` plus the Gaussian over the weights (``np.mean``/``np.cov``,
``from_weight_distribution``) — the same estimator as ours; its EM
``imitate`` needs ``(T d)²`` dense matrices per demonstration (3.9 GB here)
and is not run.  Conditioning: its ``condition_position``.  Figures are
medians in µs (:func:`~comparisons.bench.timer.median_us`, at least 5 calls
over 0.2 s); compare the ratios, not the absolute numbers.
"""

from __future__ import annotations

import contextlib
import json
import time
import warnings
from collections.abc import Callable

import numpy as np

from wbc.blas import blas_threads

from .timer import median_us

__all__ = ["run_bench"]


def _median_us(fn: Callable[[], object]) -> float:
    """:func:`~comparisons.bench.timer.median_us` with at least 5 calls over 0.2 s."""
    return median_us(fn, min_calls=5, min_time=0.2, max_calls=10_000)


def _data(n_demos: int = 10, n_steps: int = 1000, d: int = 7, seed: int = 0):
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, n_steps)
    mix = rng.normal(size=(d, 4)) * 0.2
    ts, ys = [], []
    for _ in range(n_demos):
        z = rng.normal(size=4)
        g = np.stack([np.sin(np.pi * t), np.sin(2 * np.pi * t), t, t * t], 1)
        base = np.stack([0.5 * (1 - np.cos(np.pi * t)) * (j + 1) for j in range(d)], 1)
        ts.append(t.copy())
        ys.append(base + g @ (mix * z).T)
    return ts, ys


def _report(out: dict) -> str:
    w = out["workload"]
    lines = [f"ProMP benchmark: {w['demos']} demos x {w['steps']} steps x {w['dims']} dims, {w['n_basis']} basis "
             "functions (median µs)",
             f"  fit                         ours {out['ours_fit_us']:10.1f}",
             f"  condition (7 positions)     ours {out['ours_condition_us']:10.1f}",
             f"  gains(t)                    ours {out['ours_gains_us']:10.2f}",
             f"  robust term (Eq. 10-12)     ours {out['ours_robust_acceleration_us']:10.2f}",
             f"  gains + robust              ours {out['ours_gains_plus_robust_us']:10.2f}",
             f"  controller precompute (1 kHz, {w['steps']} steps): {out['ours_controller_precompute_s'] * 1e3:.0f} ms",
             f"  numpy BLAS threads: {out.get('blas_threads') or 'unchanged'}"]
    if "mp_fit_us" in out:
        lines += [f"  movement-primitives fit {out['mp_fit_us']:10.1f}  ratio mp/ours {out['ratio_fit_mp_over_ours']:.2f}",
                  f"  movement-primitives condition {out['mp_condition_us']:10.1f}  ratio mp/ours "
                  f"{out['ratio_condition_mp_over_ours']:.2f}"]
    else:
        lines.append("  movement-primitives: not installed, no comparison")
    return "\n".join(lines)


def run_bench(json_path: str | None = None, verbose: bool = True, n_threads: int | None = 1) -> dict:
    """Run the ProMP benchmark; print a summary (``verbose``), return the figures
    (µs) and optionally write them as JSON to ``json_path``.  ``n_threads``:
    the OpenBLAS thread count during the run (:func:`wbc.blas.blas_threads`; None: leave it)."""
    with (blas_threads(n_threads) if n_threads is not None else contextlib.nullcontext()) as threads:
        out = _run()
    out["blas_threads"] = threads
    if verbose:
        print(_report(out))
    if json_path is not None:
        with open(json_path, "w") as f:
            json.dump(out, f, indent=2)
    return out


def _run() -> dict:
    from wbc.promp import ProMP, RobustController

    ts, ys = _data()
    d, n_basis = ys[0].shape[1], 20
    out: dict = {"workload": {"demos": len(ts), "steps": len(ts[0]), "dims": d, "n_basis": n_basis}}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        p = ProMP.fit(ts, ys, n_basis=n_basis)
    t_c = 0.5
    y_c = p.mean(t_c)[:d] + 0.05
    out["ours_fit_us"] = _median_us(lambda: ProMP.fit(ts, ys, n_basis=n_basis))
    out["ours_condition_us"] = _median_us(lambda: p.condition(t_c, y_c, 1e-6 * np.eye(d)))
    t0 = time.perf_counter()
    ctrl = p.controller(1e-3)
    out["ours_controller_precompute_s"] = time.perf_counter() - t0
    robust = RobustController(ctrl)
    y = ctrl.ref_mean[400] + 0.01
    out["ours_gains_us"] = _median_us(lambda: ctrl.gains(0.4))
    out["ours_robust_acceleration_us"] = _median_us(lambda: robust.acceleration(0.4, y))
    out["ours_gains_plus_robust_us"] = _median_us(lambda: (ctrl.gains(0.4), robust.acceleration(0.4, y)))
    try:
        from movement_primitives.promp import ProMP as MPProMP
    except ImportError:  # pragma: no cover - optional dependency
        out["movement_primitives"] = "not installed"
    else:
        def mp_fit():
            m = MPProMP(n_dims=d, n_weights_per_dim=n_basis)
            W = np.array([m.weights(t.copy(), y) for t, y in zip(ts, ys)])
            m.from_weight_distribution(W.mean(axis=0), np.cov(W, rowvar=False))
            return m

        m = mp_fit()
        out["mp_fit_us"] = _median_us(mp_fit)
        out["mp_condition_us"] = _median_us(lambda: m.condition_position(y_c, 1e-6 * np.eye(d), t=t_c, t_max=1.0))
        out["ratio_fit_mp_over_ours"] = out["mp_fit_us"] / out["ours_fit_us"]
        out["ratio_condition_mp_over_ours"] = out["mp_condition_us"] / out["ours_condition_us"]
    return out


def main(json_path: str | None = None, quick: bool = False) -> dict:
    """``wbc bench promp`` (one workload: ``quick`` changes nothing)."""
    return run_bench(json_path)
