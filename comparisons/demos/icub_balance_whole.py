"""Whole-body IK for the balance scenario: the soles fixed on the floor, the legs free, the centre of mass kept back.

The scenario's first IK (:mod:`comparisons.demos.icub_balance_study`, :func:`comparisons.demos.icub_palm.reach_flat`)
fixes the root and holds the legs at the stance, so a reach can move the centre of mass (CoM) only by
bending the torso.  A standing robot also has its legs: bending the knees and the ankles carries the hips back
(the "hip strategy") and keeps the CoM over the feet while the hands go forward and down.  This module's IK runs
on the free-base model with both soles held where they stand and three levels, each solved in the null space
of the ones before (damped pseudo-inverses, λ² = ``DAMPING``; a joint on its bound that a step pushes
outwards is held and the level solved again, as :func:`comparisons.demos.ik.bounded_dls_step`):

1. the soles' poses (12 rows) and the hands' targets: positions (3 rows each) and, for a *flat* frame,
   its z axis turned onto +z (2 rows, the rotation about the vertical free);
2. the CoM's ground projection towards ``com_target`` (2 rows);
3. the posture: every joint towards ``q_home`` (k = 1 per iteration).

:func:`balanced_reach` is the static IK; :func:`best_margin` finds, by bisection on where level 2 holds the
CoM, the posture whose CoM is as far back towards the feet's centre as the hands' targets allow: the
largest support margin a posture of the whole body has for those targets (local: the IK starts from home).

Units: m, rad.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from wbc import so3
from wbc.contacts import tangent_basis
from wbc.robot import RobotModel
from wbc.support import convex_hull, polygon_margin, support_points

from . import icub_balance_scenario as sc

#: λ² of the damped pseudo-inverses
DAMPING = 1e-6
#: rcond of the null-space projectors' pseudo-inverses
RCOND = 1e-8
#: m: the largest CoM correction asked per iteration (a far target is approached, not jumped at)
COM_STEP = 0.01
#: rad (or m): the largest change of a coordinate per iteration
MAX_STEP = 0.05
UP = np.array([0.0, 0.0, 1.0])
#: rad/s (m/s for the base): the largest rate :func:`track_balanced` integrates
MAX_RATE = 3.0
#: 1/s: the CoM level's gain in :func:`track_balanced`
KC = 20.0


def _log3(R: np.ndarray) -> np.ndarray:
    import pinocchio as pin

    return np.asarray(pin.log3(R))


def _pinv(X: np.ndarray) -> np.ndarray:
    return X.T @ np.linalg.inv(X @ X.T + DAMPING * np.eye(X.shape[0]))


def hierarchy_rate(levels: Sequence[tuple[np.ndarray, np.ndarray]], post: np.ndarray, movable: np.ndarray,
                   q_joints: np.ndarray, lo: np.ndarray, hi: np.ndarray, nb: int = 6) -> np.ndarray:
    """``q̇`` (nv,) meeting ``A_k q̇ = b_k`` level by level in the null space of the levels before, then ``post``
    in what is left: ``q̇ ← q̇ + (A_k N)⁺_λ (b_k − A_k q̇)``, ``N ← N − (A_k N)⁺ (A_k N)`` (damped for the rate,
    exact, ``RCOND``, for the projector), restricted to the
    ``movable`` columns (bool, nv).  A joint (column ``nb + j``) at ``lo_j``/``hi_j`` (``q_joints``: the joints'
    positions, nv − nb) whose rate points outwards is held at 0 and the hierarchy solved again."""
    nv = post.shape[0]
    free = movable.astype(bool).copy()
    qd = np.zeros(nv)
    for _ in range(nv):
        F = np.diag(free.astype(float))
        qd = np.zeros(nv)
        N = F.copy()
        for A, b in levels:
            AN = A @ N
            qd = qd + _pinv(AN) @ (b - A @ qd)
            N = N - np.linalg.pinv(AN, rcond=RCOND) @ AN  # the exact projector (the damped one leaks)
        qd = qd + N @ post
        qj = qd[nb:]
        out = ((q_joints <= lo + 1e-9) & (qj < 0)) | ((q_joints >= hi - 1e-9) & (qj > 0))
        if not (out & free[nb:]).any():
            break
        free[nb:] &= ~out
    return qd


@dataclass
class Reach:
    """One static whole-body posture: ``q`` (nq) of the free model, the largest error of level 1 (m or rad),
    the CoM's ground projection (2,) and its margin in the feet's polygon (m, > 0 inside)."""

    q: np.ndarray
    error: float
    com: np.ndarray
    margin: float


def feet_polygon(free: RobotModel, q: np.ndarray) -> np.ndarray:
    """The soles' support polygon (ccw, (k, 2), m) at ``q``."""
    from .icub_balance_study import sole_contacts

    return convex_hull(support_points(sole_contacts(), free, q))


