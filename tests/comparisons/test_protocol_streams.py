"""The validation stream of docs/protocol.md is disjoint from the test draws, and a P2 record is checked."""

from __future__ import annotations

import numpy as np
import pytest

from comparisons import seeds
from comparisons.experiments.protocol import (VALIDATION, p2_choice, protocol_lines, validation_demo_seed,
                                              validation_sequence)
from comparisons.runner import trial_seeds


def test_the_validation_stream_is_disjoint_from_trial_seeds_and_seed_branches():
    base = 0
    val = {int(validation_sequence(base, k).generate_state(1)[0]) for k in range(5)}
    val |= {validation_demo_seed(base, k) for k in range(5)}
    test = set(trial_seeds(base, 50)) | set(seeds.demo_seeds(base, 10, first=7)[1:])
    test |= {s for k in range(1, 5) for s in seeds.group_trial_seeds(base, k, 10)}
    assert not (val & test) and len(val) == 10
    assert VALIDATION != seeds.SEEDS_BRANCH
    # deterministic, and per demonstration seed
    assert validation_demo_seed(3, 1) == validation_demo_seed(3, 1) != validation_demo_seed(3, 2)
    with pytest.raises(ValueError, match="k must be >= 0"):
        validation_sequence(0, -1)


def test_a_p2_record_names_a_chosen_value_outside_its_grid_and_a_score_count_mismatch():
    c = p2_choice("lambda", [0.1, 1.0], [{"avoid": 1.0, "err_cm": 2.0}, 0.5], 1.0, "best rate", "5 goals")
    assert c["chosen"] == 1.0 and "| lambda | 1.0 |" in protocol_lines([c])[2]
    with pytest.raises(ValueError, match="not in the grid"):
        p2_choice("lambda", [0.1, 1.0], [1, 2], 3.0, "r", "d")
    with pytest.raises(ValueError, match="2 scores for 3 candidates"):
        p2_choice("lambda", [0.1, 1.0, 10.0], [1, 2], 1.0, "r", "d")
    np.testing.assert_equal(len(protocol_lines([c, c])), 4)


def test_every_experiment_under_the_protocol_spells_its_modes_alike():
    """``[experiment] protocol = "fixed"`` and the default ``"protocol"`` mean the same in every experiment."""
    import typing

    from comparisons import registry

    seen = []
    for name in registry.EXPERIMENTS:
        s = registry.get(name).settings(smoke=True)
        if hasattr(s, "protocol"):
            seen.append(name)
            assert s.protocol == "protocol", name
            hints = typing.get_type_hints(type(s))
            assert set(typing.get_args(hints["protocol"])) == {"protocol", "fixed"}, name
            s.replace({"protocol": "fixed"})
    assert {"library-adaptation", "tracking", "expert", "data-efficiency", "robustness"} <= set(seen)
