"""``qp``: the optimization view of the task combination, Eq. 13, as one QP (Sec. IV).

With the prior ``N(μ_q, Σq)`` and the tasks ``A_i q̈ ≈ b_i`` (covariance ``Σx_i``)::

    min_q̈  Σ_i (A_i q̈ − b_i)ᵀ Σx_i⁻¹ (A_i q̈ − b_i) + (q̈ − μ_q)ᵀ Σq⁻¹ (q̈ − μ_q)      (Eq. 13)
    s.t.   lb ≤ q̈ ≤ ub,   G q̈ ≤ h,   A_j q̈ = b_j for the hard tasks (Σx_j = 0)

In QP form ``min ½ q̈ᵀ H q̈ + fᵀ q̈`` with ``H = Σq⁻¹ + Σ_i A_iᵀ Σx_i⁻¹ A_i`` and
``f = −Σq⁻¹ μ_q − Σ_i A_iᵀ Σx_i⁻¹ b_i`` (half of Eq. 13).  A task whose
``Σx`` is singular but nonzero is split by the eigen-decomposition
``Σx = V diag(w) Vᵀ``: the directions with ``w ≤ eq_rtol · max w`` become
equality rows ``Vₑᵀ A q̈ = Vₑᵀ b``, the others stay soft with weight ``1/w``.
Directions with ``w ≤ SPREAD_RTOL · |A|_F² max diag Σq`` (1e-15, below what
whitening can resolve) are equalities too.  The accumulated equality rows are
compressed to an independent set in priority order (quadprog fails on
dependent rows; :func:`compress_equalities`): a direction of a task that keeps
less than ``EQ_PROJECTION_RTOL`` (1e-6) of its singular value once the rows of
the tasks above are projected out is dropped — the task is flagged
incompatible and keeps its residual, as in ``bayes``, ``strict`` and ``hqp`` —
so contradicting or nearly dependent hard tasks no longer fail the solve.

Optimality check.  A backend can report "optimal" for a point that is not:
daqp drops directions of an ill-conditioned ``H`` below its ``zero_tol``,
proxqp stops early.  After every solve the Newton step ``Σ (H q̈ + f)`` is
measured; without active inequalities a step above ``OPTIMALITY_RTOL`` (1e-8,
relative to ``1 + |q̈|∞``) makes ``qp`` return the closed form (``bayes``
single-step conditioning) with ``info["fallback"] = "closed_form"`` — also when
the backend finds no solution and there are no limits; with active inequalities
the KKT conditions on the active set are checked and
:class:`~wbc.errors.SolverFailedError` raised when they fail.
``info["optimality_step"]`` holds the measured step.

Without active inequalities the minimizer is the single-step Gaussian
conditioning on all tasks at once (``make_solver("bayes", covariance="posterior")``).
The returned covariance is that conditioning's posterior — ``H⁻¹``, the
inverse of the Hessian of Eq. 13 (the posterior precision), or, with equality
rows, :func:`wbc.gaussian.condition` on the stacked tasks: **active
inequalities are not reflected in it**.  Diagnostics are those of the Bayesian cascade with
``covariance="posterior"``, in priority order: the condition number of
``Σx + A Σq Aᵀ`` with ``Σq`` updated by the tasks above, the residual at the
returned mean, and ``incompatible`` when that condition number is past
``cond_threshold`` (or the matrix singular) or a hard task keeps a residual.

``Σq`` must be positive definite (Eq. 13 uses ``Σq⁻¹``); a singular prior is
rejected with :class:`~wbc.errors.CovarianceError` (use ``bayes`` or ``strict``).

Limits are passed to the QP solver as bounds (``lb``/``ub``), never as
duplicated inequality rows (proxqp 0.8 reports PRIMAL_INFEASIBLE on those).
When a solve fails, subsets of {bounds, equalities, inequalities} are checked
with feasibility LPs (scipy's HiGHS) and the smallest infeasible combination
is named in the error's ``constraint_set``.

Options
-------
backend : "daqp" (default), "proxqp", "quadprog", "osqp", or another installed qpsolvers name
    daqp, proxqp and quadprog are called through their own APIs (the proxqp
    workspace is reused with ``update()`` while the dimensions do not change);
    any other name goes through ``qpsolvers.solve_problem``.
cond_threshold : float, default 1e10
    Condition number past which a task is flagged incompatible.
eq_rtol : float, default 1e-12
    Eigenvalues of ``Σx`` below ``eq_rtol · max eig`` are treated as exact
    (equality) directions.
tolerance : float or None, default None
    Stopping tolerance of the iterative backends, on the objective scaled to a
    unit largest Hessian diagonal.  None picks per backend what was measured to
    agree with the closed form: proxqp ``eps_abs = 1e-12`` (its error grows like
    ``tolerance · cond(H)``), osqp ``eps_abs = eps_rel = 1e-9`` (needed to agree
    beyond 1e-5; osqp gives up on ``cond(H) ≳ 1e8``), others 1e-10.
max_iter : int, default 20000
    Iteration cap of the iterative backends.
"""

