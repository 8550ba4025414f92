"""The QP solvers behind ``qp`` and ``hqp``: one call for daqp, proxqp, quadprog and any qpsolvers backend.

A problem is a :class:`QPData`::

    min ½ xᵀ H x + fᵀ x   s.t.   E x = e,   lo ≤ C x ≤ hi,   lb ≤ x ≤ ub

and :meth:`QPBackend.solve` returns ``(x, status)`` (``x`` None when the
solver found none).  daqp, proxqp and quadprog are called through their own
APIs (the proxqp workspace is reused with ``update()`` while the dimensions
do not change); any other installed qpsolvers name through
``qpsolvers.solve_problem``.  Limits stay bounds (``lb``/``ub``), never
duplicated inequality rows: proxqp 0.8 reports PRIMAL_INFEASIBLE on a feasible
problem whose bounds were stacked as rows (docs/solvers.md).

The options every QP-based backend takes (``backend``, ``tolerance``,
``max_iter``) are checked here (:func:`check_backend`, :func:`qp_backend`).
"""

from __future__ import annotations

import importlib
import warnings
from ctypes import c_int
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import ConfigError, SolverNotInstalledError, UnknownNameError
from ..kernels import LIMITS
from ..problem import Limits
from .base import option_positive

_C_INT = np.dtype(c_int)  # daqp's constraint-sense type

#: The backends the project documents, with the Python module each needs.
KNOWN_BACKENDS: dict[str, str] = {"daqp": "daqp", "proxqp": "proxsuite", "quadprog": "quadprog", "osqp": "osqp"}
#: Backends called through their own API (the rest through qpsolvers).
NATIVE_BACKENDS = ("daqp", "proxqp", "quadprog")
#: Stopping tolerances of the iterative backends when the option ``tolerance`` is None (``qp`` and ``hqp``).
DEFAULT_TOLERANCE: dict[str, float] = {"proxqp": 1e-12, "osqp": 1e-9}
#: daqp's primal feasibility tolerance (its default 1e-6 leaves limits violated by up to that much).
DAQP_PRIMAL_TOL = 1e-10
#: Relative tolerance of the post-solve check of limits and equalities.
FEAS_RTOL = 1e-8
#: Relative relaxation of the limits for the retry of a QP that failed at a degenerate vertex
#: although a feasible point is known (``hqp`` below level 1, the limited cascade's second stage).
RELAX_RTOL = 1e-9


def _writeable(a: np.ndarray) -> np.ndarray:
    """``a`` as a C-contiguous writeable float64 array (a copy only when needed)."""
    a = np.ascontiguousarray(a, dtype=float)
    return a if a.flags.writeable else a.copy()


def valid_backends() -> list[str]:
    """Backend names accepted by ``qp``/``hqp``: the known four plus any other installed qpsolvers solver."""
    names = set(KNOWN_BACKENDS)
    try:
        import qpsolvers

        names.update(qpsolvers.available_solvers)
    except ImportError:  # pragma: no cover - qpsolvers is a dependency
        pass
    return sorted(names)


def check_backend(solver: str, name: Any) -> str:
    """Validate ``backend``: unknown → :class:`UnknownNameError`; known but missing → :class:`SolverNotInstalledError`."""
    if not isinstance(name, str) or name not in valid_backends():
        raise UnknownNameError(f"{solver} backend", name, valid_backends())
    module = KNOWN_BACKENDS.get(name)
    if module is not None:
        try:
            importlib.import_module(module)
        except ImportError:
            raise SolverNotInstalledError(
                f"solver {solver!r}: backend {name!r} needs the Python package {module!r}, which is not installed "
                f"(pip install {module}); or choose another backend"
            ) from None
    return name


# --------------------------------------------------------------------------- the QP record


