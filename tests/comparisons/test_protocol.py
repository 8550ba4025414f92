"""The evaluation protocol's rules as code (comparisons.experiments.protocol, docs/protocol.md)."""

from comparisons.experiments.protocol import P1_N_BASIS, p1_grid


def test_the_protocol_grid_lists_rule_p1s_candidates_once_each():
    """docs/protocol.md, P1: 5 basis counts × (ρ = 0 once + 4 ρ × 2 targets) = 45 settings, simple first."""
    grid = p1_grid()
    assert len(grid) == len(P1_N_BASIS) * (1 + 4 * 2) == 45
    assert len({tuple(sorted(c.items())) for c in grid}) == 45
    assert grid[0] == {"n_basis": 5, "shrinkage": 0.0, "shrinkage_target": "diagonal"}
