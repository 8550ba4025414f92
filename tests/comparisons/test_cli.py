"""The wbc command line: compare, list, config files, bad input."""

import json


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
