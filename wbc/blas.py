"""The thread count of the OpenBLAS libraries numpy and scipy bring along.

Control loops and benchmarks work on small matrices, where a second BLAS
thread only spin-waits; on a loaded 2-core machine that was measured to cost
30–500×: a 140×140 Cholesky took 6.7 ms with 2 threads and 0.19 ms with 1, the
cascade's triangular solve 7.6 ms instead of 15 µs.  ``OPENBLAS_NUM_THREADS``
acts only if set before the libraries load; :func:`blas_threads` changes the
count at run time, in numpy's *and* scipy's bundled OpenBLAS, and restores it.
"""

from __future__ import annotations

import contextlib
import ctypes
import glob
import os
from collections.abc import Iterator


def _libraries() -> list[tuple[ctypes.CDLL, str]]:
    import numpy
    import scipy

    out = []
    for pkg, suffix in ((numpy, "64_"), (scipy, "")):
        pattern = os.path.join(os.path.dirname(pkg.__file__), os.pardir, f"{pkg.__name__}.libs", "libscipy_openblas*.so")
        for path in glob.glob(pattern):
            try:
                lib = ctypes.CDLL(path)
                getattr(lib, f"scipy_openblas_get_num_threads{suffix}")
            except (OSError, AttributeError):
                continue
            out.append((lib, suffix))
    return out


@contextlib.contextmanager
def blas_threads(n: int = 1) -> Iterator[int | None]:
    """Run the block with ``n`` OpenBLAS threads in numpy and scipy; yields ``n``, or None if
    no OpenBLAS could be reached (another BLAS: nothing is changed)."""
    libs = _libraries()
    old = []
    for lib, sfx in libs:
        old.append(int(getattr(lib, f"scipy_openblas_get_num_threads{sfx}")()))
        getattr(lib, f"scipy_openblas_set_num_threads{sfx}")(int(n))
    try:
        yield int(n) if libs else None
    finally:
        for (lib, sfx), k in zip(libs, old):
            getattr(lib, f"scipy_openblas_set_num_threads{sfx}")(k)