from __future__ import annotations

import importlib
import warnings
from collections.abc import Sequence
from ctypes import c_int
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy.linalg import lapack

from ..constraints import SoftConstraint
from ..errors import (
    ConfigError,
    CovarianceError,
    InfeasibleError,
    SolverFailedError,
    SolverNotInstalledError,
    UnknownNameError,
)
from ..problem import Limits
from ..gaussian import Gaussian, augment, condition, condition_augmented, task_scale
from .base import (
    DEFAULT_COND_THRESHOLD,
    SolveResult,
    Solver,
    TaskDiagnostics,
    check_problem,
    hard_residual_tol,
    option_positive,
)

_dpotrf, _dtrtri, _dtrtrs, _dpocon, _dlange = lapack.dpotrf, lapack.dtrtri, lapack.dtrtrs, lapack.dpocon, lapack.dlange
_dpotrs = lapack.dpotrs

_C_INT = np.dtype(c_int)  # daqp's constraint-sense type

#: The backends named in the design, with the Python module each needs.
KNOWN_BACKENDS: dict[str, str] = {"daqp": "daqp", "proxqp": "proxsuite", "quadprog": "quadprog", "osqp": "osqp"}
#: Backends called through their own API (the rest through qpsolvers).
NATIVE_BACKENDS = ("daqp", "proxqp", "quadprog")
#: Relative singular-value cut-off when compressing equality rows (of one task's own ``σ_max``).
EQ_RANK_RTOL = 1e-10
#: A direction of a task's equality rows that keeps less than this fraction of its singular value
#: once the rows of the tasks above are projected out is dropped (as ``strict``/``hqp`` drop it).
EQ_PROJECTION_RTOL = 1e-6
#: Stopping tolerances of the iterative backends when the option ``tolerance`` is None (``qp`` and ``hqp``).
DEFAULT_TOLERANCE: dict[str, float] = {"proxqp": 1e-12, "osqp": 1e-9}
#: Relative size (to ``1 + |q̈|∞``) of the Newton step ``Σ (H q̈ + f)`` above which a QP solution
#: without active inequalities is not trusted and replaced by the closed form.
OPTIMALITY_RTOL = 1e-8
#: Eigenvalues of a task's ``Σx`` below this fraction of its predicted spread under the prior,
#: ``|A|_F² max diag Σq``, are exact (equality) directions: below rounding, whitening cannot resolve them.
SPREAD_RTOL = 1e-15
#: daqp's primal feasibility tolerance (its default 1e-6 leaves limits violated by up to that much).
DAQP_PRIMAL_TOL = 1e-10
#: Relative tolerance of the post-solve check of limits and equalities.
FEAS_RTOL = 1e-8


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
        """Largest violation of any constraint at ``x``, relative to the data's scale."""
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
        try:
            if rows:
                Cm = np.concatenate(rows)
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


# --------------------------------------------------------------------------- helpers shared with hqp


