"""Rule P1 as the experiments apply it (``comparisons.experiments.promp_choice``): the branches of the rule."""

from __future__ import annotations

import numpy as np
import pytest

from comparisons.experiments import promp_choice as pc
from comparisons.experiments.protocol import choose_promp_settings, p1_grid
from wbc.errors import ConfigError

FIXED = {"n_basis": 15, "shrinkage": 0.5, "shrinkage_target": "diagonal"}
NONE = {"n_basis": None, "shrinkage": None, "shrinkage_target": None}
GRID = {"n_basis": (3, 8), "shrinkage": (0.0, 0.5), "targets": ("diagonal", "blocks")}


def _demos(n: int, seed: int = 0) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Two-dimensional sine movements with a random amplitude and phase per demonstration."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, 60)
    ys = [np.stack([(1 + 0.2 * rng.standard_normal()) * np.sin(2 * np.pi * t + 0.3 * rng.standard_normal()),
                    0.5 * t + 0.05 * rng.standard_normal()], axis=1) for _ in range(n)]
    return [t] * n, ys


def test_the_protocol_branch_is_choose_promp_settings_over_the_restricted_grid():
    """The record's choice and score are exactly what ``choose_promp_settings`` gives on the same candidates."""
    t, y = _demos(6)
    rec = pc.choose(t, y, protocol="protocol", given=NONE, fixed=FIXED, grid=GRID)
    cands = p1_grid(GRID["n_basis"], GRID["shrinkage"], GRID["targets"])
    sel = choose_promp_settings(t, y, cands)
    assert rec["setting"] == sel.best
    assert rec["held_out_nats"] == pytest.approx(next(m for c, m, _ in sel.scores if c == sel.best))
    assert rec["rule"] == f"P1, leave-one-out over {len(cands)} candidates" and rec["demos"] == 6


def test_a_given_field_holds_that_choice_and_p1_chooses_the_rest():
    t, y = _demos(5)
    rec = pc.choose(t, y, protocol="protocol", given={**NONE, "n_basis": 8}, fixed=FIXED, grid=GRID)
    assert rec["setting"]["n_basis"] == 8 and rec["rule"].endswith("over 3 candidates")
    # a target given keeps ρ = 0 in the grid (the same model whatever the target)
    assert pc.candidates({**NONE, "shrinkage_target": "blocks"}, GRID) == [
        {"n_basis": n, "shrinkage": r, "shrinkage_target": "blocks"} for n in (3, 8) for r in (0.0, 0.5)]
    all_given = {"n_basis": 8, "shrinkage": 0.5, "shrinkage_target": "blocks"}
    rec = pc.choose(t, y, protocol="protocol", given=all_given, fixed=FIXED, grid=GRID)
    assert rec == {"setting": all_given, "rule": "set in [experiment]", "held_out_nats": None, "demos": 5}


def test_fixed_gives_the_old_values_unless_a_field_is_given():
    t, y = _demos(2)
    rec = pc.choose(t, y, protocol="fixed", given=NONE, fixed=FIXED)
    assert rec["setting"] == FIXED and rec["held_out_nats"] is None
    rec = pc.choose(t, y, protocol="fixed", given={**NONE, "shrinkage": 0.0}, fixed=FIXED)
    assert rec["setting"] == {**FIXED, "shrinkage": 0.0}


def test_below_three_demonstrations_the_validation_choice_is_used_and_without_one_it_is_refused():
    tv, yv = _demos(10, seed=1)
    val = pc.choose(tv, yv, protocol="protocol", given=NONE, fixed=FIXED, grid=GRID)
    t, y = _demos(2)
    rec = pc.choose(t, y, protocol="protocol", given=NONE, fixed=FIXED, grid=GRID, fallback=val)
    assert rec["setting"] == val["setting"] and rec["demos"] == 2 and "validation set (10" in rec["rule"]
    with pytest.raises(ConfigError, match="cannot cross-validate hip from 2"):
        pc.choose(t, y, protocol="protocol", given=NONE, fixed=FIXED, grid=GRID, name="hip")
    with pytest.raises(ConfigError, match="protocol must be one of"):
        pc.choose(t, y, protocol="p1", given=NONE, fixed=FIXED)


def test_tally_counts_the_settings_chosen_over_many_fits():
    recs = [{"setting": FIXED, "held_out_nats": 1.0, "rule": "a", "demos": 3},
            {"setting": FIXED, "held_out_nats": 3.0, "rule": "a", "demos": 3},
            {"setting": {**FIXED, "n_basis": 5}, "held_out_nats": None, "rule": "b", "demos": 1}]
    t = pc.tally(recs)
    assert t == {"settings": {"15, 0.5, diagonal": 2, "5, 0.5, diagonal": 1}, "fits": 3, "held_out_nats": 2.0,
                 "rules": ["a", "b"]}
