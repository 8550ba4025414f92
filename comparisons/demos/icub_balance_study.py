"""Study of the Sec. V-D balance scenario (:mod:`comparisons.demos.icub_balance_scenario`): does it show balance?

``python -m comparisons.demos.icub_balance_study`` prints, for the proposed
constants, the checks per object and per pair (module docstring of the
scenario); ``--reach-limit`` the farthest the CoM can get past the feet with
straight legs and with the stance; ``--choose`` re-runs the search that the
scenario's rule defines; ``--timing`` the fraction of each single-arm
demonstration at which the CoM leaves the polygon.

All postures come from the existing IK (``icub_reaching.reach_check``, and
``icub_reaching.demonstrate`` with its torso + arm chain) on the fixed-root
iCub; the legs are then set to the stance (they are out of the chain) and the
posture is placed on the floor for the free-base model (soles at z = 0).

Statics.  With ``q̇ = 0`` and ``q̈ = 0`` the equation of motion leaves
``J_cᵀ f = h(q, 0)`` (gravity); :func:`wbc.contact_forces.supporting_forces`
returns the least-norm forces inside the cones (or None).  The least load
the hand must carry is the LP ``min n·f_hand`` over the same set
(:func:`least_hand_force`).  Units: m, N, rad.
"""

from __future__ import annotations

import argparse
import itertools
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linprog, minimize

from wbc.contact_forces import ContactStack, stack_contacts, supporting_forces
from wbc.contacts import PointContact, SurfaceContact
from wbc.robot import RobotModel

from . import icub_balance_scenario as sc
from . import icub_reaching as base

CM = 100.0


@dataclass
class Scene:
    """The fixed-root iCub (IK), the free-base one (CoM, statics) and the stance they are checked at."""

    robot: RobotModel
    free: RobotModel
    kappa: float = sc.KNEE_BEND
    root: np.ndarray | None = None  # root in the world frame; None: sc.root_in_world(robot, kappa)
    probes: dict = field(default_factory=dict)  # {(table z, edge x): TableProbe}, opened on first use

    def __post_init__(self) -> None:
        if self.root is None:
            self.root = sc.root_in_world(self.robot, self.kappa)

    @classmethod
    def load(cls, kappa: float = sc.KNEE_BEND, heel: bool = False) -> Scene:
        """Both models with the grasp frame (``sc.load_fixed``/``sc.load_free``); ``heel``: also the left hand's
        contact frames of :func:`comparisons.demos.icub_palm.contact_frames` (``left_palm_heel``, ...)."""
        extra = None
        if heel:
            from . import icub_palm as ip

            extra = ip.contact_frames(sc.load_fixed())
        return cls(sc.load_fixed(extra=extra), sc.load_free(extra=extra), kappa)

    def at(self, kappa: float) -> Scene:
        return Scene(self.robot, self.free, kappa)

    def close_probes(self) -> None:
        """Close the pybullet connections of :func:`right_clearance`."""
        for p in self.probes.values():
            p.close()
        self.probes.clear()


class TableProbe:
    """The free iCub in pybullet (DIRECT) with the scenario's table (``sc.table_in_world``), for distances."""

    def __init__(self, free: RobotModel, table_z: float, edge_x: float, root: np.ndarray):
        import robots
        from robots.plant import Floor

        self.plant = robots.BulletPlant(free, dt=1e-3, floor=Floor(friction=sc.SOLE_MU))
        centre = np.asarray(root, float) + [edge_x - sc.TABLE_SIZE[0] / 2.0, 0.0, table_z]  # as sc.table_in_world
        centre, size, height = centre[:2], sc.TABLE_SIZE, float(centre[2])
        self.table = self.plant.add_table(centre, size, height, friction=sc.HAND_MU)

    def distances(self, q_free: np.ndarray, max_distance: float = 0.3) -> dict[str, float]:
        """``{link: signed distance (m)}`` to the table of the links within ``max_distance``, at ``q_free``
        placed on the floor (as test_icub_balance_scenario's clearance test)."""
        self.plant.reset(self.plant.place_on_floor(q_free, clearance=0.0))
        return self.plant.link_distances(self.table, max_distance=max_distance)

    def close(self) -> None:
        self.plant.close()


