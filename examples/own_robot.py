"""Your own robot: load a URDF from a description package that pip installs, and run a task on it.

``example-robot-data`` (a dependency of this project: a wheel of URDFs and
meshes, no Python module) holds the Universal Robots UR5 and the Franka
Panda among others; :func:`robots.example_robot_data_file` finds a file in
it and :func:`robots.from_urdf` loads it (pinocchio for the model, pybullet
for the plant: the same file).  Any other URDF works the same way
(``--urdf PATH --frame LINK``; ``package_dirs`` resolve its ``package://``
meshes), and so does a MuJoCo MJCF model through ``robots.from_mjcf``
(``--mjcf PATH --frame BODY``; pinocchio reads it, the kinematic plant runs
it: docs/userdata.md).

The task: the frame reaches a point 10–15 cm from where it starts
(an expert PD attractor, ``ExpertPDTask``, σ² = 1e-4) over a posture prior
towards the start posture, combined by the Bayesian cascade, with the
robot's position, velocity and effort limits on (the default).  Printed: the
distance left at the end and the worst joint speed against its limit.

Run:  .venv/bin/python examples/own_robot.py [--robot ur5|panda] [--duration 2] [--solver bayes] [--view] [--html FILE]
      .venv/bin/python examples/own_robot.py --urdf my_arm.urdf --frame tool0 [--q0 0,0.5,...]
      .venv/bin/python examples/own_robot.py --mjcf my_arm.xml --frame tip
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import robots
from robots.viewer import add_view_arguments, shown
from tasks import ExpertPDTask, PosturePrior
from wbc.controller import WholeBodyController
from wbc.loop import run
from wbc.recorder import Recorder

#: example-robot-data robots: (file under robots/, the frame that reaches, a start posture in rad / m)
KNOWN = {
    "ur5": ("ur_description/urdf/ur5_robot.urdf", "tool0", [0.0, -1.2, 1.5, -1.9, -1.57, 0.0]),
    "panda": ("panda_description/urdf/panda.urdf", "panda_hand_tcp", [0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8, 0.02, 0.02]),
}
#: m: where the frame goes, relative to where it starts
OFFSET = np.array([0.08, 0.10, -0.06])


def middle(robot: robots.PinocchioRobot) -> np.ndarray:
    """The middle of each joint's position range (0 where a joint is unlimited): a start away from the limits."""
    lo, hi = robot.position_limits
    return np.where(np.isfinite(lo) & np.isfinite(hi), 0.5 * (lo + hi), 0.0)


def load(args: argparse.Namespace) -> tuple[robots.PinocchioRobot, str, np.ndarray, str]:
    """The robot, its reaching frame, its start posture and the plant kind the command line asks for."""
    if args.mjcf is not None:
        robot = robots.from_mjcf(args.mjcf)
        frame, q0, plant = args.frame, middle(robot), "kinematic"
    elif args.urdf is not None:
        robot = robots.from_urdf(args.urdf, package_dirs=[args.urdf.parent])
        frame, q0, plant = args.frame, middle(robot), "bullet"
    else:
        relative, frame, q0 = KNOWN[args.robot]
        robot = robots.from_urdf(robots.example_robot_data_file(relative),
                                 package_dirs=[robots.example_robot_data_share()])
        q0, plant = np.array(q0), "bullet"
    if args.q0 is not None:
        q0 = np.array([float(v) for v in args.q0.split(",")])
    if frame is None:
        raise SystemExit("--frame is needed with --urdf or --mjcf (one of: " + ", ".join(robot.frames) + ")")
    return robot, frame, q0, args.plant or plant


def main(argv: list[str] | None = None) -> dict[str, float]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", choices=sorted(KNOWN), default="ur5", help="an example-robot-data arm")
    ap.add_argument("--urdf", type=Path, help="any URDF instead")
    ap.add_argument("--mjcf", type=Path, help="any MJCF model instead (kinematic plant)")
    ap.add_argument("--frame", help="the frame that reaches (with --urdf / --mjcf)")
    ap.add_argument("--q0", help="start posture, comma-separated (default: the robot's, or the middle of the limits)")
    ap.add_argument("--plant", choices=("bullet", "kinematic"), help="default: bullet for a URDF, kinematic for MJCF")
    ap.add_argument("--duration", type=float, default=2.0)
    ap.add_argument("--solver", default="bayes")
    add_view_arguments(ap)
    args = ap.parse_args(argv)

    robot, frame, q0, plant_kind = load(args)
    target = robot.frame_position(q0, frame) + OFFSET
    reach = ExpertPDTask(robot, frame, target=target, kp=40.0, cov=1e-4, name="reach")
    ctrl = WholeBodyController(robot, PosturePrior(q0, kp=4.0, cov=1.0), [reach], args.solver)
    rec = Recorder()
    plant = robots.BulletPlant(robot, dt=1e-3) if plant_kind == "bullet" else robots.KinematicPlant(robot, dt=1e-3)
    with plant, shown(args.view, args.html):
        out = run(ctrl, plant, q0, None, args.duration, rec, mode="torque" if plant_kind == "bullet" else "acceleration")
    if not out.ok:
        raise SystemExit(f"{robot.name}: {out.reason}")
    qd = rec.arrays()["qd"]
    res = {"nq": robot.nq, "error_cm": 100 * float(np.linalg.norm(robot.frame_position(out.q, frame) - target)),
           "speed_vs_limit": float(np.max(np.abs(qd) / robot.velocity_limits))}
    speed = (f"fastest joint at {100 * res['speed_vs_limit']:.0f} % of its velocity limit"
             if np.isfinite(robot.velocity_limits).any() else "the model gives no velocity limits")
    print(f"{robot.name} ({robot.nq} joints, {plant_kind} plant, {args.solver}): {frame} reached to "
          f"{res['error_cm']:.2f} cm of a point {100 * np.linalg.norm(OFFSET):.1f} cm away; {speed}")
    return res


if __name__ == "__main__":
    main()
