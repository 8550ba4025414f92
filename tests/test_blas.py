"""wbc.blas: the OpenBLAS thread count is set in numpy's and scipy's libraries, and restored."""

from wbc.blas import _libraries, blas_threads


def test_blas_threads_sets_and_restores():
    libs = _libraries()
    get = [getattr(lib, f"scipy_openblas_get_num_threads{sfx}") for lib, sfx in libs]
    before = [g() for g in get]
    with blas_threads(1) as n:
        if libs:
            assert n == 1 and all(g() == 1 for g in get)
    assert [g() for g in get] == before