# ------------------------------------------------------------------ geometry
def com_margin(S: Scene, q: np.ndarray, extra: tuple = ()) -> float:
    """Signed distance (m, > 0 inside) of the CoM's ground projection to the polygon of the soles (+ ``extra``
    world points), for the fixed-root posture ``q`` placed on the floor (the free-base model's CoM: the
    fixed-root model's ``com_position`` leaves out ``root_link``, 5.09 of 33.06 kg)."""
    qf = sc.free_posture(q, S.root)
    return base.polygon_margin(base.support_polygon(S.free, qf, extra), S.free.com_position(qf))


def right_clearance(S: Scene, q: np.ndarray, table_z: float = sc.TABLE_Z, edge_x: float = sc.TABLE_EDGE_X) -> float:
    """The least distance (m; negative: inside) of a right arm/hand link (``sc.RIGHT_ARM_LINKS``) to the table
    (top at ``table_z``, near edge at ``edge_x``, root_link) in pybullet, the fixed-root posture ``q`` on the
    floor."""
    key = (round(table_z, 4), round(edge_x, 4))
    if key not in S.probes:
        S.probes[key] = TableProbe(S.free, *key, S.root)
    d = S.probes[key].distances(sc.free_posture(q, S.root))
    return float(min((d.get(n, np.inf) for n in sc.RIGHT_ARM_LINKS), default=np.inf))


def joint_margin(robot: RobotModel, q: np.ndarray) -> float:
    """Smallest distance (rad) of a joint to its limits."""
    lo, hi = robot.position_limits
    return float(min((q - lo).min(), (hi - q).min()))


def reach(S: Scene, targets: dict[str, np.ndarray]) -> tuple[np.ndarray, float]:
    """The scenario's IK, then the stance: :func:`reach_flat` with the grasp frame turned flat (palm down) when
    it is a target, else ``icub_reaching.reach_check`` (torso + both arms from home; root_link targets).
    The error (m or rad) is the largest of the position errors and the grasp frame's tilt."""
    if sc.GRASP_FRAME in targets:
        q, err, tilt = reach_flat(S.robot, targets, (sc.GRASP_FRAME,))
        return sc.with_stance(S.robot, q, S.kappa), max(err, tilt)
    q, err = base.reach_check(S.robot, targets)
    return sc.with_stance(S.robot, q, S.kappa), err


def reach_flat(robot: RobotModel, targets: dict[str, np.ndarray], flats: tuple[str, ...], iters: int = 1500,
               q0: np.ndarray | None = None, damping: float = 1e-4, tol: float = 1e-6,
               margin: float = sc.JOINT_MARGIN + 0.005) -> tuple[np.ndarray, float, float]:
    """:func:`comparisons.demos.icub_palm.reach_flat` with the frames ``flats`` turned flat (onto the world's +z)."""
    from .icub_palm import reach_flat as _reach_flat

    return _reach_flat(robot, targets, tuple(flats), iters, q0=q0, damping=damping, tol=tol, margin=margin)


# ------------------------------------------------------------------ statics
def sole_contacts() -> list[SurfaceContact]:
    L, W = 2 * base.SOLE_BOX["left_foot"][2], 2 * base.SOLE_BOX["left_foot"][3]
    return [SurfaceContact(f, sc.SOLE_MU, name=f, length=L, width=W) for f in sc.SOLE_FRAMES]


def hand_contact() -> PointContact:
    return PointContact("left_hand", sc.HAND_MU, name="left_hand", normal=(0.0, 0.0, 1.0))


def _stack(S: Scene, q_fixed: np.ndarray, contacts: list, torque_limits: bool) -> tuple:
    free, qf = S.free, sc.free_posture(q_fixed, S.root)
    qd = np.zeros(free.nv)
    s = stack_contacts(contacts, free, qf, qd, free.torque_limits if torque_limits else None)
    return s, free.mass_matrix(qf), free.nonlinear_effects(qf, qd)


