"""A hand-written controller as a task, in a few lines.

The KUKA iiwa reaches a point with its end effector (an expert PD attractor,
Sec. V-B) over a posture prior, while a controller written here keeps the
elbow (``lbr_iiwa_link_4``) at a height: a task is anything that returns
``(A, b, Σ)`` with ``A q̈ ≈ b`` — here ``A = J_z`` of the elbow,
``b = k_p (z* − z) − k_d ż − (J̇ q̇)_z`` (Eq. 5 with a PD law), ``Σ`` its
accuracy.  Loose (``--elbow-sigma 1``), the elbow gives way and the reach
is exact.  At this reach the elbow cannot stay as high as it started, so a
precise elbow task (``--elbow-sigma 1e-4``, as precise as the reach) conflicts
with the reach and the Bayesian combination splits the error between them
by their accuracies.  The controller enforces the robot's position, velocity
and effort limits (the default).  Without them (``--no-limits``) a strict
hierarchy (``--solver strict``) keeps the reach exact only until the arm nears
its wrist singularity, where the undamped inverse of the elbow task explodes —
the instability of Sec. II that the Bayesian inverse's regularization avoids;
with them the explosion is cut at the limits (``strict`` then has the
semantics of ``hqp`` with the limits above every task).

Run:  .venv/bin/python examples/custom_task.py [--duration 2.0] [--solver bayes] [--no-limits]
      [--view] [--html FILE]

``--view`` shows the run live in the browser (meshcat: open the printed URL,
press Enter; the run is paced to real time), then replays it with a time
slider until Ctrl-C; ``--html FILE`` writes the replay as a standalone page
(docs/viewer.md).
"""

from __future__ import annotations

import argparse

import numpy as np

import robots
from robots.viewer import add_view_arguments, shown
from tasks import ExpertPDTask, FunctionTask, PosturePrior
from wbc.controller import WholeBodyController
from wbc.loop import run
from wbc.recorder import Recorder


def elbow_height(z_target: float, kp: float = 50.0, sigma: float = 1.0):
    """A hand-written controller: PD on the elbow's height, as a soft constraint."""

    def task(robot, q, qd, t):
        J = robot.frame_jacobian(q, "lbr_iiwa_link_4")[2:3]          # the z row
        z = robot.frame_position(q, "lbr_iiwa_link_4")[2]
        drift = robot.frame_jdot_qd(q, qd, "lbr_iiwa_link_4")[2:3]
        b = kp * (z_target - z) - 2 * np.sqrt(kp) * (J @ qd) - drift
        return J, b, [[sigma]]

    return FunctionTask("elbow_height", task)


def main(argv: list[str] | None = None) -> dict[str, float]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=2.0)
    ap.add_argument("--solver", default="bayes")
    ap.add_argument("--elbow-sigma", type=float, default=1.0)
    ap.add_argument("--no-limits", action="store_true", help="do not enforce the robot's limits")
    add_view_arguments(ap)
    args = ap.parse_args(argv)

    robot = robots.load("kuka_iiwa")
    q0 = np.array([0.0, 0.4, 0.0, -1.4, 0.0, 1.0, 0.0])
    target = np.array([0.55, 0.25, 0.35])
    reach = ExpertPDTask(robot, "ee", target=target, kp=40.0, cov=1e-4, name="reach")
    elbow = elbow_height(z_target=robot.frame_position(q0, "lbr_iiwa_link_4")[2], sigma=args.elbow_sigma)
    ctrl = WholeBodyController(robot, PosturePrior(q0, kp=4.0, cov=1.0), [reach, elbow], args.solver,
                               limits=None if args.no_limits else "robot")
    rec = Recorder()
    with robots.BulletPlant(robot, dt=1e-3) as plant, shown(args.view, args.html):  # the browser only if asked
        out = run(ctrl, plant, q0, None, args.duration, rec)
    if not out.ok:
        raise SystemExit(out.reason)
    data = rec.arrays()
    res = {
        "reach_error_cm": 100 * float(np.linalg.norm(data["task_error/reach"][-1])),
        "elbow_drop_cm": 100 * float(robot.frame_position(q0, "lbr_iiwa_link_4")[2]
                                     - robot.frame_position(out.q, "lbr_iiwa_link_4")[2]),
    }
    res["elbow_cond"] = float(data["cond/elbow_height"][-1])
    print(f"reach error {res['reach_error_cm']:.2f} cm, elbow dropped by {res['elbow_drop_cm']:.2f} cm "
          f"(σ_elbow = {args.elbow_sigma:g}) with {args.solver}; cond(Σx + J Σq Jᵀ) of the elbow task "
          f"at the end: {res['elbow_cond']:.3g}")
    return res


if __name__ == "__main__":
    main()