def spd_inverse(S: np.ndarray, what: str, hint: str) -> np.ndarray:
    """``S⁻¹ = L⁻ᵀ L⁻¹`` of a positive-definite ``S = L Lᵀ``, or :class:`CovarianceError` naming ``what``."""
    L, info = _dpotrf(S, lower=1, clean=1)
    if info != 0:
        raise CovarianceError(f"{what} is not positive definite; {hint}")
    Li, info = _dtrtri(L, lower=1)
    if info != 0:  # pragma: no cover - dpotrf succeeded
        raise CovarianceError(f"{what} is singular; {hint}")
    return Li.T @ Li


def compress_equalities(
    blocks: Sequence[tuple[np.ndarray, np.ndarray]],
) -> tuple[np.ndarray, np.ndarray, list[int]]:
    """An independent, well-conditioned set of rows for the equality blocks ``E_k x = e_k`` (priority order).

    Returns ``(E, e, dropped)``.  When the stacked rows are well conditioned
    (``σ_min/σ_max`` of the stack above ``EQ_PROJECTION_RTOL``, by LAPACK's
    estimate on the Gram matrix) they are kept as they are.  Otherwise the blocks
    are taken highest priority first, as ``strict`` takes its tasks: block ``k``
    is projected onto the null space of the rows kept so far, ``X_k = E_k (I − Q Qᵀ)``;
    the singular directions of ``X_k`` at or below ``EQ_RANK_RTOL · σ_max(E_k)``, or
    keeping less than ``EQ_PROJECTION_RTOL`` of the block's own singular value
    (nearly a combination of the rows above), are dropped, the others become
    orthonormal rows ``Q``.  ``dropped`` lists the blocks that lost a direction:
    their rows are met only as far as the blocks above allow (a contradiction is
    left as a residual, reported by the diagnostics, not an error).
    """
    from .strict import kept_directions, singular_values

    E = np.concatenate([B for B, _ in blocks]) if len(blocks) > 1 else blocks[0][0]
    e = np.concatenate([v for _, v in blocks]) if len(blocks) > 1 else blocks[0][1]
    Gram = E @ E.T
    Lg, info = _dpotrf(Gram, lower=1, clean=1)
    if info == 0:
        rc, info_c = _dpocon(Lg, _dlange("1", Gram), uplo="L")
        if info_c == 0 and rc > EQ_PROJECTION_RTOL**2:
            return E, e, []
    n = E.shape[1]
    Q = np.zeros((0, n))  # orthonormal rows kept so far
    xp = np.zeros(n)  # the minimum-norm point meeting them
    dropped: list[int] = []
    for i, (B, v) in enumerate(blocks):
        X = B - (B @ Q.T) @ Q if Q.shape[0] else B
        U, sv, Vt = np.linalg.svd(X, full_matrices=False)
        s_task = sv if not Q.shape[0] else singular_values(B)
        keep = kept_directions(sv, s_task, EQ_RANK_RTOL, EQ_PROJECTION_RTOL)
        k = int(keep.sum())
        if k < B.shape[0]:
            dropped.append(i)
        if k:
            xp = xp + Vt[:k].T @ ((U[:, :k].T @ (v - B @ xp)) / sv[:k])
            Q = np.concatenate([Q, Vt[:k]])
    return np.ascontiguousarray(Q), Q @ xp, dropped


def _lp_feasible(n: int, lb: np.ndarray | None, ub: np.ndarray | None, E: np.ndarray | None, e: np.ndarray | None,
                 G: np.ndarray | None, h: np.ndarray | None) -> bool:
    from scipy.optimize import linprog

    lo = np.full(n, -np.inf) if lb is None else lb
    hi = np.full(n, np.inf) if ub is None else ub
    bounds = [(None if not np.isfinite(a) else a, None if not np.isfinite(b) else b) for a, b in zip(lo, hi)]
    res = linprog(np.zeros(n), A_ub=G, b_ub=h, A_eq=E, b_eq=e, bounds=bounds, method="highs")
    return res.status != 2


