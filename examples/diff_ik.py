"""Differential IK: the iiwa's tip reaches a point, then traces a circle, at the velocity level.

The velocity-level mode (docs/ik.md): tasks give first-order constraints
``J v ≈ ẋ* + α (x* − x)/dt``, any backend combines them with a prior over the
joint velocity ``v``, and the loop integrates ``q ⊕ dt v`` — a position or
velocity command for a position-controlled robot, as pink and mink do.  The
tip first reaches the circle's start (α = 0.2 per step), then follows the
circle with its feed-forward velocity, over a posture prior that keeps the
elbow near its start; the robot's position and speed limits are bounds on
``v`` (``--no-limits`` turns them off; on this path none is reached).  On
the circle the tip lags its target by ``|ẍ*| dt² / (2α)``: each step holds
the target's velocity at its start, the target's curvature adds
``½ |ẍ*| dt²`` of error per step, and a fraction α of the error is removed
per step (0.30 mm at the defaults; a quarter of that at half the step).

Run:  .venv/bin/python examples/diff_ik.py [--solver qp] [--dt 0.01] [--duration 4] [--no-limits]
"""

from __future__ import annotations

import argparse

import numpy as np

import robots
from tasks.ik import FrameVelocityTask, PostureVelocityPrior
from wbc.ik import DifferentialIK, run_ik


def circle(center: np.ndarray, radius: float, period: float, start: float):
    """The target ``x*(t)`` (m) and its velocity ``ẋ*(t)`` (m/s): still at the circle's start point until
    ``start`` s, then once round per ``period`` s in the y–z plane."""
    w = 2 * np.pi / period

    def position(t: float) -> np.ndarray:
        a = w * max(t - start, 0.0)
        return center + radius * np.array([0.0, np.cos(a), np.sin(a)])

    def velocity(t: float) -> np.ndarray:
        if t < start:
            return np.zeros(3)
        a = w * (t - start)
        return radius * w * np.array([0.0, -np.sin(a), np.cos(a)])

    return position, velocity


def main(argv: list[str] | None = None) -> dict[str, float]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--solver", default="qp", help="bayes, qp, strict, damped or hqp")
    ap.add_argument("--dt", type=float, default=0.01, help="the step, s")
    ap.add_argument("--duration", type=float, default=4.0, help="s")
    ap.add_argument("--no-limits", action="store_true", help="do not bound v by the robot's limits")
    args = ap.parse_args(argv)

    robot = robots.load("kuka_iiwa")
    q0 = np.array([0.0, 0.4, 0.0, -1.4, 0.0, 1.0, 0.0])
    start = 1.0
    position, velocity = circle(np.array([0.55, 0.0, 0.5]), 0.12, 2.0, start)
    tip = FrameVelocityTask(robot, "ee", position, gain=0.2, target_velocity=velocity, name="tip")
    ik = DifferentialIK(robot, [tip], args.solver, prior=PostureVelocityPrior(q0, gain=0.05),
                        limits=None if args.no_limits else "robot")
    run = run_ik(ik, q0, args.dt, args.duration)
    err = np.linalg.norm(run.errors["tip"], axis=1)
    tracking = err[run.t >= start + 0.25]
    out = {
        "ok": float(run.ok),
        "start_error_cm": 100 * float(err[0]),
        "tracking_error_max_mm": 1000 * float(tracking.max()) if tracking.size else float("nan"),
        "final_error_mm": 1000 * float(err[-1]),
        "worst_speed_ratio": run.worst_speed_ratio,
        "worst_position_excess_rad": run.worst_position_excess,
    }
    print(f"{args.solver}: {run.steps} steps of {args.dt} s, {'ok' if run.ok else run.reason}")
    print(f"  tip error: {out['start_error_cm']:.1f} cm at the start, at most {out['tracking_error_max_mm']:.3f} mm "
          f"on the circle, {out['final_error_mm']:.3f} mm at the end")
    print(f"  fastest joint at {100 * run.worst_speed_ratio:.0f} % of its speed limit")
    return out


if __name__ == "__main__":
    main()
