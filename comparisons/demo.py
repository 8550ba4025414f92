"""A small end-to-end demo of the solver backends (``wbc demo``).

A redundant 7-joint problem: a joint-space prior that wants to stay near rest,
a precise "end-effector" task of 3 rows, and a loose 2-row task that partly
conflicts with it.  Every backend combines them; the table shows how each
task is met, which is the paper's point in miniature: the Bayesian cascade
trades tasks by their accuracy, the strict hierarchy by their order.
"""

from __future__ import annotations

import time

import numpy as np

from wbc import Gaussian, SoftConstraint
from wbc.solvers import make_solver

BACKENDS = [
    ("bayes", {}),
    ("bayes", {"covariance": "posterior"}),
    ("qp", {"backend": "daqp"}),
    ("strict", {}),
    ("damped", {"lam": 1e-2}),
    ("hqp", {}),
]


def problem(seed: int = 0) -> tuple[Gaussian, list[SoftConstraint]]:
    rng = np.random.default_rng(seed)
    n = 7
    prior = Gaussian(np.zeros(n), np.eye(n))
    J1 = rng.standard_normal((3, n))
    J2 = np.vstack([J1[0] + 0.1 * rng.standard_normal(n), rng.standard_normal(n)])
    precise = SoftConstraint(J1, [1.0, -0.5, 0.2], 1e-4 * np.eye(3), "precise")
    loose = SoftConstraint(J2, [-1.0, 0.3], 1.0 * np.eye(2), "loose")
    return prior, [precise, loose]


def main() -> int:
    prior, cs = problem()
    print("wbc demo: a 7-joint prior, a precise 3-row task and a loose, conflicting 2-row task\n")
    print(f"{'backend':<28} {'|r precise|':>12} {'|r loose|':>10} {'|qdd|':>8} {'µs/solve':>9}")
    for name, opts in BACKENDS:
        label = name + ("" if not opts else "(" + ", ".join(f"{k}={v}" for k, v in opts.items()) + ")")
        try:
            solver = make_solver(name, **opts)
            res = solver.solve(prior, cs)
        except Exception as e:  # show what failed, do not hide it
            print(f"{label:<28} failed: {e}")
            continue
        t0 = time.perf_counter()
        for _ in range(200):
            solver.solve(prior, cs)
        us = (time.perf_counter() - t0) / 200 * 1e6
        r = [d.residual for d in res.diagnostics]
        flags = " ".join(f"[{d.name} incompatible]" for d in res.diagnostics if d.incompatible)
        print(f"{label:<28} {r[0]:12.2e} {r[1]:10.3f} {np.linalg.norm(res.mean):8.3f} {us:9.1f} {flags}")
    return 0
