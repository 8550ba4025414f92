"""comparisons: the paper's experiments (Sec. V), demonstration generators, reports, the CLI.

Importing it registers the external peer backend ``placo`` (:mod:`comparisons.placo_peer`)
with :func:`wbc.make_solver`.
"""

from wbc.solvers import register as _register

_register("placo", "comparisons.placo_peer", "PlacoSolver")
