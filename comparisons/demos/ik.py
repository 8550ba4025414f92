"""Demonstrations by IK-based trajectory tracking (the paper's "optimal control" / teaching stand-in).

A Cartesian reference ``x*(t)`` for a frame is turned into a joint trajectory
by resolved-rate control with a null-space posture term, integrated at a fine
step and recorded at the demonstration rate:

    q̇ = J⁺ (ẋ*(t) + k_x (x*(t) − x)) + (I − J⁺ J) k_n (q_post(t) − q)

with ``J⁺`` a damped pseudo-inverse (λ² = 1e-6).  The posture target glides
from ``q0`` to ``q_posture`` along a minimum-jerk profile over
``posture_ramp`` seconds, so that a demonstration whose reference starts at
rest starts at rest in the joints too (a target held fixed from t = 0 starts
them at ``k_n × offset``, 0.5 rad/s for a 0.1 rad offset).  The joint trajectory and
the frame's trajectory that it really produces (forward kinematics) are both
returned, so that joint- and task-space ProMPs are trained on consistent data.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from wbc.robot import RobotModel


def track(robot: RobotModel, frame: str, q0: np.ndarray, duration: float, x_ref: Callable[[float], np.ndarray],
          rows: np.ndarray | slice = slice(0, 3), q_posture: np.ndarray | None = None, record_dt: float = 0.01,
          sub_dt: float = 0.002, kx: float = 50.0, kn: float = 5.0, posture_ramp: float = 0.0
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Track ``x_ref(t)`` (rows of the frame position) from ``q0``; returns ``(t, q, x)`` at ``record_dt``."""
    q = np.array(q0, dtype=float)
    q_start = q.copy()
    post_end = q.copy() if q_posture is None else np.asarray(q_posture, dtype=float)

    def post_at(t: float) -> np.ndarray:
        if posture_ramp <= 0.0:
            return post_end
        return q_start + minimum_jerk(t / posture_ramp) * (post_end - q_start)

    lo, hi = robot.position_limits
    n_rec = int(round(duration / record_dt))
    sub = max(1, int(round(record_dt / sub_dt)))
    h = record_dt / sub
    ts, qs, xs = [], [], []
    t = 0.0
    for k in range(n_rec + 1):
        ts.append(k * record_dt)
        qs.append(q.copy())
        xs.append(robot.frame_position(q, frame)[rows])
        if k == n_rec:
            break
        for _ in range(sub):
            J = robot.frame_jacobian(q, frame)[:3][rows]
            x = robot.frame_position(q, frame)[rows]
            xd_ref = (x_ref(t + 1e-4) - x_ref(t - 1e-4)) / 2e-4
            Jp = J.T @ np.linalg.inv(J @ J.T + 1e-6 * np.eye(J.shape[0]))
            qd = Jp @ (xd_ref + kx * (x_ref(t) - x)) + (np.eye(robot.nv) - Jp @ J) @ (kn * (post_at(t) - q))
            q = np.clip(q + h * qd, lo + 1e-3, hi - 1e-3)
            t += h
    return np.asarray(ts), np.asarray(qs), np.asarray(xs)


def minimum_jerk(tau: np.ndarray | float) -> np.ndarray | float:
    """``s(τ) = 10τ³ − 15τ⁴ + 6τ⁵``: 0 → 1 with zero velocity and acceleration at both ends."""
    tau = np.clip(tau, 0.0, 1.0)
    return tau**3 * (10 - 15 * tau + 6 * tau**2)


def warp(tau: float, a: float) -> float:
    """A monotone time warp of [0, 1] (|a| < 1): τ + a sin(2πτ)/(2π)."""
    return tau + a * np.sin(2 * np.pi * tau) / (2 * np.pi)


def via_path(x0: np.ndarray, via: np.ndarray, goal: np.ndarray, duration: float, warp_a: float = 0.0
             ) -> Callable[[float], np.ndarray]:
    """``x0 → via (at mid-phase) → goal``: a minimum-jerk line bent by a sin² bump through ``via``.

    ``x(τ) = x0 + s(τ)(goal − x0) + sin²(πτ) (via − x0 − s(½)(goal − x0))``,
    zero velocity at both ends, through ``via`` at τ = ½ (before warping).
    """
    x0, via, goal = (np.asarray(v, dtype=float) for v in (x0, via, goal))
    bend = via - x0 - 0.5 * (goal - x0)

    def x(t: float) -> np.ndarray:
        tau = warp(min(max(t / duration, 0.0), 1.0), warp_a)
        return x0 + minimum_jerk(tau) * (goal - x0) + np.sin(np.pi * tau) ** 2 * bend

    return x


def wobble(rng: np.random.Generator, envelope: Callable[[float], float], std: float, bumps: int, width: float,
           dim: int) -> Callable[[float], np.ndarray]:
    """A smooth random deviation of a teacher's reference, in phase ``τ ∈ [0, 1]``:

    ``envelope(τ) Σ_k c_k exp(−(τ − τ_k)² / 2 width²)`` with ``bumps`` centres ``τ_k``
    spread over [0, 1] and ``c_k ~ N(0, std² I_dim)`` (m).
    """
    c = std * rng.standard_normal((bumps, dim))
    centers = np.linspace(0.0, 1.0, bumps)

    def f(tau: float) -> np.ndarray:
        g = np.exp(-0.5 * ((tau - centers) / width) ** 2)
        return envelope(tau) * (g @ c)

    return f


def bounded_dls_step(J: np.ndarray, e: np.ndarray, q: np.ndarray, lo: np.ndarray, hi: np.ndarray, margin: float,
                     damping: float) -> np.ndarray:
    """One damped least-squares IK step ``dq = J_fᵀ (J_f J_fᵀ + damping I)⁻¹ e`` over the free joints, with
    joints on their bound (``margin`` rad inside ``[lo, hi]``) that the step pushes outwards taken out and the
    rest solved again (an active set, at most one pass per joint); ``J`` (m, k), ``e`` (m,), ``q``/``lo``/``hi``
    (k,) of the joints in the step."""
    k = q.shape[0]
    free = np.ones(k, bool)
    dq = np.zeros(k)
    for _ in range(k):
        Jf = J[:, free]
        dq = np.zeros(k)
        dq[free] = Jf.T @ np.linalg.solve(Jf @ Jf.T + damping * np.eye(e.shape[0]), e)
        out = ((q <= lo + margin + 1e-9) & (dq < 0)) | ((q >= hi - margin - 1e-9) & (dq > 0))
        if not (out & free).any():
            break
        free &= ~out
    return dq
