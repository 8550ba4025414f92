"""``qp``: the optimization view of the task combination, Eq. 13, as one QP (Sec. IV).

With the prior ``N(μ_q, Σq)`` and the tasks ``A_i q̈ ≈ b_i`` (covariance ``Σx_i``)::

    min_q̈  Σ_i (A_i q̈ − b_i)ᵀ Σx_i⁻¹ (A_i q̈ − b_i) + (q̈ − μ_q)ᵀ Σq⁻¹ (q̈ − μ_q)      (Eq. 13)
    s.t.   lb ≤ q̈ ≤ ub,   G q̈ ≤ h,   A_j q̈ = b_j for the hard tasks (Σx_j = 0)

In QP form ``min ½ q̈ᵀ H q̈ + fᵀ q̈`` with ``H = Σq⁻¹ + Σ_i A_iᵀ Σx_i⁻¹ A_i`` and
``f = −Σq⁻¹ μ_q − Σ_i A_iᵀ Σx_i⁻¹ b_i`` (half of Eq. 13).  A task whose
``Σx`` is singular but nonzero is split by the eigen-decomposition
``Σx = V diag(w) Vᵀ``: the directions with ``w ≤ eq_rtol · max w`` become
equality rows ``Vₑᵀ A q̈ = Vₑᵀ b``, the others stay soft with weight ``1/w``.
The accumulated equality rows are compressed to an independent set by SVD
(quadprog fails on dependent rows); rows that contradict each other raise
:class:`~wbc.errors.InfeasibleError` naming the hard tasks.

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
from ..gaussian import Gaussian, augment, condition, condition_augmented
from .base import (
    DEFAULT_COND_THRESHOLD,
    Limits,
    SolveResult,
    Solver,
    TaskDiagnostics,
    check_problem,
    hard_residual_tol,
    option_positive,
)

_dpotrf, _dtrtri, _dtrtrs, _dpocon, _dlange = lapack.dpotrf, lapack.dtrtri, lapack.dtrtrs, lapack.dpocon, lapack.dlange

_C_INT = np.dtype(c_int)  # daqp's constraint-sense type

#: The backends named in the design, with the Python module each needs.
KNOWN_BACKENDS: dict[str, str] = {"daqp": "daqp", "proxqp": "proxsuite", "quadprog": "quadprog", "osqp": "osqp"}
#: Backends called through their own API (the rest through qpsolvers).
NATIVE_BACKENDS = ("daqp", "proxqp", "quadprog")
#: Relative singular-value cut-off when compressing equality rows.
EQ_RANK_RTOL = 1e-10
#: Stopping tolerances of the iterative backends when the option ``tolerance`` is None.
DEFAULT_TOLERANCE: dict[str, float] = {"proxqp": 1e-12, "osqp": 1e-9}
#: daqp's primal feasibility tolerance (its default 1e-6 leaves limits violated by up to that much).
DAQP_PRIMAL_TOL = 1e-10
#: Relative tolerance of the post-solve check of limits and equalities.
FEAS_RTOL = 1e-8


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
            np.ascontiguousarray(d.H), np.ascontiguousarray(d.f), np.ascontiguousarray(A), up, lo, sense,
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
    E: np.ndarray, e: np.ndarray, label: str, scale: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """An independent set of rows with the same solutions as ``E x = e``.

    When ``E Eᵀ`` is well conditioned the rows are kept; otherwise the SVD
    ``E = U S Vᵀ`` gives the orthonormal rows ``V_kᵀ x = S_k⁻¹ U_kᵀ e`` for the
    singular values above ``EQ_RANK_RTOL · s_max``.  Rows that contradict each
    other (``e`` off the range of ``E`` beyond a relative 1e-8) raise
    :class:`InfeasibleError` with ``label`` as the constraint set.
    """
    Gram = E @ E.T
    Lg, info = _dpotrf(Gram, lower=1, clean=1)
    if info == 0:
        rc, info_c = _dpocon(Lg, _dlange("1", Gram), uplo="L")
        if info_c == 0 and rc > EQ_RANK_RTOL**2:
            return E, e
    U, s, Vt = np.linalg.svd(E, full_matrices=False)
    smax = float(s[0]) if s.size else 0.0
    keep = s > EQ_RANK_RTOL * max(smax, np.finfo(float).tiny)
    Uk = U[:, keep]
    proj = Uk.T @ e
    off = float(np.linalg.norm(e - Uk @ proj))
    if off > 1e-8 * max(1.0, float(np.linalg.norm(e)), scale):
        raise InfeasibleError(
            f"the {label} contradict each other: the right-hand side is {off:.3g} off the range of the stacked "
            f"rows (rank {int(keep.sum())} of {E.shape[0]}); no q̈ meets them all",
            label,
        )
    return np.ascontiguousarray(Vt[keep]), proj / s[keep]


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
        if cfg["tolerance"] is not None:
            option_positive(self.name, "tolerance", cfg["tolerance"])
        mi = cfg["max_iter"]
        if not (isinstance(mi, int) and not isinstance(mi, bool) and mi > 0):
            raise ConfigError(f"solver {self.name!r}: max_iter must be a positive integer, got {mi!r}")
        self._backend = QPBackend(cfg["backend"], cfg["tolerance"], mi)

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
        eq_rows: list[np.ndarray] = []
        eq_rhs: list[np.ndarray] = []
        eq_names: list[str] = []
        soft: list[np.ndarray] = []  # whitened [Ā | b̄] blocks
        for c in constraints:
            if c.rows == 0:
                continue
            if c.hard:
                eq_rows.append(c.A)
                eq_rhs.append(c.b)
                eq_names.append(c.name)
                continue
            T, Ae, be = _whiten(c, eq_rtol)
            if T is not None:
                soft.append(T)
            if Ae is not None:
                eq_rows.append(Ae)
                eq_rhs.append(be)
                eq_names.append(f"{c.name} (exact directions)")
        if soft:
            # Σ_i [Ā_i | b̄_i]ᵀ [Ā_i | b̄_i] in one product: Σ ĀᵀĀ and Σ Āᵀb̄
            T = np.concatenate(soft) if len(soft) > 1 else soft[0]
            TT = T.T @ T
            H += TT[:n, :n]
            f -= TT[:n, n]
        E = e = None
        eq_label = eq_label_for(eq_names)
        if eq_rows:
            E = np.concatenate(eq_rows) if len(eq_rows) > 1 else eq_rows[0]
            e = np.concatenate(eq_rhs) if len(eq_rhs) > 1 else eq_rhs[0]
            E, e = compress_equalities(E, e, eq_label)
        H = 0.5 * (H + H.T)
        # scale the objective to a unit largest Hessian diagonal: the iterative backends'
        # absolute tolerances then act as relative ones (the minimizer is unchanged)
        w = 1.0 / float(np.max(np.diagonal(H)))
        data = QPData(H * w, f * w, E, e, limits.G, None, limits.h, limits.lb, limits.ub)
        x, status = self._backend.solve(data)
        if x is None or not np.isfinite(x).all() or data.violation(x) > FEAS_RTOL:
            if x is not None and np.isfinite(x).all():
                status = f"{status}, but constraints violated by {data.violation(x):.3g}"
            raise diagnose_infeasible(n, limits, E, e, eq_label, self.name, cfg["backend"], status)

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
        thr = cfg["cond_threshold"]
        cons = tuple(constraints)
        mean_prior, cov_prior = prior.mean, prior.cov

        def diagnostics() -> list[TaskDiagnostics]:
            X = augment(mean_prior, cov_prior)
            out = []
            for c in cons:
                step = condition_augmented(X, c.A, c.b, c.cov, False)
                res = float(np.linalg.norm(c.A @ x - c.b))
                bad = step.singular or not (step.condition_number <= thr)
                if c.hard and res > hard_residual_tol(c, x):
                    bad = True
                out.append(TaskDiagnostics(c.name, step.condition_number, bool(bad), res, c.hard))
            return out

        info = {"backend": cfg["backend"], "status": status, "active_limits": _active_count(limits, x)}
        return SolveResult(x, cov, diagnostics, self.name, info)


def _whiten(c: SoftConstraint, eq_rtol: float) -> tuple[np.ndarray | None, np.ndarray | None, np.ndarray | None]:
    """``([Ā | b̄], Aₑ, bₑ)``: ``ĀᵀĀ = Aᵀ Σx⁺ A`` on the soft directions of ``Σx``, ``Aₑ q̈ = bₑ`` on its exact ones.

    Cholesky ``Σx = L Lᵀ`` gives ``[Ā | b̄] = L⁻¹ [A | b]``; when ``Σx`` is
    singular, or LAPACK's estimate of its reciprocal condition number is below
    ``eq_rtol`` (the Cholesky factor of a nearly singular matrix need not show
    it on its diagonal), the eigen-decomposition splits it.
    """
    S = c.cov
    m, n = c.A.shape
    L, info = _dpotrf(S, lower=1, clean=1)
    if info == 0:
        rc, info_c = _dpocon(L, _dlange("1", S), uplo="L")
        if info_c == 0 and rc > eq_rtol:
            Ab = np.empty((m, n + 1))
            Ab[:, :n] = c.A
            Ab[:, n] = c.b
            Ab, _ = _dtrtrs(L, Ab, lower=1)
            return Ab, None, None
    w, V = np.linalg.eigh(S)
    wmax = float(w[-1])
    soft = w > eq_rtol * wmax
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
