"""library-adaptation at smoke size, the fixed-choice run (``protocol = "fixed"``, the code path of the figures
of before the protocol): structure, the qualitative claim, reproducibility.  The protocol's default is
tested in test_library_adaptation_protocol.py."""

import json

import pytest

from comparisons.runner import run_experiment

OBJECTS = ("bottle", "peg", "button")


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    out = tmp_path_factory.mktemp("la")
    return run_experiment("library-adaptation", smoke=True, workers=1, out=out, overrides=FIXED), out


#: The fixed-choice run, on the authored demonstrations its figures (docs/experiments.md, "before the protocol")
#: came from: the claims below are that run's.  The drawn demonstrations' own figures differ (after 0/30).
FIXED = {"protocol": "fixed", "demonstrations": "authored"}


def test_json_has_the_documented_keys(smoke):
    result, out = smoke
    data = json.loads((out / "library-adaptation.json").read_text())
    assert set(data) >= {"figures", "settings", "timing", "trials"}
    for obj in OBJECTS:
        fig = data["figures"][obj]
        for case in ("before", "after", "standard", "strict"):
            assert 0.0 <= fig[case]["avoidance_rate"]["mean"] <= 1.0
        for case in ("after", "standard", "strict"):
            assert set(fig[case]["ee_error_cm"]) >= {"mean", "std"}
    assert (out / "library-adaptation.md").read_text().startswith("# library-adaptation")
    assert (out / "library-adaptation-paths.png").stat().st_size > 1000


def test_adaptation_avoids_where_the_library_alone_collides(smoke):
    """Table III: before adaptation every reproduction meets the obstacle, after it none does, and the goal
    is still reached (the README: 30/30 avoid, goals to 0.1–1.0 cm; this deterministic smoke run: 1.0)."""
    figs = smoke[0]["figures"]
    for o in OBJECTS:
        assert figs[o]["before"]["avoidance_rate"]["mean"] == 0.0, o
        assert figs[o]["after"]["avoidance_rate"]["mean"] == 1.0, o
        assert figs[o]["after"]["failed"] == 0 and figs[o]["after"]["ee_error_cm"]["mean"] < 1.0, o


#: A reproduction "reaches" its goal when it ends this close (cm); after adaptation ours end within 1 cm.
REACHES_CM = 2.0


def test_no_fixed_lambda_both_avoids_and_reaches_and_the_strict_hierarchy_never_avoids(smoke):
    """Table III's comparison as the README states it: no λ of the damped least-squares sweep both avoids the
    obstacle and reaches the goal, and the strict hierarchy (the task exact, avoidance in its null space)
    never avoids."""
    figs = smoke[0]["figures"]
    for o in OBJECTS:
        sweep = figs[o]["standard_sweep"]
        assert len(sweep) == 2
        for lam, row in sweep.items():
            assert not (row["avoidance_rate"]["mean"] == 1.0 and row["ee_error_cm"]["mean"] <= REACHES_CM), (o, lam)
        reaching = [row for row in sweep.values() if row["ee_error_cm"]["mean"] <= REACHES_CM]
        assert reaching and all(row["avoidance_rate"]["mean"] == 0.0 for row in reaching), o  # the small λ reach, and hit
        assert figs[o]["standard"]["avoidance_rate"]["mean"] == 0.0, o  # the λ with the smallest error collides
        assert figs[o]["strict"]["avoidance_rate"]["mean"] == 0.0, o
        assert figs[o]["strict"]["ee_error_cm"]["mean"] <= REACHES_CM, o  # it reaches: the task is exact


def test_the_collision_baselines_keep_every_link_off_the_sphere(smoke):
    """The QP and HQP baselines (issue 13) carry the obstacle as a distance inequality on every link: they must
    avoid it in every reproduction and keep the 2 cm safety distance (0.1 cm of linearisation slack), whatever
    they then do at the goal (reported, not asserted)."""
    figs = smoke[0]["figures"]
    for o in OBJECTS:
        for case in ("qp_collision", "hqp_collision"):
            row = figs[o][case]
            assert row["failed"] == 0 and row["avoidance_rate"]["mean"] == 1.0, (o, case, row)
            assert row["min_distance_cm"]["mean"] >= 1.9, (o, case, row)
            print(o, case, row["ee_error_cm"]["mean"], row["min_distance_cm"]["mean"])


