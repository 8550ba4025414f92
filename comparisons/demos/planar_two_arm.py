"""Demonstrations on the 13-DoF two-arm planar robot (Sec. V-B ``expert``, Sec. V-C ``data-efficiency``).

The scenario, fixed before anything was measured:

* The robot (``robots.load("planar_two_arm")``: 3 torso links, two 5-link
  arms branching at the torso's top, the ``hip`` frame; 1 m links, x-y plane,
  y up) starts at rest at ``HOME_Q``: the torso bent as a zig-zag
  ``(a, −2a, a)``, ``cos a = 3/4``, which puts the hip at (0, 2.5) m with the
  top link vertical; both arms bent up and in (end-effectors at (∓3.82, 2.12)).
* **Hip demonstrations** (``expert``): the hip sways sideways and back at the
  constant height of 2.5 m — x from 0 through a via point (x ~ U(0.2, 0.4) m
  at mid-phase) back to x ~ N(0, (3 cm)²) at the end, y held at 2.5 m up to
  a 3 mm wobble; duration 2 s.  The arms do what the posture term says
  (a per-demonstration random posture, σ = 0.1 rad per joint).
* **Reaching demonstrations** (``data-efficiency``): each end-effector goes
  to one of its three targets (left (−4, 1), (−4, 4), (−2, 6); right
  mirrored) at t_end = 1 s, the hip held at (0, 2.5); nine combinations.

Independent sources of variation per demonstration (docs/promp.md: one source
leaves Σ_u ≈ 0): per end-effector an end-point error of the teacher
(σ = ``GOAL_STD`` per axis, the inaccuracy the primitives average out), a
via point (the straight line bent by σ = 0.2 m per axis at mid-phase), its
own time warp (|a| ≤ 0.2), and a wobble (``WOBBLE_BUMPS`` Gaussian bumps in
time per axis with independent amplitudes, under a ``sin²(πτ)`` envelope:
loose in the middle, exact at start and end); for the hip a small wobble of
its own; a null-space posture offset (13 joints); white measurement noise
(1 mrad, 1 mm).  Joint trajectories come from IK tracking of all the
Cartesian references at once (:func:`track_frames`); the frame channels are
their forward kinematics (plus the measurement noise).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

import numpy as np

from wbc.robot import RobotModel

from .format import DemoSet
from .ik import via_path

_A = float(np.arccos(0.75))
_ARM = np.array([-0.9, 0.5, 0.5, 0.5, 0.5])
HOME_Q = np.concatenate([[_A, -2 * _A, _A], _ARM, -_ARM])
HIP = np.array([0.0, 2.5])  # m: the hip's height (and rest position) of Sec. V-B
#: Sec. V-C: the three targets of each end-effector (m), by name.
LEFT_TARGETS: dict[str, np.ndarray] = {"low": np.array([-4.0, 1.0]), "mid": np.array([-4.0, 4.0]),
                                       "high": np.array([-2.0, 6.0])}
RIGHT_TARGETS: dict[str, np.ndarray] = {k: v * np.array([-1.0, 1.0]) for k, v in LEFT_TARGETS.items()}
COMBINATIONS: list[tuple[str, str]] = [(a, b) for a in LEFT_TARGETS for b in RIGHT_TARGETS]
#: Sec. V-B: the expert's attractors.
EXPERT_TARGETS = {"left_ee": np.array([-2.0, 6.0]), "right_ee": np.array([2.0, 6.0])}
REACH_DURATION = 1.0  # s (t_end of Sec. V-C)
HIP_DURATION = 2.0  # s
GOAL_STD = 0.1  # m, the teacher's end-point error per axis
VIA_STD = 0.2  # m
WARP_MAX = 0.2
WOBBLE_STD = 0.08  # m, amplitude of each end-effector wobble bump
HIP_WOBBLE_STD = (0.01, 0.003)  # m, hip wobble bumps (x, y)
WOBBLE_BUMPS = 10
WOBBLE_WIDTH = 0.06  # phase units
POSTURE_STD = 0.1  # rad
Q_NOISE, X_NOISE = 1e-3, 1e-3


def envelope(tau: float) -> float:
    """Looseness over the phase: free in the middle, exact at both ends."""
    return float(np.sin(np.pi * tau) ** 2)


def wobble(rng: np.random.Generator, std: float | Sequence[float], dim: int = 2) -> Callable[[float], np.ndarray]:
    """A smooth random deviation ``sin²(πτ) Σ_k c_k exp(−(τ−τ_k)²/2w²)``, ``c_k ~ N(0, diag(std²))``."""
    c = np.asarray(std, dtype=float) * rng.standard_normal((WOBBLE_BUMPS, dim))
    centers = np.linspace(0.0, 1.0, WOBBLE_BUMPS)

    def f(tau: float) -> np.ndarray:
        g = np.exp(-0.5 * ((tau - centers) / WOBBLE_WIDTH) ** 2)
        return envelope(tau) * (g @ c)

    return f


def track_frames(robot: RobotModel, refs: Mapping[str, Callable[[float], np.ndarray]], q0: np.ndarray,
                 duration: float, rows: Sequence[int] = (0, 1), q_posture: np.ndarray | None = None,
                 record_dt: float = 0.01, sub_dt: float = 0.002, kx: float = 50.0, kn: float = 5.0
                 ) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """:func:`comparisons.demos.ik.track` for several frames at once.

    ``q̇ = J⁺ (ẋ* + k_x (x* − x)) + (I − J⁺ J) k_n (q_post − q)`` with ``J``
    the stacked ``rows`` of every frame's Jacobian and ``x*`` the stacked
    references; ``J⁺`` damped (λ² = 1e-6).  Returns ``(t, q, {frame: x})``
    sampled at ``record_dt`` (``x`` the frames' forward kinematics).
    """
    rows = list(rows)
    frames = list(refs)
    q = np.array(q0, dtype=float)
    post = q.copy() if q_posture is None else np.asarray(q_posture, dtype=float)
    lo, hi = robot.position_limits
    n_rec = int(round(duration / record_dt))
    sub = max(1, int(round(record_dt / sub_dt)))
    h = record_dt / sub
    eye = np.eye(robot.nv)
    ts, qs = [], []
    xs: dict[str, list[np.ndarray]] = {f: [] for f in frames}

    def ref(t: float) -> np.ndarray:
        return np.concatenate([refs[f](t) for f in frames])

    t = 0.0
    for k in range(n_rec + 1):
        ts.append(k * record_dt)
        qs.append(q.copy())
        for f in frames:
            xs[f].append(robot.frame_position(q, f)[rows])
        if k == n_rec:
            break
        for _ in range(sub):
            J = np.vstack([robot.frame_jacobian(q, f)[rows] for f in frames])
            x = np.concatenate([robot.frame_position(q, f)[rows] for f in frames])
            xd_ref = (ref(t + 1e-4) - ref(t - 1e-4)) / 2e-4
            Jp = J.T @ np.linalg.inv(J @ J.T + 1e-6 * np.eye(J.shape[0]))
            qd = Jp @ (xd_ref + kx * (ref(t) - x)) + (eye - Jp @ J) @ (kn * (post - q))
            q = np.clip(q + h * qd, lo + 1e-3, hi - 1e-3)
            t += h
    return np.asarray(ts), np.asarray(qs), {f: np.asarray(v) for f, v in xs.items()}


def _phase(t: float, duration: float) -> float:
    return min(max(t / duration, 0.0), 1.0)


def _finish(robot: RobotModel, rng: np.random.Generator, q: np.ndarray, xs: dict[str, np.ndarray]
            ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Measurement noise; every demonstration starts exactly at rest at home."""
    lo, hi = robot.position_limits
    q = np.clip(q + Q_NOISE * rng.standard_normal(q.shape), lo, hi)
    q[0] = HOME_Q
    out = {}
    for f, x in xs.items():
        x = x + X_NOISE * rng.standard_normal(x.shape)
        x[0] = robot.frame_position(HOME_Q, f)[:2]
        out[f] = x
    return q, out


def reach_demo(robot: RobotModel, left: str, right: str, rng: np.random.Generator, record_dt: float = 0.01,
               sub_dt: float = 0.002) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray], dict[str, list]]:
    """One demonstration of the combination (left target, right target): ``(t, q, frames, info)``."""
    T = REACH_DURATION
    refs: dict[str, Callable[[float], np.ndarray]] = {}
    info: dict[str, list] = {}
    for frame, target in (("left_ee", LEFT_TARGETS[left]), ("right_ee", RIGHT_TARGETS[right])):
        x0 = robot.frame_position(HOME_Q, frame)[:2]
        goal = target + GOAL_STD * rng.standard_normal(2)
        via = 0.5 * (x0 + goal) + VIA_STD * rng.standard_normal(2)
        base = via_path(x0, via, goal, T, rng.uniform(-WARP_MAX, WARP_MAX))
        wob = wobble(rng, WOBBLE_STD)
        refs[frame] = (lambda b, w: lambda s: b(s) + w(_phase(s, T)))(base, wob)
        info[frame] = goal.tolist()
    hip_wob = wobble(rng, HIP_WOBBLE_STD)
    refs["hip"] = lambda s: HIP + hip_wob(_phase(s, T))
    post = HOME_Q + POSTURE_STD * rng.standard_normal(robot.nv)
    t, q, xs = track_frames(robot, refs, HOME_Q, T, q_posture=post, record_dt=record_dt, sub_dt=sub_dt)
    q, xs = _finish(robot, rng, q, xs)
    return t, q, xs, info


