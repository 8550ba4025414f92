"""Two hands, one held in the other's frame: a relative-pose task on the iCub.

The right hand reaches a point (a position task) while the left hand holds a fixed pose *in the right
hand's frame* (``ExpertPDTask(..., coords="pose", relative_to="r_hand")``: position and orientation of
``l_hand`` expressed in ``r_hand``, both moving) — a bimanual hold of an object between the hands.
The relative target is the start's relative pose with the hands 5 cm closer; the iCub's base is fixed,
pybullet at 1 kHz, the robot's limits on.

Run:  .venv/bin/python examples/dual_arm_hold.py [--duration 2.0] [--solver bayes] [--plant kinematic] [--view] [--html FILE]
"""

from __future__ import annotations

import argparse

import numpy as np

import robots
from robots.viewer import add_view_arguments, shown
from tasks import ExpertPDTask, FramePoseCoordinates, PosturePrior
from wbc.blas import blas_threads
from wbc.controller import WholeBodyController
from wbc.loop import run
from wbc.recorder import Recorder


def main(argv: list[str] | None = None) -> dict[str, float]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=2.0)
    ap.add_argument("--solver", default="bayes")
    ap.add_argument("--plant", choices=("bullet", "kinematic"), default="bullet",
                    help="pybullet (torques), or exact integration of q̈ (fast)")
    add_view_arguments(ap)
    args = ap.parse_args(argv)

    robot = robots.load("icub")
    q0 = robot.neutral()
    for side in "lr":  # the forearms forward, the hands in front of the chest
        for joint, angle in (("shoulder_pitch", -0.6), ("shoulder_roll", 0.3), ("elbow", 1.2)):
            q0[robot.joint_names.index(f"{side}_{joint}")] = angle
    T_rel = FramePoseCoordinates(robot, "l_hand", relative_to="r_hand").position(robot, q0)
    T_rel[:3, 3] *= (np.linalg.norm(T_rel[:3, 3]) - 0.05) / np.linalg.norm(T_rel[:3, 3])  # 5 cm closer
    reach_point = robot.frame_position(q0, "r_hand") + np.array([0.05, 0.0, 0.05])          # m
    hold = ExpertPDTask(robot, "l_hand", T_rel, coords="pose", relative_to="r_hand", kp=40.0, cov=1e-4,
                        name="hold")
    reach = ExpertPDTask(robot, "r_hand", reach_point, kp=40.0, cov=1e-3, name="reach")
    ctrl = WholeBodyController(robot, PosturePrior(q0, kp=4.0, cov=1.0), [hold, reach], args.solver)
    rec = Recorder()
    plant = robots.BulletPlant(robot, dt=1e-3) if args.plant == "bullet" else robots.KinematicPlant(robot, dt=1e-3)
    with blas_threads(1), plant, shown(args.view, args.html):
        out = run(ctrl, plant, q0, None, args.duration, rec, mode="torque" if args.plant == "bullet" else "acceleration")
    if not out.ok:
        raise SystemExit(out.reason)
    data = rec.arrays()
    hold_err, reach_err = data["task_error/hold"], data["task_error/reach"]
    res = {"hold_start_cm": 100 * float(np.linalg.norm(hold_err[0, :3])),
           "hold_position_cm": 100 * float(np.linalg.norm(hold_err[-1, :3])),
           "hold_angle_deg": float(np.degrees(np.linalg.norm(hold_err[-1, 3:]))),
           "reach_cm": 100 * float(np.linalg.norm(reach_err[-1]))}
    print(f"left hand in the right hand's frame: {res['hold_start_cm']:.1f} cm → {res['hold_position_cm']:.3f} cm, "
          f"{res['hold_angle_deg']:.3f}°; right hand {res['reach_cm']:.3f} cm from its point "
          f"after {args.duration:g} s with {args.solver}")
    return res


if __name__ == "__main__":
    main()
