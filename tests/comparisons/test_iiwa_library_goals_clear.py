"""``obstacle = "goals-clear"`` (rules O1, O1′ and O2 of docs/protocol.md): the sphere really keeps home and the
goal postures clear, it is still in the library's way, it is the first candidate of the written order, and the
avoidance demonstrations and their mean clear it."""

import numpy as np
import pytest

import robots
from comparisons.demos import iiwa_library as scen
from wbc.errors import ConfigError

OBJS = ("bottle", "peg", "button")
GC = (scen.GOALS_CLEAR_CENTER, scen.OBSTACLE_RADIUS)


@pytest.fixture(scope="module")
def robot():
    return robots.load("kuka_iiwa")


@pytest.fixture(scope="module")
def placement(robot):
    return scen.goals_clear_placement(robot)


@pytest.fixture(scope="module")
def training(robot):
    """The experiment's training demonstrations with ``obstacle = "goals-clear"``: demonstration seed 7, 10 per
    primitive, the library first and then the avoidance set, in ``_models``' order."""
    rng = np.random.default_rng(7)
    lib = {obj: scen.GOALS_CLEAR.library_demos(robot, obj, 10, rng) for obj in OBJS}
    return lib, scen.GOALS_CLEAR.avoidance_demos(robot, 10, rng)


def test_the_sphere_keeps_home_and_every_goal_posture_of_the_grid_clear(robot):
    """Every link, by the geometry (pybullet's signed distance), at home and at the 27 goal postures."""
    d = scen.clearances(robot, [scen.HOME_Q[None], *(q[None] for q in scen.goal_postures(robot))], GC)
    assert len(d) == 28 and min(d) >= scen.PLACEMENT_CLEARANCE - 1e-4, min(d)
    assert all(np.linalg.norm(g[:2] - scen.OBJECTS[o][:2]) <= scen.AREA / np.sqrt(2) + 1e-12
               for g, o in zip(scen.goal_grid(), np.repeat(list(scen.OBJECTS), 9)))
    assert len({tuple(g) for g in scen.goal_grid()}) == 27


def test_the_centre_is_the_path_point_moved_off_the_path_and_the_path_still_runs_through_it(robot):
    """The constants are the construction: ``path_point(f) + δ path_normal(f)``; the normal is a unit vector
    perpendicular to the path's tangent, in its x–z plane, with x > 0; the direct path (the end effector along
    the joint-space line) enters the sphere by ``R − δ`` = 3 cm."""
    f, delta = scen.GOALS_CLEAR_FRACTION, scen.GOALS_CLEAR_OFFSET
    n = scen.path_normal(robot, f)
    chord = scen.path_point(robot, f + 0.01) - scen.path_point(robot, f - 0.01)  # the normal's own difference
    tangent = scen.path_point(robot, f + 1e-3) - scen.path_point(robot, f - 1e-3)
    assert abs(np.linalg.norm(n) - 1) < 1e-12 and abs(n @ chord) < 1e-12 * np.linalg.norm(chord)
    assert abs(n @ tangent) < 1e-3 * np.linalg.norm(tangent)  # a finer difference: within the path's curvature
    assert n[0] > 0 and n[1] == 0
    c = scen.path_point(robot, f) + delta * n
    assert np.linalg.norm(c - scen.GOALS_CLEAR_CENTER) < 1e-4
    q_c = scen.ik(robot, scen.GOAL_REGION_CENTER, scen.HOME_Q)
    ee = np.array([robot.frame_position(scen.HOME_Q + s * (q_c - scen.HOME_Q), "ee") for s in np.linspace(0, 1, 201)])
    depth = scen.OBSTACLE_RADIUS - np.min(np.linalg.norm(ee - scen.GOALS_CLEAR_CENTER, axis=1))
    assert 0.029 < depth < 0.031, depth


