"""Demonstrations for the tracking experiment (Sec. V-A, Fig. 2–3) on the 7-link planar arm.

The paper made its ten demonstrations by optimal control in joint space,
with "different variability at different time-steps of the movement, e.g. at
t = 0.33 s the end effector has low variability in both task-space
dimensions".  Here a teacher's Cartesian reference is tracked by IK with a
null-space posture term (the resolved-rate law of
:func:`comparisons.demos.ik.track`, its posture target gliding from the start
posture to the demonstration's own); the joint trajectory and its forward
kinematics are the two channels, so the joint-space and the task-space ProMP
see consistent data.

**No variance is written over time.**  Every demonstration draws its task
parameters — start posture, via-points, the timing of the loose via-point,
the goal, a preferred posture — and its own independent noise; how loose the
end effector is at each instant is whatever these draws leave there (the
tight point at t = 0.33 s is tight because the task puts a precise via-point
there, not because an envelope says so).  Until 2026-12-17 a random "wobble"
of the reference was multiplied by a hand-written envelope over the phase
(zero at the start, nearly zero around τ = 1/3, full elsewhere), which wrote
the variability profile that the ProMPs then learned (issue 13); it is gone.

The scenario (x right, y up, metres; the arm's base at the origin, gravity
along −y).  Per demonstration, independently:

* the start: at rest at ``HOME_Q`` plus N(0, (``START_STD`` = 2 mrad)²) per
  joint (end effector at about (3.57, 4.06) m); the movement lasts
  ``DURATION`` = 1 s;
* the task's via-points, the knots of the teacher's reference: ``TIGHT`` at
  phase τ = 1/3 drawn with σ = ``TIGHT_STD`` = 1 cm per axis (the precise
  via-point), ``LOOSE`` drawn with σ = ``LOOSE_STD`` = 25 cm per axis at a
  phase drawn around 2/3 with σ = ``LOOSE_PHASE_STD`` = 0.03 (30 ms, clipped
  to [0.6, 0.73]), and the ``GOAL`` at τ = 1 drawn with σ = ``GOAL_STD`` =
  20 cm per axis;
* the teacher's own irregularity: three free knots at τ = 1/6, 1/2 and 5/6,
  each at the midpoint of its two neighbouring knots plus independent
  N(0, (``FREE_STD`` = 6 cm)²) per axis.  The same σ at every free knot: no
  shape over time;
* the reference (:func:`reference`) is the quintic interpolating spline
  through these seven knots in phase ``τ = t / T``, at rest with zero
  acceleration at both ends;
* a preferred posture ``HOME_Q`` + N(0, (``POSTURE_STD`` = 0.1 rad)²) per
  joint, the null-space target, reached along a minimum-jerk glide from the
  start over the whole movement (``ik.track``'s ``posture_ramp``), so that the
  joints too start at rest — the redundancy the joint-space ProMP learns and
  the task-space one does not see;
* white measurement noise of σ = ``NOISE_EE`` = 1 mm on the end effector and
  ``NOISE_Q`` = 1 mrad on the joints, from the second sample on (the first
  sample is the exact start, at rest).

Independent sources of variation per task dimension: three task knots, the
loose knot's timing, three free knots, the start, the noise; plus seven
posture offsets and seven start offsets in joint space.

The two via-points of the adaptation (Fig. 2 green and red, Fig. 3 rows 2–3)
are ``VIA_POINTS``, at t = ``VIA_TIME`` = 0.66 s: the centre of the loose
knot's distribution displaced by (−20, +20) cm and (+20, −20) cm, inside the
demonstrated spread there but away from its mean (a test checks that each is
within 2σ of the demonstrations at 0.66 s on each axis).
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import make_interp_spline

from wbc.robot import RobotModel

from .format import DemoSet
from .ik import track

HOME_Q = np.array([1.9, -0.35, -0.35, -0.35, -0.35, -0.35, -0.35])
DURATION = 1.0        # s
START_STD = 0.002     # rad per joint, the start posture around HOME_Q
TIGHT = np.array([4.6, 3.3])       # m, the precise via-point at τ = 1/3
TIGHT_STD = 0.01      # m per axis
TIGHT_PHASE = 1 / 3
LOOSE = np.array([4.9, 1.8])       # m, the loose via-point, at a phase around 2/3
LOOSE_STD = 0.25      # m per axis
LOOSE_PHASE = 2 / 3
LOOSE_PHASE_STD = 0.03
LOOSE_PHASE_RANGE = (0.6, 0.73)
GOAL = np.array([4.0, 0.6])        # m, at τ = 1
GOAL_STD = 0.20       # m per axis
FREE_PHASES = (1 / 6, 1 / 2, 5 / 6)
FREE_STD = 0.06       # m per axis, each free knot about the midpoint of its neighbours
POSTURE_STD = 0.1     # rad per joint, the preferred posture around HOME_Q
NOISE_EE = 1e-3       # m
NOISE_Q = 1e-3        # rad
VIA_TIME = 0.66       # s
#: name → end-effector via-point (m) at VIA_TIME
VIA_POINTS: dict[str, np.ndarray] = {
    "via_a": LOOSE + np.array([-0.2, 0.2]),
    "via_b": LOOSE + np.array([0.2, -0.2]),
}


def draw_task(x0: np.ndarray, rng: np.random.Generator) -> dict[str, np.ndarray | float]:
    """One demonstration's task parameters and free knots (m; phases in [0, 1]), from start ``x0`` (m)."""
    tight = TIGHT + TIGHT_STD * rng.standard_normal(2)
    loose = LOOSE + LOOSE_STD * rng.standard_normal(2)
    phase = float(np.clip(LOOSE_PHASE + LOOSE_PHASE_STD * rng.standard_normal(), *LOOSE_PHASE_RANGE))
    goal = GOAL + GOAL_STD * rng.standard_normal(2)
    anchors = [x0, tight, loose, goal]
    free = [0.5 * (anchors[i] + anchors[i + 1]) + FREE_STD * rng.standard_normal(2) for i in range(3)]
    return {"tight": tight, "loose": loose, "loose_phase": phase, "goal": goal, "free": np.array(free)}


