"""Demonstrations for the balance scenario (Sec. V-D): one arm at a time, the left hand's heel flat on the table.

The scenario is :mod:`comparisons.demos.icub_balance_scenario` (knees bent
stance, table top at ``TABLE_Z`` = −0.20 m in ``root_link``, contacts and
objects there); the left hand leans on the table with the heel of its palm,
the frame ``left_palm_heel`` of :mod:`comparisons.demos.icub_palm` (z: the
face's normal *into* the hand, so "flat on the table" is z = world +z).  The
robot is the fixed-root iCub with that frame, :func:`comparisons.demos.icub_palm.load_fixed`.

Each demonstration is one arm's movement from ``home`` (the iCub home arms,
legs at the stance), as in :mod:`comparisons.demos.icub_reaching`: the
teacher moves the task frame from its home position along a Cartesian
reference ``x*(t) = via_path(x₀, via, end)(t) + wobble(τ)``, tracked by
resolved-rate IK over the torso and that arm's 7 joints; the legs (at the
stance), the neck and the other arm are out of the task and only follow their
posture target (:func:`track_flat_ramped`).

Left (:func:`demonstrate_left`): the heel's position follows ``x*`` and its
normal ``n`` turns from its home direction ``n₀`` onto ``+z`` along
``n*(t) = Rot(n₀ × e_z, s(w(t/T)) θ₀) n₀`` (``s`` minimum jerk, ``w`` the
demonstration's time warp, ``θ₀`` the start angle), two rows more than the
position (the hand's yaw about the normal stays free, for the posture).  It
ends at rest with the heel flat on the table top at the contact.  Right
(:func:`demonstrate_right`): the position of ``frame`` (default
``right_hand``) only, as icub_reaching.

Sources of variation (icub_reaching's, by import, except where said):

* end point: contacts σ = 1 cm on the table plane (``CONTACT_END_STD[:2]``)
  and **0 in height** (changed: icub_reaching's 2 mm would put the heel into
  the table or 2 mm above it; the table is rigid and the heel rests on it);
  objects ``OBJECT_END_STD`` (1 cm per axis);
* via point at mid-phase: ``APPROACH_HEIGHT`` (6 cm left, 4 cm right) above
  the straight line, ``VIA_STD`` = 2 cm per axis;
* null-space posture of torso and active arm ``ACTIVE_POSTURE_STD``, the idle
  arm's rest ``IDLE_ARM_STD``, gliding in over ``POSTURE_RAMP`` of the duration;
* duration ``DURATION`` ± 5 %, time warp ``a ~ U(−0.2, 0.2)``;
* wobble: ``WOBBLE_BUMPS`` Gaussian bumps per axis, σ = ``WOBBLE_STD``,
  envelope sin²(πτ);
* measurement noise ``NOISE_Q`` (q, and the normal: 1 mrad per component,
  renormalised), ``NOISE_X`` (hand position); the CoM is computed from the
  recorded (noisy) q, as icub_reaching.

One rule added for the left hand (approach from above): the reference's
height never goes below the table top — a teacher does not push the hand
through the table.  A draw of (via point, wobble) whose reference dips below
``TABLE_Z`` anywhere on a 201-point phase grid is drawn again (at most
``MAX_REDRAWS`` times, :class:`~wbc.errors.InputError` after that); the near-end
approach is from above when the via point's bend plus the wobble is upward,
which most draws are (bend 6 cm ± 2 cm against a wobble of about 2 cm): 2–3 % of the draws are redrawn
(300 demonstrations per contact, seed 0).

Figures (``python -m comparisons.demos.icub_balance_demos [--no-noise]``, 10 per task, 10 ms / 2 ms): without
noise every left demonstration ends within 0.01 mm of its drawn end, the normal within 0.002° of vertical,
at 0.2–0.4 cm/s, every joint ≥ ``TRACK_MARGIN`` inside its limits; the right ones within 0.01 mm.  About
1.5 s of CPU per left and 0.5 s per right demonstration.

World coordinates: ``p_world = p_root + ROOT_IN_WORLD`` (no rotation,
:func:`comparisons.demos.icub_balance_scenario.to_world`); the CoM is the
fixed-root model's, which includes the ``root_link`` and equals the free-base
model's at :func:`~comparisons.demos.icub_balance_scenario.free_posture`
(tested).  Units: m, rad, s.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from wbc import so3
from wbc.contacts import tangent_basis
from wbc.errors import InputError, UnknownNameError
from wbc.robot import RobotModel

from . import icub_balance_scenario as sc
from . import icub_reaching as base
from .format import DemoSet
from .ik import minimum_jerk, track, via_path, warp

#: the left hand's contact frame (heel of the palm, :mod:`comparisons.demos.icub_palm`)
HEEL = "left_palm_heel"
#: m: the teacher's spread at a contact: on the table plane as icub_reaching, none in height (docstring)
CONTACT_END_STD = np.array([base.CONTACT_END_STD[0], base.CONTACT_END_STD[1], 0.0])
#: redraws of (via, wobble) allowed when the left reference dips below the table (docstring)
MAX_REDRAWS = 20
UP = np.array([0.0, 0.0, 1.0])
#: rad: the left demonstrations keep every joint this far inside its limits (the heel flat needs the wrist
#: near its limits; a joint on this bound is held and the others take over, :func:`_limited_rate`)
TRACK_MARGIN = 0.01


def _names(table: dict[str, np.ndarray], name: str, what: str) -> np.ndarray:
    if name not in table:
        raise UnknownNameError(what, name, list(table))
    return np.array(table[name], dtype=float)


def _rotate(v: np.ndarray, axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues: ``v`` rotated by ``angle`` (rad) about the unit ``axis``."""
    return np.cos(angle) * v + np.sin(angle) * so3.cross(axis, v) + (1 - np.cos(angle)) * (axis @ v) * axis


