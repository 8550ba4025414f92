"""The evaluation protocol's rules as code (comparisons.experiments.protocol, docs/protocol.md)."""

from comparisons.experiments.protocol import P1_N_BASIS, p1_grid


def test_the_protocol_grid_lists_rule_p1s_candidates_once_each():
    """docs/protocol.md, P1: 5 basis counts × (ρ = 0 once + 4 ρ × 2 targets) = 45 settings, simple first."""
    grid = p1_grid()
    assert len(grid) == len(P1_N_BASIS) * (1 + 4 * 2) == 45
    assert len({tuple(sorted(c.items())) for c in grid}) == 45
    assert grid[0] == {"n_basis": 5, "shrinkage": 0.0, "shrinkage_target": "diagonal"}


def _sets():
    """Two demonstration sets of a random 3-D ProMP: 6 on one time grid (leave-one-out) and 12 on their own
    grids (5-fold)."""
    import numpy as np

    from wbc.promp import GaussianBasis, ProMP

    rng = np.random.default_rng(5)
    A = rng.standard_normal((21, 21)) * 0.3
    p = ProMP(GaussianBasis(7), 3, 1.0, rng.standard_normal(21), A @ A.T + 1e-3 * np.eye(21))
    shared = [np.linspace(0.0, 1.0, 80)] * 6
    own = [np.linspace(0.0, rng.uniform(0.8, 1.5), int(rng.integers(60, 100))) for _ in range(12)]
    out = []
    for times in (shared, own):
        demos = [p.sample(1, np.linspace(0.0, 1.0, t.size), rng)[0] + 0.01 * rng.standard_normal((t.size, 3))
                 for t in times]
        out.append((times, demos))
    return out


def _subsets():
    """The candidate lists a sensitivity sweep gives rule P1 (one of its choices held), as promp_choice builds them."""
    from comparisons.experiments import promp_choice

    none = dict.fromkeys(promp_choice.KEYS)
    return [promp_choice.candidates({**none, **given}) for given in
            ({"n_basis": 10}, {"shrinkage": 0.5}, {"shrinkage_target": "blocks"}, {"n_basis": 25, "shrinkage": 0.9})]


def test_a_candidates_scores_do_not_depend_on_the_candidates_cross_validated_with_it():
    """What the memo of choose_promp_settings relies on: the scores of a candidate cross-validated within the
    full grid equal, to the bit, its scores cross-validated within any sweep's subset."""
    import numpy as np

    from wbc.promp.selection import cross_validate

    for times, demos in _sets():
        folds = None if len(demos) <= 10 else 5
        full = {json_key(c): (m, per) for c, m, per in cross_validate(times, demos, p1_grid(), folds=folds).scores}
        for cands in _subsets():
            for c, m, per in cross_validate(times, demos, cands, folds=folds).scores:
                fm, fper = full[json_key(c)]
                assert m == fm and np.array_equal(per, fper), c


def json_key(c):
    """A candidate's identity: ρ = 0 is the same setting whatever its target."""
    return (c["n_basis"], c["shrinkage"], c["shrinkage_target"] if c["shrinkage"] else None)


def test_p1_serves_a_set_asked_again_from_its_stored_scores(monkeypatch):
    """A sweep's subset of a set cross-validated before is answered from the stored scores (cross_validate is not
    called), with the Selection a fresh cross-validation of the subset gives; a changed demonstration is a new set."""
    import numpy as np
    import pytest

    from comparisons.experiments import protocol
    from wbc.promp.selection import cross_validate

    protocol._P1_SCORES.clear()
    (times, demos), _ = _sets()
    first = protocol.choose_promp_settings(times, demos)
    fresh = [cross_validate(times, demos, cands) for cands in _subsets()]

    def refuse(*args, **kwargs):
        raise AssertionError("cross-validated again")

    monkeypatch.setattr(protocol, "cross_validate", refuse)
    again = protocol.choose_promp_settings(times, demos)
    assert again.best == first.best and again.rule == first.rule
    for cands, ref in zip(_subsets(), fresh):
        sel = protocol.choose_promp_settings(times, demos, cands)
        assert (sel.best, sel.folds, sel.rule) == (ref.best, ref.folds, ref.rule)
        for (c, m, per), (rc, rm, rper) in zip(sel.scores, ref.scores):
            assert c == rc and m == rm and np.array_equal(per, rper)
    changed = [y.copy() for y in demos]
    changed[2][5, 1] += 1e-9
    with pytest.raises(AssertionError, match="cross-validated again"):
        protocol.choose_promp_settings(times, changed)
    protocol._P1_SCORES.clear()
