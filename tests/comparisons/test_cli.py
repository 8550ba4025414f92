"""The wbc command line: compare, list, config files, bad input."""

import json

import pytest

from comparisons.cli import main


def test_list(capsys):
    assert main(["compare", "--list"]) == 0
    assert "library-adaptation" in capsys.readouterr().out


def test_unknown_experiment_lists_the_valid_ones(capsys):
    assert main(["compare", "nope"]) == 1
    assert "unknown experiment 'nope'; valid:" in capsys.readouterr().err


def test_config_file_sets_solver_and_settings(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text('[solver]\nname = "bayes"\ncovariance = "posterior"\n[experiment]\nlambdas = [0.01]\nseed = 5\n')
    out = tmp_path / "out"
    assert main(["compare", "library-adaptation", "--smoke", "--config", str(cfg), "--out", str(out),
                 "--json", str(tmp_path / "r.json"), "--workers", "1"]) == 0
    data = json.loads((tmp_path / "r.json").read_text())
    assert data["settings"]["solver"] == {"name": "bayes", "covariance": "posterior"}
    assert data["settings"]["seed"] == 5 and data["settings"]["lambdas"] == [0.01]


def test_config_file_with_an_unknown_setting_is_rejected(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text('[experiment]\nlamdas = [0.01]\n')
    assert main(["compare", "library-adaptation", "--smoke", "--config", str(cfg)]) == 1
    assert "unknown key 'lamdas'" in capsys.readouterr().err


def test_bench_solvers_quick(tmp_path, capsys):
    path = tmp_path / "b.json"
    assert main(["bench", "solvers", "--quick", "--json", str(path)]) == 0
    rows = json.loads(path.read_text())["rows"]
    assert {r["backend"] for r in rows} >= {"bayes", "qp-daqp", "strict", "hqp"}
    assert all("median_us" in r for r in rows if r["backend"] in ("bayes", "qp-daqp"))


def test_bench_control_quick_writes_the_contract(tmp_path, capsys):
    """``wbc bench control --json``: rows of robot, solver, step_us, placo_us and the simulated speed per robot."""
    path = tmp_path / "control.json"
    assert main(["bench", "control", "--quick", "--json", str(path)]) == 0
    out = json.loads(path.read_text())
    rows = out["rows"]
    assert {r["robot"] for r in rows} == {"planar7", "kuka_iiwa"}
    assert {"bayes", "qp-daqp", "strict", "damped", "hqp"} <= {r["solver"] for r in rows}
    for r in rows:
        assert r["step_us"] > 0 and r["placo_us"] > 0 and "placo_error" not in r
        assert r["ratio_to_placo"] == pytest.approx(r["step_us"] / r["placo_us"])
    assert set(out["sim_speed"]) == {"planar7", "kuka_iiwa"} and all(v > 0 for v in out["sim_speed"].values())
    assert "placo µs" in capsys.readouterr().out