def _tilt(n: np.ndarray, up: np.ndarray = UP) -> float:
    """Angle (rad) between the unit vectors ``n`` and ``up``."""
    return float(np.arctan2(np.linalg.norm(so3.cross(n, up)), n @ up))


def _limited_rate(A: np.ndarray, b: np.ndarray, qd_post: np.ndarray, q: np.ndarray, mask: np.ndarray,
                  lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``q̇ = A_f⁺ b + (I − A_f⁺ A_f) q̇_post`` over the free joints, ``A_f = A diag(f)``, ``A_f⁺`` damped
    (λ² = 1e-6); ``f`` starts as ``mask`` (the task's joints); a joint on a bound (``q ≤ lo`` or ``q ≥ hi``)
    whose rate points outwards is taken out of the task and held (q̇_j = 0), and the rest solved again (the
    active-set rule of :func:`comparisons.demos.icub_palm.reach_flat`)."""
    free = mask.astype(bool)
    held = np.zeros(len(q), bool)
    eye = np.eye(len(q))
    for _ in range(len(q)):
        Af = A * free
        Ap = Af.T @ np.linalg.inv(Af @ Af.T + 1e-6 * np.eye(A.shape[0]))
        qd = Ap @ b + (eye - Ap @ Af) @ qd_post
        qd[held] = 0.0
        out = ((q <= lo + 1e-9) & (qd < 0)) | ((q >= hi - 1e-9) & (qd > 0))
        if not out.any():
            break
        held |= out
        free &= ~out
    return qd


def track_flat_ramped(robot: RobotModel, frame: str, q0: np.ndarray, duration: float,
                      x_ref: Callable[[float], np.ndarray], joints: list[int], q_posture: np.ndarray | None = None,
                      phase: Callable[[float], float] | None = None, up: np.ndarray = UP, record_dt: float = 0.01,
                      sub_dt: float = 0.002, kx: float = 50.0, kr: float = 20.0, kn: float = 5.0,
                      posture_ramp: float = 0.0, margin: float = 1e-3
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`comparisons.demos.icub_palm.track_flat` with a posture that glides in and an idle body that follows it.

    Rows: the frame's position ``ẋ* + k_x (x* − x)`` and the two tilt rows ``t_iᵀ J_ω`` with
    ``t_iᵀ (ω* + k_r (n × n*))`` (``t₁, t₂ ⊥ n``, ``n`` the frame's z), through the damped pseudo-inverse
    (λ² = 1e-6) of the Jacobian restricted to ``joints``; in its null space every joint follows
    ``k_n (q_post(t) − q)``, with ``q_post(t) = q₀ + s(t / posture_ramp) (q_posture − q₀)`` (``s`` minimum jerk;
    ``posture_ramp`` = 0: the target from the start).  So the joints outside ``joints`` (the legs, the neck, the
    idle arm) move to their posture targets only, as in :func:`comparisons.demos.ik.track` with
    icub_reaching's chain view; ``track_flat`` holds them where they are.  Joints stay ``margin`` (rad) inside
    their limits: one on its bound that the step pushes outwards is held and the task solved without it
    (:func:`_limited_rate`; ``track_flat`` clips, and the normal then stops short of flat).  The reference normal is
    ``n*(t) = Rot(n₀ × up, s(phase(t)) θ₀) n₀`` (``phase`` default ``t / duration``), so the frame starts at
    rest and arrives flat.  Returns ``(t, q, x, n)`` at ``record_dt`` (n: the frame's z axis, unit)."""
    up = np.asarray(up, float) / np.linalg.norm(up)
    q = np.array(q0, float)
    q_start = q.copy()
    post_end = q.copy() if q_posture is None else np.asarray(q_posture, float)
    phase = (lambda t: min(max(t / duration, 0.0), 1.0)) if phase is None else phase
    lo, hi = robot.position_limits
    mask = np.zeros(robot.nv)
    mask[list(joints)] = 1.0
    n_ref = normal_reference(robot.frame_rotation(q, frame)[:, 2], up, phase)
    post_at = posture_ramp_of(q_start, post_end, posture_ramp)

    def advance(q: np.ndarray, t: float, h: float) -> np.ndarray:
        J = robot.frame_jacobian(q, frame)
        nz = robot.frame_rotation(q, frame)[:, 2]
        t1, t2 = tangent_basis(nz)
        w = so3.cross(n_ref(t - 1e-4), n_ref(t + 1e-4)) / 2e-4 + kr * so3.cross(nz, n_ref(t))
        xd = (x_ref(t + 1e-4) - x_ref(t - 1e-4)) / 2e-4 + kx * (x_ref(t) - robot.frame_position(q, frame))
        A = np.vstack([J[:3], t1 @ J[3:], t2 @ J[3:]])
        b = np.concatenate([xd, [t1 @ w, t2 @ w]])
        qd = _limited_rate(A, b, kn * (post_at(t) - q), q, mask, lo + margin, hi - margin)
        return np.clip(q + h * qd, lo + margin, hi - margin)

    return record_loop(robot, frame, q, duration, record_dt, sub_dt, advance)


def normal_reference(n0: np.ndarray, up: np.ndarray, phase: Callable[[float], float]
                     ) -> Callable[[float], np.ndarray]:
    """``n*(t) = Rot(n₀ × up, s(phase(t)) θ₀) n₀``: the unit ``n0`` turned onto ``up`` along the minimum-jerk
    profile ``s`` of ``phase`` (θ₀ the angle between them; any axis when they are parallel)."""
    axis = so3.cross(n0, up)
    th0 = _tilt(n0, up)
    axis = axis / np.linalg.norm(axis) if np.linalg.norm(axis) > 1e-12 else np.array([1.0, 0.0, 0.0])
    return lambda t: _rotate(n0, axis, th0 * float(minimum_jerk(phase(t))))


def posture_ramp_of(q_start: np.ndarray, q_end: np.ndarray, ramp: float) -> Callable[[float], np.ndarray]:
    """``q_post(t) = q_start + s(t / ramp) (q_end − q_start)`` (``s`` minimum jerk); ``ramp`` ≤ 0: ``q_end``."""
    if ramp <= 0.0:
        return lambda t: q_end
    return lambda t: q_start + minimum_jerk(t / ramp) * (q_end - q_start)


def record_loop(robot: RobotModel, frame: str, q0: np.ndarray, duration: float, record_dt: float, sub_dt: float,
                advance: Callable[[np.ndarray, float, float], np.ndarray]
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A resolved-rate tracker's time loop: ``q ← advance(q, t, h)`` at sub-steps ``h ≈ sub_dt`` (a whole
    number of them per ``record_dt``), ``(t, q, x, n)`` recorded every ``record_dt`` s over ``duration``
    (``x``, ``n``: ``frame``'s position and z axis)."""
    q = np.array(q0, float)
    n_rec = round(duration / record_dt)
    sub = max(1, round(record_dt / sub_dt))
    h = record_dt / sub
    ts, qs, xs, ns = [], [], [], []
    t = 0.0
    for k in range(n_rec + 1):
        ts.append(k * record_dt)
        qs.append(q.copy())
        xs.append(robot.frame_position(q, frame))
        ns.append(robot.frame_rotation(q, frame)[:, 2])
        if k == n_rec:
            break
        for _ in range(sub):
            q = advance(q, t, h)
            t += h
    return np.asarray(ts), np.asarray(qs), np.asarray(xs), np.asarray(ns)


def _posture(robot: RobotModel, side: str, rng: np.random.Generator) -> np.ndarray:
    """The null-space posture target: home (stance legs) with torso, active and idle arm spread (docstring)."""
    other = "right" if side == "left" else "left"
    post = sc.home(robot)
    post[base.torso_joints(robot)] += base.ACTIVE_POSTURE_STD["torso"] * rng.standard_normal(3)
    post[base.arm_joints(robot, side)] += base.ACTIVE_POSTURE_STD["arm"] * rng.standard_normal(7)
    post[base.arm_joints(robot, other)] += base.IDLE_ARM_STD * rng.standard_normal(7)
    lo, hi = robot.position_limits
    return np.clip(post, lo + 0.02, hi - 0.02)


def _noisy_q(robot: RobotModel, q: np.ndarray, rng: np.random.Generator, noise: bool) -> np.ndarray:
    """Measurement noise on the joints (``NOISE_Q``); a whole-body recording's base (its first 7 columns) is
    kept as tracked; the first sample is home, exactly."""
    lo, hi = robot.position_limits
    j = slice(7, None) if q.shape[1] == robot.nq + 7 else slice(None)
    if noise:
        q[:, j] = np.clip(q[:, j] + base.NOISE_Q * rng.standard_normal(q[:, j].shape), lo, hi)
    q[0, j] = sc.home(robot)  # every demonstration starts at rest at home
    return q


#: whether the whole-body teacher holds the CoM back (level 2 of track_balanced) for each arm
HOLD_COM = {"left": True, "right": True}
def _measured(robot: RobotModel, frame: str, home: np.ndarray, q: np.ndarray, x: np.ndarray, n: np.ndarray,
              rng: np.random.Generator, noise: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The recording of a tracked demonstration: measurement noise on the joints (:func:`_noisy_q`), the
    frame's position (``NOISE_X``) and its normal (``NOISE_Q`` per component, renormalised) when ``noise``; the
    first sample exact, at home."""
    q = _noisy_q(robot, q, rng, noise)
    if noise:
        x = x + base.NOISE_X * rng.standard_normal(x.shape)
        n = n + base.NOISE_Q * rng.standard_normal(n.shape)
        n /= np.linalg.norm(n, axis=1, keepdims=True)
    x[0], n[0] = robot.frame_position(home, frame), robot.frame_rotation(home, frame)[:, 2]
    return q, x, n


#: the whole-body teacher moves these joints besides the active arm and the torso (the legs; the base follows)
LEG_PREFIXES = ("l_hip", "l_knee", "l_ankle", "r_hip", "r_knee", "r_ankle")


def _track_whole(free: RobotModel, robot: RobotModel, frame: str, side: str, home: np.ndarray, duration: float,
                 x_ref: Callable[[float], np.ndarray], post: np.ndarray, phase: Callable[[float], float],
                 record_dt: float, sub_dt: float, com_end: np.ndarray | None = None
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The whole-body teacher (:func:`comparisons.demos.icub_balance_whole.track_balanced`): the same
    reference, in the world; returns ``(t, q_free (T, nq), x (root_link coordinates: world − ROOT_IN_WORLD), n)``."""
    from .icub_balance_whole import track_balanced

    movable = np.zeros(free.nv, bool)
    movable[:6] = True
    for i in [*base.torso_joints(robot), *base.arm_joints(robot, side)]:
        movable[6 + i] = True
    for i, name in enumerate(free.joint_names[6:]):
        if name.startswith(LEG_PREFIXES):
            movable[6 + i] = True
    t, q, x, n = track_balanced(free, frame, sc.free_posture(home), duration, lambda s: sc.to_world(x_ref(s)),
                                movable, q_posture=sc.free_posture(post), phase=phase, record_dt=record_dt,
                                sub_dt=sub_dt, posture_ramp=base.POSTURE_RAMP * duration, margin=TRACK_MARGIN,
                                hold_com=HOLD_COM[side], com_end=com_end)
    return t, q, x - sc.ROOT_IN_WORLD, n


def _check_frame(robot: RobotModel, frame: str) -> None:
    if frame not in robot.frames:
        raise UnknownNameError("frame", frame, list(robot.frames))


def demonstrate_left(robot: RobotModel, name: str, rng: np.random.Generator, record_dt: float = 0.01,
                     sub_dt: float = 0.002, targets: dict[str, np.ndarray] | None = None, frame: str = HEEL,
                     noise: bool = True, whole_body: RobotModel | None = None, com_end: np.ndarray | None = None
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One left-arm demonstration to contact ``name``: ``(t, q, x, n, end)`` in ``root_link`` (module docstring).

    ``robot``: the fixed-root iCub with ``frame`` (:func:`comparisons.demos.icub_palm.load_fixed`);
    ``targets``: ``{name: (3,)}`` replacing the scenario's ``CONTACTS``; ``x`` (T, 3) m the frame's position,
    ``n`` (T, 3) its z axis (unit), ``end`` (3,) the teacher's drawn end point (on the table top); ``noise``:
    the measurement noise (off: the tracked trajectory itself)."""
    _check_frame(robot, frame)
    table = sc.CONTACTS if targets is None else targets
    contact = _names(table, name, "contact")
    home = sc.home(robot)
    end = contact + CONTACT_END_STD * rng.standard_normal(3)
    duration = base.DURATION * (1 + rng.uniform(-0.05, 0.05))
    x0 = robot.frame_position(home, frame)
    active = base.torso_joints(robot) + base.arm_joints(robot, "left")
    post = _posture(robot, "left", rng)
    a = rng.uniform(-0.2, 0.2)
    grid = np.linspace(0.0, duration, 201)
    for _ in range(MAX_REDRAWS):
        via = 0.5 * (x0 + end) + np.array([0.0, 0.0, base.APPROACH_HEIGHT["left"]]) + base.VIA_STD * rng.standard_normal(3)
        path, wob = via_path(x0, via, end, duration, a), base.wobble(rng)

        def x_ref(s: float, path=path, wob=wob) -> np.ndarray:
            return path(s) + wob(min(max(s / duration, 0.0), 1.0))

        if min(x_ref(s)[2] for s in grid) >= contact[2] - 1e-9:
            break
    else:
        raise InputError(f"contact {name!r}: no approach from above in {MAX_REDRAWS} draws (is it above home?)")
    phase = lambda s: warp(min(max(s / duration, 0.0), 1.0), a)
    if whole_body is not None:
        t, q, x, n = _track_whole(whole_body, robot, frame, "left", home, duration, x_ref, post, phase, record_dt,
                                  sub_dt, com_end)
    else:
        t, q, x, n = track_flat_ramped(robot, frame, home, duration, x_ref, active, q_posture=post, phase=phase,
                                       record_dt=record_dt, sub_dt=sub_dt, posture_ramp=base.POSTURE_RAMP * duration,
                                       margin=TRACK_MARGIN)
    q, x, n = _measured(robot, frame, home, q, x, n, rng, noise)
    return t, q, x, n, end


def demonstrate_right(robot: RobotModel, name: str, rng: np.random.Generator, record_dt: float = 0.01,
                      sub_dt: float = 0.002, targets: dict[str, np.ndarray] | None = None, frame: str = "right_hand",
                      noise: bool = True, palm_down: bool = False, whole_body: RobotModel | None = None,
                      com_end: np.ndarray | None = None
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One right-arm demonstration to object ``name`` with ``frame``: ``(t, q, x, n, end)`` in ``root_link``
    (``n``: the frame's z axis, unit).

    As :func:`comparisons.demos.icub_reaching.demonstrate` for the right hand (its constants), but from
    ``home`` at the stance, with the scenario's ``OBJECTS`` (or ``targets``) and any frame of the right arm.
    Position only, or with ``palm_down`` the frame's z turned onto +z as the left heel's
    (:func:`track_flat_ramped`, :data:`TRACK_MARGIN`): the grasp frame ``right_grasp`` palm down, as the
    scenario's rule 2 placed the objects for."""
    _check_frame(robot, frame)
    table = sc.OBJECTS if targets is None else targets
    obj = _names(table, name, "object")
    home = sc.home(robot)
    end = obj + base.OBJECT_END_STD * rng.standard_normal(3)
    duration = base.DURATION * (1 + rng.uniform(-0.05, 0.05))
    x0 = robot.frame_position(home, frame)
    via = 0.5 * (x0 + end) + np.array([0.0, 0.0, base.APPROACH_HEIGHT["right"]]) + base.VIA_STD * rng.standard_normal(3)
    active = base.torso_joints(robot) + base.arm_joints(robot, "right")
    post = _posture(robot, "right", rng)
    a = rng.uniform(-0.2, 0.2)
    path = via_path(x0, via, end, duration, a)
    wob = base.wobble(rng)

    def x_ref(s: float) -> np.ndarray:
        return path(s) + wob(min(max(s / duration, 0.0), 1.0))

    if whole_body is not None:
        if not palm_down:
            raise InputError("demonstrate_right: the whole-body teacher turns the frame palm down (palm_down=True)")
        t, q, x, n = _track_whole(whole_body, robot, frame, "right", home, duration, x_ref, post,
                                  lambda s: warp(min(max(s / duration, 0.0), 1.0), a), record_dt, sub_dt, com_end)
    elif palm_down:
        t, q, x, n = track_flat_ramped(robot, frame, home, duration, x_ref, active, q_posture=post,
                                       phase=lambda s: warp(min(max(s / duration, 0.0), 1.0), a),
                                       record_dt=record_dt, sub_dt=sub_dt, posture_ramp=base.POSTURE_RAMP * duration,
                                       margin=TRACK_MARGIN)
    else:
        t, q, x = track(base._ChainView(robot, active), frame, home, duration, x_ref, q_posture=post,
                        record_dt=record_dt, sub_dt=sub_dt, posture_ramp=base.POSTURE_RAMP * duration)
        n = np.array([robot.frame_rotation(qk, frame)[:, 2] for qk in q])
    q, x, n = _measured(robot, frame, home, q, x, n, rng, noise)
    return t, q, x, n, end


def _on_timeline(t: np.ndarray, chans: dict[str, np.ndarray], start: float, horizon: float | None,
                 rng: np.random.Generator, noise: bool) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """A demonstration placed on a longer recording: ``start`` s at rest before it (its first sample
    repeated), and at rest after it up to ``horizon`` s (its last sample repeated), on the same sampling
    interval; the repeated samples carry fresh measurement noise when ``noise`` (``NOISE_Q`` on q and
    the normal, renormalised; ``NOISE_X`` on the hand), as a recording of a resting arm would.  The very
    first sample stays exact (every demonstration starts at rest at home)."""
    dt = float(t[1] - t[0])
    n0 = round(start / dt)
    n1 = 0 if horizon is None else max(0, round((horizon - start) / dt) + 1 - len(t))
    if n0 == 0 and n1 == 0:
        return t, chans
    if n0 < 0:
        raise InputError(f"task_demos: start must be >= 0 s, got {start!r}")
    scale = {"q": base.NOISE_Q, "hand": base.NOISE_X, "normal": base.NOISE_Q}
    out = {}
    for key, v in chans.items():
        pre, post = np.repeat(v[:1], n0, axis=0), np.repeat(v[-1:], n1, axis=0)
        if noise:
            pre = pre + scale[key] * rng.standard_normal(pre.shape)
            post = post + scale[key] * rng.standard_normal(post.shape)
            if key == "normal":
                pre /= np.linalg.norm(pre, axis=1, keepdims=True)
                post /= np.linalg.norm(post, axis=1, keepdims=True)
        w = np.concatenate([pre, v, post])
        w[0] = v[0]
        out[key] = w
    return dt * np.arange(n0 + len(t) + n1), out


def task_demos(robot: RobotModel, side: str, name: str, n: int, rng: np.random.Generator, record_dt: float = 0.01,
               sub_dt: float = 0.002, targets: dict[str, np.ndarray] | None = None, frame: str | None = None,
               noise: bool = True, palm_down: bool = False, start: float = 0.0, horizon: float | None = None,
               whole_body: RobotModel | None = None, com_end: np.ndarray | None = None) -> DemoSet:
    """``n`` single-arm demonstrations of one task as a :class:`~comparisons.demos.format.DemoSet`.

    ``palm_down`` (right only): the frame's z turned onto +z (:func:`demonstrate_right`); ``start`` (s):
    the arm rests that long before it moves (the right hand waits for the left one on the table,
    :data:`~comparisons.demos.icub_balance_scenario.RIGHT_DELAY`), ``horizon`` (s): the recording goes on,
    the arm at rest, until then (:func:`_on_timeline`).  The CoM is computed after the padding.
    ``whole_body`` (the free-base model with the same frames): the whole-body teacher
    (:func:`_track_whole`: the soles fixed, the legs moving, the CoM held back as far as the hand lets
    it); ``q`` is then the 32 joints and the channel ``base`` (T, 7) the root's pose (position, quaternion
    x y z w), the CoM the free model's; ``com_end`` (world x, y): where that teacher moves the CoM by
    the end (default: held where it is at home; :func:`comparisons.demos.icub_balance_whole.track_balanced`).

    Channels: ``q`` (T, nq) rad, legs at the stance; ``hand`` (T, 3) m, the task frame's position in the world
    (sole-level) frame; ``normal`` (T, 3), left only, the heel frame's z axis (world = root_link axes);
    ``com`` (T, 3) m, world, of the recorded q.  ``frame``: the task frame (default ``left_palm_heel`` /
    ``right_hand``).  Meta as icub_reaching's (``target`` and ``ends`` in root_link) plus ``target_world``,
    ``ends_world``, ``durations`` (s) and ``scenario``."""
    if side not in ("left", "right"):
        raise UnknownNameError("side", side, ["left", "right"])
    if not isinstance(n, (int, np.integer)) or n < 1:
        raise InputError(f"task_demos needs n >= 1 demonstrations, got {n!r}")
    frame = (HEEL if side == "left" else "right_hand") if frame is None else frame
    table = (sc.CONTACTS if side == "left" else sc.OBJECTS) if targets is None else targets
    target = _names(table, name, "contact" if side == "left" else "object")
    ts, qs, xs, ns, cs, ends, bases = [], [], [], [], [], [], []
    for _ in range(n):
        if side == "left":
            t, q, x, nz, end = demonstrate_left(robot, name, rng, record_dt, sub_dt, targets, frame, noise,
                                                whole_body, com_end)
        else:
            t, q, x, nz, end = demonstrate_right(robot, name, rng, record_dt, sub_dt, targets, frame, noise,
                                                 palm_down, whole_body, com_end)
        t, ch = _on_timeline(t, {"q": q, "hand": x, "normal": nz}, start, horizon, rng, noise)
        ts.append(t), xs.append(sc.to_world(ch["hand"])), ns.append(ch["normal"]), ends.append(end)
        if whole_body is None:
            qs.append(ch["q"])
            cs.append(sc.to_world(np.array([robot.com_position(qk) for qk in ch["q"]])))
        else:
            qs.append(ch["q"][:, 7:])
            bases.append(ch["q"][:, :7])
            cs.append(np.array([whole_body.com_position(qk) for qk in ch["q"]]))
    channels = {"q": qs, "hand": xs, "com": cs, "normal": ns}
    if whole_body is not None:
        channels["base"] = bases
    meta = {"side": side, "task": name, "frame": frame, "target": target.tolist(),
            "target_world": sc.to_world(target).tolist(), "ends": [e.tolist() for e in ends],
            "ends_world": [sc.to_world(e).tolist() for e in ends], "durations": [float(t[-1]) for t in ts],
            "start": float(start), "palm_down": bool(palm_down),
            "whole_body": whole_body is not None,
            "coords": "hand, com: world (sole level, icub_balance_scenario.to_world); target, ends: root_link",
            "scenario": sc.__name__, "knee_bend": sc.KNEE_BEND, "noise": bool(noise), "generator": __name__}
    return DemoSet(f"{side}-{name}", ts, channels, meta)


# ------------------------------------------------------------------ figures
def summary(robot: RobotModel, n: int = 10, seed: int = 0, record_dt: float = 0.01, sub_dt: float = 0.002,
            noise: bool = True) -> list[dict]:
    """Per task, ``n`` demonstrations and their figures: generation time (s), durations (s), the largest end
    error to the drawn end (m), the heel's height above the table and its normal's tilt (deg) at the end, the
    end speed (m/s, last interval) and the least joint margin (rad)."""
    import time

    lo, hi = robot.position_limits
    rows = []
    for k, (side, name) in enumerate([*(("left", c) for c in sc.CONTACTS), *(("right", o) for o in sc.OBJECTS)]):
        t0 = time.perf_counter()
        d = task_demos(robot, side, name, n, np.random.default_rng(seed + k), record_dt, sub_dt, noise=noise)
        row = {"task": d.name, "seconds": time.perf_counter() - t0,
               "duration": (min(d.meta["durations"]), max(d.meta["durations"]))}
        x_end = np.array([x[-1] for x in d.channels["hand"]])
        row["end_error"] = float(np.linalg.norm(x_end - np.array(d.meta["ends_world"]), axis=1).max())
        row["target_spread"] = float(np.linalg.norm(np.array(d.meta["ends"]) - np.array(d.meta["target"]), axis=1).max())
        row["end_speed"] = float(max(np.linalg.norm(x[-1] - x[-2]) / (t[-1] - t[-2])
                                     for t, x in zip(d.times, d.channels["hand"])))
        row["joint_margin"] = float(min(np.minimum(q - lo, hi - q).min() for q in d.channels["q"]))
        if side == "left":
            top = float(sc.to_world(np.array([0.0, 0.0, sc.TABLE_Z]))[2])
            row["height"] = float(np.abs(x_end[:, 2] - top).max())
            row["tilt_deg"] = float(max(np.degrees(_tilt(nz[-1])) for nz in d.channels["normal"]))
        rows.append(row)
    return rows


def main(argv: list[str] | None = None) -> None:
    import argparse

    from .icub_palm import load_fixed

    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--n", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--record-dt", type=float, default=0.01)
    ap.add_argument("--sub-dt", type=float, default=0.002)
    ap.add_argument("--no-noise", action="store_true", help="the tracked trajectories without measurement noise")
    a = ap.parse_args(argv)
    rows = summary(load_fixed(), a.n, a.seed, a.record_dt, a.sub_dt, not a.no_noise)
    print("| task | time (s) | durations (s) | end error (mm) | end spread (mm) | end speed (cm/s) | "
          "heel height (mm) | tilt (deg) | joint margin (rad) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['task']} | {r['seconds']:.1f} | {r['duration'][0]:.2f}–{r['duration'][1]:.2f} | "
              f"{1e3 * r['end_error']:.2f} | {1e3 * r['target_spread']:.1f} | {100 * r['end_speed']:.2f} | "
              + (f"{1e3 * r['height']:.2f} | {r['tilt_deg']:.3f}" if "height" in r else "– | –")
              + f" | {r['joint_margin']:.3f} |")


if __name__ == "__main__":
    main()