def test_rule_o1_finds_nothing_on_the_path_and_o1_prime_gives_the_constants(placement):
    """The search in the written order: every candidate on the path (δ = 0) has a goal posture inside the
    sphere (docs/protocol.md's table: at f = 0.5, 6 postures, by 3.8 cm), every candidate before the chosen one
    fails a condition, and the chosen one is the module's constants."""
    cands = placement["candidates"]
    on_path = [c for c in cands if c["offset"] == 0]
    assert [c["fraction"] for c in on_path] == list(scen.PLACEMENT_FRACTIONS)
    assert all(c["goal_clearance"] < 0 and c["inside"] > 0 for c in on_path)
    assert on_path[0]["inside"] == 6 and round(-on_path[0]["goal_clearance"], 3) == 0.038
    order = [(d, f) for d in scen.PLACEMENT_OFFSETS for f in scen.PLACEMENT_FRACTIONS]
    assert [(c["offset"], c["fraction"]) for c in cands] == order[:len(cands)]
    for c in cands[:-1]:
        assert (min(c["home_clearance"], c["goal_clearance"]) < scen.PLACEMENT_CLEARANCE
                or not c["margin_rule"]["qualified"]), c
    chosen = cands[-1]
    assert chosen["margin_rule"]["qualified"] and chosen["margin_rule"]["mean_clearance"] >= scen.MEAN_CLEARANCE
    assert (placement["offset"], placement["fraction"]) == (scen.GOALS_CLEAR_OFFSET, scen.GOALS_CLEAR_FRACTION)
    assert np.linalg.norm(np.asarray(placement["center"]) - scen.GOALS_CLEAR_CENTER) < 1e-4


def test_the_training_avoidance_demonstrations_and_their_mean_clear_the_sphere(robot, training):
    """Seed 7, as the experiment draws it: each demonstration by rule O2's margin at every sample, the mean
    joint path by ``MEAN_CLEARANCE`` at every one of its phases; and the library still meets the obstacle
    (its mean paths pass inside the sphere, so ``before`` is a real test)."""
    lib, av = training
    rule = av.meta["margin_rule"]
    assert rule["qualified"] and rule["margin"] in scen.AVOID_MARGINS
    for c in scen.clearances(robot, av.channels["q"], GC):
        assert c >= rule["margin"] - 1e-3, c
    mean_c = scen.clearance(robot, scen.mean_path(av.times, av.channels["q"]), GC)
    assert mean_c >= scen.MEAN_CLEARANCE and abs(mean_c - rule["mean_clearance"]) < 1e-12
    means = [scen.mean_path(d.times, d.channels["q"]) for d in lib.values()]
    assert all(c < 0 for c in scen.clearances(robot, means, GC))


def test_rule_o2_draws_every_margin_from_the_same_state_and_falls_back_to_the_clearest_mean(robot, monkeypatch):
    """With a mean clearance no set can reach, every margin of the list is tried (those the budget cannot draw
    recorded as such), none qualifies, and the set kept is the one whose mean clears most; it is bit-identical to
    the set :func:`avoidance_demos` draws at that margin from the same seed (every margin starts from the same
    generator state)."""
    monkeypatch.setattr(scen, "MEAN_CLEARANCE", 1.0)
    d = scen.avoidance_by_margin(robot, 2, np.random.default_rng(3), GC, max_tries=3)
    rule = d.meta["margin_rule"]
    assert [t["margin"] for t in rule["tried"]] == list(scen.AVOID_MARGINS) and not rule["qualified"]
    drawn = [t for t in rule["tried"] if t["mean_clearance"] is not None]
    assert drawn and rule["mean_clearance"] == max(t["mean_clearance"] for t in drawn)
    assert rule["margin"] == next(t["margin"] for t in drawn if t["mean_clearance"] == rule["mean_clearance"])
    again = scen.avoidance_demos(robot, 2, np.random.default_rng(3), max_tries=3, obstacle=GC, margin=rule["margin"])
    assert all(np.array_equal(a, b) for a, b in zip(d.channels["q"], again.channels["q"]))


def test_rule_o2_stops_at_the_first_margin_that_qualifies(robot, monkeypatch):
    """With the threshold set just above the mean clearance the smallest margin gives, that margin is refused:
    the rule moves on, and whatever it keeps either qualifies (every earlier margin failed) or is the fallback,
    the drawn set whose mean clears most (which may be the smallest margin's)."""
    first = scen.avoidance_by_margin(robot, 2, np.random.default_rng(3), GC, max_tries=3).meta["margin_rule"]
    assert first["margin"] == scen.AVOID_MARGINS[0] and first["qualified"]
    monkeypatch.setattr(scen, "MEAN_CLEARANCE", first["mean_clearance"] + 1e-6)
    rule = scen.avoidance_by_margin(robot, 2, np.random.default_rng(3), GC, max_tries=3).meta["margin_rule"]
    assert rule["tried"][0] == {**first["tried"][0]} and len(rule["tried"]) > 1  # refused, and the rule moved on
    if rule["qualified"]:
        assert rule["margin"] != scen.AVOID_MARGINS[0]
        assert all(t["mean_clearance"] is None or t["mean_clearance"] < scen.MEAN_CLEARANCE for t in rule["tried"][:-1])
        assert rule["tried"][-1]["margin"] == rule["margin"]
    else:
        assert rule["mean_clearance"] == max(t["mean_clearance"] for t in rule["tried"] if t["mean_clearance"] is not None)


