"""comparisons: the paper's experiments (Sec. V), demonstration generators, reports, benchmarks, the CLI.

The external peer backend ``placo`` is registered with :func:`wbc.make_solver`
by :func:`comparisons.peers.register_peers` (the command line and the runner
call it), not by importing this package.
"""
