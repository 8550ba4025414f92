"""wbc: probabilistic prioritization of movement primitives (Paraschos et al.).

The engine: Gaussians over joint accelerations, soft constraints ``A q̈ ≈ b``,
the solver backends that combine them, ProMPs and the controller.  It knows no
robot (see :mod:`wbc.robot` for the protocol robots implement).
"""

from .constraints import SoftConstraint
from .errors import WbcError
from .gaussian import Gaussian
from .problem import Limits
from .solvers import SolveResult, TaskDiagnostics, make_solver

__all__ = ["Gaussian", "Limits", "SoftConstraint", "SolveResult", "TaskDiagnostics", "WbcError", "make_solver"]
__version__ = "0.1.0"