def level_one(free: RobotModel, q: np.ndarray, soles: dict[str, tuple[np.ndarray, np.ndarray]],
              targets: dict[str, np.ndarray], flats: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """``(A, e)`` of level 1 at ``q``: the soles' pose errors (position, log₃ of the rotation), the targets'
    position errors, and for each flat frame the tilt error ``t_iᵀ (z × up)`` scaled to the angle."""
    rows, errs = [], []
    for f, (p0, R0) in soles.items():
        rows.append(free.frame_jacobian(q, f))
        errs.append(np.concatenate([p0 - free.frame_position(q, f), _log3(R0 @ free.frame_rotation(q, f).T)]))
    for f, x in targets.items():
        J = free.frame_jacobian(q, f)
        rows.append(J[:3])
        errs.append(np.asarray(x, float) - free.frame_position(q, f))
        if f in flats:
            z = free.frame_rotation(q, f)[:, 2]
            w = so3.cross(z, UP)
            s = np.linalg.norm(w)
            angle = float(np.arctan2(s, z @ UP))
            t1, t2 = tangent_basis(z)
            rows.append(np.vstack([t1 @ J[3:], t2 @ J[3:]]))
            errs.append(np.array([t1 @ w, t2 @ w]) * (angle / s if s > 1e-12 else 1.0))
    return np.vstack(rows), np.concatenate(errs)


def balanced_reach(free: RobotModel, q0: np.ndarray, targets: dict[str, np.ndarray], flats: Sequence[str] = (),
                   com_target: np.ndarray | str | None = None, q_home: np.ndarray | None = None,
                   movable: np.ndarray | None = None, iters: int = 800, step: float = 0.5,
                   margin: float = sc.JOINT_MARGIN + 0.005, tol: float = 1e-6) -> Reach:
    """The static three-level IK from ``q0`` (module docstring): soles held at their poses at ``q0``,
    ``targets`` (world, m) with ``flats``, the CoM towards ``com_target`` (world x, y; default: its place at
    ``q0``; ``"free"``: no CoM level), the posture towards ``q_home`` (default ``q0``).  ``movable`` (bool, nv): the columns that may
    move (default all: the base, the legs, the torso, both arms, the neck); joints kept ``margin`` inside
    their limits."""
    q = np.array(q0, float)
    q_home = q.copy() if q_home is None else np.asarray(q_home, float)
    soles = {f: (free.frame_position(q, f), free.frame_rotation(q, f)) for f in sc.SOLE_FRAMES}
    hold = not (isinstance(com_target, str) and com_target == "free")
    c_t = free.com_position(q)[:2] if com_target is None or not hold else np.asarray(com_target, float)[:2]
    lo, hi = free.position_limits
    lo, hi = lo[6:] + margin, hi[6:] - margin
    movable = np.ones(free.nv, bool) if movable is None else np.asarray(movable, bool)
    err = np.inf
    for _ in range(iters):
        A1, e1 = level_one(free, q, soles, targets, flats)
        err = float(np.abs(e1).max())
        A2, e2 = free.com_jacobian(q)[:2], c_t - free.com_position(q)[:2]
        n2 = float(np.linalg.norm(e2))
        if n2 > COM_STEP:
            e2 = e2 * (COM_STEP / n2)
        post = np.concatenate([np.zeros(6), q_home[7:] - q[7:]])
        levels = [(A1, e1), (A2, e2)] if hold else [(A1, e1)]
        dq = hierarchy_rate(levels, post, movable, q[7:], lo, hi)
        big = float(np.abs(step * dq).max())
        q = free.integrate(q, step * dq * (MAX_STEP / big if big > MAX_STEP else 1.0))
        q[7:] = np.clip(q[7:], lo, hi)
        if err < tol and np.abs(step * dq).max() < 1e-7:
            break
    c = free.com_position(q)
    return Reach(q, err, c[:2], polygon_margin(feet_polygon(free, q), c))


def best_margin(free: RobotModel, q0: np.ndarray, targets: dict[str, np.ndarray], flats: Sequence[str] = (),
                steps: int = 7, **kw) -> Reach:
    """The posture with the CoM as far back towards the feet's centre as the targets allow: the CoM held
    (level 2) at ``x_c + s`` (``x_c`` the feet's centre, the robot facing −x; y as at ``q0``), ``s`` bisected
    (``steps`` times) between the CoM of the reach without a CoM level (``s_0 ≤ 0``, always reachable) and
    0 (the centre).  A shift counts as reachable when the IK ends with level 1 within 1e-5 and the CoM
    within 1 mm of its target.  Returns the reach at the best shift found (a local result of the IK from
    ``q0``, on a ``|s_0| / 2^steps`` grid)."""
    xc = float(feet_polygon(free, q0).mean(axis=0)[0])
    y0 = float(free.com_position(q0)[1])
    loose = balanced_reach(free, q0, targets, flats, com_target="free", **kw)
    best = loose
    if loose.error > 1e-5:
        return loose  # the targets themselves are out of reach
    s_lo, s_hi = min(0.0, float(loose.com[0]) - xc), 0.0

    def held(s: float) -> Reach | None:
        r = balanced_reach(free, q0, targets, flats, com_target=np.array([xc + s, y0]), **kw)
        ok = r.error < 1e-5 and np.linalg.norm(r.com - [xc + s, y0]) < 1e-3
        return r if ok else None

    r = held(s_hi)
    if r is not None:
        return r
    for _ in range(steps):
        mid = 0.5 * (s_lo + s_hi)
        r = held(mid)
        if r is None:
            s_hi = mid
        else:
            s_lo, best = mid, r
    return best


# ------------------------------------------------------------------ the scenario's checks with the legs free
@dataclass
class PairStatics:
    """A pair's whole-body posture (heel flat on its contact, the grasp frame palm down on its object) and
    its statics: level-1 error, the CoM's margin in the soles + heel polygon (m), the worst joint torque over
    its limit at the headroom forces (None: no forces within the limits), that joint, the heel's normal force (N)."""

    reach: Reach
    margin_with_heel: float
    worst_torque: float | None
    worst_joint: str
    heel_force: float | None


def pair_statics(free: RobotModel, q0: np.ndarray, contact: np.ndarray, obj: np.ndarray, heel: str,
                 heel_contact, com_target: np.ndarray | str = "best") -> PairStatics:
    """The pair's posture by :func:`best_margin` (``com_target="best"``, the CoM as far back as the targets
    allow) or :func:`balanced_reach` (world targets; the CoM level ``com_target``) and its
    statics with the soles and ``heel_contact`` (a SurfaceContact at ``heel``), ``supporting_forces`` with
    ``|τ| ≤ τ_max`` and the headroom objective."""
    from wbc.contact_forces import headroom_weights, stack_contacts, supporting_forces

    from .icub_balance_study import sole_contacts

    targets, flats = {heel: contact, sc.GRASP_FRAME: obj}, (heel, sc.GRASP_FRAME)
    r = (best_margin(free, q0, targets, flats, q_home=q0) if isinstance(com_target, str) and com_target == "best"
         else balanced_reach(free, q0, targets, flats, com_target=com_target, q_home=q0))
    contacts = [*sole_contacts(), heel_contact]
    qd = np.zeros(free.nv)
    s = stack_contacts(contacts, free, r.q, qd, free.torque_limits)
    M, h = free.mass_matrix(r.q), free.nonlinear_effects(r.q, qd)
    f = supporting_forces(np.zeros(free.nv), M, h, s, torque_weights=headroom_weights(free.torque_limits, s.nb))
    margin = polygon_margin(convex_hull(support_points(contacts, free, r.q)), free.com_position(r.q))
    if f is None:
        return PairStatics(r, margin, None, "", None)
    tau = s.generalized_torque(np.zeros(free.nv), f, M, h)[s.nb:]  # at rest: h − J_cᵀ f
    ratio = np.abs(tau) / s.tau_max
    k = int(np.argmax(ratio))
    return PairStatics(r, margin, float(ratio[k]), free.joint_names[s.nb + k], float(f[s.slices[-1]][2]))


# ------------------------------------------------------------------ demonstrations with the legs
def track_balanced(free: RobotModel, frame: str, q0: np.ndarray, duration: float, x_ref, movable: np.ndarray,
                   q_posture: np.ndarray | None = None, phase=None, record_dt: float = 0.01, sub_dt: float = 0.002,
                   kx: float = 50.0, kr: float = 20.0, kc: float | None = None, kn: float = 5.0, posture_ramp: float = 0.0,
                   margin: float = 0.01, hold_com: bool = True, com_end: np.ndarray | None = None
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`comparisons.demos.icub_balance_demos.track_flat_ramped` on the free-base model with the legs:
    resolved-rate tracking with three levels (module docstring): (1) both soles held
    (``k_x`` × their pose errors) and ``frame``'s position ``ẋ* + k_x (x* − x)`` with its z axis turned flat
    along ``n*(t)`` (``k_r``); (2) the CoM's ground projection along ``c*(t) = c₀ + s(phase(t)) (c_end − c₀)``
    (``ċ* + k_c (c* − c)``; ``s`` minimum jerk, ``c₀`` at ``q0``, ``com_end`` default ``c₀``: held) — the
    teacher moves the CoM to where the most balanced posture at the target has it (:func:`best_margin`,
    which may be outside the feet: then the teacher holds the robot; ``hold_com=False``: no CoM level at
    all); (3) the posture ``q_post(t)`` (gliding from ``q0`` to
    ``q_posture`` over ``posture_ramp`` s, gain ``k_n``).  ``movable`` (bool, nv): the columns of levels 1–3
    (the base, the legs, the torso, the active arm); the other joints (the idle arm, the neck) follow the
    posture only.  ``x_ref``: world coordinates.  Returns ``(t, q (nq), x, n)`` at ``record_dt``."""
    from .icub_balance_demos import normal_reference, posture_ramp_of, record_loop
    from .ik import minimum_jerk

    q = np.array(q0, float)
    post_end = q.copy() if q_posture is None else np.asarray(q_posture, float)
    phase = (lambda t: min(max(t / duration, 0.0), 1.0)) if phase is None else phase
    lo, hi = free.position_limits
    lo, hi = lo[6:] + margin, hi[6:] - margin
    movable = np.asarray(movable, bool)
    idle = ~movable
    idle[:6] = False
    soles = {f: (free.frame_position(q, f), free.frame_rotation(q, f)) for f in sc.SOLE_FRAMES}
    c0 = free.com_position(q)[:2]
    n_ref = normal_reference(free.frame_rotation(q, frame)[:, 2], UP, phase)
    post_at = posture_ramp_of(np.asarray(q0, float), post_end, posture_ramp)

    c_end = c0 if com_end is None else np.asarray(com_end, float)[:2]

    def c_at(t: float) -> np.ndarray:
        return c0 + float(minimum_jerk(phase(t))) * (c_end - c0)

    def advance(q: np.ndarray, t: float, h: float) -> np.ndarray:
        rows, bs = [], []
        for f, (p0, R0) in soles.items():
            rows.append(free.frame_jacobian(q, f))
            bs.append(kx * np.concatenate([p0 - free.frame_position(q, f), _log3(R0 @ free.frame_rotation(q, f).T)]))
        J = free.frame_jacobian(q, frame)
        nz = free.frame_rotation(q, frame)[:, 2]
        t1, t2 = tangent_basis(nz)
        w = so3.cross(n_ref(t - 1e-4), n_ref(t + 1e-4)) / 2e-4 + kr * so3.cross(nz, n_ref(t))
        xd = (x_ref(t + 1e-4) - x_ref(t - 1e-4)) / 2e-4 + kx * (x_ref(t) - free.frame_position(q, frame))
        rows += [J[:3], np.vstack([t1 @ J[3:], t2 @ J[3:]])]
        bs += [xd, np.array([t1 @ w, t2 @ w])]
        c_ref = c_at(t)
        c_dot = (c_at(t + 1e-4) - c_at(t - 1e-4)) / 2e-4
        A2, b2 = free.com_jacobian(q)[:2], c_dot + (KC if kc is None else kc) * (c_ref - free.com_position(q)[:2])
        target = post_at(t)
        post = np.concatenate([np.zeros(6), kn * (target[7:] - q[7:])])
        levels = [(np.vstack(rows), np.concatenate(bs))] + ([(A2, b2)] if hold_com else [])
        qd = hierarchy_rate(levels, post, movable, q[7:], lo, hi)
        qd[idle] = post[idle]
        fast = float(np.abs(qd).max())
        if fast > MAX_RATE:  # near a singularity the damped inverse asks too much: slow down, keep the direction
            qd *= MAX_RATE / fast
        q = free.integrate(q, h * qd)
        q[7:] = np.clip(q[7:], lo, hi)
        return q

    return record_loop(free, frame, q, duration, record_dt, sub_dt, advance)


# ------------------------------------------------------------------ the objects, third version of rule 2
#: m (world): the objects placed by :func:`place_object` (``python -m comparisons.demos.icub_balance_whole``,
#: 2026-12-17; the grasp points, the grasp frame palm down): each the nearest point, on a 1 cm grid outwards
#: from the second version's place (``icub_balance_scenario.OBJECTS``), at which no whole-body posture keeps
#: the CoM within 2 cm of the feet's polygon
OBJECTS_WORLD = {"marker": np.array([-0.6199, 0.16, 0.4941]), "ball": np.array([-0.5799, 0.25, 0.4141]),
                 "cake": np.array([-0.6299, 0.08, 0.4041])}
#: m: the search's first offsets beyond the second version's places: a coarse scan first (offsets 0.04, 0.08,
#: 0.12 m) had the best CoM margin inside the feet, +1.5 cm or more, up to these
FIRST_OFFSET = {"marker": 0.06, "ball": 0.14, "cake": 0.12}


def place_object(free: RobotModel, q0: np.ndarray, name: str, probe, first: float | None = None,
                 grid: float = 0.01, steps: int = 15) -> tuple[np.ndarray | None, list[tuple[float, float, float]]]:
    """Rule 2, third version (docs/experiments.md): object ``name`` keeps its lateral place and grasp height
    (``icub_balance_scenario.OBJECTS``); its forward offset is the least on a ``grid`` (from ``first``,
    default ``FIRST_OFFSET``) at which (a) the grasp frame palm down reaches it with the whole body (level 1
    within 1e-5), (b) even the most balanced posture (:func:`best_margin`) has the CoM ≥ ``OUT_MARGIN``
    outside the feet, and (c) no right-arm link comes within ``TABLE_CLEARANCE`` of the table (``probe``: a
    :class:`~comparisons.demos.icub_balance_study.TableProbe`).  Returns (the world point or None, the rows
    ``(offset, best margin, clearance)`` it tried)."""
    p = sc.to_world(sc.OBJECTS[name])
    d0 = FIRST_OFFSET[name] if first is None else first
    rows = []
    for k in range(steps):
        d = d0 + grid * k
        t = p + np.array([-d, 0.0, 0.0])  # the robot faces −x: outwards is −x
        r = best_margin(free, q0, {sc.GRASP_FRAME: t}, (sc.GRASP_FRAME,), q_home=q0, steps=6)
        dist = probe.distances(r.q)
        clear = min(dist.get(link, np.inf) for link in sc.RIGHT_ARM_LINKS)
        rows.append((d, r.margin, clear))
        if r.error < 1e-5 and r.margin <= -sc.OUT_MARGIN and clear >= sc.TABLE_CLEARANCE:
            return t, rows
    return None, rows


def main(argv: list[str] | None = None) -> None:
    """Place the three objects (rule 2, third version) and check the nine pairs with the legs free; ``--why``:
    the measurements that asked for the third version."""
    import argparse
    import itertools

    from . import icub_balance_demos as bd
    from .icub_balance_loop import heel_contact
    from .icub_balance_study import Scene, TableProbe
    from .icub_palm import load_fixed, load_free

    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--why", action="store_true",
                    help="only the two measurements that asked for the third version: the legs-held heel postures' "
                         "CoM margins, and the second version's objects reached with the legs free")
    a = ap.parse_args(argv)
    fixed = load_fixed()
    free = load_free(fixed)
    q0 = sc.free_posture(sc.home(fixed))
    if a.why:
        from .icub_palm import reach_flat

        feet = feet_polygon(free, q0)
        print("| contact | CoM margin in the feet, heel flat, legs held (cm) |\n|---|---|")
        for c, p in sc.CONTACTS.items():
            q, _, _ = reach_flat(fixed, {bd.HEEL: p}, bd.HEEL, q0=sc.home(fixed))
            q = sc.free_posture(sc.with_stance(fixed, q))
            print(f"| {c} | {100 * polygon_margin(feet, free.com_position(q)):+.2f} |")
        print("\n| object (second version) | best CoM margin in the feet, legs free (cm) |\n|---|---|")
        for o, p in sc.OBJECTS.items():
            r = best_margin(free, q0, {sc.GRASP_FRAME: sc.to_world(p)}, (sc.GRASP_FRAME,), q_home=q0)
            print(f"| {o} | {100 * r.margin:+.2f} |")
        return
    probe = TableProbe(free, sc.TABLE_Z, sc.TABLE_EDGE_X, Scene(fixed, free).root)
    print("| object | offset (m) | best CoM margin (cm) | right-arm clearance (cm) |\n|---|---|---|---|")
    objects = {}
    for name in sc.OBJECTS:
        t, rows = place_object(free, q0, name, probe)
        for d, m, c in rows:
            print(f"| {name} | {d:.2f} | {100 * m:+.2f} | {100 * c:.1f} |")
        objects[name] = t
    probe.close()
    print({k: None if v is None else np.round(v, 4).tolist() for k, v in objects.items()})
    heel = heel_contact(fixed)
    heel.active = True
    print("\n| pair | CoM margin, feet (cm) | feet + heel (cm) | worst τ / τ_max | joint | heel force (N) |")
    print("|---|---|---|---|---|---|")
    for c, o in itertools.product(sc.CONTACTS, objects):
        if objects[o] is None:
            continue
        ps = pair_statics(free, q0, sc.to_world(sc.CONTACTS[c]), objects[o], bd.HEEL, heel)
        wt = "none" if ps.worst_torque is None else f"{ps.worst_torque:.2f}"
        hf = "–" if ps.heel_force is None else f"{ps.heel_force:.0f}"
        print(f"| {c}-{o} | {100 * ps.reach.margin:+.2f} | {100 * ps.margin_with_heel:+.2f} | {wt} | "
              f"{ps.worst_joint} | {hf} |")


if __name__ == "__main__":
    main()
