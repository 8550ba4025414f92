"""The collision part of a ``wbc bench control`` row: the distance constraint with 10 pairs on the iiwa.

Not yet a row of ``wbc bench control`` (that row also wants a full-pose task and placo with the same
constraint); :func:`collision_figures` measures what the collision constraint adds to one control step, so
the row can take it:

* ``distances_us``: :meth:`robots.collision.CollisionScene.distances` (distances, witness points, normals, the
  distance Jacobian and the rate) for the 10 pairs;
* ``limits_us``: :meth:`tasks.collision.CollisionLimits.limits` with every pair active (the rows above, plus
  the damper's right-hand side);
* ``step_us`` / ``step_without_us``: a full ``qp`` control step (end-effector position task over a posture
  prior, the robot's limits on) with and without the collision rows.

The 10 pairs: the seven moving links against a sphere near the wrist, and three non-adjacent self pairs
(``link_1``–``link_4``, ``link_2``–``link_5``, ``link_3``–``link_6``).  States: random perturbations of a
bent posture with random velocities, every pair inside the zone (activation 2 m), so every row is built.
Medians (:func:`~comparisons.bench.timer.median_us`) over the states.
"""

from __future__ import annotations

from typing import Any

import numpy as np

import robots
from robots.collision import CollisionScene, Sphere
from tasks import ExpertPDTask, PosturePrior
from tasks.collision import CollisionLimits
from wbc.controller import WholeBodyController

from .timer import median_us

Q_NOMINAL = np.array([0.0, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0])
SELF_PAIRS = (("lbr_iiwa_link_1", "lbr_iiwa_link_4"), ("lbr_iiwa_link_2", "lbr_iiwa_link_5"),
              ("lbr_iiwa_link_3", "lbr_iiwa_link_6"))


def ten_pair_scene(robot: robots.PinocchioRobot) -> CollisionScene:
    """The iiwa's seven moving links against a sphere 12 cm beyond the wrist, and three self pairs."""
    ball = robot.frame_position(Q_NOMINAL, "ee") + np.array([0.0, 0.2, 0.0])
    links = [f"lbr_iiwa_link_{i}" for i in range(1, 8)]
    return CollisionScene(robot, {"ball": Sphere(ball, 0.08)}, pairs=[*((a, "ball") for a in links), *SELF_PAIRS])


def collision_figures(n_states: int = 50, seed: int = 0, min_calls: int = 30) -> dict[str, Any]:
    """The figures of the module docstring (µs), for ``n_states`` random states (each timer makes at least
    ``min_calls`` calls, :func:`~comparisons.bench.timer.median_us`)."""
    robot = robots.load("kuka_iiwa")
    scene = ten_pair_scene(robot)
    rng = np.random.default_rng(seed)
    states = [(Q_NOMINAL + 0.1 * rng.normal(size=7), 0.3 * rng.normal(size=7)) for _ in range(n_states)]
    limits = CollisionLimits(scene, d_safe=0.0, activation=2.0, dt=1e-3)
    target = robot.frame_position(Q_NOMINAL, "ee") + np.array([0.0, 0.3, 0.0])

    def controller(with_collision: bool) -> WholeBodyController:
        ee = ExpertPDTask(robot, "ee", target, kp=50.0, cov=1e-4)
        lim = ["robot", limits] if with_collision else "robot"
        return WholeBodyController(robot, PosturePrior(Q_NOMINAL, kp=5.0, cov=1.0), [ee], "qp", limits=lim, dt=1e-3)

    with_c, without = controller(True), controller(False)
    min_time = 0.05 if min_calls >= 30 else 0.0

    def us(fn) -> float:
        return median_us(fn, states, min_calls=min_calls, min_time=min_time)

    rows = [limits.limits(robot, q, qd).G.shape[0] for q, qd in states]
    return {
        "robot": "kuka_iiwa",
        "pairs": len(scene),
        "rows_min": int(min(rows)),
        "distances_us": us(lambda q, qd: scene.distances(q, qd)),
        "limits_us": us(lambda q, qd: limits.limits(robot, q, qd)),
        "step_us": us(lambda q, qd: with_c.step(q, qd, 0.0)),
        "step_without_us": us(lambda q, qd: without.step(q, qd, 0.0)),
    }
