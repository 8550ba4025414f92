"""The *authored* demonstrations of the library-adaptation experiment, kept for comparison (issue 13).

These are the demonstrations every library-adaptation figure before 2026-12-17
(session 14) came from, unchanged: their variance over time is written into
hand-made envelopes (``library_envelope``, ``avoidance_envelope``), and the
obstacle sits on the library's mean via-point.  The experiment's default is now
:mod:`comparisons.demos.iiwa_library`, whose variability comes from drawn task
parameters and whose obstacle is placed from the task; ``[experiment]
demonstrations = "authored"`` selects this module so that both figures can be
reported (docs/protocol.md).  Same ``HOME_Q``, objects, goal squares and
``sample_goal`` draws as the default module (tested).

The scenario, fixed before anything was measured:

* The arm starts at rest at ``HOME_Q``, raised (end effector at (0.30, 0, 0.75) m).
* Three library primitives, each from 10 demonstrations: approach a bottle
  for grasping, drop a peg into a bowl, push a button.  Each goal is drawn
  uniformly from a 25 cm × 25 cm square (x–y) around its object, at the
  object's height.  Like a teacher who cares only about the goal, the path in
  between is loose: it bends through a via region over the middle of the
  table (``VIA_MEAN``, σ = 3 cm per axis, ``VIA_STD``).
* The obstacle ("the size of a cat's head", a sphere of radius 7 cm) is
  placed at ``VIA_MEAN``, where every library primitive's mean reproduction
  passes: it was not there when the library was taught.  (So "before" avoids
  in none of the reproductions by construction: issue 13 asks for an
  obstacle placed from the task instead.)
* The avoidance primitive is demonstrated without any of the objects: from
  home, under and in front of the obstacle (via ``AVOID_VIA`` at
  (0.40, 0, 0.34) m, 25 cm below the sphere's bottom and 15 cm nearer the
  robot than its centre, σ = 1 cm), then to end points spread over a wide
  box beyond the obstacle (so its variance is large at the end).  A
  demonstration that comes closer than 6 cm (``AVOID_MARGIN``) to the
  obstacle is discarded and drawn again (the teacher kept clear of the cat).

Independent sources of variation per demonstration (docs/promp.md: one source
leaves Σ_u ≈ 0): goal (2), via point (3), null-space posture offset (7 joints),
duration (±5 %), time warp, white measurement noise (0.5 mm / 1 mrad), and a
*wobble*: the teacher's hand follows the reference with a smooth random
deviation, 12 Gaussian bumps in time per axis with independent amplitudes,
under an envelope that says when the task is loose — ``sin²(πτ)`` for the
library primitives (free in the middle, exact at start and goal), small
around the obstacle pass and growing towards the end for the avoidance
primitive.  The wobble is what makes the acceleration given the state
uncertain (Σ_u), the quantity the controllers prioritize by; without it Σ_u
collapses onto the weight prior.
Joint trajectories come from IK tracking (:mod:`comparisons.demos.ik`); the
end-effector channel is their forward kinematics.
"""

from __future__ import annotations

import numpy as np

from wbc.robot import RobotModel

from .format import DemoSet
from .ik import track, via_path
from .ik import wobble as ik_wobble
# The start, the goal squares and their draws are the default scenario's, so that the two runs are paired.
from .iiwa_library import AREA, HOME_Q, OBJECTS, sample_goal  # noqa: F401  (part of this module's scenario)

DURATION = 2.0  # s, nominal
OBSTACLE_CENTER = np.array([0.55, 0.0, 0.66])
OBSTACLE_RADIUS = 0.07  # m
VIA_MEAN = OBSTACLE_CENTER.copy()
VIA_STD = 0.03
WOBBLE_STD = 0.04  # m, amplitude of each wobble bump
WOBBLE_BUMPS = 12
WOBBLE_WIDTH = 0.05  # in phase units
AVOID_VIA = np.array([0.40, 0.0, 0.34])
AVOID_VIA_STD = 0.01
AVOID_END_LO = np.array([0.55, -0.40, 0.12])
AVOID_END_HI = np.array([0.80, 0.40, 0.32])
AVOID_MARGIN = 0.06  # m: avoidance demonstrations keep at least this clearance


def library_envelope(tau: float) -> float:
    """Looseness of a library primitive over its phase: free in the middle, exact at both ends."""
    return float(np.sin(np.pi * tau) ** 2)


