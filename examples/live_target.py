"""A target that moves while the robot runs: a learned reach re-aimed mid-run, and a task added on the way.

The KUKA iiwa (pybullet, 1 kHz, torque control) runs a reach learned as a ProMP from ten
demonstrations (minimum-jerk reaches to goals spread by 2 cm), with robust tracking (Eq. 10–12),
over a posture prior.  At ``--at`` seconds the goal moves (``--shift`` cm along x, y, z):
``task.set_target(new_goal)`` conditions the running primitive on the new goal at its end (Eq. 1
conditioned) and rebuilds its gains (Eq. 3).  At ``--elbow-at`` seconds a task joins the controller,
``ctl.add_task(elbow)``: a PD task that holds the elbow's height (``lbr_iiwa_link_4``) where it is
then, below the reach in priority.  The ProMP's gain table is on a 5 ms grid (``--promp-dt``; the loop
at 1 kHz takes the nearest step's gains): conditioning rebuilds the whole table, a cost per grid step
(docs/loop.md, "Live changes").  Both changes are made by a loop observer between two control steps — the
pattern of ``robots.touch.TouchSwitch``, which switches a contact the same way.

Run:  .venv/bin/python examples/live_target.py [--at 0.4] [--shift 4 -5 3] [--elbow-at 0.6] [--solver bayes] [--view] [--html FILE]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import robots
from robots.viewer import add_view_arguments, shown
from tasks import ExpertPDTask, FrameProMPTask, PosturePrior
from wbc.blas import blas_threads
from wbc.controller import WholeBodyController
from wbc.loop import Observer, run
from wbc.promp import ProMP, RobustController

DT = 1e-3
Q0 = np.array([0.0, 0.5, 0.0, -1.2, 0.0, 0.9, 0.0])


def demonstrations(x0: np.ndarray, goal: np.ndarray, duration: float, n: int = 10, seed: int = 0):
    """``n`` minimum-jerk reaches of ``duration`` s from ``x0`` to goals 2 cm (σ) around ``goal``, m."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, duration, 151)
    s = t / duration
    s = 10 * s**3 - 15 * s**4 + 6 * s**5
    demos = [x0 + 0.002 * rng.standard_normal(3) + np.outer(s, goal + 0.02 * rng.standard_normal(3) - x0)
             + np.outer(np.sin(np.pi * t / duration), 0.01 * rng.standard_normal(3)) for _ in range(n)]
    return [t] * n, demos


class At(Observer):
    """Run ``change(q)`` once, at the first state at or after ``t`` s (before the control step from it)."""

    def __init__(self, t: float, change):
        self.t, self.change, self.seconds = t, change, None

    def state(self, k: int, t: float, q: np.ndarray, qd: np.ndarray) -> None:
        if self.seconds is None and t >= self.t - 1e-9:
            t0 = time.perf_counter()
            self.change(q)
            self.seconds = time.perf_counter() - t0


class Track(Observer):
    """The end effector's position at every state."""

    def __init__(self, robot):
        self.robot, self.ee = robot, []

    def state(self, k: int, t: float, q: np.ndarray, qd: np.ndarray) -> None:
        self.ee.append(self.robot.frame_position(q, "ee"))


def main(argv: list[str] | None = None) -> dict[str, float]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=1.0, help="the primitive's duration, s")
    ap.add_argument("--hold", type=float, default=0.2, help="s run after the primitive's end")
    ap.add_argument("--at", type=float, default=0.4, help="when the goal moves, s")
    ap.add_argument("--shift", type=float, nargs=3, default=[4.0, -5.0, 3.0], help="how far it moves, cm")
    ap.add_argument("--elbow-at", type=float, default=0.6, help="when the elbow task joins, s (negative: never)")
    ap.add_argument("--solver", default="bayes")
    ap.add_argument("--promp-dt", type=float, default=5e-3,
                    help="the ProMP controller's grid, s (the 1 kHz loop takes the nearest step's gains)")
    add_view_arguments(ap)
    args = ap.parse_args(argv)
    with blas_threads(1):  # small matrices everywhere: a second BLAS thread only spin-waits (wbc.blas)
        return _run(args)


def _run(args: argparse.Namespace) -> dict[str, float]:
    robot = robots.load("kuka_iiwa")
    x0 = robot.frame_position(Q0, "ee")
    goal = x0 + np.array([0.10, 0.08, -0.06])
    promp = ProMP.fit(*demonstrations(x0, goal, args.duration), n_basis=12)
    policy = RobustController(promp.controller(args.promp_dt), K_sc=(100.0, 20.0))
    reach = FrameProMPTask(robot, "ee", policy, name="reach")
    ctl = WholeBodyController(robot, PosturePrior(Q0, kp=5.0, cov=1.0), [reach], args.solver, dt=DT)
    old_goal = promp.mean(promp.duration)[:3]
    new_goal = old_goal + 0.01 * np.array(args.shift)
    elbow_z = []

    def add_elbow(q: np.ndarray) -> None:  # hold the elbow's height where it is when the task joins
        elbow_z.append(robot.frame_position(q, "lbr_iiwa_link_4")[2])
        ctl.add_task(ExpertPDTask(robot, "lbr_iiwa_link_4", elbow_z, kp=30.0, cov=1e-2, coords="z", name="elbow"))

    move = At(args.at, lambda q: reach.set_target(new_goal, 1e-8))
    observers = [move, Track(robot)]
    if args.elbow_at >= 0:
        observers.append(At(args.elbow_at, add_elbow))
    with robots.BulletPlant(robot, dt=DT) as plant, shown(args.view, args.html):
        out = run(ctl, plant, Q0, None, args.duration + args.hold, observers=observers)
    if not out.ok:
        raise SystemExit(out.reason)
    ee = np.asarray(observers[1].ee)
    res = {
        "new_goal_error_cm": 100 * float(np.linalg.norm(ee[-1] - new_goal)),
        "old_goal_distance_cm": 100 * float(np.linalg.norm(ee[-1] - old_goal)),
        "retarget_ms": 1e3 * move.seconds,
        "elbow_drop_cm": 100 * float(elbow_z[0] - robot.frame_position(out.q, "lbr_iiwa_link_4")[2]) if elbow_z
        else float("nan"),
    }
    print(f"goal moved by {np.linalg.norm(new_goal - old_goal) * 100:.1f} cm at t = {args.at} s "
          f"(conditioning and new gains took {res['retarget_ms']:.0f} ms); with {args.solver} the end effector "
          f"ends {res['new_goal_error_cm']:.2f} cm from the new goal, {res['old_goal_distance_cm']:.1f} cm from "
          f"the old one; the elbow task {'joined at ' + str(args.elbow_at) + ' s, the elbow then dropped ' if elbow_z else 'never joined'}"
          f"{format(res['elbow_drop_cm'], '.2f') + ' cm' if elbow_z else ''}")
    return res


if __name__ == "__main__":
    main()
