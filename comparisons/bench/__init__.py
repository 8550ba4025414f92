"""The benchmarks of ``wbc bench``, beside the command line that runs them.

One timer for all (:mod:`.timer`: the median µs of one call) and one module
per subject: :mod:`.solvers` (every backend against plain numpy),
:mod:`.promp` (fit, condition, one control step; against movement-primitives),
:mod:`.plants` (robot models and plants), :mod:`.control` (one full control
step per robot and backend, against placo; the 1 kHz loop's speed).  Each
module's ``main(json_path, quick)`` prints its table and writes its figures.
"""

from __future__ import annotations

from importlib import import_module
from pathlib import Path
from typing import Any

#: ``wbc bench WHAT`` → the module whose ``main`` runs it.
BENCHES = {"solvers": "comparisons.bench.solvers", "promp": "comparisons.bench.promp",
           "robots": "comparisons.bench.plants", "control": "comparisons.bench.control"}


def run(what: str, json_path: str | Path | None = None, quick: bool = False) -> dict[str, Any]:
    """Run the benchmark ``what`` (a key of :data:`BENCHES`); its figures, also written to ``json_path``."""
    return import_module(BENCHES[what]).main(None if json_path is None else str(json_path), quick=quick)
