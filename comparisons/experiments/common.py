"""Pieces the experiments share: ProMP controllers from demonstrations, rollouts with metrics."""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

import robots
from wbc.controller import WholeBodyController
from wbc.errors import WbcError
from wbc.promp import PriorWarning, ProMP
from wbc.promp.robust import RobustController


def fit_promp(times: Sequence[np.ndarray], values: Sequence[np.ndarray], n_basis: int,
              shrinkage: float = 0.0, target: str = "diagonal") -> ProMP:
    """``ProMP.fit`` with ``shrinkage`` of Σ_w towards ``target`` (see ``ProMP.fit``).

    The experiments were designed with the diagonal target (the default
    here); ``tracking`` uses the per-dimension blocks, and
    ``library-adaptation`` reports the other target as an ablation.

    The prior warning for few demonstrations is expected in sweeps and kept quiet here.
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PriorWarning)
        return ProMP.fit(times, values, n_basis=n_basis, shrinkage=shrinkage, shrinkage_target=target)


def robust_gains(duration: float, fraction: float = 0.1) -> tuple[float, float]:
    """``K^SC`` of Eq. 12 from the movement's time scale: a critically damped return
    to the demonstrated mean with time constant ``fraction × duration``
    (``ω = 1 / (fraction T)``, ``K^SC = [ω² I, 2ω I]``); 5 rad/s for a 2 s movement."""
    w = 1.0 / (fraction * duration)
    return w * w, 2.0 * w


def policy(promp: ProMP, dt: float, robust: bool, K_sc: tuple[float, float] | None = None) -> Any:
    """The ProMP's discrete-time controller, wrapped in robust tracking (Eq. 10–12) if asked.

    ``K_sc`` defaults to :func:`robust_gains` of the primitive's duration.
    """
    ctrl = promp.controller(dt)
    if not robust:
        return ctrl
    return RobustController(ctrl, K_sc=tuple(K_sc) if K_sc is not None else robust_gains(promp.duration))


@dataclass
class Rollout:
    """The outcome of one closed-loop run."""

    ok: bool
    reason: str
    t: np.ndarray
    q: np.ndarray
    frames: dict[str, np.ndarray]          # frame → (T, 3) positions
    min_distance: float = float("inf")     # to the obstacle, m (inf without one)
    extra: dict[str, Any] = field(default_factory=dict)


def rollout(controller: WholeBodyController, plant: robots.Plant, q0: np.ndarray, duration: float,
            frames: Sequence[str], obstacle: int | None = None, mode: str = "torque", every: int = 10,
            probe: Callable[[float, np.ndarray, np.ndarray, Any], None] | None = None,
            qd0: np.ndarray | None = None) -> Rollout:
    """Run ``controller`` on ``plant`` from ``(q0, qd0)`` (default at rest); record frames every ``every`` steps.

    The obstacle distance is queried at every step (collision is judged over
    the whole trajectory).  A solver or model fault stops the run with its
    reason; what was recorded is kept.
    """
    robot = controller.robot
    plant.reset(q0, qd0)
    q = np.array(q0, dtype=float)
    qd = np.zeros(robot.nv) if qd0 is None else np.array(qd0, dtype=float)
    n = int(round(duration / plant.dt))
    ts, qs = [], []
    paths: dict[str, list[np.ndarray]] = {f: [] for f in frames}
    dmin = float("inf")
    ok, reason = True, "completed"
    for i in range(n + 1):
        t = i * plant.dt
        if obstacle is not None:
            dmin = min(dmin, plant.min_distance(obstacle, max_distance=0.5))
        if i % every == 0 or i == n:
            ts.append(t)
            qs.append(q.copy())
            for f in frames:
                paths[f].append(robot.frame_position(q, f))
        if i == n:
            break
        try:
            step = controller.step(q, qd, t)
        except WbcError as e:
            ok, reason = False, f"stopped at t = {t:.3f} s: {type(e).__name__}: {e}"
            break
        if probe is not None:
            probe(t, q, qd, step)
        q, qd = plant.step_torque(step.u) if mode == "torque" else plant.step_acceleration(step.qdd)
        if not (np.isfinite(q).all() and np.isfinite(qd).all()) or np.abs(qd).max() > 1e3:
            ok, reason = False, f"diverged at t = {t:.3f} s (|qd| = {np.abs(qd).max():.3g} rad/s)"
            break
    return Rollout(ok, reason, np.asarray(ts), np.asarray(qs), {f: np.asarray(p) for f, p in paths.items()}, dmin)


def make_plant(robot: Any, kind: str, dt: float) -> robots.Plant:
    if kind == "bullet":
        return robots.BulletPlant(robot, dt=dt)
    if kind == "kinematic":
        return robots.KinematicPlant(robot, dt=dt)
    raise WbcError(f"unknown plant {kind!r}; valid: bullet, kinematic")


def plant_mode(kind: str) -> str:
    return "torque" if kind == "bullet" else "acceleration"


def settings_key(settings: Mapping[str, Any], keys: Sequence[str]) -> tuple:
    return tuple((k, _freeze(settings[k])) for k in keys)


def _freeze(v: Any) -> Any:
    if isinstance(v, list):
        return tuple(_freeze(x) for x in v)
    if isinstance(v, dict):
        return tuple(sorted((k, _freeze(x)) for k, x in v.items()))
    return v
