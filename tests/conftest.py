"""Test configuration: hypothesis runs a fixed set of examples in CI (CI=true), random ones elsewhere;
the ``kernel`` fixture runs a test module on both kernels of the cascade (``pytestmark``)."""

import os

import pytest
from hypothesis import HealthCheck, settings

# the kernel fixture below is function-scoped and constant across a test's examples
_FIXTURE_OK = [HealthCheck.function_scoped_fixture]
settings.register_profile("ci", derandomize=True, deadline=None, print_blob=True, suppress_health_check=_FIXTURE_OK)
settings.register_profile("dev", deadline=None, print_blob=True, suppress_health_check=_FIXTURE_OK)
settings.load_profile("ci" if os.environ.get("CI") else "dev")


@pytest.fixture(params=["compiled", "numpy"])
def kernel(request, monkeypatch):
    """Run a test on both kernels of the Bayesian cascade (``wbc.solvers.cascade``).

    "numpy" is what a machine without a C compiler runs: the module's
    ``COMPILED`` is set to None for the test, so every backend built in it
    (``kernel="auto"``, the default) takes the numpy kernel.  "compiled" skips
    where ``wbc._cascade`` was not built.
    """
    from wbc.solvers import cascade

    if request.param == "compiled" and cascade.COMPILED is None:
        pytest.skip("wbc._cascade was not built")
    if request.param == "numpy":
        monkeypatch.setattr(cascade, "COMPILED", None)
        monkeypatch.setattr(cascade, "KERNEL", "numpy")
    return request.param


@pytest.fixture(scope="session", autouse=True)
def _one_blas_thread():
    """The tests run on small matrices, as the control loops do: one OpenBLAS thread (wbc.blas: a second one
    only spin-waits, 30–500× slower on a loaded machine)."""
    from wbc.blas import blas_threads

    with blas_threads(1):
        yield


@pytest.fixture
def ctrl_c():
    """Ctrl-C raises ``KeyboardInterrupt`` in this process, and in the programs it starts, as in a terminal —
    whatever the suite was started with.  A command run in the background of a non-interactive shell
    (``cmd &`` in a script, ``nohup``) starts with SIGINT ignored, every child inherits that, and Python then
    installs no ``KeyboardInterrupt`` handler: the signal tests failed so in one CI run started that way (the
    run was ignoring Ctrl-C, as a background job should).  The handler is set for the test and put back after;
    ``exec`` resets a handled signal to its default, so a subprocess started in the test handles it too."""
    import signal

    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
