"""The compiled kernels: which were built and which are in use.

Three C extensions stand in for numpy code on the control step's path (plain C over the buffer protocol,
built at install time where a C compiler is present; ``setup.py``):

* ``wbc._cascade`` — the Bayesian cascade of Eq. 7–9 (:mod:`wbc.solvers.cascade`; the same steps, its
  sums in another order: equal to rounding);
* ``wbc._limits`` — the joint limits on q̈ (:meth:`wbc.joint_limits.JointLimits.limits`), the
  feasibility test of :meth:`wbc.problem.Limits.satisfied_by`, the QP rows of
  :func:`wbc.solvers.qp_backends.limits_qp`, ``QPData.violation`` and
  :func:`wbc.solvers.optimality.active_count` (the same element-wise operations: equal bit for bit);
* ``wbc._plan`` — the plan's gather of the frames' rows, its PD laws and the posture prior's mean
  (:meth:`wbc.plan.Plan.terms`; the same element-wise operations: equal bit for bit).

``WBC_KERNEL=numpy`` in the environment turns all three off for a whole program (the numpy path of every one
of them still works without a compiler).
"""

from __future__ import annotations

import importlib
import os
from types import ModuleType

__all__ = ["LIMITS", "PLAN", "load"]


def load(name: str) -> ModuleType | None:
    """The compiled module ``wbc.<name>`` if it was built and ``WBC_KERNEL=numpy`` is not set, else None."""
    if os.environ.get("WBC_KERNEL") == "numpy":
        return None
    try:
        return importlib.import_module(f"wbc.{name}")
    except ImportError:
        return None


#: ``wbc._limits`` (None: not built, or ``WBC_KERNEL=numpy``).
LIMITS = load("_limits")
#: ``wbc._plan`` (None: not built, or ``WBC_KERNEL=numpy``).
PLAN = load("_plan")
