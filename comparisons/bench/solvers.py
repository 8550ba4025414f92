"""``wbc bench solvers``: median µs per solve of every backend (:func:`~comparisons.bench.timer.median_us`), next to plain numpy.

Problems: a random prior over ``n`` joints and ``k`` soft tasks of 6 rows
(covariances well conditioned), ``n ∈ {7, 13, 32, 100}``, ``k ∈ {1, 2, 4, 8}``.
The reference is the same cascade written plainly in numpy (Eq. 7–9 with
``np.linalg.inv`` and ``np.linalg.cond``, as a first implementation would),
measured in the same run, so that ratios — not absolute figures — are what to
compare across machines.  A timed call is ``solve`` and the reading of the
combined covariance (``bayes`` on the numpy kernel defers its last task's
covariance update until it is read, which a controller commanding the mean
never does; the ``mean_only_us`` column times ``solve`` alone).  ``bayes`` is
the kernel ``kernel="auto"`` picks (the compiled one where it was built; the
JSON's ``machine.kernel`` says which), ``bayes-numpy`` the numpy kernel.  Per-task diagnostics are
computed when read and are not timed; the numpy reference computes its
condition numbers.
"""

from __future__ import annotations

import json
import platform
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from wbc.constraints import SoftConstraint
from wbc.gaussian import Gaussian
from wbc.solvers import make_solver
from wbc.solvers.bayes import KERNEL

from .timer import median_us

#: (label, solver name, options)
BACKENDS: tuple[tuple[str, str, dict[str, Any]], ...] = (
    ("bayes", "bayes", {}),
    ("bayes-numpy", "bayes", {"kernel": "numpy"}),
    ("bayes-posterior", "bayes", {"covariance": "posterior"}),
    ("damped", "damped", {"lam": 1e-2}),
    ("strict", "strict", {}),
    ("qp-daqp", "qp", {"backend": "daqp"}),
    ("qp-proxqp", "qp", {"backend": "proxqp"}),
    ("qp-quadprog", "qp", {"backend": "quadprog"}),
    ("hqp", "hqp", {}),
)


def bench_problem(n: int, k: int, m: int = 6, seed: int = 0) -> tuple[Gaussian, list[SoftConstraint]]:
    """A random, well-conditioned prior over ``n`` joints and ``k`` tasks of ``m`` rows."""
    rng = np.random.default_rng(seed)
    B = rng.standard_normal((n, n))
    prior = Gaussian(rng.standard_normal(n), B @ B.T / n + np.eye(n))
    cs = []
    for i in range(k):
        C = rng.standard_normal((m, m))
        cs.append(SoftConstraint(rng.standard_normal((m, n)), rng.standard_normal(m), C @ C.T / m + 0.1 * np.eye(m), f"t{i}"))
    return prior, cs


def numpy_cascade(prior: Gaussian, constraints: Sequence[SoftConstraint]) -> tuple[np.ndarray, np.ndarray, list[float]]:
    """The reference: Eq. 7–9 written literally in numpy (explicit inverse, SVD condition number)."""
    mu, S = prior.mean, prior.cov
    conds = []
    for c in constraints:
        M = c.cov + c.A @ S @ c.A.T
        conds.append(float(np.linalg.cond(M)))
        Jd = S @ c.A.T @ np.linalg.inv(M)
        mu = mu + Jd @ (c.b - c.A @ mu)
        S = (np.eye(len(mu)) - Jd @ c.A) @ S + Jd @ c.cov @ Jd.T
    return mu, S, conds


def run(
    sizes: Sequence[int] = (7, 13, 32, 100),
    task_counts: Sequence[int] = (1, 2, 4, 8),
    backends: Sequence[tuple[str, str, dict[str, Any]]] = BACKENDS,
    min_time: float = 0.05,
) -> dict[str, Any]:
    """Measure every backend on every problem; returns ``{"rows": [...], "machine": {...}}``."""
    rows = []
    for n in sizes:
        for k in task_counts:
            prior, cs = bench_problem(n, k)
            ref = median_us(lambda: numpy_cascade(prior, cs), min_time=min_time, max_calls=5000)
            for label, name, opts in backends:
                try:
                    solver = make_solver(name, **opts)
                except Exception as e:  # a backend that is not available here is reported, not hidden
                    rows.append({"backend": label, "n": n, "tasks": k, "error": str(e)})
                    continue
                us = median_us(lambda: solver.solve(prior, cs).cov, min_time=min_time, max_calls=5000)
                mean_us = median_us(lambda: solver.solve(prior, cs), min_time=min_time, max_calls=5000)
                rows.append({"backend": label, "n": n, "tasks": k, "median_us": us, "mean_only_us": mean_us,
                             "numpy_us": ref, "ratio_to_numpy": us / ref})
    return {
        "benchmark": "solvers",
        "rows": rows,
        "machine": {"python": platform.python_version(), "numpy": np.__version__, "processor": platform.machine(),
                    "kernel": KERNEL},
    }


def table(result: dict[str, Any]) -> str:
    """Markdown table: one row per (n, tasks), one column per backend (µs, ratio to numpy)."""
    rows = result["rows"]
    labels = list(dict.fromkeys(r["backend"] for r in rows))
    keys = list(dict.fromkeys((r["n"], r["tasks"]) for r in rows))
    out = ["| n | tasks | numpy µs | " + " | ".join(labels) + " |", "|---|---|---|" + "---|" * len(labels)]
    for n, k in keys:
        cells = {r["backend"]: r for r in rows if r["n"] == n and r["tasks"] == k}
        ref = next((r["numpy_us"] for r in cells.values() if "numpy_us" in r), float("nan"))
        vals = []
        for lab in labels:
            r = cells.get(lab)
            vals.append("n/a" if r is None or "median_us" not in r else f"{r['median_us']:.1f} ({r['ratio_to_numpy']:.2f}×)")
        out.append(f"| {n} | {k} | {ref:.1f} | " + " | ".join(vals) + " |")
    return "\n".join(out)


def main(json_path: str | Path | None = None, quick: bool = False) -> dict[str, Any]:
    result = run(sizes=(7, 32) if quick else (7, 13, 32, 100), task_counts=(1, 4) if quick else (1, 2, 4, 8),
                 min_time=0.01 if quick else 0.05)
    print(table(result))
    if json_path:
        Path(json_path).write_text(json.dumps(result, indent=2))
        print(f"wrote {json_path}")
    return result
