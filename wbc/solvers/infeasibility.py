"""Which constraint set made a QP infeasible: feasibility LPs on the subsets of {bounds, equalities, inequalities}.

Users of QP-based controllers ask which hard constraint made the problem
infeasible; after a failed solve :func:`diagnose_infeasible` checks the
subsets with scipy's HiGHS, singletons first, and names the smallest
infeasible combination in :class:`~wbc.errors.InfeasibleError`'s
``constraint_set`` — or raises :class:`~wbc.errors.SolverFailedError` when
every set is feasible and the backend failed for another reason.
"""

from __future__ import annotations

from collections.abc import Sequence
from itertools import combinations
from typing import Any

import numpy as np
from scipy.optimize import linprog

from ..errors import InfeasibleError, SolverFailedError
from ..problem import Limits


def _lp_feasible(n: int, lb: np.ndarray | None, ub: np.ndarray | None, E: np.ndarray | None, e: np.ndarray | None,
                 G: np.ndarray | None, h: np.ndarray | None) -> bool:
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


#: How much further than the LP's vertex a bound that gives way is moved (relative to ``1 + |q̈|``).
#: Set after a measurement: with no margin, hqp's daqp reported the widened limits (a vertex) infeasible
#: in tests/test_controller.py's too-fast joint; 1e-6 was the first value tried and works on every backend.
WIDEN_MARGIN = 1e-6


def widen_bounds(limits: Limits) -> tuple[Limits, float] | None:
    """When the bounds and the inequalities cannot hold together: the inequalities win, the bounds give way.

    For :class:`wbc.joint_limits.JointLimits` the inequalities are the torque limits (what the
    actuators can do) and the bounds the velocity and position dampers (what the state asks over the
    next period): a joint moving fast towards a limit may be unable to brake within one period under
    its effort limit, and then braking as hard as the efforts allow is the answer.  The bounds are
    widened by the least total amount (L1, so the fewest joints give way): the LP
    ``min Σ (d⁻ + d⁺)`` s.t. ``G q̈ ≤ h``, ``lb − d⁻ ≤ q̈ ≤ ub + d⁺``, ``d ≥ 0`` (scipy's HiGHS).
    Returns the widened limits and the largest widening (rad/s²), or None when the inequalities
    alone are infeasible.
    """
    if limits.G is None or (limits.lb is None and limits.ub is None):
        return None
    n = limits.G.shape[1]
    lb = np.full(n, -np.inf) if limits.lb is None else limits.lb
    ub = np.full(n, np.inf) if limits.ub is None else limits.ub
    eye, zero = np.eye(n), np.zeros((n, n))
    # variables [q̈, d⁻, d⁺]; rows: G q̈ ≤ h; −q̈ − d⁻ ≤ −lb; q̈ − d⁺ ≤ ub (infinite bounds dropped)
    gz = np.zeros((limits.G.shape[0], n))
    rows = [np.hstack([limits.G, gz, gz])]
    rhs = [limits.h]
    fl, fu = np.isfinite(lb), np.isfinite(ub)
    if fl.any():
        rows.append(np.hstack([-eye, -eye, zero])[fl])
        rhs.append(-lb[fl])
    if fu.any():
        rows.append(np.hstack([eye, zero, -eye])[fu])
        rhs.append(ub[fu])
    c = np.concatenate([np.zeros(n), np.ones(2 * n)])
    bounds = [(None, None)] * n + [(0, None)] * (2 * n)
    res = linprog(c, A_ub=np.concatenate(rows), b_ub=np.concatenate(rhs), bounds=bounds, method="highs")
    if res.status != 0:
        return None
    x = res.x[:n]
    # the joints that give way get WIDEN_MARGIN more (relative), so that the feasible set has an interior
    # for the QP solvers instead of the LP's vertex
    margin = WIDEN_MARGIN * (1.0 + np.abs(x))
    new_lb = None if limits.lb is None else np.where(x < limits.lb, x - margin, limits.lb)
    new_ub = None if limits.ub is None else np.where(x > limits.ub, x + margin, limits.ub)
    widening = float(res.x[n:].max(initial=0.0))
    return Limits.from_validated(n, new_lb, new_ub, limits.G, limits.h), widening
