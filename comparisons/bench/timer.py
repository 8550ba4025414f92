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


#: Iterations of the pure-Python reference loop of :func:`machine_reference`.
PY_LOOP_N = 1_000_000


def machine_reference(repeat: int = 3) -> dict[str, float]:
    """How fast this interpreter and numpy are, measured beside a benchmark so that its figures can be compared
    across machines (issue 15): ``python_loop_ms`` — the best of ``repeat`` runs of a fixed pure-Python loop of
    ``PY_LOOP_N`` integer additions; ``python_call_ns`` — one call of an empty Python function (median of
    :func:`median_us` over a batch of 1000 calls); ``numpy_add_us`` — ``np.add`` of two (7,) arrays into a third.
    A step made of many small Python calls scales with the first two; placo's C++ does not."""
    def loop() -> int:
        x = 0
        for i in range(PY_LOOP_N):
            x += i
        return x

    best = float("inf")
    for _ in range(max(1, int(repeat))):
        t0 = time.perf_counter()
        loop()
        best = min(best, time.perf_counter() - t0)

    def empty() -> None:
        return None

    def calls() -> None:
        for _ in range(1000):
            empty()

    a, b, c = np.ones(7), np.ones(7), np.empty(7)
    return {"python_loop_ms": 1e3 * best, "python_call_ns": median_us(calls) / 1000 * 1e3,
            "numpy_add_us": median_us(np.add, ((a, b, c),)), **machine_identity()}


def machine_identity() -> dict[str, Any]:
    """What the machine is and how busy it was: ``python`` (version and implementation), ``cpu`` (the model
    name from /proc/cpuinfo, else ``platform.processor()``), ``cores`` (``os.cpu_count()``) and ``load``
    (the 1-minute load average when the benchmark ran; None where the OS does not say)."""
    import os
    import platform

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next((line.split(":", 1)[1].strip() for line in f if line.startswith("model name")), cpu)
    except OSError:
        pass
    try:
        load: float | None = os.getloadavg()[0]
    except (OSError, AttributeError):
        load = None
    return {"python": f"{platform.python_implementation()} {platform.python_version()}", "cpu": cpu,
            "cores": os.cpu_count(), "load": load}


def describe_machine(ref: dict[str, float]) -> str:
    """One line for a benchmark's output: the figures of :func:`machine_reference`."""
    line = (f"machine reference: a {PY_LOOP_N:,}-step pure-Python loop {ref['python_loop_ms']:.0f} ms, "
            f"a Python call {ref['python_call_ns']:.0f} ns, np.add of (7,) arrays {ref['numpy_add_us']:.2f} µs")
    if "cpu" in ref:
        load = ref.get("load")
        line += (f"; {ref['python']} on {ref['cpu']} ({ref['cores']} cores"
                 + (f", load {load:.1f}" if load is not None else "") + ")")
    return line