def avoidance_envelope(tau: float) -> float:
    """Looseness of the avoidance primitive: tight at the obstacle pass (τ ≈ ½), growing to the end."""
    return float((1 - np.exp(-(((tau - 0.5) / 0.3) ** 2))) * np.sin(np.pi * tau / 2) ** 2)


def wobble(rng: np.random.Generator, envelope, dim: int = 3):
    """:func:`comparisons.demos.ik.wobble` under ``envelope``, ``WOBBLE_*`` bumps."""
    return ik_wobble(rng, envelope, WOBBLE_STD, WOBBLE_BUMPS, WOBBLE_WIDTH, dim)


def _demo(robot: RobotModel, rng: np.random.Generator, via: np.ndarray, goal: np.ndarray, posture_std: float,
          warp_max: float, record_dt: float, envelope, posture_ramp: bool = True
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    duration = DURATION * (1 + rng.uniform(-0.05, 0.05))
    x0 = robot.frame_position(HOME_Q, "ee")
    post = HOME_Q + posture_std * rng.standard_normal(robot.nv)
    base = via_path(x0, via, goal, duration, rng.uniform(-warp_max, warp_max))
    wob = wobble(rng, envelope)
    t, q, x = track(robot, "ee", HOME_Q, duration, lambda s: base(s) + wob(min(max(s / duration, 0.0), 1.0)),
                    q_posture=post, record_dt=record_dt, posture_ramp=0.5 * duration if posture_ramp else 0.0)
    lo, hi = robot.position_limits
    q = np.clip(q + 1e-3 * rng.standard_normal(q.shape), lo, hi)
    x = x + 5e-4 * rng.standard_normal(x.shape)
    q[0], x[0] = HOME_Q, x0  # every demonstration starts at rest at home
    return t, q, x


def library_demos(robot: RobotModel, obj: str, n: int, rng: np.random.Generator, record_dt: float = 0.01,
                  posture_ramp: bool = True) -> DemoSet:
    """``n`` demonstrations of the library primitive ``obj`` (channels ``q`` (rad) and ``ee`` (m))."""
    ts, qs, xs, goals = [], [], [], []
    for _ in range(n):
        goal = sample_goal(obj, rng)
        via = VIA_MEAN + VIA_STD * rng.standard_normal(3)
        t, q, x = _demo(robot, rng, via, goal, 0.1, 0.2, record_dt, library_envelope, posture_ramp)
        ts.append(t), qs.append(q), xs.append(x), goals.append(goal.tolist())
    return DemoSet(obj, ts, {"q": qs, "ee": xs}, {"goals": goals, "generator": __name__})


def clearance(robot: RobotModel, q: np.ndarray) -> float:
    """Smallest distance (m) between the arm and the obstacle along a joint trajectory ``(T, nv)``."""
    import robots

    plant = robots.KinematicPlant(robot, dt=0.01)
    try:
        obs = plant.add_sphere(OBSTACLE_CENTER, OBSTACLE_RADIUS)
        d = np.inf
        for qk in q:
            plant.reset(qk)
            d = min(d, plant.min_distance(obs, max_distance=0.5))
        return float(d)
    finally:
        plant.close()


def avoidance_demos(robot: RobotModel, n: int, rng: np.random.Generator, record_dt: float = 0.01,
                    max_tries: int = 20, posture_ramp: bool = True) -> DemoSet:
    """``n`` demonstrations of the obstacle-avoidance primitive (no objects present)."""
    ts, qs, xs, tries = [], [], [], 0
    while len(ts) < n:
        tries += 1
        if tries > max_tries * n:
            raise RuntimeError("avoidance demonstrations keep hitting the obstacle: the scenario is inconsistent")
        goal = rng.uniform(AVOID_END_LO, AVOID_END_HI)
        via = AVOID_VIA + AVOID_VIA_STD * rng.standard_normal(3)
        t, q, x = _demo(robot, rng, via, goal, 0.05, 0.1, record_dt, avoidance_envelope, posture_ramp)
        if clearance(robot, q[::2]) < AVOID_MARGIN:
            continue
        ts.append(t), qs.append(q), xs.append(x)
    return DemoSet("avoid", ts, {"q": qs, "ee": xs}, {"generator": __name__, "draws": tries})