def static_forces(S: Scene, q_fixed: np.ndarray, hand: bool, torque_limits: bool = False
                  ) -> tuple[np.ndarray | None, ContactStack]:
    """``supporting_forces(0, M, h, stack)`` at the posture on the floor: soles (+ the left palm)."""
    contacts = sole_contacts() + ([hand_contact()] if hand else [])
    s, M, h = _stack(S, q_fixed, contacts, torque_limits)
    return supporting_forces(np.zeros(S.free.nv), M, h, s), s


def least_hand_force(S: Scene, q_fixed: np.ndarray) -> float | None:
    """The least normal force (N) of the left palm with which soles + palm hold the posture statically."""
    s, _, h = _stack(S, q_fixed, sole_contacts() + [hand_contact()], False)
    c = np.zeros(s.nf)
    c[s.slices[-1]] = s.contacts[-1].normal
    res = linprog(c, A_ub=s.C, b_ub=s.d, A_eq=s.J[:, :s.nb].T, b_eq=h[:s.nb], bounds=(None, None), method="highs")
    return float(res.fun) if res.status == 0 else None


# ------------------------------------------------------------------ the farthest the CoM can go
def reach_limit(S: Scene, side_joints: str = "right", margin: float = 0.05,
                angles: tuple[float, ...] = tuple(range(0, 360, 30))) -> dict[int, float]:
    """Per ground direction (deg, 0 = +x = backwards, 180 = ahead), the largest CoM excess (m, > 0 outside)
    past the feet's polygon over the postures of torso + arm(s) within the limits (``margin`` rad inside),
    the legs at the scene's stance; L-BFGS-B from home and two fixed random starts."""
    robot = S.robot
    q0 = sc.home(robot, S.kappa)
    qf0 = sc.free_posture(q0, S.root)
    poly = base.support_polygon(S.free, qf0)
    idx = base.torso_joints(robot) + base.arm_joints(robot, "right")
    if side_joints == "both":
        idx += base.arm_joints(robot, "left")
    idx = np.array(idx)
    lo, hi = robot.position_limits
    bounds = list(zip(lo[idx] + margin, hi[idx] - margin))
    out = {}
    for ang in angles:
        d = np.array([np.cos(np.radians(ang)), np.sin(np.radians(ang))])

        def f(x: np.ndarray, d: np.ndarray = d) -> float:
            qf = qf0.copy()
            qf[7 + idx] = x
            return -float(S.free.com_position(qf)[:2] @ d)

        best = np.inf
        for k in range(3):
            x0 = q0[idx] + (0.0 if k == 0 else np.random.default_rng(k).uniform(-0.5, 0.5, len(idx)))
            x0 = np.clip(x0, lo[idx] + margin, hi[idx] - margin)
            best = min(best, minimize(f, x0, bounds=bounds, method="L-BFGS-B").fun)
        out[int(ang)] = -best - float((poly @ d).max())
    return out


# ------------------------------------------------------------------ the rule's search
def single_ok(S: Scene, q: np.ndarray, err: float, need: float, table: tuple[float, float] | None = None) -> bool:
    """Check 1 (< 1 mm, joint margin), check 2's CoM part (≥ ``need`` outside) and, given the ``table`` (top z,
    near edge x; root_link), rule 2's right arm ≥ ``sc.TABLE_CLEARANCE`` from it (pybullet, checked last)."""
    return (err < 1e-3 and joint_margin(S.robot, q) >= sc.JOINT_MARGIN and com_margin(S, q) <= -need
            and (table is None or right_clearance(S, q, *table) >= sc.TABLE_CLEARANCE))


def object_point(S: Scene, name: str, table_z: float, x_edge: float, need: float, clearance: bool = True
                 ) -> np.ndarray | None:
    """Rule 2: the nearest grid point (1 cm, from the table edge forwards) for object ``name`` (the grasp
    frame there; ``clearance``: with the right arm's clearance check)."""
    y, z = sc.OBJECT_Y[name], table_z + sc.GRASP_HEIGHT[name]
    for k in range(round(sc.TABLE_SIZE[0] * CM)):
        p = np.array([x_edge - 0.01 * k, y, z])
        q, err = reach(S, {sc.GRASP_FRAME: p})
        if single_ok(S, q, err, need, (table_z, x_edge) if clearance else None):
            return p
    return None


