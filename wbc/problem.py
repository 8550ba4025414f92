"""The problem a solver backend is given, besides the prior and the soft constraints.

A backend combines the joint-space prior ``N(μ_q, Σ_q)`` (:class:`wbc.Gaussian`)
with soft constraints ``A_i q̈ ≈ b_i`` (:class:`wbc.SoftConstraint`), highest
priority first, subject to :class:`Limits` on ``q̈``.  Tasks build limits from
here (``tasks.JointLimits``) without importing the solver package.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from .errors import InfeasibleError, InputError, ShapeError
from .kernels import LIMITS
from .validation import as_matrix, as_vector

#: Relative slack with which a point counts as meeting the limits (:meth:`Limits.satisfied_by`).
SATISFIED_RTOL = 1e-12


@dataclass(frozen=True, slots=True)
class Limits:
    """Bounds ``lb ≤ q̈ ≤ ub`` and inequalities ``G q̈ ≤ h`` (either may be absent).

    ``n``: the number of joints the limits were validated for by :meth:`checked` (or promised by
    :meth:`from_validated`); None for limits built directly, which a backend validates when given them.
    """

    lb: np.ndarray | None = None
    ub: np.ndarray | None = None
    G: np.ndarray | None = None
    h: np.ndarray | None = None
    n: int | None = field(default=None, compare=False)

    @classmethod
    def from_validated(cls, n: int, lb: np.ndarray | None, ub: np.ndarray | None, G: np.ndarray | None,
                       h: np.ndarray | None) -> "Limits":
        """The hot-loop constructor: float64 arrays of the right shapes for ``n`` joints, computed this
        step from a validated state (``tasks.JointLimits``), ``lb ≤ ub``, no NaN — the caller's promise;
        nothing is checked."""
        return cls(lb, ub, G, h, n)

    @property
    def empty(self) -> bool:
        return self.lb is None and self.ub is None and self.G is None

    @classmethod
    def checked(
        cls,
        n: int,
        lb: ArrayLike | None = None,
        ub: ArrayLike | None = None,
        G: ArrayLike | None = None,
        h: ArrayLike | None = None,
    ) -> "Limits":
        """Validate shapes and finiteness (``±inf`` allowed in bounds); ``lb > ub`` is infeasible."""
        lbv = _bound(lb, "lb", n, -np.inf)
        ubv = _bound(ub, "ub", n, np.inf)
        if lbv is not None and ubv is not None and (lbv > ubv).any():
            i = int(np.argmax(lbv > ubv))
            raise InfeasibleError(
                f"bounds are infeasible: lb[{i}] = {lbv[i]:.6g} > ub[{i}] = {ubv[i]:.6g}", "bounds"
            )
        if (G is None) != (h is None):
            raise InputError("inequalities need both G and h (G q̈ ≤ h)")
        Gm = hv = None
        if G is not None:
            Gm = as_matrix(G, "G", cols=n)
            hv = as_vector(h, "h", Gm.shape[0])
        return cls(lbv, ubv, Gm, hv, n)

    def violation(self, x: np.ndarray) -> float:
        """Largest violation of the limits at ``x`` (0 when satisfied)."""
        v = 0.0
        if self.lb is not None:
            v = max(v, float(np.max(self.lb - x, initial=0.0)))
        if self.ub is not None:
            v = max(v, float(np.max(x - self.ub, initial=0.0)))
        if self.G is not None:
            v = max(v, float(np.max(self.G @ x - self.h, initial=0.0)))
        return v

    def satisfied_by(self, x: np.ndarray, rtol: float = SATISFIED_RTOL) -> bool:
        """Whether ``x`` meets the limits within ``rtol · (1 + |x|∞)`` (a point a QP solver returned
        sits on an active limit up to its rounding).  The same test as ``violation(x) <= tol``, with
        fewer operations: it runs at every control step.  On the compiled kernel (``wbc._limits``) the
        maxima are taken in C, with the same outcome as :meth:`satisfied_by_numpy` (NaN included)."""
        kernel = LIMITS
        if kernel is None or x.__class__ is not np.ndarray or x.ndim != 1:
            return self.satisfied_by_numpy(x, rtol)
        G = self.G
        try:
            if G is None or G.shape[0] == 0:
                return kernel.satisfied(x, self.lb, self.ub, None, None, rtol)
            return kernel.satisfied(x, self.lb, self.ub, G @ x, self.h, rtol)
        except (TypeError, ValueError, AttributeError):  # not 1-D float64 arrays (limits built from lists, an
            return self.satisfied_by_numpy(x, rtol)      # integer x): numpy's way, as before the kernel

    def satisfied_by_numpy(self, x: np.ndarray, rtol: float = SATISFIED_RTOL) -> bool:
        """:meth:`satisfied_by` in numpy (the reference of the compiled kernel)."""
        if x.shape[0] == 0:
            return True
        # np.maximum.reduce is ndarray.max without numpy's Python wrapper (the same reduction)
        tol = rtol * (1.0 + _max(_abs(x)))
        if self.lb is not None and _max(self.lb - x) > tol:
            return False
        if self.ub is not None and _max(x - self.ub) > tol:
            return False
        return self.G is None or self.G.shape[0] == 0 or _max(self.G @ x - self.h) <= tol


_max, _abs = np.maximum.reduce, np.absolute


def _bound(x: ArrayLike | None, name: str, n: int, fill: float) -> np.ndarray | None:
    if x is None:
        return None
    a = np.asarray(x, dtype=float)
    if a.ndim == 0:
        a = np.full(n, float(a))
    if a.shape != (n,):
        raise ShapeError(f"{name} must have {n} entries, got shape {a.shape}")
    if np.isnan(a).any():
        raise InputError(f"{name} holds NaN")
    if np.isinf(a).any() and (np.sign(a[np.isinf(a)]) != np.sign(fill)).any():
        raise InputError(f"{name} holds {'+' if fill < 0 else '-'}inf, which no q̈ can meet")
    return a
