"""Reach a pose: the KUKA iiwa's end effector to a position *and* an orientation.

One :class:`tasks.ExpertPDTask` with ``coords="pose"`` (6 rows: position, then orientation as
the SO(3) logarithm ``log(R* Rᵀ)``) over a posture prior, in pybullet at 1 kHz with the robot's
limits on.  The target is a 4×4 pose: the tool pointing straight down at (0.5, 0.2, 0.4) m, which
from the start posture is a half turn (180°) away; the orientation may also be given as a rotation
matrix or a quaternion ``(x, y, z, w)``, and ``task.set_target(new)`` moves it between steps.

Run:  .venv/bin/python examples/reach_pose.py [--duration 2.0] [--solver bayes] [--view] [--html FILE]
"""

from __future__ import annotations

import argparse

import numpy as np

import robots
from robots.viewer import add_view_arguments, shown
from tasks import ExpertPDTask, PosturePrior
from wbc.blas import blas_threads
from wbc.controller import WholeBodyController
from wbc.loop import run
from wbc.recorder import Recorder


def main(argv: list[str] | None = None) -> dict[str, float]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=2.0)
    ap.add_argument("--solver", default="bayes")
    add_view_arguments(ap)
    args = ap.parse_args(argv)

    robot = robots.load("kuka_iiwa")
    q0 = np.array([0.0, 0.4, 0.0, -1.4, 0.0, 1.0, 0.0])
    target = np.eye(4)
    target[:3, :3] = np.diag([1.0, -1.0, -1.0])    # the tool's z axis pointing down
    target[:3, 3] = [0.5, 0.2, 0.4]                # m
    reach = ExpertPDTask(robot, "ee", target, coords="pose", kp=40.0, cov=1e-4, name="reach")
    ctrl = WholeBodyController(robot, PosturePrior(q0, kp=4.0, cov=1.0), [reach], args.solver)
    rec = Recorder()
    with blas_threads(1), robots.BulletPlant(robot, dt=1e-3) as plant, shown(args.view, args.html):
        out = run(ctrl, plant, q0, None, args.duration, rec)
    if not out.ok:
        raise SystemExit(out.reason)
    err = rec.arrays()["task_error/reach"]           # [position (m); rotation vector (rad)] per step
    res = {"start_angle_deg": float(np.degrees(np.linalg.norm(err[0, 3:]))),
           "position_error_cm": 100 * float(np.linalg.norm(err[-1, :3])),
           "angle_error_deg": float(np.degrees(np.linalg.norm(err[-1, 3:])))}
    print(f"from {res['start_angle_deg']:.1f}° away: position error {res['position_error_cm']:.3f} cm, "
          f"orientation error {res['angle_error_deg']:.3f}° after {args.duration:g} s with {args.solver}")
    return res


if __name__ == "__main__":
    main()
