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