def reference(x0: np.ndarray, task: dict[str, np.ndarray | float]):
    """The teacher's path in phase: the quintic interpolating spline through the seven knots (``x0`` at
    τ = 0, the first free knot at 1/6, ``tight`` at 1/3, the second free knot at 1/2, ``loose`` at its drawn
    phase, the third free knot at 5/6, ``goal`` at 1), with zero velocity and acceleration at both ends."""
    free = np.asarray(task["free"])
    phases = [0.0, FREE_PHASES[0], TIGHT_PHASE, FREE_PHASES[1], float(task["loose_phase"]), FREE_PHASES[2], 1.0]
    knots = np.vstack([x0, free[0], task["tight"], free[1], task["loose"], free[2], task["goal"]])
    zero = [(1, np.zeros(2)), (2, np.zeros(2))]
    return make_interp_spline(np.array(phases), knots, k=5, bc_type=(zero, zero), axis=0)


def demos(robot: RobotModel, n: int, rng: np.random.Generator, record_dt: float = 0.01) -> DemoSet:
    """``n`` demonstrations: channels ``q`` (rad, 7) and ``ee`` (m, x–y of frame ``ee``)."""
    ts, qs, xs, meta = [], [], [], []
    for _ in range(n):
        q_start = HOME_Q + START_STD * rng.standard_normal(robot.nv)
        x0 = robot.frame_position(q_start, "ee")[:2]
        task = draw_task(x0, rng)
        path = reference(x0, task)
        offset = POSTURE_STD * rng.standard_normal(robot.nv)

        def x_ref(t: float, path=path) -> np.ndarray:
            return path(min(max(t / DURATION, 0.0), 1.0))

        t, q, x = track(robot, "ee", q_start, DURATION, x_ref, rows=slice(0, 2), q_posture=HOME_Q + offset,
                        record_dt=record_dt, posture_ramp=DURATION)
        q[1:] += NOISE_Q * rng.standard_normal(q[1:].shape)
        x[1:] += NOISE_EE * rng.standard_normal(x[1:].shape)
        ts.append(t), qs.append(q), xs.append(x)
        meta.append({"start_q": q_start.tolist(), **{k: np.asarray(v).tolist() for k, v in task.items()}})
    return DemoSet("planar_tracking", ts, {"q": qs, "ee": xs}, {"tasks": meta, "generator": __name__})