def diagnose_infeasible(
    n: int,
    limits: Limits,
    E: np.ndarray | None,
    e: np.ndarray | None,
    eq_label: str,
    solver: str,
    backend: str,
    status: str,
) -> Exception:
    """After a failed solve: the smallest infeasible combination of constraint sets, as an exception.

    Checks the subsets of {bounds, equalities, inequalities} with feasibility
    LPs, singletons first.  Returns an :class:`InfeasibleError` naming the
    first infeasible combination, or a :class:`SolverFailedError` when every
    combination is feasible (the backend failed for another reason).
    """
    from itertools import combinations

    sets: dict[str, dict[str, Any]] = {}
    if limits.lb is not None or limits.ub is not None:
        sets["bounds"] = {"lb": limits.lb, "ub": limits.ub}
    if E is not None and E.shape[0]:
        sets[eq_label] = {"E": E, "e": e}
    if limits.G is not None:
        sets["inequalities"] = {"G": limits.G, "h": limits.h}
    names = list(sets)
    for k in range(1, len(names) + 1):
        for combo in combinations(names, k):
            kw: dict[str, Any] = {"lb": None, "ub": None, "E": None, "e": None, "G": None, "h": None}
            for c in combo:
                kw.update(sets[c])
            if not _lp_feasible(n, **kw):
                label = " + ".join(combo)
                what = f"the {combo[0]}" if k == 1 else "the " + ", ".join(combo[:-1]) + f" and {combo[-1]} together"
                return InfeasibleError(
                    f"solver {solver!r}: the QP is infeasible: {what} cannot be met "
                    f"(backend {backend!r} said {status!r}; checked by a feasibility LP)",
                    label,
                )
    return SolverFailedError(
        f"solver {solver!r}: backend {backend!r} found no solution ({status}) although every constraint set "
        f"({', '.join(names) or 'none'}) is feasible; try another backend or loosen the tolerances"
    )


def eq_label_for(names: Sequence[str]) -> str:
    """The constraint-set label of the equality rows contributed by the tasks ``names``."""
    return f"equalities (hard tasks {', '.join(names)})"


# --------------------------------------------------------------------------- the backend


