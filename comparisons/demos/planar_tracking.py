"""Demonstrations for the tracking experiment (Sec. V-A, Fig. 2–3) on the 7-link planar arm.

The paper made its ten demonstrations by optimal control in joint space,
with "different variability at different time-steps of the movement, e.g. at
t = 0.33 s the end effector has low variability in both task-space
dimensions".  Here, as for the iiwa library (:mod:`comparisons.demos.iiwa_library`),
a teacher's Cartesian reference is tracked by IK with a null-space posture
term (the resolved-rate law of :func:`comparisons.demos.ik.track`, its
posture target gliding to the demonstration's offset); the joint
trajectory and its forward kinematics are the two channels, so the
joint-space and the task-space ProMP see consistent data.

The scenario (x right, y up, metres; the arm's base at the origin, gravity
along −y).  It was fixed before the experiment's figures were measured, with
two corrections made while checking the demonstrations themselves, both
about their realism, not about any result: the geometry was moved in once
(a first version passed 6.5 m from the base, near full stretch, with joint
rates up to 35 rad/s), and the reference and the posture target were made to
start at rest (a clamped cubic spline and a posture target set at once gave
the fitted ProMPs a spurious spread of 0.2–0.4 rad/s in the joint velocities
at t = 0, although every demonstration starts at rest):

* every demonstration starts at rest at ``HOME_Q`` (end effector at about
  (3.57, 4.06) m) and lasts ``DURATION`` = 1 s;
* the reference (:func:`reference`) is a spline in phase ``τ = t / T`` that
  starts and stops at rest with zero acceleration, through four knots: the
  start, ``TIGHT`` at τ = 1/3 (drawn with σ = ``TIGHT_STD`` = 1 cm per axis:
  the low-variability point), ``LOOSE`` at τ = 2/3 (σ =
  ``LOOSE_STD`` = 25 cm per axis) and ``GOAL`` at τ = 1 (σ = ``GOAL_STD`` =
  20 cm per axis);
* a *wobble* is added to the reference (12 Gaussian bumps in phase per axis,
  independent amplitudes of σ = ``WOBBLE_STD``), under the envelope
  :func:`envelope`: zero at the start, nearly zero around τ = 1/3, full
  elsewhere.  It is what makes the acceleration given the state uncertain
  (Σ_u, docs/promp.md), not just the positions;
* a null-space posture offset (σ = 0.1 rad per joint), reached along a
  minimum-jerk glide of the posture target over the whole movement
  (``ik.track``'s ``posture_ramp``) so that the joints too start at rest — the redundancy the joint-space ProMP learns
  and the task-space one does not see;
* white measurement noise (1 mm on the end effector, 1 mrad on the joints).

Independent sources of variation per task dimension: three knots, twelve
wobble bumps, the noise; plus seven posture offsets in joint space.

The two via-points of the adaptation (Fig. 2 green and red, Fig. 3 rows 2–3)
are ``VIA_POINTS``, at t = ``VIA_TIME`` = 0.66 s: the designed centre of the
loose region displaced by (−20, +20) cm and (+20, −20) cm, i.e. inside the
demonstrated spread there (within 2σ on each axis: σ ≈ (11, 31) cm) but
away from its mean.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import make_interp_spline

from wbc.robot import RobotModel

from .format import DemoSet
from .ik import track
from .ik import wobble as ik_wobble

HOME_Q = np.array([1.9, -0.35, -0.35, -0.35, -0.35, -0.35, -0.35])
DURATION = 1.0  # s
TIGHT = np.array([4.6, 3.3])       # m, reached at τ = 1/3 with low variability
TIGHT_STD = 0.01
LOOSE = np.array([4.9, 1.8])       # m, the loose region at τ = 2/3
LOOSE_STD = 0.25
GOAL = np.array([4.0, 0.6])        # m, at τ = 1
GOAL_STD = 0.20
KNOTS = np.array([0.0, 1 / 3, 2 / 3, 1.0])
WOBBLE_STD = 0.06   # m, amplitude of each bump
WOBBLE_BUMPS = 12
WOBBLE_WIDTH = 0.05  # phase units
POSTURE_STD = 0.1   # rad
VIA_TIME = 0.66     # s
#: name → end-effector via-point (m) at VIA_TIME
VIA_POINTS: dict[str, np.ndarray] = {
    "via_a": LOOSE + np.array([-0.2, 0.2]),
    "via_b": LOOSE + np.array([0.2, -0.2]),
}


def envelope(tau: float) -> float:
    """How loose the teacher is over the phase: 0 at the start, ≈ 0 around τ = 1/3, 1 elsewhere."""
    return float(np.sin(np.pi * min(tau, 0.5)) ** 2 * (1 - np.exp(-(((tau - 1 / 3) / 0.07) ** 2))))


def wobble(rng: np.random.Generator, dim: int = 2):
    """:func:`comparisons.demos.ik.wobble` under :func:`envelope`, ``WOBBLE_*`` bumps."""
    return ik_wobble(rng, envelope, WOBBLE_STD, WOBBLE_BUMPS, WOBBLE_WIDTH, dim)


def reference(x0: np.ndarray, tight: np.ndarray, loose: np.ndarray, goal: np.ndarray):
    """The teacher's path in phase: a quintic interpolating spline through the knots (``x0`` at τ = 0,
    ``tight`` at 1/3, ``loose`` at 2/3, ``goal`` at 1) with zero velocity and acceleration at both ends —
    a smooth start and stop, as a minimum-effort optimal-control demonstration would have."""
    zero = [(1, np.zeros(2)), (2, np.zeros(2))]
    return make_interp_spline(KNOTS, np.vstack([x0, tight, loose, goal]), k=5, bc_type=(zero, zero), axis=0)


def demos(robot: RobotModel, n: int, rng: np.random.Generator, record_dt: float = 0.01) -> DemoSet:
    """``n`` demonstrations: channels ``q`` (rad, 7) and ``ee`` (m, x–y of frame ``ee``)."""
    x0 = robot.frame_position(HOME_Q, "ee")[:2]
    ts, qs, xs, knots = [], [], [], []
    for _ in range(n):
        tight = TIGHT + TIGHT_STD * rng.standard_normal(2)
        loose = LOOSE + LOOSE_STD * rng.standard_normal(2)
        goal = GOAL + GOAL_STD * rng.standard_normal(2)
        path = reference(x0, tight, loose, goal)
        wob = wobble(rng)
        offset = POSTURE_STD * rng.standard_normal(robot.nv)

        def x_ref(t: float, path=path, wob=wob) -> np.ndarray:
            tau = min(max(t / DURATION, 0.0), 1.0)
            return path(tau) + wob(tau)

        t, q, x = track(robot, "ee", HOME_Q, DURATION, x_ref, rows=slice(0, 2), q_posture=HOME_Q + offset,
                        record_dt=record_dt, posture_ramp=DURATION)
        q = q + 1e-3 * rng.standard_normal(q.shape)
        x = x + 1e-3 * rng.standard_normal(x.shape)
        q[0], x[0] = HOME_Q, x0  # every demonstration starts at rest at home
        ts.append(t), qs.append(q), xs.append(x)
        knots.append({"tight": tight.tolist(), "loose": loose.tolist(), "goal": goal.tolist()})
    return DemoSet("planar_tracking", ts, {"q": qs, "ee": xs}, {"knots": knots, "generator": __name__})