def test_mean_path_averages_at_equal_phases_whatever_the_durations():
    """Two demonstrations of linear paths over different durations and sample counts: the mean at phase z is
    the mean of the two lines at z (linear interpolation is exact on lines)."""
    a, b = np.array([0.1, -0.2]), np.array([0.5, 0.3])
    t1, t2 = np.linspace(0, 2.0, 201), np.linspace(0.5, 2.6, 57)
    q1 = a + np.outer(t1 / 2.0, b)
    q2 = 2 * a + np.outer((t2 - 0.5) / 2.1, 3 * b)
    z = np.linspace(0, 1, 11)
    assert np.allclose(scen.mean_path([t1, t2], [q1, q2], 11), 1.5 * a + np.outer(z, 2 * b), atol=1e-12)


def test_the_experiment_takes_the_option_and_refuses_what_does_not_fit():
    from comparisons.experiments.library_adaptation import (MODEL_KEYS, LibraryAdaptation, LibrarySettings,
                                                            _obstacle, scenario)

    assert LibrarySettings(trials=1).obstacle == "path-midpoint"  # today's default, unchanged
    assert np.array_equal(_obstacle(LibrarySettings(trials=1))[0], scen.OBSTACLE_CENTER)
    assert np.array_equal(_obstacle(LibrarySettings(trials=1, obstacle="goals-clear"))[0], scen.GOALS_CLEAR_CENTER)
    assert scenario("drawn", "goals-clear") is scen.GOALS_CLEAR and scenario("drawn") is scen
    assert "obstacle" in MODEL_KEYS  # the demonstrations depend on it: a model cache key
    with pytest.raises(ConfigError, match="authored"):
        LibrarySettings(trials=1, demonstrations="authored", obstacle="goals-clear")
    with pytest.raises(ConfigError, match="obstacle"):
        LibrarySettings(trials=1, obstacle="on-the-mean")
    ok = {"obstacle": "goals-clear", "center": [0.5, 0.0, 0.6],
          "margin_rule": {"margin": 0.03, "mean_clearance": 0.004, "qualified": False,
                          "tried": [{"margin": 0.02, "mean_clearance": 0.002}, {"margin": 0.03, "mean_clearance": 0.004},
                                    {"margin": 0.04, "mean_clearance": None}]}}
    text = " ".join(LibraryAdaptation._scenario_lines(ok))
    assert "margin 3 cm" in text and "0.40 cm" in text and "no margin of the list qualified" in text
    assert "4 cm (not drawn)" in text
    assert LibraryAdaptation._scenario_lines(None) == []


def test_the_report_line_reads_the_seeds_figures_too():
    """Under ``--seeds`` the scenario record is aggregated (:func:`comparisons.seeds.aggregate`): each seed's
    margin and mean clearance are printed, the one that did not qualify marked."""
    from comparisons.experiments.library_adaptation import LibraryAdaptation
    from comparisons.seeds import aggregate

    def rec(margin, clear, ok):
        return {"obstacle": "goals-clear", "center": scen.GOALS_CLEAR_CENTER.tolist(),
                "margin_rule": {"margin": margin, "mean_clearance": clear, "qualified": ok,
                                "tried": [{"margin": margin, "mean_clearance": clear}]}}

    text = " ".join(LibraryAdaptation._scenario_lines(aggregate([rec(0.02, 0.0216, True), rec(0.03, 0.005, False)])))
    assert "(0.517, 0.000, 0.659) m" in text
    assert "margin 2 cm, their mean joint path clears the sphere by 2.16 cm;" in text
    assert text.count("no margin of the list qualified") == 1 and "margin 3 cm" in text
    default = {"obstacle": "path-midpoint", "center": scen.OBSTACLE_CENTER.tolist(), "margin_rule": None}
    assert " ".join(LibraryAdaptation._scenario_lines(aggregate([default, default]))).endswith("(0.555, 0.000, 0.551) m.")