class QPSolver(Solver):
    """Eq. 13 as one QP: every task a quadratic cost weighted by ``Σx⁻¹``, hard tasks as equalities, plus limits."""

    name = "qp"
    options = {
        "backend": "daqp",
        "cond_threshold": DEFAULT_COND_THRESHOLD,
        "eq_rtol": 1e-12,
        "tolerance": None,
        "max_iter": 20000,
    }

    def _check_options(self) -> None:
        super()._check_options()
        cfg = self.config
        check_backend(self.name, cfg["backend"])
        option_positive(self.name, "eq_rtol", cfg["eq_rtol"])
        self._backend = qp_backend(self.name, cfg)

    def solve(
        self,
        prior: Gaussian,
        constraints: Sequence[SoftConstraint],
        lb: ArrayLike | None = None,
        ub: ArrayLike | None = None,
        G: ArrayLike | None = None,
        h: ArrayLike | None = None,
        **per_step: Any,
    ) -> SolveResult:
        """Solve Eq. 13 subject to ``lb ≤ q̈ ≤ ub`` and ``G q̈ ≤ h`` (each optional).

        Raises :class:`InfeasibleError` (with ``constraint_set``) when no q̈
        meets the limits and the hard tasks, :class:`CovarianceError` for a
        singular prior covariance.
        """
        if per_step:
            raise ConfigError(
                f"solver 'qp' takes only lb, ub, G, h per step, got {', '.join(sorted(per_step))}"
            )
        n = check_problem(prior, constraints)
        limits = Limits.checked(n, lb, ub, G, h)
        cfg = self.config
        eq_rtol = float(cfg["eq_rtol"])

        # Eq. 13: H = Σq⁻¹ + Σ_i A_iᵀ Σx_i⁻¹ A_i,  f = −Σq⁻¹ μ_q − Σ_i A_iᵀ Σx_i⁻¹ b_i
        H = spd_inverse(
            prior.cov, "qp: the prior covariance Σq",
            "Eq. 13 needs Σq⁻¹ — use the 'bayes' or 'strict' backend for a singular prior",
        )
        f = -(H @ prior.mean)
        eq_blocks: list[tuple[np.ndarray, np.ndarray]] = []
        eq_names: list[str] = []
        eq_task: list[int] = []  # index of the constraint each equality block comes from
        soft: list[np.ndarray] = []  # whitened [Ā | b̄] blocks
        prior_scale = float(prior.cov.diagonal().max(initial=0.0))
        for i, c in enumerate(constraints):
            if c.rows == 0:
                continue
            if c.hard:
                eq_blocks.append((c.A, c.b))
                eq_names.append(c.name)
                eq_task.append(i)
                continue
            T, Ae, be = _whiten(c, eq_rtol, prior_scale)
            if T is not None:
                soft.append(T)
            if Ae is not None:
                eq_blocks.append((Ae, be))
                eq_names.append(f"{c.name} (exact directions)")
                eq_task.append(i)
        if soft:
            # Σ_i [Ā_i | b̄_i]ᵀ [Ā_i | b̄_i] in one product: Σ ĀᵀĀ and Σ Āᵀb̄
            T = np.concatenate(soft) if len(soft) > 1 else soft[0]
            TT = T.T @ T
            H += TT[:n, :n]
            f -= TT[:n, n]
        E = e = None
        eq_label = eq_label_for(eq_names)
        reduced: set[int] = set()  # constraints whose equality rows were (partly) dropped
        if eq_blocks:
            E, e, dropped = compress_equalities(eq_blocks)
            reduced = {eq_task[j] for j in dropped}
        H = 0.5 * (H + H.T)
        # scale the objective to a unit largest Hessian diagonal: the iterative backends'
        # absolute tolerances then act as relative ones (the minimizer is unchanged)
        w = 1.0 / float(np.max(np.diagonal(H)))
        data = QPData(H * w, f * w, E, e, limits.G, None, limits.h, limits.lb, limits.ub)
        x, status = self._backend.solve(data)
        failed = x is None or not np.isfinite(x).all() or data.violation(x) > FEAS_RTOL
        if failed:
            if x is not None and np.isfinite(x).all():
                status = f"{status}, but constraints violated by {data.violation(x):.3g}"
            if not limits.empty:
                raise diagnose_infeasible(n, limits, E, e, eq_label, self.name, cfg["backend"], status)
            # no limits: the equalities are consistent by construction, so the closed form is the optimum
            from .bayes import cascade

            x = cascade(prior.mean, prior.cov, constraints, "posterior", np.inf, 1e-12, self.name).mean

        # The covariance of the unconstrained posterior: H⁻¹ (the Hessian of Eq. 13 is the
        # posterior precision); with equality rows, single-step conditioning on all tasks.
        cov = None
        if E is None:
            try:
                cov = spd_inverse(H, "qp: the Hessian of Eq. 13", "")
            except CovarianceError:  # numerically singular: fall back to the conditioning formula
                cov = None
        if cov is None:
            cov = _stacked_posterior_cov(prior, constraints)
        info: dict[str, Any] = {"backend": cfg["backend"], "status": status}
        if failed:
            info["fallback"] = "closed_form"
            info["status"] = f"{status}: no solution from the backend, closed form used (no limits)"
        else:
            x = self._verified(x, H, f, E, cov, limits, info, prior, constraints)
        thr = cfg["cond_threshold"]
        cons = tuple(constraints)
        mean_prior, cov_prior = prior.mean, prior.cov

        def diagnostics() -> list[TaskDiagnostics]:
            X = augment(mean_prior, cov_prior)
            out = []
            for i, c in enumerate(cons):
                # the floor of the bayes cascade: a pivot below 1e-12 × the task's prior scale is singular
                floor = 1e-12 * task_scale(c.A, c.cov, prior_scale)
                step = condition_augmented(X, c.A, c.b, c.cov, False, 1e-12, floor)
                res = float(np.linalg.norm(c.A @ x - c.b))
                bad = step.singular or not (step.condition_number <= thr) or i in reduced
                if c.hard and res > hard_residual_tol(c, x):
                    bad = True
                out.append(TaskDiagnostics(c.name, step.condition_number, bool(bad), res, c.hard))
            return out

        info["active_limits"] = _active_count(limits, x)
        return SolveResult(x, cov, diagnostics, self.name, info)

    def _verified(
        self,
        x: np.ndarray,
        H: np.ndarray,
        f: np.ndarray,
        E: np.ndarray | None,
        cov: np.ndarray,
        limits: Limits,
        info: dict[str, Any],
        prior: Gaussian,
        constraints: Sequence[SoftConstraint],
    ) -> np.ndarray:
        """Check that the backend's ``x`` is optimal, not only feasible; return the point to use.

        A backend may drop a direction of an ill-conditioned ``H`` (daqp below its
        ``zero_tol``) or stop early (proxqp) and still report "optimal".  The
        gradient ``g = H x + f`` is tiny along such a direction, so it is
        measured by the Newton step it implies.  Without active inequalities:
        ``δ = Σ g`` with ``Σ`` the posterior covariance (``H⁻¹`` restricted to the
        null space of the equalities), ``x − δ`` the optimum to ``eps · cond(H)``;
        when ``|δ|∞ > OPTIMALITY_RTOL (1 + |x|∞)`` the closed form — the single-step
        conditioning of ``bayes`` with ``covariance="posterior"``, which works
        with ``Σx + A Σq Aᵀ`` instead of the ill-conditioned ``H`` — is returned
        with ``info["fallback"] = "closed_form"``, or
        :class:`SolverFailedError` raised if it breaks a limit.  With active
        inequalities: the Newton step on the null space of the equalities and
        active limits, and the signs of their multipliers (when unique), or
        :class:`SolverFailedError`.
        """
        xmax = 1.0 + float(np.abs(x).max(initial=0.0))
        backend = self.config["backend"]
        # the limits active at x (as _active_count counts them)
        tol = 1e-7 * xmax
        at_lb = None if limits.lb is None else x - limits.lb <= tol
        at_ub = None if limits.ub is None else limits.ub - x <= tol
        G_active = limits.G is not None and bool(
            (limits.h - limits.G @ x <= tol * (1.0 + float(np.abs(limits.h).max(initial=0.0)))).any()
        )
        if not (G_active or (at_lb is not None and at_lb.any()) or (at_ub is not None and at_ub.any())):
            delta = cov @ (H @ x + f)
            err = float(np.abs(delta).max(initial=0.0))
            info["optimality_step"] = err
            if err <= OPTIMALITY_RTOL * xmax:
                return x
            from .bayes import cascade

            xc = cascade(prior.mean, prior.cov, constraints, "posterior", np.inf, 1e-12, "qp").mean
            if limits.violation(xc) > FEAS_RTOL * (1.0 + float(np.abs(xc).max(initial=0.0))):
                raise SolverFailedError(
                    f"solver 'qp': backend {backend!r} reported {info['status']!r} but its point is not optimal "
                    f"(Newton step {err:.3g}), and the closed-form optimum breaks a limit; try another backend"
                )
            info["fallback"] = "closed_form"
            info["status"] = f"{info['status']}, not optimal (Newton step {err:.3g}): closed form used"
            return xc
        g = H @ x + f
        noise_eps = 100.0 * np.finfo(float).eps
        gscale = float(np.abs(g).max(initial=0.0)) + float(np.abs(f).max(initial=0.0)) + 1.0
        if E is None and not G_active:
            # only bounds active: the reduced problem is H on the free joints (no SVD needed)
            at_lb = np.zeros(x.shape, bool) if at_lb is None else at_lb
            at_ub = np.zeros(x.shape, bool) if at_ub is None else at_ub
            free = ~(at_lb | at_ub)
            err, kappa = 0.0, 1.0
            if free.any():
                Hf = H[free][:, free]
                Lf, inf_ = _dpotrf(Hf, lower=1, clean=1)
                if inf_ == 0:
                    step, _ = _dpotrs(Lf, g[free], lower=1)
                    err = float(np.abs(step).max(initial=0.0))
                    if err > OPTIMALITY_RTOL * xmax:  # the rounding allowance, only when needed
                        rc, inf_c = _dpocon(Lf, _dlange("1", Hf), uplo="L")
                        kappa = 1.0 / rc if inf_c == 0 and rc > 0 else np.inf
            info["optimality_step"] = err
            _check_stationary(backend, info["status"], err, kappa, (OPTIMALITY_RTOL + noise_eps * kappa) * xmax)
            # multipliers: x_i ≤ ub_i active: λ = −g_i ≥ 0; x_i ≥ lb_i: λ = g_i ≥ 0 (both: an equality)
            lam = np.concatenate([g[at_lb & ~at_ub], -g[at_ub & ~at_lb]])
            _check_multipliers(backend, info["status"], lam, gscale, "bound")
            return x
        # active inequalities (general): KKT on the null space of the equalities and active limits
        active = _active_rows(limits, x)
        A_all = E if active is None else (active if E is None else np.concatenate([E, active]))
        U, sv, Vt = np.linalg.svd(A_all, full_matrices=True)
        rank = int((sv > 1e-10 * max(float(sv[0]) if sv.size else 0.0, np.finfo(float).tiny)).sum())
        Z = Vt[rank:].T
        err = 0.0
        kappa = 1.0
        if Z.shape[1]:
            Hr = Z.T @ H @ Z
            w, V = np.linalg.eigh(0.5 * (Hr + Hr.T))
            if w[0] > 0:
                kappa = float(w[-1] / w[0])
                delta = Z @ (V @ ((V.T @ (Z.T @ g)) / w))
                err = float(np.abs(delta).max(initial=0.0))
        info["optimality_step"] = err
        _check_stationary(backend, info["status"], err, kappa, (OPTIMALITY_RTOL + noise_eps * kappa) * xmax)
        if rank == A_all.shape[0]:  # unique multipliers: the active limits must push, not pull
            # KKT: g + A_allᵀ μ = 0  ⇒  μ = −(A_allᵀ)⁺ g, with (A_allᵀ)⁺ = U S⁻¹ Vᵀ
            mu = -(U[:, :rank] @ ((Vt[:rank] @ g) / sv[:rank]))
            _check_multipliers(backend, info["status"], mu[0 if E is None else E.shape[0]:], gscale, "limit")
        return x