def table_edge(S: Scene) -> float:
    """x (root_link) of the table's near edge: ``TABLE_GAP`` ahead of the toes at the stance."""
    toes = float(base.support_polygon(S.robot, sc.home(S.robot, S.kappa))[:, 0].min())
    return toes - sc.TABLE_GAP


def contact_points(S: Scene, table_z: float, x_edge: float, reach: float = sc.CONTACT_REACH
                   ) -> dict[str, np.ndarray]:
    """Rule 4: the contact triangle on the table top (green straight ahead of the left sole box, ``reach``
    beyond the table edge)."""
    y_green = float(sc.sole_bottom_centres(S.robot, sc.home(S.robot, S.kappa))[0, 1])
    g = np.array([x_edge - reach, y_green, table_z])
    return {"blue": g + [0.10, -0.05, 0.0], "green": g, "red": g + [0.05, -0.10, 0.0]}


@dataclass
class PairCheck:
    contact: str
    obj: str
    ik_error: float  # m
    joint_margin: float  # rad
    margin_feet: float  # m, CoM to the soles' polygon (without the hand)
    margin_hand: float  # m, CoM to the hull of soles + the hand's ground projection
    hand_force: float | None  # N, the least-norm forces' normal force at the hand (None: no forces)
    least_hand_force: float | None  # N, the least the hand must carry (LP)
    supported_in_torque_limits: bool  # the same check with |τ| ≤ the preset's ICUB_LIMITS


def check_pair(S: Scene, contact: np.ndarray, obj: np.ndarray, names: tuple[str, str] = ("", "")) -> PairCheck:
    q, err = reach(S, {"left_hand": contact, sc.GRASP_FRAME: obj})
    hand = sc.free_posture(q, S.root)  # the hand's world position, for the hull
    hand = S.free.frame_position(hand, "left_hand")
    f, s = static_forces(S, q, hand=True)
    ft, _ = static_forces(S, q, hand=True, torque_limits=True)
    fn = None if f is None else s.normal_forces(f)["left_hand"]
    return PairCheck(names[0], names[1], err, joint_margin(S.robot, q), com_margin(S, q), com_margin(S, q, (hand,)),
                     fn, least_hand_force(S, q), ft is not None)


def pair_ok(pc: PairCheck) -> bool:
    """Checks 1 and 3 on one pair."""
    return (pc.ik_error < 1e-3 and pc.joint_margin >= sc.JOINT_MARGIN and pc.margin_hand >= sc.IN_MARGIN
            and pc.hand_force is not None)


def choose(S: Scene, kappas: tuple[float, ...] = (0.30, 0.35, 0.40, 0.45),
           z_grid: tuple[float, ...] = tuple(round(-0.05 - 0.01 * k, 2) for k in range(26)), need: float = sc.OUT_MARGIN,
           verbose: bool = True, heel: bool = True,
           reaches: tuple[float, ...] = tuple(round(0.20 + 0.01 * k, 2) for k in range(6))) -> dict | None:
    """The scenario's rule: the least knee bend, then the highest table top, for which rule 2 finds all
    three objects and all nine pairs pass (rule 4's contacts); the home CoM must stay ≥ 2 cm inside.
    ``need`` (m): how far outside the feet the single-arm postures must put the CoM.  ``heel``: the pairs
    with the left heel flat (:func:`heel_ok`; the scene needs ``Scene.load(heel=True)``), else the point
    contact at ``l_hand`` (:func:`pair_ok`, the first version).  ``reaches`` (m): rule 4's CONTACT_REACH, the
    least on this grid for which the nine pairs pass (second version; the first had 0.20 only)."""
    for kappa in kappas:
        Sk = S.at(kappa)
        home_m = com_margin(Sk, sc.home(Sk.robot, kappa))
        if home_m < 0.02:
            if verbose:
                print(f"knee bend {kappa:.2f}: home margin {CM * home_m:.2f} cm < 2 cm")
            break
        x_edge = table_edge(Sk)
        for z in z_grid:
            Sk.close_probes()  # one table per top
            objs = {n: object_point(Sk, n, float(z), x_edge, need) for n in sc.OBJECT_Y}
            if any(p is None for p in objs.values()):
                if verbose:
                    print(f"knee bend {kappa:.2f}, table top {z:+.2f}: no place for "
                          f"{[n for n, p in objs.items() if p is None]}")
                continue
            for reach in reaches:
                cons = contact_points(Sk, float(z), x_edge, reach)
                bad = [(c, o) for (c, cp), (o, op) in itertools.product(cons.items(), objs.items())
                       if not (heel_ok(heel_check(Sk, cp, op, table=(float(z), x_edge))) if heel
                               else pair_ok(check_pair(Sk, cp, op)))]
                if verbose:
                    print(f"knee bend {kappa:.2f}, table top {z:+.2f}, contact reach {reach:.2f}: objects "
                          f"{ {n: p.round(3).tolist() for n, p in objs.items()} }, failing pairs {bad}", flush=True)
                if not bad:
                    return {"KNEE_BEND": kappa, "TABLE_Z": float(z), "CONTACT_REACH": reach, "OBJECTS": objs,
                            "CONTACTS": cons, "table_edge": x_edge, "home_margin": home_m}
    return None


