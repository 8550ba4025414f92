"""Learn a ProMP from your own demonstrations (a CSV file) and track it with the iiwa's end effector.

The file ``examples/data/iiwa_reach.csv`` holds ten demonstrations of a
reach in the KUKA iiwa's workspace, in the documented CSV format
(docs/userdata.md): a header ``demo,t,x,y,z`` and one row per sample, times
in s, end-effector positions in m.  They are generated here (``--write-data``
writes them again): minimum-jerk paths from the end effector's position at
the start posture, each through a via-point and to a goal drawn around
nominal ones (σ 2 and 1.5 cm), over 1.8–2.2 s, sampled at 50 Hz with 0.5 mm
of measurement noise — a stand-in for recordings of your own.

What it does, in the few lines a user writes::

    promp = fit_file("iiwa_reach.csv", FitOptions(n_basis=12))   # = wbc fit iiwa_reach.csv --out p.npz --n-basis 12
    q0, qd0 = start_state(robot, "ee", promp, Q0)                # the ProMP's mean state at t = 0
    reach = FrameProMPTask(robot, "ee", RobustController(promp.controller(dt)), name="reach")
    ctrl = WholeBodyController(robot, PosturePrior(q0, kp=4.0, cov=1.0), [reach], "bayes")
    run(ctrl, plant, q0, qd0, promp.duration, recorder)

and prints how far the end effector stayed from the ProMP's mean path
(``task_error/reach``, the largest over the run and at the end) and how many
σ of the ProMP that is.  ``--plant bullet`` runs pybullet under torque
control at 1 kHz; the default is the kinematic plant (exact integration of
q̈) at 2 ms.

Where it starts matters.  The controller's contract (docs/promp.md) is to
reproduce the ProMP's mean from the ProMP's distribution at t = 0, and its
exact gains amplify an offset measured in units of the small σ there.  The
fitted mean at t = 0 is not exactly the demonstrations' rest: twelve basis
functions give it a start velocity of about 2 cm/s.  So the run starts at the
ProMP's mean state at t = 0 (``start_state``: a few Gauss–Newton steps of
inverse kinematics from ``Q0`` for the position, ``J⁺ ẋ₀`` for the
velocity).  ``--from-rest`` starts at rest at ``Q0`` instead, to show the
difference.

Run:  .venv/bin/python examples/fit_and_track.py [--csv FILE] [--plant kinematic|bullet] [--solver bayes] [--view] [--html FILE]
      .venv/bin/wbc fit examples/data/iiwa_reach.csv --out /tmp/reach.npz --n-basis 12
      .venv/bin/wbc show /tmp/reach.npz --demos examples/data/iiwa_reach.csv
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import robots
from robots.viewer import add_view_arguments, shown
from comparisons.demos import DemoSet
from comparisons.userdata import FitOptions, fit_file, save_csv
from tasks import FrameProMPTask, PosturePrior
from wbc.controller import WholeBodyController
from wbc.loop import run
from wbc.promp import ProMP, RobustController
from wbc.recorder import Recorder

DATA = Path(__file__).resolve().parent / "data" / "iiwa_reach.csv"
#: rad: the start posture (the demonstrations start at its end-effector position)
Q0 = np.array([0.0, 0.4, 0.0, -1.4, 0.0, 1.0, 0.0])
#: m, relative to the start: the nominal via-point (at 45 % of the movement) and goal
VIA, GOAL = np.array([0.05, 0.15, 0.12]), np.array([0.10, 0.30, -0.05])


def minimum_jerk(z: np.ndarray) -> np.ndarray:
    """``10 z³ − 15 z⁴ + 6 z⁵``: 0 → 1 at rest at both ends."""
    return 10 * z**3 - 15 * z**4 + 6 * z**5


def make_demos(robot: robots.PinocchioRobot, n: int = 10, seed: int = 0) -> DemoSet:
    """``n`` reaches of the end effector (see the module docstring), as a :class:`DemoSet` with one channel ``x``."""
    rng = np.random.default_rng(seed)
    start = robot.frame_position(Q0, "ee")
    times, paths = [], []
    for _ in range(n):
        T = rng.uniform(1.8, 2.2)
        t = np.arange(0.0, T + 1e-9, 0.02)
        z = t / t[-1]
        via = start + VIA + rng.normal(0.0, 0.02, 3)
        goal = start + GOAL + rng.normal(0.0, 0.015, 3)
        # start → goal on a minimum-jerk profile, plus a bump through the via-point's offset from that line
        line = start + minimum_jerk(z)[:, None] * (goal - start)
        zv = 0.45
        bump = np.exp(-0.5 * ((z - zv) / 0.15) ** 2) * (1 - minimum_jerk(np.clip((z - 0.8) / 0.2, 0, 1)))
        bump *= minimum_jerk(np.clip(z / 0.2, 0, 1))
        offset = via - (start + minimum_jerk(np.array(zv)) * (goal - start))
        x = line + bump[:, None] * offset + rng.normal(0.0, 5e-4, (t.size, 3))
        x[0] = start  # every demonstration starts at the start posture's end effector
        times.append(np.round(t, 6))  # s, to the µs; m, to the µm (a readable file)
        paths.append(np.round(x, 6))
    return DemoSet("iiwa_reach", times, {"x": paths},
                   {"dim_names": {"x": ["x", "y", "z"]}, "demo_labels": [str(i) for i in range(n)],
                    "generator": "examples/fit_and_track.py make_demos", "seed": seed})


def start_state(robot: robots.PinocchioRobot, frame: str, promp: ProMP, q: np.ndarray,
                iterations: int = 20) -> tuple[np.ndarray, np.ndarray]:
    """``(q, q̇)`` with ``frame`` at the ProMP's mean position and velocity at t = 0 (m, m/s): Gauss–Newton on
    the position from ``q``, then the least-norm ``q̇ = J⁺ ẋ₀``."""
    y0 = promp.mean(0.0)
    d = promp.n_dims
    for _ in range(iterations):
        J = robot.frame_jacobian(q, frame)[:d]
        q = q + np.linalg.pinv(J) @ (y0[:d] - robot.frame_position(q, frame))
    return q, np.linalg.pinv(robot.frame_jacobian(q, frame)[:d]) @ y0[d:]


def main(argv: list[str] | None = None) -> dict[str, float]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--csv", type=Path, default=DATA, help="the demonstrations (default: the shipped example)")
    ap.add_argument("--write-data", type=Path, metavar="CSV", help="write the generated demonstrations here and stop")
    ap.add_argument("--n-basis", type=int, default=12)
    ap.add_argument("--plant", choices=("kinematic", "bullet"), default="kinematic")
    ap.add_argument("--dt", type=float, help="control period, s (default 2 ms on the kinematic plant, 1 ms on pybullet)")
    ap.add_argument("--solver", default="bayes")
    ap.add_argument("--from-rest", action="store_true", help="start at rest at Q0, not at the ProMP's start state")
    add_view_arguments(ap)
    args = ap.parse_args(argv)

    robot = robots.load("kuka_iiwa")
    if args.write_data is not None:
        save_csv(make_demos(robot), args.write_data)
        print(f"wrote {args.write_data}")
        return {}
    promp = fit_file(args.csv, FitOptions(n_basis=args.n_basis))
    q0, qd0 = (Q0, None) if args.from_rest else start_state(robot, "ee", promp, Q0)
    dt = args.dt if args.dt is not None else (1e-3 if args.plant == "bullet" else 2e-3)
    reach = FrameProMPTask(robot, "ee", RobustController(promp.controller(dt)), name="reach")
    ctrl = WholeBodyController(robot, PosturePrior(q0, kp=4.0, cov=1.0), [reach], args.solver)
    rec = Recorder()
    plant = robots.BulletPlant(robot, dt=dt) if args.plant == "bullet" else robots.KinematicPlant(robot, dt=dt)
    with plant, shown(args.view, args.html):
        out = run(ctrl, plant, q0, qd0, promp.duration, rec, mode="torque" if args.plant == "bullet" else "acceleration")
    if not out.ok:
        raise SystemExit(out.reason)
    data = rec.arrays()
    err = np.linalg.norm(data["task_error/reach"], axis=1)
    t = data["t"]
    # σ = √tr Σ_x(t) of the ProMP (m); compared where it is above 1 mm (it is ~0 at the common start)
    sigma = np.sqrt(np.trace(promp.cov(np.clip(t, 0, promp.duration))[:, :3, :3], axis1=1, axis2=2))
    wide = sigma > 1e-3
    res = {"max_error_cm": 100 * float(err.max()), "final_error_cm": 100 * float(err[-1]),
           "max_error_sigmas": float(np.max(err[wide] / sigma[wide])), "duration_s": promp.duration,
           "dims": ",".join(promp.dim_names)}
    start = "rest at Q0" if args.from_rest else "the ProMP's start state"
    print(f"learned {promp} over ({res['dims']}) from {args.csv.name}; tracked on {args.plant} with {args.solver} "
          f"from {start}: "
          f"largest distance from the ProMP's mean {res['max_error_cm']:.2f} cm "
          f"({res['max_error_sigmas']:.2f} σ of the ProMP, σ = √tr Σ_x), at the end {res['final_error_cm']:.2f} cm")
    return res


if __name__ == "__main__":
    main()
