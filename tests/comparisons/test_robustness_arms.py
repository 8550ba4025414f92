"""``wbc compare robustness --robot NAME``: the arm table, the refusals, a smoke run on the UR5 and the Panda."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from comparisons.arms import ARMS, arm
from comparisons.cli import main
from comparisons.demos import iiwa_library as scen
from comparisons.experiments import robustness as R
from wbc.errors import ConfigError, UnknownNameError


def test_the_iiwa_entry_is_what_the_experiment_used_before_the_table():
    """The default run goes through the table: the iiwa's fields must be the constants the experiment read
    before, and its goal the same draw, to the bit, as ``sample_goal`` of the bottle."""
    a = arm("kuka_iiwa")
    assert np.array_equal(a.start(), scen.HOME_Q) and a.frame == "ee"
    assert a.push_link == R.FULL.push_link and a.demonstrations
    for seed in range(20):
        assert np.array_equal(a.sample_goal(np.random.default_rng(seed)),
                              scen.sample_goal(R.OBJECT, np.random.default_rng(seed)))


def test_the_default_settings_json_has_no_robot_key_and_naming_the_iiwa_changes_nothing():
    assert "robot" not in R.FULL.as_dict()
    assert R.FULL.replace({"robot": "kuka_iiwa"}) == R.FULL


@pytest.mark.parametrize("name", sorted(ARMS))
def test_every_arm_is_consistent_with_its_model(name):
    """The start posture fits the model and lies inside its limits, the task frame and the pushed link exist, and
    a drawn goal lies in the arm's square (that the arm reaches the square is the smoke runs' to show)."""
    a = arm(name)
    r = a.load()
    q0 = a.start()
    lo, hi = r.position_limits
    assert q0.shape == (r.nq,) and np.all(q0 > lo) and np.all(q0 < hi)
    assert a.frame in r.frames and a.push_link in r.frames
    assert np.isfinite(r.frame_position(q0, a.frame)).all()
    g = a.sample_goal(np.random.default_rng(0))
    assert np.all(np.abs(g[:2] - np.asarray(a.goal_center)[:2]) <= a.goal_side / 2) and g[2] == a.goal_center[2]


def test_an_unknown_arm_names_the_known_ones():
    with pytest.raises(UnknownNameError, match="ur5"):
        arm("ur10")


def test_another_arm_brings_its_push_link_and_leaves_out_the_primitive():
    s = R.FULL.replace({"robot": "ur5"})
    assert s.robot == "ur5" and s.push_link == "wrist_3_link" and s.controllers == ("expert",)
    assert s.as_dict()["robot"] == "ur5"
    given = R.FULL.replace({"robot": "panda", "push_link": "panda_link5", "controllers": ["expert_integral"]})
    assert given.push_link == "panda_link5" and given.controllers == ("expert_integral",)


def test_the_primitive_on_an_arm_without_demonstrations_is_refused_with_the_reason():
    with pytest.raises(ConfigError, match=r"'primitive' cannot run on robot 'ur5'.*demonstrations"):
        R.FULL.replace({"robot": "ur5", "controllers": ["primitive", "expert"]})
    with pytest.raises(ConfigError, match="robot: unknown 'ur10'"):
        R.FULL.replace({"robot": "ur10"})


def test_robot_refused_by_an_experiment_that_does_not_take_it(tmp_path, capsys):
    assert main(["compare", "tracking", "--robot", "ur5", "--smoke", "--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err
    assert "experiment 'tracking' does not take --robot" in err
    assert "robustness (kuka_iiwa, ur5, panda)" in err
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").iterdir())  # refused before anything ran


def test_robot_unknown_to_robustness_is_refused(tmp_path, capsys):
    assert main(["compare", "robustness", "--robot", "ur10", "--smoke", "--out", str(tmp_path / "o")]) == 1
    assert "does not know robot 'ur10'; it takes --robot kuka_iiwa, ur5, panda" in capsys.readouterr().err


def test_primitive_on_the_ur5_from_the_command_line_is_refused(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text('[experiment]\ncontrollers = ["primitive"]\n')
    assert main(["compare", "robustness", "--robot", "ur5", "--smoke", "--config", str(cfg),
                 "--out", str(tmp_path / "o")]) == 1
    assert "there are none for the Universal Robots UR5" in capsys.readouterr().err


def test_seeds_on_an_arm_without_demonstrations_is_refused(tmp_path, capsys):
    assert main(["compare", "robustness", "--robot", "ur5", "--seeds", "2", "--smoke",
                 "--out", str(tmp_path / "o")]) == 1
    assert "robot 'ur5' has no demonstrations" in capsys.readouterr().err


def test_ur5_smoke_run_from_the_command_line(tmp_path, capsys):
    """One seed, one backend, one push of 100 N, no nominal cell, pybullet at 200 Hz: the run is the UR5's (its
    settings, its report's title, a goal in its square, its pushed link) and every figure is finite."""
    cfg = tmp_path / "c.toml"
    cfg.write_text('[experiment]\nbackends = ["bayes"]\nfaults = ["push"]\npush_forces = [100.0]\nnominal = false\n')
    out = tmp_path / "o"
    assert main(["compare", "robustness", "--robot", "ur5", "--smoke", "--trials", "1", "--config", str(cfg),
                 "--out", str(out), "--workers", "1"]) == 0
    data = json.loads((out / "robustness.json").read_text())
    s = data["settings"]
    assert s["robot"] == "ur5" and s["push_link"] == "wrist_3_link" and s["controllers"] == ["expert"]
    md = (out / "robustness.md").read_text()
    assert md.startswith("# robustness (issue 11): every backend under faults, Universal Robots UR5")
    assert "Controllers: `expert` (ExpertPDTask on `tool0`" in md and "`primitive`" not in md
    (trial,) = data["trials"]
    a = arm("ur5")
    assert np.all(np.abs(np.array(trial["goal"][:2]) - a.goal_center[:2]) <= a.goal_side / 2)
    (cell,) = trial["cells"]
    r = cell["runs"]["expert"]["bayes"]
    assert r["completed"], r["reason"]
    assert math.isfinite(r["final_error_cm"])
    assert set(r["worst_ratio"]) == set(R.CHECKS) and all(math.isfinite(v) for v in r["worst_ratio"].values())
    assert r["recovery_s"] is None or math.isfinite(r["recovery_s"])
    c = data["figures"]["cells"]["expert"]["bayes"]["push"]["100"]
    assert c["success_rate"]["n"] == 1 and math.isfinite(c["final_error_cm"]["mean"])


def test_panda_nominal_reach_under_the_qp():
    """The Panda's nominal cell, one backend: completed, within its limits, and reaching its goal. The 2 cm rule
    is the experiment's; the four corners of the square ended 0.02–0.04 cm off (measured), so the margin is wide."""
    s = R.SMOKE.replace({"trials": 1, "robot": "panda"})
    draw = R.Draw.from_seed(11, s.arm)
    r = R.run_case("expert", "qp", "nominal", 0.0, draw, s)
    assert r["ok"] and r["completed"] and r["success"], r
    assert all(v <= 1 + 1e-9 for v in r["worst_ratio"].values())