@dataclass(slots=True)
class QPData:
    """``min ½ xᵀ H x + fᵀ x`` s.t. ``E x = e``, ``lo ≤ C x ≤ hi``, ``lb ≤ x ≤ ub`` (any part may be None).

    ``lo``/``hi`` and ``lb``/``ub`` may hold ``∓inf``; ``lo`` None means ``−inf``.
    """

    H: np.ndarray
    f: np.ndarray
    E: np.ndarray | None = None
    e: np.ndarray | None = None
    C: np.ndarray | None = None
    lo: np.ndarray | None = None
    hi: np.ndarray | None = None
    lb: np.ndarray | None = None
    ub: np.ndarray | None = None

    @property
    def n(self) -> int:
        return self.f.shape[0]

    def violation(self, x: np.ndarray) -> float:
        """Largest violation of any constraint at ``x``, relative to the data's scale.

        On the compiled kernel (``wbc._limits``) the element-wise part in C after numpy's products ``C x``,
        ``E x``: the same number (:meth:`violation_numpy`, ``tests/test_limits_kernel.py``)."""
        kernel = LIMITS
        if kernel is None or x.__class__ is not np.ndarray or x.ndim != 1:
            return self.violation_numpy(x)
        C, E = self.C, self.E
        try:
            return kernel.qp_violation(x, None if C is None else C @ x, self.lo, self.hi, self.lb, self.ub,
                                       None if E is None else E @ x, self.e)
        except (TypeError, ValueError):  # not 1-D float64 arrays (a scalar bound, another dtype): numpy's way
            return self.violation_numpy(x)

    def violation_numpy(self, x: np.ndarray) -> float:
        """:meth:`violation` in numpy (the reference of the compiled kernel)."""
        v = 0.0
        if self.E is not None:
            v = max(v, float(np.max(np.abs(self.E @ x - self.e), initial=0.0)) / (1.0 + float(np.abs(self.e).max(initial=0.0))))
        if self.C is not None:
            Cx = self.C @ x
            scale = 1.0 + float(np.abs(Cx).max(initial=0.0))
            v = max(v, float(np.max(Cx - self.hi, initial=0.0)) / scale)
            if self.lo is not None:
                v = max(v, float(np.max(self.lo - Cx, initial=0.0)) / scale)
        scale = 1.0 + float(np.abs(x).max(initial=0.0))
        if self.lb is not None:
            v = max(v, float(np.max(self.lb - x, initial=0.0)) / scale)
        if self.ub is not None:
            v = max(v, float(np.max(x - self.ub, initial=0.0)) / scale)
        return v


def qp_backend(solver: str, cfg: dict[str, Any]) -> "QPBackend":
    """The :class:`QPBackend` of a solver's ``backend``, ``tolerance`` and ``max_iter`` options, checked."""
    if cfg["tolerance"] is not None:
        option_positive(solver, "tolerance", cfg["tolerance"])
    mi = cfg["max_iter"]
    if not (isinstance(mi, int) and not isinstance(mi, bool) and mi > 0):
        raise ConfigError(f"solver {solver!r}: max_iter must be a positive integer, got {mi!r}")
    return QPBackend(cfg["backend"], cfg["tolerance"], mi)


