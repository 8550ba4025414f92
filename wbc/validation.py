"""Checks of user-supplied arrays, shared by every module that takes arrays.

Each function returns the input as a float64 array (a view of the caller's
array when it already is one: it is never modified, and objects that must not
alias it copy) or raises an :mod:`wbc.errors` exception whose message names
the argument.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike
from scipy.linalg.lapack import dpotrf as _dpotrf

from .errors import CovarianceError, InputError, NonFiniteError, ShapeError

#: float64, for the fast paths' dtype tests, written ``dtype is FLOAT64 or dtype == FLOAT64``: ``is`` is the
#: cheap test, ``==`` keeps an unpickled array on the fast path (pickle rebuilds the dtype object, equal to
#: this one without being it: a ProMP loaded from a pickle, data sent to a worker process or a Ray task).
FLOAT64 = np.dtype(np.float64)
#: Relative tolerance of the symmetry test ``|C - C^T| <= SYM_RTOL * max|C|``.
SYM_RTOL = 1e-9
#: Relative tolerance of the PSD test ``lambda_min >= -PSD_RTOL * lambda_max``.
PSD_RTOL = 1e-9


def _finite(a: np.ndarray, name: str) -> None:
    if not np.isfinite(a).all():
        bad = np.argwhere(~np.isfinite(a))[0]
        where = tuple(int(i) for i in bad)
        raise NonFiniteError(f"{name} holds NaN or inf (first at index {where})")


def as_float_array(x: ArrayLike, name: str) -> np.ndarray:
    """``x`` as a float64 array; strings, ragged lists and complex numbers are refused by name."""
    if isinstance(x, np.ndarray) and x.dtype == np.float64:
        return x
    try:
        raw = np.asarray(x)
    except (TypeError, ValueError) as e:
        raise InputError(f"{name} must be an array of numbers: {e}") from None
    if np.iscomplexobj(raw):
        raise InputError(f"{name} must be real, got a complex array")
    try:
        return raw.astype(float, copy=False)
    except (TypeError, ValueError) as e:
        raise InputError(f"{name} must be an array of numbers: {e}") from None


def as_vector(x: ArrayLike, name: str, size: int | None = None) -> np.ndarray:
    """``x`` as a finite float64 1-D array of ``size`` entries (any size if None)."""
    a = as_float_array(x, name)
    if a.ndim != 1:
        raise ShapeError(f"{name} must be a 1-D array, got shape {a.shape}")
    if size is not None and a.shape[0] != size:
        raise ShapeError(f"{name} must have {size} entries, got {a.shape[0]}")
    _finite(a, name)
    return a


def as_matrix(x: ArrayLike, name: str, rows: int | None = None, cols: int | None = None) -> np.ndarray:
    """``x`` as a finite float64 2-D array of the given shape (None: any)."""
    a = as_float_array(x, name)
    if a.ndim != 2:
        raise ShapeError(f"{name} must be a 2-D array, got shape {a.shape}")
    if rows is not None and a.shape[0] != rows:
        raise ShapeError(f"{name} must have {rows} rows, got shape {a.shape}")
    if cols is not None and a.shape[1] != cols:
        raise ShapeError(f"{name} must have {cols} columns, got shape {a.shape}")
    _finite(a, name)
    return a


def as_covariance(x: ArrayLike, name: str, size: int) -> np.ndarray:
    """``x`` as a symmetric PSD ``(size, size)`` covariance.

    A 1-D array of ``size`` entries is taken as the diagonal, a scalar as
    ``x * I``.  Symmetry is tested to :data:`SYM_RTOL` relative to the largest
    entry; positive semi-definiteness first by a Cholesky factorization (cheap,
    succeeds for every positive-definite matrix) and, only if that fails, by the
    eigenvalues to :data:`PSD_RTOL` relative to the largest one.  The returned
    matrix is exactly symmetric, ``(C + C^T) / 2``.
    """
    a = as_float_array(x, name)
    if a.ndim == 0:
        a = float(a) * np.eye(size)
    elif a.ndim == 1:
        if a.shape[0] != size:
            raise ShapeError(f"{name} as a diagonal must have {size} entries, got {a.shape[0]}")
        a = np.diag(a)
    elif a.shape != (size, size):
        raise ShapeError(f"{name} must have shape ({size}, {size}), got {a.shape}")
    _finite(a, name)
    scale = float(np.abs(a).max()) if a.size else 0.0
    asym = float(np.abs(a - a.T).max()) if a.size else 0.0
    if asym > SYM_RTOL * scale:
        raise CovarianceError(f"{name} is not symmetric: max |C - C^T| = {asym:.3g} (scale {scale:.3g})")
    a = 0.5 * (a + a.T)
    if scale == 0.0:
        return a
    if _dpotrf(a, lower=1, clean=0)[1] != 0:
        eig = np.linalg.eigvalsh(a)
        if eig[0] < -PSD_RTOL * max(eig[-1], scale):
            raise CovarianceError(
                f"{name} is not positive semi-definite: smallest eigenvalue {eig[0]:.3g}, largest {eig[-1]:.3g}"
            )
    return a
