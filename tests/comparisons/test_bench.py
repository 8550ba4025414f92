"""The benchmarks beside the command line: one timer with one semantics, every bench's figures."""

import json
import math

import numpy as np
import pytest

from comparisons.bench import BENCHES
from comparisons.bench.timer import median_us


def test_the_timer_warms_up_on_the_last_arguments_then_cycles_through_all_of_them():
    calls = []
    median_us(calls.append, [("a",), ("b",), ("c",)], min_calls=7, min_time=0.0)
    assert calls == ["c", "a", "b", "c", "a", "b", "c", "a"]  # one warm-up, then exactly min_calls timed


def test_the_timer_runs_for_min_time_but_never_beyond_max_calls():
    calls = []
    median_us(lambda: calls.append(1), min_calls=3, min_time=0.05, max_calls=10)
    assert len(calls) == 1 + 10
    calls.clear()
    median_us(lambda: calls.append(1), min_calls=3, min_time=10.0, max_calls=50)
    assert len(calls) == 51


def test_the_timer_gives_the_median_of_single_calls_in_microseconds():
    import time

    def sleep(s):
        time.sleep(s)

    us = median_us(sleep, [(0.002,), (0.002,), (0.03,)], min_calls=9, min_time=0.0)  # one slow call in three
    assert 1.9e3 < us < 1.5e4


def test_every_bench_of_the_command_line_is_a_module_with_main():
    from importlib import import_module

    assert set(BENCHES) == {"solvers", "promp", "robots", "control"}
    for module in BENCHES.values():
        assert callable(import_module(module).main)
    with pytest.raises(ImportError):
        import_module("wbc.bench")


def test_promp_bench_runs_and_writes_json(tmp_path):
    from comparisons.bench.promp import run_bench

    path = tmp_path / "b.json"
    res = run_bench(str(path))
    assert json.loads(path.read_text()) == json.loads(json.dumps(res))
    for key in ("ours_fit_us", "ours_condition_us", "ours_gains_us", "ours_gains_plus_robust_us"):
        assert res[key] > 0
    assert res["workload"] == {"demos": 10, "steps": 1000, "dims": 7, "n_basis": 20}


def test_robots_bench_reports_every_metric():
    from comparisons.bench.plants import run_bench

    res = run_bench(("planar7",), n_states=5, sim_seconds=0.02)
    keys = {"kinematics_us", "cached_us", "crba_us", "nle_us", "distance_us", "link_distances_us",
            "sim_speed_raw", "sim_speed_computed_torque", "sim_speed_kinematic"}
    assert keys <= set(res["planar7"]) and all(v > 0 for v in res["planar7"].values())


def test_the_floating_icub_rows_have_our_step_and_placos_dynamics_solver_in_the_same_run():
    pytest.importorskip("placo")
    from comparisons.bench.control import FLOATING_SOLVERS, floating_rows

    rows = floating_rows(n_states=3)
    assert [r["solver"] for r in rows] == [label for label, *_ in FLOATING_SOLVERS]
    for r in rows:
        assert r["robot"] == "icub_floating" and "placo_error" not in r
        assert r["step_us"] > 0 and r["placo_dynamics_us"] > 0
        assert r["ratio_to_placo_dynamics"] == pytest.approx(r["step_us"] / r["placo_dynamics_us"])
    json.dumps(rows)


def test_the_pose_collision_row_has_our_step_and_placos_in_the_same_run():
    pytest.importorskip("placo")
    from comparisons.bench.collision import POSE_COLLISION_SOLVERS, pose_collision_rows
    from wbc.blas import blas_threads

    with blas_threads(1):  # as the command line runs it (wbc.blas)
        rows = pose_collision_rows(n_states=3, repeat=1)
    assert [r["solver"] for r in rows] == [label for label, *_ in POSE_COLLISION_SOLVERS]
    for r in rows:
        assert r["robot"] == "iiwa_pose_collision" and r["pairs"] == 10 and "placo_error" not in r
        assert {"robot", "solver", "step_us", "placo_us", "ratio_to_placo"} <= set(r)
        assert 0 < r["step_us"] < math.inf and 0 < r["placo_us"] < math.inf
        assert r["ratio_to_placo"] == pytest.approx(r["step_us"] / r["placo_us"])
    assert len({r["placo_us"] for r in rows}) == 1  # one placo figure, measured once in the run
    json.dumps(rows)