class QPBackend:
    """One QP solver behind a common call, keeping its workspace between solves when it can.

    ``solve(data)`` returns ``(x, status)``: ``x`` is None when the solver
    found no solution, ``status`` is the solver's own word for what happened.
    """

    def __init__(self, name: str, tolerance: float | None = None, max_iter: int = 20000):
        self.name = name
        self.tolerance = DEFAULT_TOLERANCE.get(name, 1e-10) if tolerance is None else float(tolerance)
        self.max_iter = max_iter
        self._prox: Any = None
        self._prox_key: tuple[int, int, int, bool] | None = None

    def solve(self, d: QPData, feasible: bool = False) -> tuple[np.ndarray | None, str]:
        """Solve ``d``; ``feasible=True`` says the caller knows a feasible point (hqp below level 1),
        so infeasibility certificates, which proxqp issues wrongly at degenerate vertices, are off."""
        if self.name == "daqp":
            return self._daqp(d)
        if self.name == "quadprog":
            return self._quadprog(d)
        if self.name == "proxqp":
            return self._proxqp(d, feasible)
        return self._qpsolvers(d)

    # daqp: min ½xᵀHx + fᵀx s.t. blower ≤ [x_box; A x] ≤ bupper, sense 5 = equality.
    # (daqp's Cython interface needs C-contiguous *writeable* buffers; a task's A may be read-only.)
    def _daqp(self, d: QPData) -> tuple[np.ndarray | None, str]:
        import daqp

        n = d.n
        nb = n if (d.lb is not None or d.ub is not None) else 0
        rows = [M for M in (d.C, d.E) if M is not None]
        mC = 0 if d.C is None else d.C.shape[0]
        mE = 0 if d.E is None else d.E.shape[0]
        A = np.concatenate(rows) if len(rows) > 1 else (rows[0] if rows else np.zeros((0, n)))
        m = nb + mC + mE
        up = np.empty(m)
        lo = np.empty(m)
        if nb:
            up[:n] = np.inf if d.ub is None else d.ub
            lo[:n] = -np.inf if d.lb is None else d.lb
        if mC:
            up[nb : nb + mC] = d.hi
            lo[nb : nb + mC] = -np.inf if d.lo is None else d.lo
        sense = np.zeros(m, dtype=_C_INT)
        if mE:
            up[nb + mC :] = d.e
            lo[nb + mC :] = d.e
            sense[nb + mC :] = 5
        x, _, flag, _ = daqp.solve(
            _writeable(d.H), _writeable(d.f), _writeable(A), up, lo, sense,
            iter_limit=self.max_iter, primal_tol=DAQP_PRIMAL_TOL,
        )
        status = {1: "optimal", 2: "soft optimal", -1: "infeasible", -2: "cycling", -3: "unbounded",
                  -4: "iteration limit", -5: "nonconvex", -6: "overdetermined initial active set"}.get(flag, f"exitflag {flag}")
        return (np.asarray(x, dtype=float) if flag > 0 else None), status

    # quadprog: min ½xᵀGx − aᵀx s.t. Cᵀx ≥ b, the first meq rows equalities.
    def _quadprog(self, d: QPData) -> tuple[np.ndarray | None, str]:
        import quadprog

        n = d.n
        rows: list[np.ndarray] = []
        rhs: list[np.ndarray] = []
        meq = 0
        if d.E is not None:
            rows.append(d.E)
            rhs.append(d.e)
            meq = d.E.shape[0]
        if d.C is not None:
            fin = np.isfinite(d.hi)
            rows.append(-d.C[fin])
            rhs.append(-d.hi[fin])
            if d.lo is not None:
                fin = np.isfinite(d.lo)
                rows.append(d.C[fin])
                rhs.append(d.lo[fin])
        eye = np.eye(n)
        if d.ub is not None:
            fin = np.isfinite(d.ub)
            rows.append(-eye[fin])
            rhs.append(-d.ub[fin])
        if d.lb is not None:
            fin = np.isfinite(d.lb)
            rows.append(eye[fin])
            rhs.append(d.lb[fin])
        # quadprog indexes out of bounds on a constraint matrix with no rows (every bound infinite,
        # or no equality left): those problems are unconstrained
        Cm = np.concatenate(rows) if rows else np.zeros((0, n))
        try:
            if Cm.shape[0]:
                res = quadprog.solve_qp(d.H, -d.f, np.ascontiguousarray(Cm.T), np.concatenate(rhs), meq)
            else:
                res = quadprog.solve_qp(d.H, -d.f)
        except ValueError as exc:
            return None, str(exc)
        return np.asarray(res[0], dtype=float), "optimal"

    # proxqp dense: min ½xᵀHx + gᵀx s.t. A x = b, l ≤ C x ≤ u, l_box ≤ x ≤ u_box; workspace reused.
    def _proxqp(self, d: QPData, feasible: bool = False) -> tuple[np.ndarray | None, str]:
        from proxsuite import proxqp

        n = d.n
        box = d.lb is not None or d.ub is not None
        mE = 0 if d.E is None else d.E.shape[0]
        mC = 0 if d.C is None else d.C.shape[0]
        lbox = ubox = None
        if box:
            lbox = np.full(n, -np.inf) if d.lb is None else d.lb
            ubox = np.full(n, np.inf) if d.ub is None else d.ub
        lo = None
        if mC:
            lo = np.full(mC, -np.inf) if d.lo is None else d.lo
        key = (n, mE, mC, box)
        args = (d.H, d.f, d.E, d.e, d.C, lo, d.hi if mC else None)
        if self._prox is not None and self._prox_key == key:
            qp = self._prox
            if box:
                qp.update(*args, lbox, ubox)
            else:
                qp.update(*args)
        else:
            qp = proxqp.dense.QP(n, mE, mC, box)
            qp.settings.eps_abs = self.tolerance
            qp.settings.eps_rel = 0.0
            qp.settings.max_iter = self.max_iter
            qp.settings.verbose = False
            # H is positive definite here (a PD prior, or hqp's regularization): no dual
            # infeasibility certificate can be right, and proxqp's default one misfires on
            # ill-conditioned H; a small proximal ρ converges in ~1 iteration on these problems.
            qp.settings.eps_dual_inf = 1e-14
            qp.settings.default_rho = 1e-10
            if box:
                qp.init(*args, lbox, ubox)
            else:
                qp.init(*args)
            self._prox, self._prox_key = qp, key
        qp.settings.eps_primal_inf = 1e-14 if feasible else 1e-4  # 1e-4: proxqp's default
        qp.solve()
        st = qp.results.info.status
        name = str(st).rsplit(".", 1)[-1]
        ok = st == proxqp.QPSolverOutput.PROXQP_SOLVED
        x = np.array(qp.results.x, dtype=float)
        if not ok and feasible and st == proxqp.QPSolverOutput.PROXQP_PRIMAL_INFEASIBLE and np.isfinite(x).all() \
                and d.violation(x) <= 1e-9:
            # at a degenerate vertex proxqp 0.8 certifies infeasibility of a problem the caller
            # knows to be feasible, while its x meets every constraint: keep x (the caller checks it)
            return x, f"{name} at a feasible point (accepted: the problem is known to be feasible)"
        if not ok:
            self._prox = None  # start afresh next time
        return (x if ok else None), name

    # any other qpsolvers backend: min ½xᵀPx + qᵀx s.t. Gx ≤ h, Ax = b, lb ≤ x ≤ ub.
    def _qpsolvers(self, d: QPData) -> tuple[np.ndarray | None, str]:
        import qpsolvers

        G = h = None
        if d.C is not None:
            fin_hi = np.isfinite(d.hi)
            Gs, hs = [d.C[fin_hi]], [d.hi[fin_hi]]
            if d.lo is not None:
                fin_lo = np.isfinite(d.lo)
                Gs.append(-d.C[fin_lo])
                hs.append(-d.lo[fin_lo])
            G, h = np.concatenate(Gs), np.concatenate(hs)
        P, Gm, Em = d.H, G, d.E
        if self.name in qpsolvers.sparse_solvers and self.name not in qpsolvers.dense_solvers:
            from scipy import sparse

            P = sparse.csc_matrix(P)
            Gm = None if G is None else sparse.csc_matrix(G)
            Em = None if d.E is None else sparse.csc_matrix(d.E)
        kw: dict[str, Any] = {}
        if self.name == "osqp":
            # polish only with inequalities: osqp 1.1 prints "Polishing not needed" otherwise
            polish = d.C is not None or d.lb is not None or d.ub is not None
            kw = {"eps_abs": self.tolerance, "eps_rel": self.tolerance, "max_iter": self.max_iter, "polish": polish}
        problem = qpsolvers.Problem(P, d.f, Gm, h, Em, d.e, d.lb, d.ub)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                sol = qpsolvers.solve_problem(problem, self.name, **kw)
            except Exception as exc:  # backends raise their own error types
                return None, f"{type(exc).__name__}: {exc}"
        if not sol.found or sol.x is None:
            return None, "not found"
        return np.asarray(sol.x, dtype=float), "optimal"


