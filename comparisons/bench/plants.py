"""``wbc bench robots``: micro-benchmarks of the robot models and the plants.

:func:`run_bench` returns, per robot, the median µs per call
(:func:`~comparisons.bench.timer.median_us`, each of ``n_states`` states five
times) of

* ``kinematics``: frame position + frame Jacobian + J̇q̇ of one frame at a new
  state (what one frame task costs per control step, through this package);
* ``crba``: :meth:`mass_matrix` at a new q;
* ``nle``: :meth:`nonlinear_effects` at a new (q, qd);
* ``cached``: the same three kinematic queries again at the same state;

``distance_us`` / ``link_distances_us``: one robot-sphere distance query
(``min_distance`` / ``link_distances``, 0.5 m search radius) at a fixed q;

and the speed of the 1 kHz pybullet loop in simulated seconds per wall-clock
second: ``sim_speed_raw`` (gravity-compensation torques from pinocchio,
``step_torque``) and ``sim_speed_computed_torque`` (``step_acceleration``:
M q̈ + h from pinocchio, then pybullet).
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from robots import BulletPlant, KinematicPlant, load

from .timer import median_us

#: The frame timed on each preset.
BENCH_FRAME = {"planar7": "ee", "planar_two_arm": "left_ee", "kuka_iiwa": "ee", "icub": "right_hand"}


def _median_us(fn, states, repeat: int = 5) -> float:
    """µs per call of ``fn(*s)``: every state ``repeat`` times (:func:`~comparisons.bench.timer.median_us`)."""
    return median_us(fn, states, min_calls=repeat * len(states), min_time=0.0)


def bench_robot(name: str, n_states: int = 200, sim_seconds: float = 0.5, seed: int = 0) -> dict[str, float]:
    """Timings of one preset (see the module docstring)."""
    r = load(name)
    rng = np.random.default_rng(seed)
    f = BENCH_FRAME.get(name, r.frames[-1])
    qs = [r.random_configuration(rng) for _ in range(n_states)]
    qds = [rng.normal(size=r.nv) for _ in range(n_states)]

    def kin(q, qd):
        r.frame_position(q, f)
        r.frame_jacobian(q, f)
        r.frame_jdot_qd(q, qd, f)

    out: dict[str, float] = {"nv": float(r.nv)}
    out["kinematics_us"] = _median_us(kin, list(zip(qs, qds)))
    q0, qd0 = qs[0], qds[0]
    kin(q0, qd0)
    out["cached_us"] = _median_us(kin, [(q0, qd0)] * n_states)
    out["crba_us"] = _median_us(lambda q: r.mass_matrix(q), [(q,) for q in qs])
    out["nle_us"] = _median_us(lambda q, qd: r.nonlinear_effects(q, qd), list(zip(qs, qds)))
    n_steps = int(sim_seconds / 1e-3)
    with BulletPlant(r) as p:
        p.reset(r.random_configuration(rng, margin=0.5))
        t0 = time.perf_counter()
        for _ in range(n_steps):
            p.step_torque(r.gravity_torques(p.q))
        out["sim_speed_raw"] = sim_seconds / (time.perf_counter() - t0)
        t0 = time.perf_counter()
        zero = np.zeros(r.nv)
        for _ in range(n_steps):
            p.step_acceleration(zero)
        out["sim_speed_computed_torque"] = sim_seconds / (time.perf_counter() - t0)
    with KinematicPlant(r) as k:
        k.reset(r.random_configuration(rng, margin=0.5))
        c = r.frame_position(k.q, f)
        s = k.add_sphere(c + np.array([0.0, 0.0, 0.2]), 0.05)
        k.min_distance(s, 0.5)  # first call builds the geometry world
        out["distance_us"] = _median_us(lambda: k.min_distance(s, 0.5), [()] * 50)
        out["link_distances_us"] = _median_us(lambda: k.link_distances(s, 0.5), [()] * 50)
        t0 = time.perf_counter()
        zero = np.zeros(r.nv)
        for _ in range(n_steps):
            k.step_acceleration(zero)
        out["sim_speed_kinematic"] = sim_seconds / (time.perf_counter() - t0)
    return out


def run_bench(robots: Sequence[str] = ("planar7", "planar_two_arm", "kuka_iiwa", "icub"), **kw) -> dict:
    """``{robot name: {metric: value}}`` for the given presets (see the module docstring)."""
    return {name: bench_robot(name, **kw) for name in robots}


def main(json_path: str | None = None, quick: bool = False) -> dict:
    """``wbc bench robots``: print one line per robot, write the figures as JSON to ``json_path``."""
    result = run_bench(("planar7", "kuka_iiwa"), n_states=50, sim_seconds=0.1) if quick else run_bench()
    for name, res in result.items():
        print(name, "  ".join(f"{k}={v:.3g}" for k, v in res.items()))
    if json_path:
        Path(json_path).write_text(json.dumps(result, indent=2))
        print(f"wrote {json_path}")
    return result
