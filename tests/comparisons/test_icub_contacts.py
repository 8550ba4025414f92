"""icub-contacts at smoke size: scenario, structure, the qualitative claim, reproducibility."""

import json

import numpy as np
import pytest

import robots
from comparisons.demos import icub_reaching as scen
from comparisons.demos.format import load_demos, save_demos
from comparisons.experiments.icub_contacts import COMBOS, combo_key
from comparisons.runner import run_experiment


@pytest.fixture(scope="module")
def icub():
    return robots.load("icub")


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    out = tmp_path_factory.mktemp("icub")
    return run_experiment("icub-contacts", smoke=True, workers=1, out=out), out


def test_scenario_every_pair_is_reachable(icub):
    """The nine combinations exist: torso + both arms reach each contact/object pair within the limits."""
    lo, hi = icub.position_limits
    for contact, obj in COMBOS:
        q, err = scen.reach_check(icub, {"left_hand": scen.CONTACTS[contact], "right_hand": scen.OBJECTS[obj]})
        assert err < 1e-4, (contact, obj, err)
        assert np.all(q >= lo) and np.all(q <= hi)


def test_support_polygon_and_margin(icub):
    home = scen.home_posture(icub)
    poly = scen.support_polygon(icub, home)
    span = poly.max(axis=0) - poly.min(axis=0)
    assert span[0] == pytest.approx(0.16, abs=1e-3)            # one sole's length
    assert span[1] == pytest.approx(0.140 + 2 * 0.005 + 0.072, abs=2e-3)  # soles 14 cm apart, boxes 5 mm out, 7.2 cm wide
    centre = poly.mean(axis=0)
    assert scen.polygon_margin(poly, centre) > 0.05
    assert scen.polygon_margin(poly, centre + np.array([0.5, 0.0])) == pytest.approx(-(0.5 - (poly[:, 0].max() - centre[0])), abs=1e-3)
    # the left hand's contact ahead of the feet enlarges the polygon towards it
    supp = scen.support_polygon(icub, home, [scen.CONTACTS["green"]])
    p = np.array([poly[:, 0].min() - 0.02, -0.05])
    assert scen.polygon_margin(poly, p) < 0 < scen.polygon_margin(supp, p)


def test_single_arm_demonstrations_move_one_arm(icub, tmp_path):
    d = scen.task_demos(icub, "left", "blue", 2, np.random.default_rng(0), record_dt=0.02, sub_dt=0.005)
    save_demos(d, tmp_path / "blue.npz")
    back = load_demos(tmp_path / "blue.npz")
    assert back.meta == d.meta and all(np.array_equal(a, b) for a, b in zip(back.channels["q"], d.channels["q"]))
    legs, right = scen.leg_joints(icub), scen.arm_joints(icub, "right")
    for q, x in zip(d.channels["q"], d.channels["hand"]):
        assert np.abs(q[:, legs] - q[0, legs]).max() < 0.01          # legs held (measurement noise only)
        assert np.abs(q[:, right] - q[0, right]).max() < 0.3          # idle arm near its rest posture
        assert np.linalg.norm(x[-1] - scen.CONTACTS["blue"]) < 0.05   # the left hand got there


def test_json_and_figures(smoke):
    result, out = smoke
    data = json.loads((out / "icub-contacts.json").read_text())
    assert set(data) >= {"figures", "settings", "timing", "trials"}
    for c in COMBOS:
        row = data["figures"]["combos"][combo_key(*c)]
        for case in ("ours", "joint_prior", "strict", "tight_prior"):
            for k in ("left_error_cm", "right_error_cm", "com_margin_min_cm", "com_margin_end_with_contact_cm"):
                assert set(row[case][k]) >= {"mean", "std", "n"}
    md = (out / "icub-contacts.md").read_text()
    assert md.startswith("# icub-contacts") and "Blue — Marker" in md and "| 2.38 ± 0.91 |" in md
    for f in ("icub-contacts-errors.png", "icub-contacts-com.png", "icub-contacts-priority.png"):
        assert (out / f).stat().st_size > 1000


def test_unseen_combinations_reach_both_targets(smoke):
    """Sec. V-D: all nine combinations, none demonstrated, reproduce both single-arm primitives."""
    figs = smoke[0]["figures"]
    assert figs["overall"]["failed"] == 0
    for c in COMBOS:
        o = figs["combos"][combo_key(*c)]["ours"]
        for side in ("left", "right"):
            assert o[f"{side}_error_cm"]["mean"] < 2.0, (c, side)       # paper: 1.7–4.2 cm on the robot
            assert o[f"{side}_deviation_cm"]["mean"] < 1.0, (c, side)   # followed its own primitive
        # combining costs little against each primitive reproduced alone
        for side, name in zip(("left", "right"), c):
            alone = figs["alone"][name]["deviation_cm"]["mean"]
            assert abs(o[f"{side}_deviation_cm"]["mean"] - alone) < 0.5, (c, side)
        # the kinematic contact enlarges the support where the CoM is
        assert o["com_margin_end_with_contact_cm"]["mean"] > o["com_margin_end_cm"]["mean"]
    # a prior that competes with the tasks (σ_free = 10 rad/s²) leaks into them
    tight = np.mean([figs["combos"][combo_key(*c)]["tight_prior"]["left_deviation_cm"]["mean"] for c in COMBOS])
    ours = np.mean([figs["combos"][combo_key(*c)]["ours"]["left_deviation_cm"]["mean"] for c in COMBOS])
    assert tight > 2 * ours


def test_same_seed_same_numbers_serial_and_parallel():
    kw = dict(smoke=True, seed=5, trials=2, overrides={"strict_case": False, "alone_case": False,
                                                        "ablation_prior_free": None, "joint_prior_case": False})
    a = run_experiment("icub-contacts", workers=1, **kw)
    b = run_experiment("icub-contacts", workers=2, **kw)
    assert json.dumps(a["figures"], sort_keys=True) == json.dumps(b["figures"], sort_keys=True)
    assert a["settings"]["trial_seeds"] == b["settings"]["trial_seeds"]
