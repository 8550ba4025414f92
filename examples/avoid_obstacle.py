"""Avoid an obstacle with the distance constraint.

The KUKA iiwa's end effector is asked to move 0.5 m sideways, straight
through a sphere of radius 8 cm (an expert PD attractor over a posture
prior).  The scene — every link of the arm against the sphere, from the
URDF's collision meshes (their convex hulls) — gives each pair's signed
distance and its Jacobian; :class:`tasks.collision.CollisionLimits` turns
them into one velocity-damper row per pair close to the sphere, beside the
robot's joint limits, so the closest link stops at ``d_safe`` and the arm
slides round the sphere towards the target.  ``--soft`` replaces the rows by
the repulsive task (:class:`tasks.collision.CollisionAvoidanceTask`, placed
above the reach), which keeps the arm out of the zone by its accuracy
instead of by a hard inequality.  ``--no-avoidance`` shows the arm passing
through the sphere.

Run:  .venv/bin/python examples/avoid_obstacle.py [--solver qp] [--soft] [--d-safe 0.02] [--duration 1.5] [--view] [--html FILE]
"""

from __future__ import annotations

import argparse

import numpy as np

import robots
from robots.viewer import add_view_arguments, shown
from robots.collision import CollisionScene, Sphere
from tasks import ExpertPDTask, PosturePrior
from tasks.collision import CollisionAvoidanceTask, CollisionLimits
from wbc.controller import WholeBodyController
from wbc.loop import Observer, run

Q0 = np.array([0.0, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0])


class Closest(Observer):
    """The smallest distance between the arm and the sphere over the run, and the pair that had it."""

    def __init__(self, scene: CollisionScene):
        self.scene, self.distance, self.pair = scene, np.inf, None

    def state(self, k, t, q, qd):
        pair, d = self.scene.distances(q, jacobians=False).closest()
        if d < self.distance:
            self.distance, self.pair = d, pair


def main(argv: list[str] | None = None) -> dict[str, object]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--solver", default="qp", help="qp (default), hqp, bayes, damped or strict")
    ap.add_argument("--soft", action="store_true", help="the repulsive task instead of the distance rows")
    ap.add_argument("--no-avoidance", action="store_true", help="neither: the arm goes through the sphere")
    ap.add_argument("--d-safe", type=float, default=0.02, help="distance the rows keep, m (default 0.02)")
    ap.add_argument("--duration", type=float, default=1.5, help="seconds (default 1.5)")
    add_view_arguments(ap)
    args = ap.parse_args(argv)

    robot = robots.load("kuka_iiwa")
    start = robot.frame_position(Q0, "ee")
    target = start + [0.0, 0.5, 0.0]
    scene = CollisionScene(robot, [Sphere(start + [0.0, 0.25, 0.0], 0.08)])  # every link against the sphere

    tasks: list = [ExpertPDTask(robot, "ee", target, kp=50.0, cov=1e-2 if args.soft else 1e-4)]
    limits: object = "robot"
    if args.soft:
        tasks.insert(0, CollisionAvoidanceTask(scene, activation=0.1, std=1e-3))
    elif not args.no_avoidance:
        limits = ["robot", CollisionLimits(scene, d_safe=args.d_safe)]
    ctl = WholeBodyController(robot, PosturePrior(Q0, kp=5.0, cov=1.0), tasks, args.solver, limits=limits)
    closest = Closest(scene)
    plant = robots.KinematicPlant(robot, dt=0.01)
    with shown(args.view, args.html):
        rollout = run(ctl, plant, Q0, None, args.duration, mode="acceleration", observers=[closest])
    out = {
        "ok": rollout.ok,
        "min_distance_cm": 100.0 * closest.distance,
        "closest_pair": closest.pair,
        "final_error_cm": 100.0 * float(np.linalg.norm(robot.frame_position(plant.q, "ee") - target)),
    }
    print(f"{args.solver}{' + soft task' if args.soft else ''}: closest {out['min_distance_cm']:.1f} cm "
          f"({out['closest_pair'][0]} and the sphere), end effector {out['final_error_cm']:.1f} cm from the target")
    return out


if __name__ == "__main__":
    main()
