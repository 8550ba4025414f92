"""tracking at smoke size: structure, the qualitative claims of Sec. V-A, reproducibility."""

import json
import math

import pytest

from comparisons.demos.planar_tracking import VIA_POINTS, VIA_TIME
from comparisons.runner import run_experiment

CASES = ("reproduce", "reproduce_rest", "reproduce_plain", "via_a", "via_b", "via_a_plain", "via_b_plain", "drift_robust", "drift_plain", "reproduce_coarse")


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    out = tmp_path_factory.mktemp("tracking")
    return run_experiment("tracking", smoke=True, workers=1, out=out), out


def test_json_has_the_documented_keys(smoke):
    result, out = smoke
    data = json.loads((out / "tracking.json").read_text())
    assert set(data) >= {"figures", "settings", "timing", "trials"}
    figs = data["figures"]
    assert len(data["trials"]) == data["settings"]["trials"] + 1
    for case in CASES:
        f = figs["cases"][case]
        assert f["n"] + f["failed"] == data["settings"]["trials"]
        assert set(f) >= {"mean_error_cm", "std_ratio_median", "frac_in_2sigma", "series"}
    for via in ("via_a", "via_b"):
        assert set(figs["cases"][via]["via"]) >= {"mean_distance_cm", "distance_cm", "frac_within_1cm"}
        assert {"ours", "strict"} <= set(figs["backends"][via])
    assert (out / "tracking.md").read_text().startswith("# tracking")
    for png in ("tracking-distribution.png", "tracking-configurations.png"):
        assert (out / png).stat().st_size > 1000


def test_demonstrations_are_tight_at_a_third_of_a_second(smoke):
    """The scenario: low end-effector variability at t = 0.33 s, loose at 0.66 s."""
    m = smoke[0]["figures"]["model"]
    assert max(m["demo_std_cm_at_0.33"]) < 2.0
    assert max(m["demo_std_cm_at_0.66"]) > 10.0
    assert 0.8 < m["promp_std_ratio_median"] < 1.25


def test_reproduction_follows_the_demonstrated_distribution(smoke):
    f = smoke[0]["figures"]["cases"]["reproduce"]
    assert f["failed"] == 0
    assert f["mean_z_max"] < 1.0            # the mean stays within 1 demonstrated σ
    assert f["frac_in_2sigma"] > 0.9
    assert all(0.5 < r < 2.0 for r in f["std_ratio_at_0.33"])   # tight where the demonstrations are


def test_via_points_are_reached_without_ik(smoke):
    """Fig. 2: conditioning the task-space ProMP alone moves the end effector through each via-point (< 1 cm)."""
    figs = smoke[0]["figures"]
    for via in ("via_a", "via_b"):
        assert figs["backends"][via]["ours"]["via_distance_cm"] < 1.0      # the mean-command reproduction
        plain = figs["cases"][f"{via}_plain"]["via"]                       # sampled, plain controllers
        assert plain["mean_distance_cm"] < 1.0 and plain["frac_within_1cm"] >= 0.8
        # and it was the conditioning: the unconditioned reproduction passes far from the via-point
        series = figs["cases"]["reproduce"]["series"]
        i = min(range(len(series["t"])), key=lambda k: abs(series["t"][k] - VIA_TIME))
        assert 100 * math.dist(series["mean"][i], VIA_POINTS[via]) > 10.0


def test_robust_tracking_recovers_where_the_plain_controller_drifts(smoke):
    c = smoke[0]["figures"]["cases"]
    robust, plain = c["drift_robust"], c["drift_plain"]
    assert robust["failed"] == 0 and robust["mean_error_cm"]["time_mean"] < 10.0
    plain_err = plain["mean_error_cm"]["time_mean"] if "mean_error_cm" in plain else float("inf")
    assert plain_err > 5 * robust["mean_error_cm"]["time_mean"]


def test_same_seed_same_numbers_serial_and_parallel():
    kw = dict(smoke=True, seed=3, overrides={"trials": 2})
    a = run_experiment("tracking", workers=1, **kw)
    b = run_experiment("tracking", workers=2, **kw)
    assert json.dumps(a["figures"], sort_keys=True) == json.dumps(b["figures"], sort_keys=True)
    assert a["settings"]["trial_seeds"] == b["settings"]["trial_seeds"]


def test_demonstrations_start_at_rest_and_round_trip(tmp_path):
    import numpy as np

    import robots
    from comparisons.demos import planar_tracking as scen
    from comparisons.demos.format import load_demos, save_demos

    robot = robots.load("planar7")
    demos = scen.demos(robot, 2, np.random.default_rng(0))
    for q in demos.channels["q"]:
        # the joints start at rest: after 50 ms they have moved by about the 1 mrad measurement noise only
        # (a posture target set at once would start them at k_n × offset ≈ 0.5 rad/s, 25 mrad by then)
        assert np.abs(q[5] - q[0]).max() < 0.006
    save_demos(demos, tmp_path / "d.npz")
    back = load_demos(tmp_path / "d.npz")
    assert back.meta == demos.meta
    for a, b in zip(back.channels["ee"], demos.channels["ee"]):
        np.testing.assert_array_equal(a, b)


def test_figures_do_not_move_when_the_demonstrations_change_by_rounding(smoke, monkeypatch, tmp_path):
    """A 1e-15 rad change of the demonstrations leaves the figures as they are (to 1e-9 relative).

    With samples drawn as μ + V√Λ z (eigh's eigenvectors, whose signs flip under such a change) the
    smoke figure moved from 7.97 to 4.83 cm under the perturbations of patterns 2 and 5 (two of five tried;
    which ones flip depends on the LAPACK build — measured with numpy's OpenBLAS); with C^{1/2} (psd_sqrt) it
    agrees to 1e-11.  Pattern 2 only since 2026-12-17 (each pattern is a smoke run, 24 s of the suite's budget)."""
    import numpy as np

    from comparisons.demos import planar_tracking as scen
    from comparisons.experiments import tracking as tr

    orig = scen.demos
    ref = smoke[0]["figures"]["cases"]

    def clear():
        tr._models.cache_clear()
        tr._policies.cache_clear()

    for pattern in (2,):
        def perturbed(robot, n, rng, record_dt=0.01, pattern=pattern):
            d = orig(robot, n, rng, record_dt)  # the start stays exact (every demonstration starts at home)
            d.channels["q"] = [q + np.r_[0.0, np.ones(len(q) - 1)][:, None] * 1e-15
                               * np.random.default_rng(pattern).standard_normal(q.shape) for q in d.channels["q"]]
            return d

        monkeypatch.setattr(scen, "demos", perturbed)
        clear()
        try:
            got = run_experiment("tracking", smoke=True, workers=1, out=tmp_path / str(pattern))["figures"]["cases"]
        finally:
            monkeypatch.setattr(scen, "demos", orig)
            clear()
        for case in ("reproduce", "reproduce_plain", "via_a", "drift_robust"):
            a, b = ref[case]["mean_error_cm"]["time_mean"], got[case]["mean_error_cm"]["time_mean"]
            assert math.isclose(a, b, rel_tol=1e-9), (pattern, case, a, b)
