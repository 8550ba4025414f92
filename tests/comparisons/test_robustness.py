"""The ``robustness`` experiment: limits hold, a blow-up is a failure, the JSON's keys, determinism."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from comparisons.experiments import robustness as R
from comparisons.runner import run_experiment
from robots.faults import Fault

#: One seed, the nominal cell and the largest push, every backend, the expert reach only (the primitive's
#: ProMP fit and gains cost more than the rest of the run); pybullet at 200 Hz.
SMALL = {"trials": 1, "controllers": ["expert"], "faults": ["push", "torque_limit"], "push_forces": [400.0]}
#: A cheap single run for the unit tests below.
TINY = replace(R.SMOKE, trials=1, controllers=("expert",))


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    out = tmp_path_factory.mktemp("robustness")
    res = run_experiment("robustness", smoke=True, overrides=SMALL, workers=1, out=out, progress=False)
    return res, out


def _runs(res):
    for t in res["trials"]:
        for cell in t["cells"]:
            for kind, per in cell["runs"].items():
                for backend, r in per.items():
                    yield cell["fault"], kind, backend, r


def test_the_json_has_the_documented_keys(smoke):
    res, out = smoke
    data = json.loads((out / "robustness.json").read_text())
    assert {"settings", "timing", "figures", "trials"} <= set(data)
    assert (out / "robustness.md").read_text().startswith("# robustness")
    assert (out / "robustness-success.png").stat().st_size > 0
    F = data["figures"]
    assert set(F["cells"]) == {"expert"}
    assert set(F["cells"]["expert"]) == {"bayes", "damped", "strict", "qp", "hqp", "placo"}
    for backend, per in F["cells"]["expert"].items():
        assert set(per) == {"nominal", "push", "torque_limit"}
        push = per["push"]["400"]
        for key in ("success_rate", "final_error_cm", "recovery_s"):
            assert {"mean", "ci95", "n"} <= set(push[key]), (backend, key)
        for key in ("success_rate", "final_error_cm"):  # rule P3's headline figures keep their reproductions
            assert len(push[key]["samples"]) == push[key]["n"] == 1, (backend, key)
        assert set(push["worst_ratio"]) == set(R.CHECKS) == set(push["runs_beyond"])
        lo, hi = push["success_rate"]["ci95"]
        assert 0.0 <= lo <= push["success_rate"]["mean"] <= hi <= 1.0


def test_with_limits_on_no_run_exceeds_an_effort_limit(smoke):
    res, _ = smoke
    runs = list(_runs(res))
    assert len(runs) == 3 * 6
    for fault, kind, backend, r in runs:
        assert r["beyond"]["torque"] == 0, (fault, kind, backend, r["reason"])
        assert r["worst_ratio"]["torque"] <= 1 + 1e-6, (fault, kind, backend)


def test_a_run_that_broke_a_limit_is_never_a_success(smoke):
    res, _ = smoke
    for fault, kind, backend, r in _runs(res):
        if not r["ok"]:
            assert not r["success"], (fault, kind, backend)
        if r["success"]:
            assert r["ok"] and r["final_error_cm"] < TINY.success_cm


def test_a_blow_up_without_limits_is_a_failure_not_a_success():
    """Limits off and a 5 kN push on the flange: the arm is flung past its limits; whatever its final error,
    the run is reported as failed."""
    s = replace(TINY, limits=False)
    draw = R.Draw.from_seed(3)
    r = R.run_case("expert", "bayes", "push", 5000.0, draw, s)
    assert not r["ok"] and not r["success"]
    assert r["beyond"]["velocity"] > 0


class NaNSensor(Fault):
    """A broken sensor: from ``t`` on, the measured state is NaN."""

    def __init__(self, t: float):
        self.t = t

    def measure(self, k, t, q, qd):
        return (np.full_like(q, np.nan), qd) if t >= self.t else (q, qd)


def test_a_plant_gone_non_finite_is_a_failure_even_with_the_arm_at_its_goal():
    """The sensor fails at 0.9 s of a 1 s reach, when the arm is already at the goal: the run stops, and it
    is a failure."""
    draw = R.Draw.from_seed(3)
    r = R.run_case("expert", "bayes", "nominal", 0.0, draw, TINY, extra_faults=[NaNSensor(0.9)])
    assert not r["ok"] and not r["success"]
    assert "non-finite" in r["reason"]
    assert r["final_error_cm"] is not None and r["final_error_cm"] < TINY.success_cm


def test_same_seed_same_numbers():
    draw = R.Draw.from_seed(11)
    assert np.array_equal(draw.goal, R.Draw.from_seed(11).goal)
    a = R.run_case("expert", "qp", "push", 100.0, draw, TINY)
    b = R.run_case("expert", "qp", "push", 100.0, R.Draw.from_seed(11), TINY)
    assert a == b
    c = R.run_case("expert", "qp", "push", 100.0, R.Draw.from_seed(12), TINY)
    assert c["final_error_cm"] != a["final_error_cm"]


def test_wilson_interval_and_recovery_rule():
    lo, hi = R.wilson(0, 10)
    assert lo == 0.0 and hi == pytest.approx(1.96 ** 2 / (10 + 1.96 ** 2), abs=1e-4)  # 0/10: [0, 0.2775]
    lo, hi = R.wilson(10, 10)
    assert lo == pytest.approx(10 / (10 + 1.96 ** 2), abs=1e-4) and hi == pytest.approx(1.0)
    lo, hi = R.wilson(5, 10)
    assert lo == pytest.approx(0.2366, abs=1e-4) and hi == pytest.approx(0.7634, abs=1e-4)
    t = [0.0, 0.1, 0.2, 0.3, 0.4, 0.5]
    assert R.recovery_time(t, [0.0, 0.05, 0.03, 0.01, 0.01, 0.01], 0.1, 0.02) == pytest.approx(0.2)
    assert R.recovery_time(t, [0.0, 0.01, 0.01, 0.01, 0.01, 0.01], 0.1, 0.02) == 0.0
    assert R.recovery_time(t, [0.0, 0.01, 0.01, 0.01, 0.01, 0.05], 0.1, 0.02) is None
    assert R.recovery_time(t, [0.0, 0.05, 0.01, np.nan, 0.01, 0.01], 0.1, 0.02) == pytest.approx(0.3)


def _run(ok=True, completed=True, err=0.5, success=None):
    return {"ok": ok, "completed": completed, "reason": "", "final_error_cm": err,
            "success": (ok and completed and err is not None and err < 2.0) if success is None else success,
            "worst_ratio": {}, "beyond": {}}


def test_a_run_that_did_not_complete_is_no_success_at_any_tolerance():
    """A run stopped early (``completed`` false) with its arm 0.5 cm from the goal and no limit broken: not a
    success at 1, 2 or 5 cm.  (The tolerance table once read ``ok`` and the error only, and counted it.)"""
    cell = R.summarize_cell([_run(completed=False), _run()])
    for tol in ("1", "2", "5"):
        assert cell["success_by_tolerance_cm"][tol]["mean"] == 0.5, tol
    assert cell["success_rate"]["mean"] == 0.5
    assert not R.is_success(_run(completed=False), 5.0) and R.is_success(_run(), 1.0)


def test_the_paired_difference_is_seed_by_seed_and_drops_only_unscored_seeds():
    """Backend a: errors 1, 2, 3 cm and one lost run; reference b: 0.5 cm less on each scored seed.  The paired
    final-error difference is +0.5 on three seeds (one dropped) and its interval excludes zero; the success
    difference counts every seed."""
    a = [_run(err=1.0), _run(err=2.0), _run(err=3.0), _run(ok=False, err=None)]
    b = [_run(err=0.5), _run(err=1.5), _run(err=2.5), _run(err=0.1)]
    d = R.paired_cell(a, b)
    e = d["final_error_cm"]
    assert e["n"] == 3 and e["dropped"] == 1 and e["mean"] == pytest.approx(0.5) and e["verdict"] == "larger"
    assert d["success"]["n"] == 4 and d["success"]["mean"] == pytest.approx((2 - 4) / 4)
    with pytest.raises(ValueError, match="same seeds"):
        R.paired_cell(a[:2], b)


def test_the_report_has_the_paired_verdicts_and_the_protocol(smoke):
    res, out = smoke
    text = (out / "robustness.md").read_text()
    assert "## Paired against `bayes`" in text and "## Protocol (docs/protocol.md)" in text
    paired = res["figures"]["paired"]["expert"]
    assert set(paired) == {f"{b}_minus_bayes" for b in ("damped", "strict", "qp", "hqp", "placo")}


def test_p1_chooses_the_primitives_settings_on_their_demonstrations():
    """At a 2-candidate grid (cheap): each of the two ProMPs gets P1's choice from its own demonstrations, and the
    trial's record names it with its held-out score (the rule's branches: tests/comparisons/test_promp_choice.py)."""
    s = replace(TINY, controllers=("primitive",), demos=3, p1_n_basis=(5, 10), p1_shrinkage=(0.5,),
                p1_targets=("diagonal",))
    chosen = R._primitive(R.primitive_key(s))["chosen"]
    assert set(chosen) == {"bottle/joint", "bottle/ee"}
    for rec in chosen.values():
        assert rec["setting"]["n_basis"] in (5, 10) and rec["held_out_nats"] is not None
        assert rec["rule"] == "P1, leave-one-out over 2 candidates" and rec["demos"] == 3
    assert R.primitive_key(replace(s, protocol="fixed")) != R.primitive_key(s)


def test_the_primitive_is_learned_from_the_drawn_demonstrations_by_default():
    """``demonstrations = "drawn"`` (the default) fits the bottle on :mod:`comparisons.demos.iiwa_library`'s
    draws; ``"authored"`` on the hand-made envelopes' — the same generators library-adaptation takes, so the
    primitive is that experiment's first."""
    from comparisons.demos import iiwa_library, iiwa_library_authored
    from comparisons.experiments.library_adaptation import scenario

    assert R.FULL.demonstrations == "drawn"
    assert scenario("drawn") is iiwa_library and scenario("authored") is iiwa_library_authored
    s = replace(TINY, controllers=("primitive",), demos=3, protocol="fixed")
    drawn, authored = (R._primitive(R.primitive_key(replace(s, demonstrations=g))) for g in ("drawn", "authored"))
    assert not np.allclose(drawn["joint"].mean_w, authored["joint"].mean_w)
    robot = R._robot()
    d = iiwa_library.library_demos(robot, "bottle", 3, np.random.default_rng(s.demo_seed), posture_ramp=True)
    fit = R.promp_choice.fit(d.times, d.channels["q"], drawn["chosen"]["bottle/joint"])
    np.testing.assert_array_equal(fit.mean_w, drawn["joint"].mean_w)