def _check_stationary(backend: str, status: str, err: float, kappa: float, tol: float) -> None:
    """:class:`SolverFailedError` when the Newton step ``err`` on the active set exceeds ``tol``."""
    if err > tol:
        raise SolverFailedError(
            f"solver 'qp': backend {backend!r} reported {status!r} but its point is not optimal on its "
            f"active set: the KKT stationarity (Newton) step is {err:.3g} (reduced Hessian condition "
            f"{kappa:.3g}); try another backend"
        )


def _check_multipliers(backend: str, status: str, lam: np.ndarray, gscale: float, what: str) -> None:
    """:class:`SolverFailedError` when an active ``what`` (bound, limit) pulls: a multiplier below ``−1e-6 gscale``."""
    if lam.size and float(lam.min()) < -1e-6 * gscale:
        raise SolverFailedError(
            f"solver 'qp': backend {backend!r} reported {status!r} but its point is not optimal: "
            f"an active {what} has multiplier {float(lam.min()):.3g} < 0 (releasing it lowers the cost); "
            "try another backend"
        )


def _whiten(
    c: SoftConstraint, eq_rtol: float, prior_scale: float = 0.0
) -> tuple[np.ndarray | None, np.ndarray | None, np.ndarray | None]:
    """``([Ā | b̄], Aₑ, bₑ)``: ``ĀᵀĀ = Aᵀ Σx⁺ A`` on the soft directions of ``Σx``, ``Aₑ q̈ = bₑ`` on its exact ones.

    Cholesky ``Σx = L Lᵀ`` gives ``[Ā | b̄] = L⁻¹ [A | b]``; when ``Σx`` is
    singular, or LAPACK's estimate of its reciprocal condition number is below
    ``eq_rtol`` (the Cholesky factor of a nearly singular matrix need not show
    it on its diagonal), the eigen-decomposition splits it.  Exact directions
    are those with ``w ≤ eq_rtol · max w`` or ``w ≤ SPREAD_RTOL · s``, ``s = |A|_F² max diag Σq``
    the task's predicted spread under the prior (``prior_scale = max diag Σq``):
    a 1-row task with ``Σx = 1e-20`` is an equality, not a 1e20 weight.  (Larger
    ``Σx``, e.g. 1e-9 against a spread of 1e3, stays soft: making it exact would
    move the optimum by ~1e-6 relative.  The ill-conditioned ``H`` such a task
    gives is caught by the optimality check of :meth:`QPSolver._verified`.)
    """
    S = c.cov
    m, n = c.A.shape
    spread = float(np.vdot(c.A, c.A)) * prior_scale
    L, info = _dpotrf(S, lower=1, clean=1)
    if info == 0:
        norm1 = _dlange("1", S)
        rc, info_c = _dpocon(L, norm1, uplo="L")
        # rc · |S|₁ estimates λ_min(S) (within a factor m)
        if info_c == 0 and rc > eq_rtol and rc * norm1 > SPREAD_RTOL * spread:
            Ab = np.empty((m, n + 1))
            Ab[:, :n] = c.A
            Ab[:, n] = c.b
            Ab, _ = _dtrtrs(L, Ab, lower=1)
            return Ab, None, None
    w, V = np.linalg.eigh(S)
    wmax = float(w[-1])
    soft = (w > eq_rtol * wmax) & (w > SPREAD_RTOL * spread)
    Vs, Ve = V[:, soft], V[:, ~soft]
    Ab = None
    if Vs.shape[1]:
        Ab = np.empty((Vs.shape[1], n + 1))
        r = 1.0 / np.sqrt(w[soft])
        Ab[:, :n] = (Vs.T @ c.A) * r[:, None]
        Ab[:, n] = (Vs.T @ c.b) * r
    Ae = Ve.T @ c.A if Ve.shape[1] else None
    be = Ve.T @ c.b if Ve.shape[1] else None
    return Ab, Ae, be