# ------------------------------------------------------------------ the pairs with the left heel flat
HEEL_FRAME = "left_palm_heel"  # comparisons.demos.icub_palm's recommended left contact (the heel of the palm)


@dataclass
class HeelCheck:
    """One pair with the left heel flat on the table (``Scene.load(heel=True)``; m, rad, N)."""

    contact: str
    obj: str
    ik_error: float  # m or rad: the largest position error and tilt of the two flat frames
    joint_margin: float  # rad
    margin_hand: float  # m, CoM to the hull of the soles + the heel frame's ground projection
    right_clearance: float  # m, right arm/hand to the table (pybullet)
    worst_torque: float | None  # max |τ_j| / τ_max,j at the headroom forces (None: no forces within the limits)
    worst_joint: str
    hand_force: float | None  # N, the heel's normal force at those forces


def heel_posture(S: Scene, contact: np.ndarray, obj: np.ndarray) -> tuple[np.ndarray, float]:
    """Heel flat at ``contact``, the grasp frame flat (palm down) at ``obj``: :func:`reach_flat` from home, and
    when that leaves more than 1 mm or 1 mrad again from the heel-alone posture (as icub_palm.pair_posture)."""
    targets, flats = {HEEL_FRAME: contact, sc.GRASP_FRAME: obj}, (HEEL_FRAME, sc.GRASP_FRAME)
    q, err, ang = reach_flat(S.robot, targets, flats)
    if max(err, ang) > 1e-3:
        q1, _, _ = reach_flat(S.robot, {HEEL_FRAME: contact}, (HEEL_FRAME,))
        q2, e2, a2 = reach_flat(S.robot, targets, flats, q0=q1)
        if max(e2, a2) < max(err, ang):
            q, err, ang = q2, e2, a2
    return sc.with_stance(S.robot, q, S.kappa), max(err, ang)


def heel_check(S: Scene, contact: np.ndarray, obj: np.ndarray, names: tuple[str, str] = ("", ""),
               table: tuple[float, float] = (sc.TABLE_Z, sc.TABLE_EDGE_X)) -> HeelCheck:
    """The pair's checks with the heel as :func:`comparisons.demos.icub_palm.hand_contact` (a SurfaceContact):
    ``supporting_forces`` with ``|τ| ≤ τ_max`` and the "torques" objective (``headroom_weights``)."""
    from wbc.contact_forces import headroom_weights

    from . import icub_palm as ip

    q, err = heel_posture(S, contact, obj)
    s, M, h = ip.contact_stack(S, q, "heel", True)
    f = supporting_forces(np.zeros(S.free.nv), M, h, s, torque_weights=headroom_weights(S.free.torque_limits, s.nb))
    heel = S.free.frame_position(sc.free_posture(q, S.root), HEEL_FRAME)
    worst, joint, fn = None, "", None
    if f is not None:
        r = np.abs(ip.joint_torques(S, q, s, h, f)) / s.tau_max
        k = int(np.argmax(r))
        worst, joint, fn = float(r[k]), S.free.joint_names[s.nb + k], float(f[s.slices[-1]][2])
    return HeelCheck(names[0], names[1], err, joint_margin(S.robot, q), com_margin(S, q, (heel,)),
                     right_clearance(S, q, *table), worst, joint, fn)