def reaching_demos(robot: RobotModel, left: str, right: str, n: int, rng: np.random.Generator,
                   record_dt: float = 0.01, sub_dt: float = 0.002) -> DemoSet:
    """``n`` demonstrations of one combination; channels ``q`` (rad, 13), ``hip``, ``left_ee``, ``right_ee`` (m, x-y)."""
    ts, chans, goals = [], {"q": [], "hip": [], "left_ee": [], "right_ee": []}, []
    for _ in range(n):
        t, q, xs, info = reach_demo(robot, left, right, rng, record_dt, sub_dt)
        ts.append(t)
        chans["q"].append(q)
        for f in ("hip", "left_ee", "right_ee"):
            chans[f].append(xs[f])
        goals.append(info)
    return DemoSet(f"{left}-{right}", ts, chans,
                   {"left": left, "right": right, "demonstrated_goals": goals, "generator": __name__})


def hip_demos(robot: RobotModel, n: int, rng: np.random.Generator, record_dt: float = 0.01,
              sub_dt: float = 0.002) -> DemoSet:
    """``n`` demonstrations of the hip sway at 2.5 m (channels ``q``, ``hip``, ``left_ee``, ``right_ee``)."""
    T = HIP_DURATION
    ts, chans = [], {"q": [], "hip": [], "left_ee": [], "right_ee": []}
    for _ in range(n):
        via = np.array([rng.uniform(0.2, 0.4), HIP[1]])
        end = np.array([0.03 * rng.standard_normal(), HIP[1]])
        base = via_path(HIP, via, end, T, rng.uniform(-WARP_MAX, WARP_MAX))
        wob = wobble(rng, HIP_WOBBLE_STD)
        post = HOME_Q + POSTURE_STD * rng.standard_normal(robot.nv)
        t, q, xs = track_frames(robot, {"hip": lambda s: base(s) + wob(_phase(s, T))}, HOME_Q, T, q_posture=post,
                                record_dt=record_dt, sub_dt=sub_dt)
        for f in ("left_ee", "right_ee"):
            xs[f] = np.array([robot.frame_position(qk, f)[:2] for qk in q])
        q, xs = _finish(robot, rng, q, xs)
        ts.append(t)
        chans["q"].append(q)
        for f in chans:
            if f != "q":
                chans[f].append(xs[f])
    return DemoSet("hip", ts, chans, {"generator": __name__})