def relax_outwards(v: np.ndarray, sign: int, rtol: float) -> np.ndarray:
    """``v`` moved outwards by ``rtol · (1 + |v|)`` (``sign`` +1 for upper, −1 for lower limits)."""
    return v + sign * rtol * (1.0 + np.abs(np.where(np.isfinite(v), v, 0.0)))


def limits_qp(
    H: np.ndarray,
    f: np.ndarray,
    x0: np.ndarray,
    N: np.ndarray | None,
    limits: Limits,
    known: bool,
    relax: float,
) -> QPData:
    """The QP ``min ½ yᵀHy + fᵀy`` s.t. the limits on ``q̈ = x0 + N y`` (``N`` n × d, None: the identity).

    With ``N`` the identity the bounds stay bounds; otherwise each bounded
    joint is one two-sided row of ``N`` (``N`` need not be orthonormal: ``hqp``
    passes a null-space basis, the limited cascade a covariance root).  ``known``: ``x0`` is feasible, so each
    limit is widened to contain it (it may sit outside by the backend's
    rounding, ≤ ``FEAS_RTOL`` = 1e-8 relative).  ``relax`` > 0 widens every limit further by
    that much (relative).
    """
    kernel = LIMITS
    if kernel is not None and N is not None and (limits.lb is not None or limits.ub is not None):
        try:
            C, lo_c, hi_c = _rows_compiled(kernel, x0, N, limits)
        except (TypeError, ValueError, AttributeError):  # not float64 arrays: numpy's way below
            pass
        else:
            return _widened(H, f, C, lo_c, hi_c, None, None, known, relax)
    rows: list[np.ndarray] = []
    los: list[np.ndarray] = []
    his: list[np.ndarray] = []
    lb = ub = None
    if limits.lb is not None or limits.ub is not None:
        lo = np.full(x0.shape, -np.inf) if limits.lb is None else limits.lb - x0
        hi = np.full(x0.shape, np.inf) if limits.ub is None else limits.ub - x0
        if N is None:
            lb = None if limits.lb is None else lo
            ub = None if limits.ub is None else hi
        else:
            bounded = np.isfinite(lo) | np.isfinite(hi)
            rows.append(N[bounded])
            los.append(lo[bounded])
            his.append(hi[bounded])
    if limits.G is not None:
        rows.append(limits.G if N is None else limits.G @ N)
        los.append(np.full(limits.G.shape[0], -np.inf))
        his.append(limits.h - limits.G @ x0)
    C = np.concatenate(rows) if rows else None
    lo_c = np.concatenate(los) if rows else None
    hi_c = np.concatenate(his) if rows else None
    return _widened(H, f, C, lo_c, hi_c, lb, ub, known, relax)


