import json
import math

from wbc.promp.bench import run_bench
from wbc.promp.figures import robust_tracking_figure

from ._data import correlated_promp


def test_robust_tracking_figure(tmp_path):
    out = robust_tracking_figure(correlated_promp(), tmp_path / "robust.png")
    assert (tmp_path / "robust.png").stat().st_size > 10_000
    assert out["robust_reentry_s"] < 0.2
    assert math.isnan(out["plain_reentry_s"]) or out["plain_reentry_s"] > out["robust_reentry_s"]


def test_bench_runs_and_writes_json(tmp_path):
    path = tmp_path / "b.json"
    res = run_bench(str(path))
    assert json.loads(path.read_text()) == json.loads(json.dumps(res))
    for key in ("ours_fit_us", "ours_condition_us", "ours_gains_us", "ours_gains_plus_robust_us"):
        assert res[key] > 0
    assert res["workload"] == {"demos": 10, "steps": 1000, "dims": 7, "n_basis": 20}
