"""Loop health: what the plant really did, checked at every step against the robot's limits.

:func:`wbc.loop.run` runs one :class:`HealthMonitor` in every rollout and puts
its :class:`HealthRecord` on the result (``rollout.health``).  The checks read
the limits from the robot model protocol (:class:`wbc.robot.RobotModel`:
``position_limits``, ``velocity_limits``, ``torque_limits``, infinite where
unlimited) and the signals from the plant, never from the controller's intent:

==========================  ====================================================  =====================
check                       ratio ``r_i`` of joint ``i`` (1 at the limit)         signal
==========================  ====================================================  =====================
``position``                ``|q_i − m_i| / h_i``, ``m = (lo + hi)/2``,           every state ``q_k``
                            ``h = (hi − lo)/2``; with one bound only (or
                            ``lo = hi``), ``1 + excess_i / (1 rad or m)``
``velocity``                ``|q̇_i| / q̇max_i``                                   every state ``q̇_k``
``torque``                  ``|u_i| / τ_i``                                       the applied torque
``plant_velocity_cap``      ``|q̇_i| / c_i``, ``c`` the plant's own silent cap     every state ``q̇_k``
``saturation``              ``|u_cmd,i| / s_i`` where the plant applied           commanded vs applied
                            ``u_i ≠ u_cmd,i``; ``s = τ`` (1 N·m where unlimited)
==========================  ====================================================  =====================

A state ``k`` is the plant's after ``k`` steps (the start included); the
applied torque is the plant's ``applied_torque`` after the step, after any
clipping.  A free base's six rows have infinite limits and are never checked
(they are not actuated); on such a robot the joint of velocity row ``i`` has
its coordinate at ``q[i + nq − nv]`` (wbc/robot.py's conventions).

**At the limit and beyond.**  For each check a sample (a state, or a step's
torque) is *beyond* when some joint has ``r_i > 1 + ε_i`` and *at the limit*
when none is beyond but some has ``r_i ≥ 1 − ε_i``; the two are counted
apart, and only *beyond* is a violation.  The tolerances (:class:`Tolerances`):

* position, ``ε_i = position / h_i`` with ``position`` = 1e-4 rad (or m):
  pybullet enforces the position limits as constraints, so a joint resting
  at its stop sits on it, up to the constraint solver's penetration
  (about 1e-7 rad for a joint held at its stop by ten times its effort
  limit, docs/robots.md); a joint driven into its stop at speed overshoots
  by 1e-2 rad and more, which is beyond.
* velocity and torque, ``ε = relative`` = 1e-6: the controller's limits put
  a speed or a torque on its bound up to the QP solver's tolerance, and a
  plant that clips applies exactly ``±τ``; both are *at* the limit.
* the plant's cap: a speed can never exceed it, so reaching it,
  ``r_i ≥ 1 − relative``, is the violation (the state has stopped being
  physics: the plant removed speed it did not say it removed).
* saturation: the plant applied ``u_i`` different from the commanded
  ``u_cmd,i`` by more than ``relative · s_i``.  It is recorded, not a
  safety violation: a plant that clips protects the robot, and the torque
  it did apply is judged by the ``torque`` check.  It is checked when the
  loop sends torques (``mode="torque"``); an acceleration command has no
  commanded torque to compare.

The safety checks are ``position``, ``velocity``, ``torque`` and
``plant_velocity_cap``: the first sample beyond one of them ends the run
with ``ok=False`` under the ``"stop"`` policy, and makes it ``ok=False``
with every later step still recorded under ``"record"`` (docs/loop.md).

Per task, over the control steps the loop reads them at: the worst norm
of the task's ``error(robot, q, q̇, t)`` (for tasks that have one, in the
task's units), the worst condition number of its diagnostics and how many
steps flagged it incompatible.  A solve computes its diagnostics when they
are first read, at about the cost of the solve itself (47 µs on the iiwa,
110 µs on the iCub, against a 70 µs and a 130 µs step, measured), and the
errors cost a kinematic query per task: the loop reads both at every
``task_every``-th step (default 10: every 10 ms at 1 kHz) and at every step
when a sink records them anyway.

Cost: one fused pass per step, eight vectorised operations over
``[q − m, q̇, u, u_cmd − u, q̇]`` scaled so that one ``max`` against 1
says whether any entry reached its at-the-limit band (about 10 µs on the
development machine); the per-joint detail is computed only then.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from .errors import ConfigError, InputError

#: The checks whose violation makes a rollout fail.
SAFETY_CHECKS = ("position", "velocity", "torque", "plant_velocity_cap")
#: Every check, in the order of the record.
CHECKS = (*SAFETY_CHECKS, "saturation")
#: Values of ``on_violation``.
POLICIES = ("stop", "record")

_WHAT = {
    "position": ("q", ""),
    "velocity": ("|qd|", " rad/s"),
    "torque": ("|u|", " N·m"),
    "plant_velocity_cap": ("|qd|", " rad/s"),
    "saturation": ("|u_cmd|", " N·m"),
}
_LIMIT = {
    "position": "position limit",
    "velocity": "velocity limit",
    "torque": "effort limit",
    "plant_velocity_cap": "plant's velocity cap",
    "saturation": "effort limit",
}


@dataclass(frozen=True)
class Tolerances:
    """How far past a limit still counts as *at* it (see the module docstring for why these values).

    ``position``: rad (m for a prismatic joint); ``relative``: a fraction of the limit.
    """

    position: float = 1e-4
    relative: float = 1e-6

    def __post_init__(self) -> None:
        for name in ("position", "relative"):
            v = getattr(self, name)
            top = 1.0 if name == "relative" else math.inf
            if not (isinstance(v, (int, float)) and math.isfinite(v) and 0 <= v < top):
                raise InputError(f"tolerance {name!r} must be a finite number >= 0 (relative: < 1), got {v!r}")


@dataclass
class CheckRecord:
    """One check over a run: ``samples`` checked, how many were ``beyond`` the limit (violations) and how
    many only ``at_limit``; the worst ratio (where and when); the first violation (joint, value, limit, time)."""

    name: str
    safety: bool
    samples: int = 0
    beyond: int = 0
    at_limit: int = 0
    worst_ratio: float = 0.0
    worst_joint: str | None = None
    first_t: float | None = None
    first_joint: str | None = None
    first_value: float | None = None
    first_limit: float | None = None

    @property
    def violated(self) -> bool:
        return self.beyond > 0


@dataclass
class TaskRecord:
    """One task over the ``steps`` control steps the loop read (every ``task_every``-th, every one when a
    sink records them; :func:`wbc.loop.run`): worst error norm (task units) and when, worst condition
    number, steps flagged incompatible."""

    name: str
    steps: int = 0
    worst_error: float | None = None
    worst_error_t: float | None = None
    worst_condition: float = 0.0
    incompatible_steps: int = 0


@dataclass
class HealthRecord:
    """The health of a run: every check and every task; ``reason`` of the first safety violation (None if none)."""

    policy: str
    tolerances: Tolerances
    checks: dict[str, CheckRecord]
    tasks: dict[str, TaskRecord] = field(default_factory=dict)
    reason: str | None = None

    @property
    def ok(self) -> bool:
        """No safety check was violated."""
        return self.reason is None

    def violations(self) -> list[str]:
        """Names of the safety checks that were violated."""
        return [c.name for c in self.checks.values() if c.safety and c.violated]

    def as_dict(self) -> dict[str, Any]:
        """Plain JSON-serialisable values (no NaN or inf: a missing value is None)."""
        def clean(x: Any) -> Any:
            if isinstance(x, float) and not math.isfinite(x):
                return None
            if isinstance(x, dict):
                return {k: clean(v) for k, v in x.items()}
            return x

        return clean({
            "ok": self.ok, "reason": self.reason, "policy": self.policy, "tolerances": asdict(self.tolerances),
            "checks": {k: asdict(c) for k, c in self.checks.items()},
            "tasks": {k: asdict(t) for k, t in self.tasks.items()},
        })


@dataclass(frozen=True)
class Violation:
    """The worst joint of a sample beyond a safety limit."""

    check: str
    joint: str
    value: float
    limit: float
    ratio: float
    t: float
    where: str

    def reason(self) -> str:
        what, unit = _WHAT[self.check]
        head = f"at t = {self.t:.4f} s ({self.where}): {self.joint} {what} = {self.value:.6g}{unit}"
        if self.check == "plant_velocity_cap":
            return (f"plant_velocity_cap reached {head}, the plant's own cap {self.limit:.6g}{unit}: "
                    f"the plant silently capped the speed")
        return f"{self.check} limit broken {head} against its {_LIMIT[self.check]} {self.limit:.6g}{unit} " \
               f"(ratio {self.ratio:.4g})"


def _positive_limit(x: np.ndarray, what: str, names: Sequence[str], unit: str) -> np.ndarray:
    x = np.array(x, dtype=float)
    bad = np.flatnonzero(~(x > 0))  # NaN, zero or negative
    if bad.size:
        raise InputError(f"the robot's {what} must be > 0 ({unit}; inf where unlimited): "
                         + ", ".join(f"{names[i]} = {float(x[i])!r}" for i in bad))
    return x


class HealthMonitor:
    """Checks one rollout (see the module docstring); :func:`wbc.loop.run` drives it.

    ``velocity_cap`` (nv,) rad/s: the speed at which the plant silently caps a
    joint (inf where it does not); ``torque_mode``: the loop sends torques (the
    saturation check runs).
    """

    def __init__(self, robot: Any, velocity_cap: Any, torque_mode: bool, policy: str = "stop",
                 tolerances: Tolerances | None = None):
        if policy not in POLICIES:
            raise ConfigError(f"on_violation must be one of {', '.join(map(repr, POLICIES))}, got {policy!r}")
        tol = Tolerances() if tolerances is None else tolerances
        if not isinstance(tol, Tolerances):
            raise ConfigError(f"tolerances must be a wbc.health.Tolerances, got {type(tol).__name__}")
        nv, nq = int(robot.nv), int(robot.nq)
        names = tuple(robot.joint_names)
        self.names, self.nv, self._off = names, nv, nq - nv
        lo, hi = (np.array(b, dtype=float) for b in robot.position_limits)
        if lo.shape != (nv,) or hi.shape != (nv,) or np.isnan(lo).any() or np.isnan(hi).any() or (lo > hi).any():
            raise InputError(f"the robot's position limits must be (lower, upper), each ({nv},), lower <= upper")
        vmax = _positive_limit(robot.velocity_limits, "velocity limits", names, "rad/s")
        tau = _positive_limit(robot.torque_limits, "torque limits", names, "N·m")
        cap = np.broadcast_to(np.asarray(velocity_cap, dtype=float), (nv,)).copy()
        cap = _positive_limit(cap, "plant's velocity cap", names, "rad/s")
        self.lo, self.hi, self.vmax, self.tau, self.cap = lo, hi, vmax, tau, cap
        two = np.isfinite(lo) & np.isfinite(hi) & (hi > lo)
        self._excess = np.flatnonzero(~two & (np.isfinite(lo) | np.isfinite(hi)))  # one bound, or lo = hi
        lo2, hi2 = np.where(two, lo, 0.0), np.where(two, hi, 0.0)
        half = np.where(two, 0.5 * (hi2 - lo2), np.inf)
        mid = 0.5 * (lo2 + hi2)
        inv = lambda x: np.where(np.isfinite(x), 1.0 / x, 0.0)  # noqa: E731
        self._sat_scale = np.where(np.isfinite(tau), tau, 1.0)
        self.tol, self.policy, self.torque_mode = tol, policy, bool(torque_mode)
        self._eps_pos = tol.position * inv(half)  # in ratio units
        self._eps_pos_ex = tol.position  # scale 1 rad for the excess joints
        rel = tol.relative
        segs = ["position", "velocity", "torque"] + (["saturation"] if torque_mode else [])
        has_cap = bool(np.isfinite(cap).any())
        if has_cap:
            segs.append("plant_velocity_cap")
        self._segs = segs
        scales = {"position": inv(half), "velocity": inv(vmax), "torque": inv(tau),
                  "saturation": 1.0 / self._sat_scale, "plant_velocity_cap": inv(cap)}
        # the ratio at which an entry needs a closer look: the low edge of its at-the-limit band
        thr = {"position": np.where(two, 1.0 - self._eps_pos, 1.0), "saturation": np.full(nv, rel)}
        self._thr = np.concatenate([thr.get(s, np.full(nv, 1.0 - rel)) for s in segs])
        self._mid = mid
        # scaled so that the fused pass compares every entry with 1: b_i = r_i / thr_i
        self._scale = np.concatenate([scales[s] for s in segs]) / np.maximum(self._thr, 1e-300)
        self._buf = np.zeros(len(segs) * nv)
        self._worst = np.zeros(len(segs) * nv)  # per entry, scaled as the buffer
        self._slice = {s: slice(i * nv, (i + 1) * nv) for i, s in enumerate(segs)}
        self._views = [self._buf[self._slice[s]] for s in segs]  # in the order of segs
        self._has_cap = has_cap
        self._has_ex = bool(self._excess.size)
        self._worst_ex = np.zeros(self._excess.size)  # ratios of the one-bound joints, unscaled
        self._record = HealthRecord(policy, tol, {c: CheckRecord(c, c in SAFETY_CHECKS) for c in CHECKS})
        self._tasks: dict[str, TaskRecord] = self._record.tasks
        self._states = self._steps = 0
        self.first: Violation | None = None

    @property
    def record(self) -> HealthRecord:
        """The record so far (its worst ratios brought up to date)."""
        rec, names = self._record, self.names
        for name, sl in self._slice.items():
            if name == "saturation":
                continue  # its worst is the commanded torque's ratio, kept when it saturates
            r = self._worst[sl] * self._thr[sl]
            if name == "position" and self._has_ex:
                r[self._excess] = self._worst_ex
            j = int(np.argmax(r))
            c = rec.checks[name]
            c.worst_ratio, c.worst_joint = float(r[j]), (names[j] if r[j] > 0 else None)
        for name, c in rec.checks.items():
            c.samples = self._steps if name in ("torque", "saturation") else self._states
        if not self.torque_mode:
            rec.checks["saturation"].samples = 0
        return rec

    # ---------------------------------------------------------------- signals
    def check(self, k: int, t: float, q: np.ndarray, qd: np.ndarray,
              u_cmd: np.ndarray | None = None, u_applied: np.ndarray | None = None,
              t_step: float | None = None) -> Violation | None:
        """State ``k`` at ``t`` s and, unless None, the torques of the step that led to it (taken at
        ``t_step``).  Returns the earliest safety violation of this sample (its worst joint), or None; the
        first of the run is the record's ``reason``, which lists the other checks broken with it."""
        b, v = self._buf, self._views
        step = u_applied is not None
        np.subtract(q[self._off:] if self._off else q, self._mid, out=v[0])
        v[1][:] = qd
        if step:
            self._steps += 1
            v[2][:] = u_applied
            if self.torque_mode:
                np.subtract(u_cmd, u_applied, out=v[3])
        else:
            b[2 * self.nv:] = 0.0  # no torque in this sample: every torque ratio 0
        self._states += 1
        if self._has_cap:
            v[-1][:] = qd
        np.abs(b, out=b)
        np.multiply(b, self._scale, out=b)
        np.fmax(self._worst, b, out=self._worst)  # fmax: a NaN entry (not reported) is skipped
        close = b.max() >= 1.0
        if self._has_ex:
            r = self._excess_ratio(q)
            np.maximum(self._worst_ex, r, out=self._worst_ex)
            close = close or r.max() >= 1.0 - self.tol.position
        if not close:  # the fast path: every entry below its at-the-limit band
            return None
        found: list[Violation] = []
        for name in self._segs:
            state_check = name in ("position", "velocity", "plant_velocity_cap")
            if not (state_check or step):
                continue
            if name == "saturation":
                if b[self._slice[name]].max() >= 1.0:
                    self._saturated(u_cmd, u_applied, t_step)
                continue
            v = self._classify(name, q, qd, u_applied, t if state_check else t_step,
                               k if state_check else k - 1, state_check)
            if v is not None:
                found.append(v)
        if not found:
            return None
        found.sort(key=lambda v: (v.t, SAFETY_CHECKS.index(v.check)))  # a step's torque precedes the state after it
        first = found[0]
        if self.first is None:
            self.first = first
            also = [v.check for v in found[1:]]
            self._record.reason = first.reason() + (f"; also beyond: {', '.join(also)}" if also else "")
        return first

    def tasks(self, t: float, step: Any, errors: dict[str, np.ndarray]) -> None:
        """One control step's task errors (name → array, task units) and its solve's per-task diagnostics."""
        recs = self._tasks
        for name, e in errors.items():
            rec = recs.get(name) or recs.setdefault(name, TaskRecord(name))
            n = math.sqrt(float(e.dot(e))) if e.ndim == 1 else float(np.linalg.norm(e))
            if rec.worst_error is None or n > rec.worst_error:
                rec.worst_error, rec.worst_error_t = n, t
        for d in step.result.diagnostics:
            rec = recs.get(d.name) or recs.setdefault(d.name, TaskRecord(d.name))
            rec.steps += 1
            c = d.condition_number
            if c > rec.worst_condition:
                rec.worst_condition = c
            if d.incompatible:
                rec.incompatible_steps += 1

    # ---------------------------------------------------------------- detail (rare)
    def _excess_ratio(self, q: np.ndarray) -> np.ndarray:
        """``1 + excess`` (rad or m) of the joints with one bound, or ``lo = hi``."""
        i = self._excess
        x = q[i + self._off]
        return 1.0 + np.maximum(self.lo[i] - x, x - self.hi[i])

    def _classify(self, name: str, q: np.ndarray, qd: np.ndarray, u: np.ndarray | None,
                  t: float, k: int, state_check: bool) -> Violation | None:
        sl = self._slice[name]
        r = self._buf[sl] * self._thr[sl]  # the ratios
        rel = self.tol.relative
        if name == "position":
            eps = self._eps_pos.copy()
            if self._has_ex:
                r[self._excess] = self._excess_ratio(q)
                eps[self._excess] = self.tol.position
        else:
            eps = rel
        rec = self._record.checks[name]
        if name == "plant_velocity_cap":
            beyond = r >= 1.0 - rel
            at = beyond
        else:
            beyond = r > 1.0 + eps
            at = r >= 1.0 - eps
        if not beyond.any():
            if at.any():
                rec.at_limit += 1
            return None
        rec.beyond += 1
        j = int(np.flatnonzero(beyond)[np.argmax(r[beyond])])
        if name == "position":
            x = float(q[j + self._off])
            value, limit = x, float(self.hi[j] if x > self.hi[j] else self.lo[j])
        elif name == "velocity":
            value, limit = abs(float(qd[j])), float(self.vmax[j])
        elif name == "torque":
            value, limit = abs(float(u[j])), float(self.tau[j])
        else:
            value, limit = abs(float(qd[j])), float(self.cap[j])
        if rec.first_t is None:
            rec.first_t, rec.first_joint, rec.first_value, rec.first_limit = t, self.names[j], value, limit
        where = f"state {k}" if state_check else f"step {k}"
        return Violation(name, self.names[j], value, limit, float(r[j]), t, where)

    def _saturated(self, u_cmd: np.ndarray, u: np.ndarray, t: float) -> None:
        rec = self._record.checks["saturation"]
        hit = self._buf[self._slice["saturation"]] > 1.0  # |u_cmd − u| > relative · s
        if not hit.any():
            return
        rec.beyond += 1
        r = np.where(hit, np.abs(u_cmd) / self._sat_scale, 0.0)
        j = int(np.argmax(r))
        if r[j] > rec.worst_ratio:
            rec.worst_ratio, rec.worst_joint = float(r[j]), self.names[j]
        if rec.first_t is None:
            rec.first_t, rec.first_joint = t, self.names[j]
            rec.first_value, rec.first_limit = abs(float(u_cmd[j])), abs(float(u[j]))