def heel_ok(hc: HeelCheck) -> bool:
    """Checks 1 and 3 with the heel: reached (< 1 mm / 1 mrad, JOINT_MARGIN), supported within the torque
    limits, the CoM ≥ IN_MARGIN inside soles + heel, the right arm clear of the table."""
    return (hc.ik_error < 1e-3 and hc.joint_margin >= sc.JOINT_MARGIN and hc.worst_torque is not None
            and hc.worst_torque <= 1.0 and hc.margin_hand >= sc.IN_MARGIN and hc.right_clearance >= sc.TABLE_CLEARANCE)


def heel_rows(S: Scene, contacts: dict | None = None, objects: dict | None = None) -> list[HeelCheck]:
    contacts = sc.CONTACTS if contacts is None else contacts
    objects = sc.OBJECTS if objects is None else objects
    return [heel_check(S, contacts[c], objects[o], (c, o)) for c, o in itertools.product(contacts, objects)]


# ------------------------------------------------------------------ timing along a demonstration
class _FrameView:
    """``robot`` with its hand frames renamed for :func:`icub_reaching.demonstrate` (which tracks
    ``left_hand``/``right_hand``): ``rename`` maps those names to the scenario's frames."""

    def __init__(self, robot: RobotModel, rename: dict[str, str]):
        self._robot, self._rename = robot, rename

    def __getattr__(self, name: str):
        return getattr(self._robot, name)

    def frame_position(self, q: np.ndarray, frame: str) -> np.ndarray:
        return self._robot.frame_position(q, self._rename.get(frame, frame))

    def frame_jacobian(self, q: np.ndarray, frame: str) -> np.ndarray:
        return self._robot.frame_jacobian(q, self._rename.get(frame, frame))


def demonstrate(robot: RobotModel, side: str, name: str, rng: np.random.Generator, record_dt: float = 0.02,
                sub_dt: float = 0.004):
    """``icub_reaching.demonstrate`` on the scenario's targets, the right hand's grasp frame (and, when the
    robot has it, the left heel frame) standing for the hand frames; positions only (the demonstrations do
    not turn the palms flat)."""
    targets = sc.CONTACTS if side == "left" else sc.OBJECTS
    rename = {"right_hand": sc.GRASP_FRAME}
    if HEEL_FRAME in robot.frames:
        rename["left_hand"] = HEEL_FRAME
    return base.demonstrate(_FrameView(robot, rename), side, name, rng, record_dt=record_dt, sub_dt=sub_dt,
                            targets=targets)


def leave_fraction(S: Scene, name: str, seed: int = 0) -> tuple[float | None, float, float]:
    """Along one single-arm demonstration of object ``name`` (``demonstrate``, ``seed``): the fraction of
    its duration at which the CoM first leaves the feet's polygon (None: never), the final margin (m)
    and the duration (s)."""
    t, q, _, _ = demonstrate(S.robot, "right", name, np.random.default_rng(seed))
    q = sc.with_stance(S.robot, q, S.kappa)
    m = np.array([com_margin(S, qk) for qk in q])
    out = np.flatnonzero(m < 0)
    return (None if not len(out) else float(t[out[0]] / t[-1])), float(m[-1]), float(t[-1])


def touch_time(S: Scene, contact: str, seed: int = 0) -> tuple[float, float, np.ndarray]:
    """Along one left demonstration of ``contact`` (the heel frame when the scene has it): ``(touch time (s),
    duration (s), the heel frame's end point (3,))``; touch = the first sample within ``sc.TOUCH_TOL`` of the
    demonstration's end point."""
    t, _, x, _ = demonstrate(S.robot, "left", contact, np.random.default_rng(seed))
    k = int(np.flatnonzero(np.linalg.norm(x - x[-1], axis=1) <= sc.TOUCH_TOL)[0])
    return float(t[k]), float(t[-1]), x[-1]