def _stacked_posterior_cov(prior: Gaussian, constraints: Sequence[SoftConstraint]) -> np.ndarray:
    """Posterior covariance of conditioning the prior on all tasks at once (:func:`wbc.gaussian.condition`)."""
    if not constraints:
        return prior.cov.copy()
    if len(constraints) == 1:
        c = constraints[0]
        return condition(prior.mean, prior.cov, c.A, c.b, c.cov, "posterior")[1]
    A = np.concatenate([c.A for c in constraints])
    b = np.concatenate([c.b for c in constraints])
    m = A.shape[0]
    Sx = np.zeros((m, m))
    i = 0
    for c in constraints:
        Sx[i : i + c.rows, i : i + c.rows] = c.cov
        i += c.rows
    return condition(prior.mean, prior.cov, A, b, Sx, "posterior")[1]


def _active_rows(limits: Limits, x: np.ndarray, rtol: float = 1e-7) -> np.ndarray | None:
    """The outward normals ``a`` (``aᵀ q̈ ≤ d``) of the limits active at ``x`` (as :func:`_active_count`), or None."""
    rows: list[np.ndarray] = []
    n = x.shape[0]
    tol = rtol * (1.0 + float(np.abs(x).max(initial=0.0)))
    eye = None
    if limits.lb is not None and (x - limits.lb <= tol).any():
        eye = np.eye(n)
        rows.append(-eye[x - limits.lb <= tol])
    if limits.ub is not None and (limits.ub - x <= tol).any():
        eye = np.eye(n) if eye is None else eye
        rows.append(eye[limits.ub - x <= tol])
    if limits.G is not None:
        act = limits.h - limits.G @ x <= tol * (1.0 + float(np.abs(limits.h).max(initial=0.0)))
        if act.any():
            rows.append(limits.G[act])
    return np.concatenate(rows) if rows else None


def _active_count(limits: Limits, x: np.ndarray, rtol: float = 1e-7) -> int:
    """Number of limits active (within a relative ``rtol``) at ``x``."""
    k = 0
    tol = rtol * (1.0 + float(np.abs(x).max(initial=0.0)))
    if limits.lb is not None:
        k += int(np.sum(x - limits.lb <= tol))
    if limits.ub is not None:
        k += int(np.sum(limits.ub - x <= tol))
    if limits.G is not None:
        k += int(np.sum(limits.h - limits.G @ x <= tol * (1.0 + float(np.abs(limits.h).max(initial=0.0)))))
    return k
