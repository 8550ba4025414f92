"""Soft constraints ``A q̈ ≈ b`` on the joint accelerations (Sec. IV).

A task-space controller ``ẍ ~ N(μ_ẍ, Σ_ẍ)`` on a frame with Jacobian ``J``
becomes ``SoftConstraint(A=J, b=μ_ẍ − J̇ q̇, cov=Σ_ẍ)`` (Eq. 5); a zero
covariance makes it a hard constraint (the strict limit of Sec. IV-A).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from .errors import ShapeError
from .validation import FLOAT64 as _F64, as_covariance, as_matrix, as_vector



def _own(a: np.ndarray, src: object) -> np.ndarray:
    """``a``, copied if it is the caller's (writeable) array itself."""
    return a.copy() if a is src and a.flags.writeable else a


class SoftConstraint:
    """``A q̈ ≈ b`` with ``b ~ N(b, cov)``; validated on construction.

    Parameters
    ----------
    A : (m, n) array
        Maps joint accelerations (rad/s²) to the task's acceleration space.
    b : (m,) array
        Desired task acceleration minus the drift, e.g. ``μ_ẍ − J̇ q̇``.
    cov : (m, m) array, (m,) diagonal, or scalar
        Covariance of ``b`` (the task's accuracy: smaller is higher priority).
        All zeros means a hard constraint.
    name : str
        Used in diagnostics and error messages.

    The constructor validates everything (finite arrays of matching shapes, a
    symmetric PSD ``cov``) and copies the caller's own writeable arrays;
    :meth:`from_validated` is the one other way to build a constraint, the
    hot-loop path (cheap checks, no copies).
    """

    __slots__ = ("A", "b", "cov", "name", "_hard")

    def __init__(self, A: ArrayLike, b: ArrayLike, cov: ArrayLike, name: str = "task"):
        self.name = str(name)
        # Copies where the input is the caller's float array: the constraint must not
        # change (or turn NaN, or stop being hard) when the caller reuses its buffers.
        self.A = _own(as_matrix(A, f"SoftConstraint {self.name!r}: A"), A)
        m = self.A.shape[0]
        self.b = _own(as_vector(b, f"SoftConstraint {self.name!r}: b"), b)
        if self.b.shape[0] != m:
            raise ShapeError(f"SoftConstraint {self.name!r}: A has {m} rows but b has {self.b.shape[0]} entries")
        self.cov = _own(as_covariance(cov, f"SoftConstraint {self.name!r}: cov", m), cov)
        self._hard: bool | None = None

    @classmethod
    def from_validated(cls, A: np.ndarray, b: np.ndarray, cov: np.ndarray, name: str) -> "SoftConstraint":
        """The hot-loop constructor: arrays a task computed this step, a covariance validated before.

        ``A`` is a float64 ``(m, n)`` array computed from a validated state (a
        frame Jacobian); ``cov`` is a symmetric PSD covariance the task
        validated when it was built — it is not checked again: that is the
        caller's promise; the three arrays belong to the task (they are not
        copied).  Checked, with a few attribute reads and one dot product: the
        types, the shapes, and the finiteness of ``b`` (``b·b``, where a NaN or
        inf from a gain or a target function shows up).  Anything else — other
        types, shapes, non-finite ``b`` — goes through the full validation of
        the constructor, which names what is wrong (entries beyond ~1e154,
        whose square overflows, take that path too and pass it, with numpy's
        overflow warning).
        """
        if (A.__class__ is np.ndarray and b.__class__ is np.ndarray and cov.__class__ is np.ndarray
                and (A.dtype is _F64 or A.dtype == _F64) and (b.dtype is _F64 or b.dtype == _F64)
                and (cov.dtype is _F64 or cov.dtype == _F64) and A.ndim == 2):
            m = A.shape[0]
            if b.shape == (m,) and cov.shape == (m, m) and math.isfinite(b.dot(b)):
                c = cls.__new__(cls)
                c.A, c.b, c.cov, c.name, c._hard = A, b, cov, name, None
                return c
        return cls(A, b, cov, name)

    @property
    def hard(self) -> bool:
        """Whether the covariance is all zeros (a hard constraint); computed when first read."""
        h = self._hard
        if h is None:
            h = self._hard = not self.cov.any()
        return h

    @property
    def rows(self) -> int:
        return self.A.shape[0]

    @property
    def dim(self) -> int:
        """Number of joint accelerations ``n`` the constraint acts on."""
        return self.A.shape[1]

    def residual(self, qdd: np.ndarray) -> np.ndarray:
        """``A q̈ − b``."""
        return self.A @ qdd - self.b

    def __repr__(self) -> str:
        kind = "hard" if self.hard else "soft"
        return f"SoftConstraint({self.name!r}, {self.rows}x{self.dim}, {kind})"
