"""tracking at smoke size: structure, the protocol's rules (P1, P2, P3), the qualitative claims of Sec. V-A,
reproducibility."""

import json
import math

import numpy as np
import pytest

from comparisons.demos.planar_tracking import VIA_POINTS, VIA_TIME
from comparisons.experiments import protocol
from comparisons.experiments import tracking as tr
from comparisons.runner import run_experiment
from wbc.config import SolverConfig
from wbc.errors import ConfigError

CASES = tr.SAMPLED
SMALL_P1 = protocol.p1_grid((5, 10), (0.0, 0.5), ("diagonal",))


def _clear():
    tr._models.cache_clear()
    tr._policies.cache_clear()
    tr._CHOICES.clear()


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    """The smoke run under the protocol (rules P1 and P2 run as in a full run) with their grids cut to 3 P1
    candidates, K^SC ∈ {0.1, 0.4} (+ off) and λ ∈ {1e-3, 1}; 3 trials, 2 validation reproductions."""
    out = tmp_path_factory.mktemp("tracking")
    real = protocol.choose_promp_settings
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(tr, "choose_promp_settings", lambda t, y: real(t, y, SMALL_P1))
        mp.setattr(tr, "P2_KSC", (0.1, 0.4))
        mp.setattr(tr, "P2_LAMBDAS", (1e-3, 1.0))
        _clear()
        try:
            result = run_experiment("tracking", smoke=True, workers=1, out=out,
                                    overrides={"trials": 3, "validation_rollouts": 2})
        finally:
            _clear()
    return result, out


@pytest.fixture(scope="module")
def fixed2():
    """One trial (and the mean-command one) with today's fixed choices (``protocol = "fixed"``: no P1, no
    validation runs)."""
    _clear()
    return run_experiment("tracking", smoke=True, seed=3, workers=1, overrides={"trials": 1, "protocol": "fixed"})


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
    assert set(figs["protocol"]) >= {"promp", "values", "records"}
    md = (out / "tracking.md").read_text()
    assert md.startswith("# tracking") and "## Protocol" in md and "(rule P3)" in md
    for png in ("tracking-distribution.png", "tracking-configurations.png"):
        assert (out / png).stat().st_size > 1000


def test_headline_paths_name_headline_figures_and_every_sweep_is_a_setting(smoke):
    from comparisons.experiments.common import is_headline

    figs = smoke[0]["figures"]
    for path in tr.Tracking.headline:
        node = figs
        for part in path.split("/"):
            node = node[part]
        assert node and all(is_headline(v) for v in node.values()), path
    for field, values in tr.Tracking.sensitivity.items():
        for v in values:
            assert getattr(tr.FULL.replace({field: v}), field) == v
    with pytest.raises(ConfigError, match="ksc_fraction"):
        tr.FULL.replace({"ksc_fraction": -0.1})
    with pytest.raises(ConfigError, match="ksc_fraction"):
        tr.FULL.replace({"ksc_fraction": "on"})


def test_paired_differences_are_the_per_reproduction_differences(smoke):
    """Each paired difference is a − b of the two cases' own headline samples, reproduction by reproduction."""
    figs = smoke[0]["figures"]
    for name, (a, b, key) in tr.PAIRS.items():
        sa, sb = figs["per_rollout"][a][key]["samples"], figs["per_rollout"][b][key]["samples"]
        want = [x - y for x, y in zip(sa, sb) if x is not None and y is not None]
        d = figs["paired"][name]
        assert d["samples"] == pytest.approx(want) and d["n"] == len(want)
        assert d["mean"] == pytest.approx(np.mean(want))
        lo, hi = d["ci95"]
        assert (d["verdict"] == "not distinguishable") == (lo <= 0.0 <= hi)


def test_every_p2_choice_follows_its_rule(smoke):
    """The chosen value is the best candidate by the rule's order, recomputed here from the printed scores."""
    recs = {r["parameter"]: r for r in smoke[0]["figures"]["protocol"]["records"]}
    assert len(recs) == 3
    inf = math.inf

    ours = recs["K^SC fraction, ours (reproduce, via-points)"]
    assert ours["grid"] == ["off", 0.1, 0.4]
    key = [(s["within_1cm"], -(s["via_cm"] if s["via_cm"] is not None else inf)) for s in ours["scores"]]
    best = max(key)
    assert ours["chosen"] == ours["grid"][key.index(best)]  # the first of the best: a tie goes to "off"

    drift = recs["K^SC fraction, drift (robust arm)"]
    assert "off" not in drift["grid"]
    key = [(s["in_band"], -(s["distance_cm"] if s["distance_cm"] is not None else inf)) for s in drift["scores"]]
    assert drift["chosen"] == drift["grid"][key.index(max(key))]

    lam = recs["λ of damped"]
    key = [(s["within_1cm"], -(s["via_cm"] if s["via_cm"] is not None else inf)) for s in lam["scores"]]
    last_best = len(key) - 1 - key[::-1].index(max(key))  # a tie goes to the larger λ
    assert lam["chosen"] == lam["grid"][last_best]
    values = smoke[0]["figures"]["protocol"]["values"]
    assert f"{values['damped_lambda']:.3g}" == lam["chosen"] and values["ksc_fraction"] == ours["chosen"]


