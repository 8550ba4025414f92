import math

from wbc.promp.figures import robust_tracking_figure

from ._data import correlated_promp


def test_robust_tracking_figure(tmp_path):
    out = robust_tracking_figure(correlated_promp(), tmp_path / "robust.png")
    assert (tmp_path / "robust.png").stat().st_size > 10_000
    assert out["robust_reentry_s"] < 0.2
    assert math.isnan(out["plain_reentry_s"]) or out["plain_reentry_s"] > out["robust_reentry_s"]