@dataclass
class Timing:
    """One pair of demonstrations (same seed) under the scenario's timing (s, m)."""

    contact: str
    obj: str
    seed: int
    touch: float  # s, the left heel's touch (left demonstration starts at 0)
    leave: float | None  # s, the CoM first outside the feet's polygon (right starts at right_delay); None: never
    min_margin_after_touch: float  # m, CoM to the polygon of feet + heel from the touch on (the pair IK)
    worst_ik: float  # m or rad, the pair IK's largest error along the samples


def pair_timing(S: Scene, contact: str, obj: str, seed: int = 0, every: int = 5) -> Timing:
    """The right demonstration of ``obj`` started ``sc.right_delay()`` after the left one of ``contact`` (both
    drawn with ``seed``).  ``leave``: when the single-arm right demonstration's CoM first leaves the feet.
    From the touch on the heel stays at its end point: at every ``every``-th sample of the right hand's path
    the pair IK (heel flat there, the grasp frame at the hand's point; :func:`reach_flat` warm-started from
    the previous sample) gives the posture whose CoM is checked against the feet + heel polygon."""
    touch, _, heel_end = touch_time(S, contact, seed)
    t, q, x, _ = demonstrate(S.robot, "right", obj, np.random.default_rng(seed))
    delay = sc.right_delay()
    qs = sc.with_stance(S.robot, q, S.kappa)
    m = np.array([com_margin(S, qk) for qk in qs])
    out = np.flatnonzero(m < 0)
    leave = None if not len(out) else float(delay + t[out[0]])
    q0, worst, margins = None, 0.0, []
    for k in list(range(0, len(t), every)) + [len(t) - 1]:
        if delay + t[k] < touch:
            continue
        qk, err, ang = reach_flat(S.robot, {HEEL_FRAME: heel_end, sc.GRASP_FRAME: x[k]}, (HEEL_FRAME,), q0=q0,
                                  iters=400 if q0 is not None else 1500)
        q0, worst = qk, max(worst, err, ang)
        qk = sc.with_stance(S.robot, qk, S.kappa)
        heel = S.free.frame_position(sc.free_posture(qk, S.root), HEEL_FRAME)
        margins.append(com_margin(S, qk, (heel,)))
    return Timing(contact, obj, seed, touch, leave, float(min(margins)), worst)


# ------------------------------------------------------------------ report
def object_rows(S: Scene) -> list[dict]:
    rows = []
    for n, p in sc.OBJECTS.items():
        q, err = reach(S, {sc.GRASP_FRAME: p})
        f, _ = static_forces(S, q, hand=False)
        rows.append({"object": n, "ik_error_mm": 1e3 * err, "joint_margin_rad": joint_margin(S.robot, q),
                     "com_margin_feet_cm": CM * com_margin(S, q), "feet_alone_supported": f is not None,
                     "right_clearance_cm": CM * right_clearance(S, q),
                     "torso_pitch": q[base.joint_index(S.robot)["torso_pitch"]]})
    return rows


def pair_rows(S: Scene) -> list[PairCheck]:
    return [check_pair(S, sc.CONTACTS[c], sc.OBJECTS[o], (c, o)) for c, o in itertools.product(sc.CONTACTS, sc.OBJECTS)]


