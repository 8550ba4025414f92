"""External peer backends, registered with :func:`wbc.make_solver` where a run needs them.

``placo`` (:mod:`comparisons.placo_peer`, Eq. 13 in placo's QP layer) is
registered by :func:`register_peers`, which the command line and the runner
call before they read a solver name; importing :mod:`comparisons` registers
nothing.
"""

from __future__ import annotations

from wbc.solvers import SOLVERS, register

#: name → (module, class) of every peer backend.
PEERS: dict[str, tuple[str, str]] = {"placo": ("comparisons.placo_peer", "PlacoSolver")}


def register_peers() -> None:
    """Register every peer of :data:`PEERS` that is not registered yet (idempotent)."""
    for name, (module, cls) in PEERS.items():
        if name not in SOLVERS:
            register(name, module, cls)
