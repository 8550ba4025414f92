"""The one timer of every benchmark (``wbc bench``): the median wall time of one call, in µs.

:func:`median_us` calls ``fn(*args[-1])`` once untimed (imports, caches,
workspaces), then ``fn(*args[0])``, ``fn(*args[1])`` … cycling through
``args``, each call timed on its own with ``time.perf_counter_ns``, until at
least ``min_calls`` calls *and* ``min_time`` seconds have passed, or
``max_calls`` calls; it returns the median.  Warming up on the last argument
set means that, with several sets, no timed call finds the state of the
call before it in a cache (a benchmark of the cached case passes one set).

Figures of a whole run — simulated seconds per wall second of a control
loop — are one wall-clock measurement of that run, not this timer.
Compare ratios measured in one run, not absolute figures across machines.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np


def median_us(fn: Callable[..., Any], args: Sequence[tuple[Any, ...]] = ((),), *, min_calls: int = 30,
              min_time: float = 0.05, max_calls: int = 100_000) -> float:
    """Median µs of one call of ``fn`` (see the module docstring for the procedure)."""
    if not args:
        raise ValueError("median_us needs at least one argument set")
    fn(*args[-1])  # warm-up
    n = len(args)
    times: list[int] = []
    start = time.perf_counter()
    while len(times) < max_calls and (len(times) < min_calls or time.perf_counter() - start < min_time):
        a = args[len(times) % n]
        t0 = time.perf_counter_ns()
        fn(*a)
        times.append(time.perf_counter_ns() - t0)
    return float(np.median(times)) / 1e3
