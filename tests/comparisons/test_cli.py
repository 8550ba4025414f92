"""The wbc command line: compare, list, config files, bad input."""

import json
import time
from pathlib import Path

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
    cfg.write_text('[solver]\nname = "bayes"\ncovariance = "posterior"\n[experiment]\nq0_std = 0.02\nicub = false\n'
                   'seed = 5\n')
    out = tmp_path / "out"
    assert main(["compare", "expert", "--smoke", "--config", str(cfg), "--out", str(out),
                 "--json", str(tmp_path / "r.json"), "--workers", "1"]) == 0
    data = json.loads((tmp_path / "r.json").read_text())
    assert data["settings"]["solver"] == {"name": "bayes", "covariance": "posterior"}
    assert data["settings"]["seed"] == 5 and data["settings"]["q0_std"] == 0.02 and data["settings"]["icub"] is False
    assert json.loads((out / "expert.json").read_text())["figures"] == data["figures"]


def test_seed_in_the_config_and_on_the_command_line_the_command_line_wins(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text("[experiment]\nseed = 5\nicub = false\n")
    assert main(["compare", "expert", "--smoke", "--config", str(cfg), "--seed", "7", "--out", str(tmp_path / "o"),
                 "--json", str(tmp_path / "r.json"), "--workers", "1"]) == 0
    assert json.loads((tmp_path / "r.json").read_text())["settings"]["seed"] == 7


def test_config_file_with_an_unknown_setting_is_rejected(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text('[experiment]\nlamdas = [0.01]\n')
    assert main(["compare", "library-adaptation", "--smoke", "--config", str(cfg)]) == 1
    assert "unknown key 'lamdas'" in capsys.readouterr().err


@pytest.mark.parametrize(("line", "message"), [
    ('seed = "abc"', "[experiment] seed must be an integer >= 0, got 'abc'"),
    ('trials = "three"', "[experiment] trials must be an integer, got 'three'"),
    ('dt = "fast"', "[experiment] dt must be a number, got 'fast'"),
    ("plant = 'pybullet'", "[experiment] plant must be one of 'bullet', 'kinematic', got 'pybullet'"),
    ("lambdas = []", "[experiment] lambdas must be a non-empty list of numbers, got []"),
    ("trials = 0", "trials must be at least 1, got 0"),
])
def test_config_values_of_the_wrong_type_are_refused_with_the_key_named_before_anything_runs(tmp_path, capsys,
                                                                                             line, message):
    cfg = tmp_path / "c.toml"
    cfg.write_text(f"[experiment]\n{line}\n")
    out = tmp_path / "out"
    t0 = time.monotonic()
    assert main(["compare", "library-adaptation", "--smoke", "--config", str(cfg), "--out", str(out)]) == 1
    assert time.monotonic() - t0 < 5.0
    assert message in capsys.readouterr().err
    assert not any(out.iterdir())  # nothing ran


def test_a_setting_unknown_to_one_experiment_of_all_fails_before_the_first_runs(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text("[experiment]\nlambdas = [0.01]\n")  # library-adaptation and tracking have it, expert has not
    out = tmp_path / "out"
    assert main(["compare", "all", "--smoke", "--config", str(cfg), "--out", str(out)]) == 1
    assert "unknown key 'lambdas' for 'expert'" in capsys.readouterr().err
    assert not any(out.iterdir())


@pytest.mark.parametrize(("args", "message"), [
    (["--trials", "-3"], "argument --trials: must be an integer >= 1, got -3"),
    (["--trials", "0"], "argument --trials: must be an integer >= 1, got 0"),
    (["--workers", "0"], "argument --workers: must be an integer >= 1, got 0"),
    (["--seed", "-1"], "argument --seed: must be an integer >= 0, got -1"),
    (["--trials", "three"], "argument --trials: must be an integer >= 1, got 'three'"),
])
def test_counts_below_their_minimum_are_refused_with_a_clear_message(capsys, args, message):
    with pytest.raises(SystemExit) as e:
        main(["compare", "tracking", "--smoke", *args])
    assert e.value.code == 2
    assert message in capsys.readouterr().err


def test_an_unwritable_out_fails_in_under_a_second(tmp_path, capsys):
    (tmp_path / "a_file").write_text("")
    t0 = time.monotonic()
    assert main(["compare", "all", "--out", str(tmp_path / "a_file" / "results")]) == 1
    assert time.monotonic() - t0 < 1.0
    assert "is not a writable directory" in capsys.readouterr().err


def test_an_occupied_out_or_json_is_refused_without_overwrite(tmp_path, capsys):
    (tmp_path / "old.json").write_text("{}")
    assert main(["compare", "expert", "--smoke", "--out", str(tmp_path)]) == 1
    assert "already holds files" in capsys.readouterr().err
    assert main(["compare", "expert", "--smoke", "--out", str(tmp_path / "new"), "--json", str(tmp_path / "old.json")]) == 1
    assert "old.json exists" in capsys.readouterr().err
    assert (tmp_path / "old.json").read_text() == "{}"


def test_the_same_command_twice_keeps_both_runs_and_latest_is_the_second(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    cfg = tmp_path / "c.toml"
    cfg.write_text("[experiment]\nicub = false\n")
    for _ in range(2):
        assert main(["compare", "expert", "--smoke", "--workers", "1", "--config", str(cfg)]) == 0
    runs = sorted(p for p in (tmp_path / "results" / "expert").iterdir() if p.name != "latest")
    assert len(runs) == 2 and all((r / "expert.json").exists() for r in runs)
    assert (tmp_path / "results" / "expert" / "latest").resolve() == max(runs, key=lambda p: p.stat().st_mtime).resolve()
    assert f"results in {Path('results') / 'expert'}" in capsys.readouterr().out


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


def test_bench_writes_a_new_file_by_default_and_refuses_to_replace_one(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["bench", "robots", "--quick"]) == 0
    (written,) = [p for p in (tmp_path / "results" / "bench-robots").glob("*/bench-robots.json")
                  if p.parent.name != "latest"]
    assert (tmp_path / "results" / "bench-robots" / "latest" / "bench-robots.json").exists()
    assert set(json.loads(written.read_text())) == {"planar7", "kuka_iiwa"}
    assert main(["bench", "robots", "--quick", "--json", str(written)]) == 1
    assert "exists" in capsys.readouterr().err


def test_placo_is_registered_by_the_command_line_not_by_importing_comparisons(tmp_path, capsys):
    import subprocess
    import sys

    code = "import comparisons, comparisons.cli, comparisons.runner, wbc.solvers as s; print('placo' in s.SOLVERS)"
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip() == "False"
    cfg = tmp_path / "c.toml"
    cfg.write_text("[experiment]\nnope = 1\n")
    assert main(["compare", "tracking", "--smoke", "--solver", "placo", "--config", str(cfg)]) == 1
    assert "unknown key 'nope'" in capsys.readouterr().err  # the solver name was accepted