def _rows_compiled(kernel: Any, x0: np.ndarray, N: np.ndarray, limits: Limits
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`limits_qp`'s rows for ``N`` given and a bound present, filled by ``wbc._limits.limit_rows``
    (the same element-wise operations; the products ``G N``, ``G x0`` from numpy, as there)."""
    G = limits.G
    mg = 0 if G is None else G.shape[0]
    n, r = N.shape
    C, lo, hi = np.empty((n + mg, r)), np.empty(n + mg), np.empty(n + mg)
    if G is None:
        m = kernel.limit_rows(x0, limits.lb, limits.ub, N, None, None, None, C, lo, hi)
    else:
        m = kernel.limit_rows(x0, limits.lb, limits.ub, N, G @ N, G @ x0, limits.h, C, lo, hi)
    if m < n + mg:
        C, lo, hi = C[:m], lo[:m], hi[:m]
    return C, lo, hi


def _widened(H: np.ndarray, f: np.ndarray, C: np.ndarray | None, lo_c: np.ndarray | None, hi_c: np.ndarray | None,
             lb: np.ndarray | None, ub: np.ndarray | None, known: bool, relax: float) -> QPData:
    """The :class:`QPData` of :func:`limits_qp`, its limits widened to hold 0 (``known``) and by ``relax``."""
    if known:
        lb = None if lb is None else np.minimum(lb, 0.0)
        ub = None if ub is None else np.maximum(ub, 0.0)
        lo_c = None if lo_c is None else np.minimum(lo_c, 0.0)
        hi_c = None if hi_c is None else np.maximum(hi_c, 0.0)
    if relax > 0:
        lb = None if lb is None else relax_outwards(lb, -1, relax)
        ub = None if ub is None else relax_outwards(ub, 1, relax)
        lo_c = None if lo_c is None else relax_outwards(lo_c, -1, relax)
        hi_c = None if hi_c is None else relax_outwards(hi_c, 1, relax)
    return QPData(H, f, None, None, C, lo_c, hi_c, lb, ub)