def test_p1_chose_from_its_grid_on_the_training_demonstrations(smoke):
    promp = smoke[0]["figures"]["protocol"]["promp"]
    for name in ("joint", "ee"):
        c = promp[name]
        assert {k: c[k] for k in ("n_basis", "shrinkage", "shrinkage_target")} in SMALL_P1
        assert all(r.startswith("P1: ") for r in c["rule"].values())
        assert c["p1_best"] == {k: c[k] for k in ("n_basis", "shrinkage", "shrinkage_target")}
        assert c["held_out_nats"] is not None and c["held_out_nats_fixed"] is None  # (15, 0.5, blocks) not in the grid


def test_a_fixed_value_overrides_its_rule_alone():
    """n_basis given: P1 still chooses the shrinkage (on its grid), and the rule says which field was fixed."""
    import robots
    from comparisons.demos import planar_tracking as scen

    demos = scen.demos(robots.load("planar7"), 4, np.random.default_rng(0))
    real = protocol.choose_promp_settings
    s = {"n_basis": 5, "shrinkage": None, "shrinkage_target": None, "protocol": "protocol"}
    import unittest.mock as um

    with um.patch.object(tr, "choose_promp_settings", lambda t, y: real(t, y, protocol.p1_grid((10,), (0.0, 0.5), ("blocks",)))):
        c = tr.promp_setting(demos.times, demos.channels["ee"], s)
    assert c["n_basis"] == 5 and c["rule"]["n_basis"] == "fixed in [experiment]"
    assert c["shrinkage"] == c["p1_best"]["shrinkage"] and c["rule"]["shrinkage"].startswith("P1: ")
    f = tr.promp_setting(demos.times, demos.channels["ee"], {**s, "protocol": "fixed"})
    assert (f["n_basis"], f["shrinkage"], f["shrinkage_target"]) == (5, 0.5, "blocks") and "p1_best" not in f


def test_fixed_protocol_is_todays_choices_without_any_validation_run(monkeypatch):
    def no_validation(key, which="train"):
        raise AssertionError(f"validation models built for {which}")

    settings = tr.SMOKE.replace({"protocol": "fixed", "damped_lambda": 0.3})
    monkeypatch.setattr(tr, "_models", no_validation)
    tr._CHOICES.clear()
    ch = tr.choices(settings, SolverConfig("bayes"))
    assert ch["values"] == {**{k: tr.FIXED[k] for k in ("ksc_fraction", "drift_ksc_fraction")}, "damped_lambda": 0.3}
    rules = [r["rule"] for r in ch["records"]]
    assert rules[-1] == "fixed in [experiment]" and all(r.startswith('protocol = "fixed"') for r in rules[:2])
    tr._CHOICES.clear()


def test_validation_uses_its_own_demonstration_set():
    from comparisons.experiments.protocol import validation_demo_seed

    assert validation_demo_seed(7, 0) != 7
    key = tr.settings_key(tr.SMOKE.replace({"protocol": "fixed", "demos": 2}), tr.MODEL_KEYS)
    train, val = tr._models(key, "train"), tr._models(key, "validation")
    assert not np.allclose(train["demos"].channels["ee"][0], val["demos"].channels["ee"][0])
    assert val["chosen"] == train["chosen"]  # fitted with the training set's settings
    tr._models.cache_clear()


def test_demonstrations_are_tight_at_a_third_of_a_second(smoke):
    """The scenario: low end-effector variability at t = 0.33 s, loose at 0.66 s; each via-point within 2σ
    of the demonstrations at 0.66 s on each axis (the generator's docstring says so)."""
    m = smoke[0]["figures"]["model"]
    assert max(m["demo_std_cm_at_0.33"]) < 2.0
    assert min(m["demo_std_cm_at_0.66"]) > 10.0
    mean, std = np.asarray(m["demo_mean_m_at_0.66"]), np.asarray(m["demo_std_cm_at_0.66"]) / 100
    for via in VIA_POINTS.values():
        assert np.all(np.abs(via - mean) < 2 * std)


