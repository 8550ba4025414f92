"""Trials as Ray tasks (``wbc compare ... --executor ray [--address ADDR]``).

Ray is an optional extra (``pip install -e ".[ray]"``; the ``test`` extra
brings it too) and is imported only here, when a run asks for it.  Without
``address``, a local Ray is started for the run with ``workers`` CPUs
(``ray.init(num_cpus=workers, include_dashboard=False)``) and shut down
after it; with ``address`` (``"auto"``, or ``HOST:PORT`` of a head started by
``ray start --head``) the run joins that cluster and leaves it running —
every node needs this package installed in the same version, at the same
Python.  Each trial is one task of one CPU running the very function a
process-pool worker runs (:func:`comparisons.runner._run_trial`) on the same
arguments, so the results are the same to the bit; so is each call of an
experiment's preparation stage (:func:`comparisons.runner._run_call`, the
runner's :func:`~comparisons.runner.prepare_plans`), on the same Ray as the
run's trials.  Results are yielded as they
finish, and when the caller stops early (interrupted, failed) the tasks
still pending are cancelled.  A failing trial raises its own exception
again (not Ray's wrapper), as the process pool does.  Several runs in a row (``wbc compare all``, a
sensitivity sweep) share one Ray through :func:`session`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any

from wbc.errors import ConfigError

#: What to install when Ray is missing.
INSTALL_HINT = 'pip install -e ".[ray]"  (ray 2.60 for Python 3.11)'


def import_ray() -> Any:
    """The ``ray`` module, or ``ConfigError`` saying how to install it."""
    try:
        import ray
    except ImportError as e:
        raise ConfigError(f"--executor ray needs the ray package, which is not installed ({e}); install it "
                          f"with: {INSTALL_HINT}") from None
    return ray


def _init(ray: Any, workers: int, address: str | None) -> None:
    """Start a local Ray of ``workers`` CPUs (``address`` None) or join the cluster at ``address``.

    ``ray.init`` installs its own SIGTERM handler (a local head kills its processes and exits with
    ``SystemExit(1)``), which took the place of the runner's (:func:`comparisons.runner.stop_on_sigterm`):
    a SIGTERM during a Ray run left ``failed: SystemExit: 1`` in its marker and exit status 1, where the
    process pool's run says "interrupted by SIGTERM", keeps its trials and exits 143.  A Python handler that
    was there before is put back (the runner then shuts Ray down as it stops); without one, Ray's stays, so
    that its processes are still cleaned up."""
    import signal
    import threading

    main = threading.current_thread() is threading.main_thread()
    previous = signal.getsignal(signal.SIGTERM) if main else None
    try:
        if address is None:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
        else:
            ray.init(address=address, log_to_driver=False)
    except ConnectionError as e:
        raise ConfigError(f"--address {address}: no Ray cluster reached ({e})") from None
    if callable(previous):
        signal.signal(signal.SIGTERM, previous)


@contextmanager
def session(workers: int, address: str | None = None) -> Iterator[None]:
    """One Ray for several runs (``wbc compare all``, a sensitivity sweep): started or joined on entry, as
    :func:`ray_trials` would, and shut down on exit; the runs inside reuse it instead of starting a Ray each.
    Does nothing when Ray is already initialised (the caller's Ray stays the caller's)."""
    ray = import_ray()
    if ray.is_initialized():
        yield
        return
    _init(ray, workers, address)
    try:
        yield
    finally:
        ray.shutdown()


def _task(run: Callable[[Any], Any], job: Any) -> Any:
    """One trial in a Ray worker: the peer backends registered first (as a pool worker's initializer does)."""
    from .peers import register_peers

    register_peers()
    return run(job)


def ray_trials(run: Callable[[Any], tuple[Any, dict[str, Any], float]], jobs: Sequence[Any], workers: int,
               address: str | None = None) -> Iterator[tuple[Any, dict[str, Any], float]]:
    """``run(job)`` of every job as Ray tasks, yielded as they finish (see the module docstring)."""
    ray = import_ray()
    started = not ray.is_initialized()
    if started:
        _init(ray, workers, address)
    try:
        remote = ray.remote(num_cpus=1, max_retries=0)(_task)
        pending = {remote.remote(run, job): job for job in jobs}
        try:
            while pending:
                ready, _ = ray.wait(list(pending), num_returns=1)
                for ref in ready:
                    del pending[ref]
                    try:
                        value = ray.get(ref)
                    except ray.exceptions.RayTaskError as e:
                        cause = getattr(e, "cause", None)
                        if isinstance(cause, BaseException):
                            raise cause from None
                        raise
                    yield value
        finally:
            for ref in pending:
                ray.cancel(ref, force=True)
    finally:
        if started:
            ray.shutdown()