def test_the_fixed_run_is_the_old_code_path(smoke):
    """``protocol = "fixed"`` fits every primitive with (15, 0.5, diagonal) and runs ``after`` as the code of
    before the protocol did (``common.policy`` with its default K^SC, the conditioned end-effector ProMP, the
    robot's limits): the same final error to the bit, rebuilt here from those pieces (on the fixture's models,
    still cached in this process: it runs before the P1 test clears the cache)."""
    import numpy as np

    from comparisons.demos import iiwa_library_authored as scen
    from comparisons.experiments import library_adaptation as la
    from comparisons.experiments.common import policy, reproduce, settings_key
    from tasks import FrameProMPTask, JointProMPPrior
    from wbc.controller import WholeBodyController
    from wbc.solvers import make_solver

    _, out = smoke
    data = json.loads((out / "library-adaptation.json").read_text())
    s = la.SMOKE.replace(FIXED)
    m = la._models(settings_key(s.model_settings(), la.MODEL_KEYS))
    assert all((c["n_basis"], c["shrinkage"], c["shrinkage_target"]) == (15, 0.5, "diagonal")
               for c in m["chosen"].values())
    assert "schedule" not in data["figures"]["bottle"] and len(data["figures"]["bottle"]["standard_sweep"]) == 2
    trial = data["trials"][0]
    goal = np.asarray(trial["goal"])
    ee = m["library"][trial["object"]]["ee"]
    ee_task = FrameProMPTask(m["robot"], "ee", policy(ee.condition(ee.duration, goal, s.goal_std ** 2 * np.eye(3)),
                                                      s.dt, True), coords="xyz", name="ee")
    ctl = WholeBodyController(m["robot"], JointProMPPrior(policy(m["avoid"], s.dt, True), name="avoid_joint"),
                              [ee_task], make_solver("bayes"), limits="robot")
    r = reproduce(ctl, s.plant, s.dt, scen.HOME_Q, ee.duration, ["ee"], every=s.record_every,
                  obstacle=(scen.OBSTACLE_CENTER, scen.OBSTACLE_RADIUS))
    assert 100 * float(np.linalg.norm(r.frames["ee"][-1] - goal)) == trial["cases"]["after"]["ee_error_cm"]


def test_same_seed_same_numbers_serial_and_parallel(tmp_path):
    a = run_experiment("library-adaptation", smoke=True, workers=1, seed=3, overrides={**FIXED, "lambdas": [0.01]})
    b = run_experiment("library-adaptation", smoke=True, workers=2, seed=3, overrides={**FIXED, "lambdas": [0.01]})
    assert json.dumps(a["figures"], sort_keys=True) == json.dumps(b["figures"], sort_keys=True)
    assert a["settings"]["trial_seeds"] == b["settings"]["trial_seeds"]


def test_rule_p1_fits_each_primitive_with_its_chosen_settings_and_the_report_shows_them(monkeypatch):
    """``promp_rule="p1"``: every primitive is fitted with what the rule chose on its own training demonstrations
    (here a two-candidate grid stands in for P1's 45, to keep the test short), and the report prints them."""
    from dataclasses import replace

    from comparisons.experiments import library_adaptation as la
    from comparisons.experiments.common import settings_key
    from wbc.promp.selection import cross_validate

    grid = [{"n_basis": 5, "shrinkage": 0.0, "shrinkage_target": "diagonal"},
            {"n_basis": 8, "shrinkage": 0.5, "shrinkage_target": "diagonal"}]
    monkeypatch.setattr(la, "choose_promp_settings", lambda t, y, candidates=None: cross_validate(t, y, grid))
    la._models.cache_clear()
    try:
        m = la._models(settings_key(replace(la.SMOKE, demos=3, promp_rule="p1"), la.MODEL_KEYS))
    finally:
        la._models.cache_clear()
    assert set(m["chosen"]) == {f"{o}/{k}" for o in la.OBJECTS for k in ("joint", "ee")} | {"avoid/joint"}
    fitted = {f"{o}/{k}": m["library"][o][k] for o in la.OBJECTS for k in ("joint", "ee")} | {"avoid/joint": m["avoid"]}
    for name, c in m["chosen"].items():
        assert fitted[name].basis.n_basis == c["n_basis"] and "leave-one-out" in c["rule"]
        assert fitted[name].info["shrinkage"] == c["shrinkage"]
    text = "\n".join(la.LibraryAdaptation._protocol(m["chosen"]))
    assert "## Protocol" in text and all(f"| {name} |" in text for name in m["chosen"])