def test_via_points_are_reached_without_ik(smoke):
    """Fig. 2: conditioning the task-space ProMP alone moves the mean-command reproduction through each
    via-point (< 1 cm); the unconditioned reproduction passes far from it."""
    figs = smoke[0]["figures"]
    for via in ("via_a", "via_b"):
        assert figs["backends"][via]["ours"]["via_distance_cm"] < 1.0
        series = figs["cases"]["reproduce"]["series"]
        i = min(range(len(series["t"])), key=lambda k: abs(series["t"][k] - VIA_TIME))
        assert 100 * math.dist(series["mean"][i], VIA_POINTS[via]) > 10.0


def test_robust_tracking_recovers_where_the_plain_controller_drifts(smoke):
    """Fig. 3 row 4 as rule P3 states it: plain − robust distance from the demonstrated mean, paired on the
    same pushed starts, has an interval above 0."""
    figs = smoke[0]["figures"]
    d = figs["paired"]["drift_plain_minus_robust_distance_cm"]
    assert d["verdict"] == "larger" and d["dropped"] == 0
    assert figs["cases"]["drift_robust"]["failed"] == 0


def test_same_seed_same_numbers_serial_and_parallel(fixed2):
    b = run_experiment("tracking", smoke=True, seed=3, workers=2, overrides={"trials": 1, "protocol": "fixed"})
    assert json.dumps(fixed2["figures"], sort_keys=True) == json.dumps(b["figures"], sort_keys=True)
    assert fixed2["settings"]["trial_seeds"] == b["settings"]["trial_seeds"]


def test_demonstrations_start_at_rest_and_round_trip(tmp_path):
    import robots
    from comparisons.demos import planar_tracking as scen
    from comparisons.demos.format import load_demos, save_demos

    robot = robots.load("planar7")
    demos = scen.demos(robot, 2, np.random.default_rng(0))
    for q, task in zip(demos.channels["q"], demos.meta["tasks"]):
        np.testing.assert_array_equal(q[0], task["start_q"])  # the first sample is the exact start
        # the joints start at rest: after 50 ms they have moved by 7.7 mrad at most (measured over ten
        # demonstrations: the 1 mrad noise and the reference's slow start), where a posture target set at once
        # would start them at k_n × offset ≈ 0.5 rad/s, 25 mrad by then
        assert np.abs(q[5] - q[0]).max() < 0.012
    save_demos(demos, tmp_path / "d.npz")
    back = load_demos(tmp_path / "d.npz")
    assert back.meta == demos.meta
    for a, b in zip(back.channels["ee"], demos.channels["ee"]):
        np.testing.assert_array_equal(a, b)


def test_figures_do_not_move_when_the_demonstrations_change_by_rounding(fixed2, monkeypatch):
    """A 1e-15 rad change of the demonstrations leaves the figures as they are (to 1e-6 relative).

    With samples drawn as μ + V√Λ z (eigh's eigenvectors, whose signs flip under such a change) the
    smoke figure moved from 7.97 to 4.83 cm under the perturbations of patterns 2 and 5 (two of five tried;
    which ones flip depends on the LAPACK build — measured with numpy's OpenBLAS); with C^{1/2} (psd_sqrt) it
    agreed to 1e-11.  Since the demonstrations draw their starts (2026-12-17) the reproduce figure moves by
    6e-8 relative under pattern 2 (5.987082291 → 5.987082668 cm, measured), so the tolerance is 1e-6: far
    below the 40 % of the sign flip that this test pins.  Pattern 2 only, on the one-trial fixed-protocol run."""
    from comparisons.demos import planar_tracking as scen

    orig = scen.demos
    ref = fixed2["figures"]["per_rollout"]

    def perturbed(robot, n, rng, record_dt=0.01):
        d = orig(robot, n, rng, record_dt)  # the start stays exact
        d.channels["q"] = [q + np.r_[0.0, np.ones(len(q) - 1)][:, None] * 1e-15
                           * np.random.default_rng(2).standard_normal(q.shape) for q in d.channels["q"]]
        return d

    monkeypatch.setattr(scen, "demos", perturbed)
    _clear()
    try:
        got = run_experiment("tracking", smoke=True, seed=3, workers=1,
                             overrides={"trials": 1, "protocol": "fixed"})["figures"]["per_rollout"]
    finally:
        monkeypatch.setattr(scen, "demos", orig)
        _clear()
    for case in ("reproduce", "reproduce_plain", "via_a", "drift_robust"):
        a, b = ref[case]["distance_cm"]["samples"][0], got[case]["distance_cm"]["samples"][0]
        assert math.isclose(a, b, rel_tol=1e-6), (case, a, b)