def study(args: argparse.Namespace) -> None:
    S = Scene.load(heel=True)
    if args.reach_limit:
        for kappa in (0.0, sc.KNEE_BEND):
            Sk = S.at(kappa)
            for which in ("right", "both"):
                lim = reach_limit(Sk, which)
                a = max(lim, key=lim.get)
                print(f"knee bend {kappa:.2f} rad, torso + {which} arm(s): best CoM excess {CM * lim[a]:+.2f} cm "
                      f"towards {a} deg (180 = ahead); home margin {CM * com_margin(Sk, sc.home(S.robot, kappa)):.2f} cm")
    if args.choose:
        print(choose(S))  # from κ = 0.30 and the top −0.05: ~15 min
    print(f"stance: knee = ankle_pitch = -{sc.KNEE_BEND} rad; root in world {sc.ROOT_IN_WORLD.round(4)} m; "
          f"home CoM margin {CM * com_margin(S, sc.home(S.robot)):.2f} cm")
    print("| object | IK error (mm) | joint margin (rad) | torso pitch (rad) | CoM margin, feet (cm) | feet alone | "
          "right arm to table (cm) |")
    print("|---|---|---|---|---|---|---|")
    for r in object_rows(S):
        print(f"| {r['object']} | {r['ik_error_mm']:.3f} | {r['joint_margin_rad']:.3f} | {r['torso_pitch']:.2f} | "
              f"{r['com_margin_feet_cm']:+.2f} | {'supported' if r['feet_alone_supported'] else 'no forces'} | "
              f"{r['right_clearance_cm']:+.2f} |")
    print()
    print("| pair, left heel flat | IK error (mm or mrad) | joint margin (rad) | CoM margin, feet + heel (cm) | "
          "right arm to table (cm) | worst |tau|/limit (torques objective) | heel normal force (N) | passes |")
    print("|---|---|---|---|---|---|---|---|")
    for p in heel_rows(S):
        wt = "none" if p.worst_torque is None else f"{p.worst_torque:.3f} {p.worst_joint}"
        hf = "none" if p.hand_force is None else f"{p.hand_force:.1f}"
        print(f"| {p.contact}–{p.obj} | {1e3 * p.ik_error:.3f} | {p.joint_margin:.3f} | {CM * p.margin_hand:+.2f} | "
              f"{CM * p.right_clearance:+.2f} | {wt} | {hf} | {heel_ok(p)} |")
    print()
    print("| pair, point at l_hand (first version) | IK error (mm) | joint margin (rad) | CoM margin, feet (cm) | "
          "CoM margin, feet + hand (cm) | "
          "hand normal force, least-norm (N) | least hand force (N) | within torque limits |")
    print("|---|---|---|---|---|---|---|---|")
    for p in pair_rows(S):
        hf = "none" if p.hand_force is None else f"{p.hand_force:.1f}"
        lf = "none" if p.least_hand_force is None else f"{p.least_hand_force:.1f}"
        print(f"| {p.contact}–{p.obj} | {1e3 * p.ik_error:.3f} | {p.joint_margin:.3f} | {CM * p.margin_feet:+.2f} | "
              f"{CM * p.margin_hand:+.2f} | {hf} | {lf} | {p.supported_in_torque_limits} |")
    if args.timing:
        for n in sc.OBJECTS:
            for seed in range(args.seeds):
                frac, end, dur = leave_fraction(S, n, seed)
                print(f"{n} seed {seed}: duration {dur:.2f} s, CoM leaves the feet at "
                      f"{'never' if frac is None else f'{frac:.2f}'} of it, final margin {CM * end:+.2f} cm")
        print(f"\nright demonstrations start {sc.RIGHT_DELAY:.2f} s after the left ones")
        print("| pair | seed | heel touches (s) | CoM leaves the feet (s) | least CoM margin, feet + heel, from the "
              "touch on (cm) | worst pair IK error |")
        print("|---|---|---|---|---|---|")
        for c, o in itertools.product(sc.CONTACTS, sc.OBJECTS):
            for seed in range(args.seeds):
                tm = pair_timing(S, c, o, seed)
                lv = "never" if tm.leave is None else f"{tm.leave:.2f}"
                print(f"| {c}–{o} | {seed} | {tm.touch:.2f} | {lv} | {CM * tm.min_margin_after_touch:+.2f} | "
                      f"{tm.worst_ik:.1e} |")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--reach-limit", action="store_true", help="the farthest the CoM gets past the feet")
    ap.add_argument("--choose", action="store_true", help="re-run the rule's search")
    ap.add_argument("--timing", action="store_true", help="when the CoM leaves along the demonstrations")
    ap.add_argument("--seeds", type=int, default=3)
    study(ap.parse_args(argv))


if __name__ == "__main__":
    main()