def test_placo_in_the_pose_collision_row_sees_our_ten_distances_and_solves_our_problem_where_no_row_binds():
    """placo's ``distances()`` are ours (same hulls, same pairs: agree to 1e-15 when measured, 1e-9 asked),
    and where none of our 10 collision rows binds its q̈ is our ``qp`` q̈: the same pose task, prior, gains
    and weights.  Tolerance 1e-3 relative, set after measuring ≤ 2.5e-4 on 30 states (the remainder is
    placo's torque cost 1e-3 and its regularisation).  Where a row binds the two dampers differ
    (docs/peers.md), so those states are only counted."""
    pytest.importorskip("placo")
    import robots
    from comparisons.bench.collision import (POSE_COLLISION, pose_collision_controller, pose_collision_states,
                                             placo_pose_collision, ten_pair_scene)
    from tasks.collision import CollisionLimits

    robot = robots.load("kuka_iiwa")
    scene = ten_pair_scene(robot)
    step, pr = placo_pose_collision(robot, scene)
    ours = pose_collision_controller(robot, "qp", scene)
    p = POSE_COLLISION
    rows = CollisionLimits(scene, d_safe=p["d_safe"], activation=p["activation"], horizon=p["horizon"], dt=1e-3)
    names = [g.name.rsplit("_", 1)[0] for g in pr.collision_model.geometryObjects]
    compared = 0
    for q, qd in pose_collision_states(12, seed=1):
        res = step(q, qd)
        assert res.success
        theirs = {(names[d.objA], names[d.objB]): d.min_distance for d in pr.distances()}
        d = scene.distances(q)
        assert set(theirs) == set(d.pairs)
        np.testing.assert_allclose([theirs[pair] for pair in d.pairs], d.distance, atol=1e-9)
        qdd = ours.step(q, qd, 0.0).qdd
        lim = rows.limits(robot, q, qd)
        if (lim.h - lim.G @ qdd).min() > 1.0:
            compared += 1
            np.testing.assert_allclose(np.asarray(res.qdd)[6:], qdd, atol=1e-3 * np.abs(qdd).max())
    assert compared >= 8


def test_the_machine_reference_is_measured_and_printed_beside_the_ratios():
    """issue 15: figures from different machines are compared through a fixed pure-Python loop, a Python call and
    a small numpy operation measured in the same run (only their form is checked here: no timing assertion)."""
    import math

    from comparisons.bench.control import table
    from comparisons.bench.timer import machine_reference

    import platform

    ref = machine_reference(repeat=1)
    speed = ("python_loop_ms", "python_call_ns", "numpy_add_us")
    assert set(ref) == {*speed, "python", "cpu", "cores", "load"}
    assert all(math.isfinite(ref[k]) and ref[k] > 0 for k in speed)
    assert ref["python"].endswith(platform.python_version()) and ref["cpu"] and ref["cores"] >= 1
    text = table({"rows": [], "sim_speed": {}, "machine": ref})
    assert "machine reference: a 1,000,000-step pure-Python loop" in text
    assert f"{ref['python']} on {ref['cpu']} ({ref['cores']} cores" in text


def test_the_floor_times_the_compiled_calls_of_the_planned_step():
    """``floor_us``: the planned bayes step's kinematic pass, compiled cascade and rnea timed alone on the step's
    own inputs (only its form and the route it requires are checked: no timing assertion), and printed."""
    import math

    import robots
    from comparisons.bench.control import controller, floor_us, nominal, table
    from wbc.solvers import make_solver

    robot = robots.load("kuka_iiwa")
    rng = np.random.default_rng(0)
    states = [(nominal(robot) + 0.01 * rng.standard_normal(robot.nv), np.zeros(robot.nv)) for _ in range(3)]
    fl = floor_us(controller(robot, make_solver("bayes")), states, repeat=1)
    assert fl is not None and math.isfinite(fl) and fl > 0
    assert floor_us(controller(robot, make_solver("qp")), states, repeat=1) is None  # not the fused route
    row = {"robot": "kuka_iiwa", "solver": "bayes", "limits": False, "step_us": 2 * fl, "calls_per_step": 24.0,
           "placo_us": fl, "ratio_to_placo": 2.0, "placo_set_joint_us": fl, "ratio_to_placo_set_joint": 2.0,
           "floor_us": fl, "floor_ratio_to_placo": 1.0}
    assert "its compiled calls alone" in table({"rows": [row], "sim_speed": {}})
