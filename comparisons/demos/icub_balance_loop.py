"""One Sec. V-D combination reproduced in closed loop on the floating-base iCub: the experiment's pieces.

``comparisons.experiments.icub_contacts`` runs every combination with these functions; from the command line
one combination: ``python -m comparisons.demos.icub_balance_loop CONTACT OBJECT [--demos N] [--seed S]
[--prior joint|posture] [--no-support] [--no-polygon] [--whole-body left,right] [--objects third|FILE]``
(icub-contacts' design: ``--whole-body left,right --objects third``).  What it runs: the floating-base iCub
standing on pybullet's floor (μ = ``SOLE_MU``) at 1 kHz under torque control, the scenario's table in front
of it (:mod:`comparisons.demos.icub_balance_scenario`), and

* **demonstrations**, one arm at a time (:func:`demonstrate`): the left heel of the palm flat onto the table
  at ``CONTACT`` (0 to ≈ 2 s, then at rest), the right hand's grasp frame palm down to ``OBJECT``, starting
  ``RIGHT_DELAY`` = 2.1 s after the left (the teacher waits until the left hand is on the table), on one
  timeline of ``HORIZON`` s; by the whole-body teacher (:mod:`comparisons.demos.icub_balance_whole`) for the
  sides in ``--whole-body``, else with the legs held;
* **ProMPs** (:func:`learn_from`; :func:`comparisons.experiments.common.fit_promp`, ρ = 0.5 towards the
  diagonal): per hand one 6-D ProMP over the task frame's position and its z axis (the palm's normal,
  :class:`tasks.FrameAxisCoordinates`), 20 basis functions per 2 s (icub-contacts' rule), the right one over
  its own movement (the task starts at ``RIGHT_DELAY``, :class:`tasks.ProMPTask` ``start=``); the joint-space
  prior a ProMP over the 32 joints from the demonstrations of both tasks (``JOINT_N_BASIS``, the same rule),
  padded with σ = 10 on the base (:class:`tasks.JointProMPPrior`) — the paper's kind — or, with
  ``prior="posture"``, a posture prior (σ 0.1 held / 100 free, rad/s²); controllers at ``POLICY_DT``
  (the joint prior's at ``JOINT_POLICY_DT``) with robust tracking (Eq. 10–12);
* **contacts**: both soles (:class:`wbc.contacts.SurfaceContact`, the sole boxes) hard from the start, the
  left heel a SurfaceContact of the heel patch (μ = ``HAND_MU``) switched on by
  :class:`robots.touch.TouchSwitch` when pybullet reports ≥ 2 N on ``l_hand`` (``support=False``: no hand
  contact, the ablation); the two-stage force step with the headroom force objective;
* **limits**: the robot's, and (``polygon=True``) :class:`wbc.support.SupportPolygonLimits` (1 cm margin)
  over the active contacts.

Figures of a run (:class:`Outcome`): completed / why not, the hands' final errors to their targets (cm), the
touch time, the smallest CoM margin in the support polygon of the *active* contacts (cm), the largest planned
heel normal force (N), whether it fell: a link other than the feet (``FEET_LINKS``) touched the floor, or the
controller stopped because no contact forces could support the motion (the CoM outside the support: the robot
tips).  Timing (2-core Intel Xeon @ 2.00 GHz, icub-contacts at full size, ``timing.trial_s``): 773–809 s per
trial of 60 demonstrations and 18 runs of 4.5 s, two trials in parallel.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from wbc.contacts import SurfaceContact
from wbc.errors import UnknownNameError
from wbc.robot import RobotModel
from wbc.support import convex_hull, polygon_margin, support_points

from . import icub_balance_demos as bd
from . import icub_balance_scenario as sc
from . import icub_reaching as base
from .icub_balance_study import (
    sole_contacts,  # the two sole boxes' bottom faces, μ = SOLE_MU
)

#: s: the demonstrations' common timeline: the right hand's start, its longest duration, 0.3 s at rest
HORIZON = sc.RIGHT_DELAY + 1.05 * base.DURATION + 0.3
#: basis functions of the hand ProMPs and of the joint prior over HORIZON (icub-contacts' 20 per 2 s; a first
#: prototype gave the joint prior 15, to save memory, and its right arm wandered: docs/experiments.md)
N_BASIS = round(20 * HORIZON / base.DURATION)
JOINT_N_BASIS = N_BASIS
#: s: the joint prior's controller grid (coarser than the hands': its tables are (HORIZON/dt) × 64 × 1440)
JOINT_POLICY_DT = 0.01
#: s: the ProMP controllers' grid (looked up at the nearest step by the 1 kHz loop)
POLICY_DT = 0.005
SHRINKAGE = 0.5  # icub-contacts' ρ towards the diagonal
SHRINK_TARGET = "diagonal"
#: N: the heel's touch switch
TOUCH_ON = 2.0
#: the links that stand on the floor; any other link touching it is a fall
FEET_LINKS = ("l_foot", "r_foot")
SUPPORT_MARGIN = 0.01


def heel_contact(fixed: RobotModel) -> SurfaceContact:
    """The left heel of the palm (the patch of :mod:`comparisons.demos.icub_palm`), inactive until touched."""
    from .icub_palm import palm_patches

    p = palm_patches(fixed)["heel"]
    return SurfaceContact(bd.HEEL, sc.HAND_MU, name="left_heel", length=p.length, width=p.width, active=False)


def _pose_rows(d) -> list[np.ndarray]:
    """Per demonstration (T, 6): the task frame's position (world) and its z axis."""
    return [np.hstack([x, n]) for x, n in zip(d.channels["hand"], d.channels["normal"])]


@dataclass
class Learned:
    """The two hand ProMPs' controllers, the joint prior's, and the demonstrations' figures."""

    left: Any
    right: Any
    joint: Any
    targets: dict[str, np.ndarray]
    demo_com_margin_cm: dict[str, list[float]] = field(default_factory=dict)


def demonstrate(fixed: RobotModel, free: RobotModel, side: str, name: str, n: int, rng: np.random.Generator,
                record_dt: float = 0.01, ik_dt: float = 0.002, whole_body: bool = True,
                objects: dict[str, np.ndarray] | None = None, com_end: np.ndarray | None = None):
    """``n`` demonstrations of one task on the common timeline (module docstring): the left heel to contact
    ``name``, or the right grasp frame palm down to object ``name`` (``objects``: root_link coordinates,
    default the scenario's), starting at RIGHT_DELAY.  ``whole_body``: by the whole-body teacher
    (:mod:`comparisons.demos.icub_balance_whole`; the right one takes the CoM to ``com_end``, default
    :func:`right_com_end`), else with the legs held."""
    wb = free if whole_body else None
    if side == "left":
        return bd.task_demos(fixed, "left", name, n, rng, record_dt, ik_dt, horizon=HORIZON, whole_body=wb)
    if wb is not None and com_end is None:
        com_end = right_com_end(fixed, free, name, objects)
    return bd.task_demos(fixed, "right", name, n, rng, record_dt, ik_dt, targets=objects, frame=sc.GRASP_FRAME,
                         palm_down=True, start=sc.RIGHT_DELAY, horizon=HORIZON, whole_body=wb, com_end=com_end)


def right_com_end(fixed: RobotModel, free: RobotModel, name: str, objects: dict[str, np.ndarray] | None = None
                  ) -> np.ndarray:
    """Where the whole-body teacher takes the CoM by the end of a right reach: the CoM of the most balanced
    posture at the object's nominal place (:func:`comparisons.demos.icub_balance_whole.best_margin`)."""
    from .icub_balance_whole import best_margin

    target = sc.to_world((sc.OBJECTS if objects is None else objects)[name])
    key = (id(fixed), id(free), name, np.asarray(target, dtype=float).tobytes())
    if key not in _COM_END:  # a static IK, the same for every demonstration set: once per process and object
        q0 = sc.free_posture(sc.home(fixed))
        _COM_END[key] = (fixed, free, best_margin(free, q0, {sc.GRASP_FRAME: target}, (sc.GRASP_FRAME,),
                                                  q_home=q0).com)  # the models kept alive: their ids stay theirs
    return _COM_END[key][2].copy()


_COM_END: dict[tuple[Any, ...], tuple[Any, Any, np.ndarray]] = {}


#: icub-contacts' settings of before the protocol (``protocol = "fixed"``): per primitive (n_basis, ρ, target),
#: and K^SC's time constant as a fraction of each primitive's duration (Eq. 12, ``robust_gains``)
FIXED_SETTINGS = {
    "left": {"n_basis": N_BASIS, "shrinkage": SHRINKAGE, "shrinkage_target": SHRINK_TARGET},
    "right": {"n_basis": round(20 * (HORIZON - sc.RIGHT_DELAY) / base.DURATION), "shrinkage": SHRINKAGE,
              "shrinkage_target": SHRINK_TARGET},
    "joint": {"n_basis": JOINT_N_BASIS, "shrinkage": SHRINKAGE, "shrinkage_target": SHRINK_TARGET},
}
FIXED_KSC = 0.1
#: K^SC "off": the plain ProMP controller, no robust tracking (Eq. 10–12 left out)
OFF = "off"


def primitive_data(role: str, dl=None, dr=None) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """The (times, values) a primitive is learned from: ``"left"`` the heel's pose rows of ``dl``; ``"right"``
    the grasp frame's of ``dr`` over its own movement (the samples from RIGHT_DELAY on, re-zeroed: the task
    starts at RIGHT_DELAY, ProMPTask(start=), and before it is absent rather than a tight hold at home);
    ``"joint"`` the 32 joints of both (the joint-space prior)."""
    if role == "left":
        return list(dl.times), _pose_rows(dl)
    if role == "right":
        k0 = round(sc.RIGHT_DELAY / float(dr.times[0][1] - dr.times[0][0]))
        return [t[k0:] - t[k0] for t in dr.times], [r[k0:] for r in _pose_rows(dr)]
    if role == "joint":
        return list(dl.times) + list(dr.times), list(dl.channels["q"]) + list(dr.channels["q"])
    raise UnknownNameError("primitive", role, ["left", "right", "joint"])


def controller(role: str, times, values, setting: dict[str, Any] | None = None, fraction: float | str = FIXED_KSC
               ) -> Any:
    """The primitive's ProMP (``setting``: n_basis, ρ, target; default :data:`FIXED_SETTINGS`) and its
    controller at ``POLICY_DT`` (the joint prior's at ``JOINT_POLICY_DT``), with robust tracking whose K^SC has
    the time constant ``fraction`` × the primitive's duration (``"off"``: the plain controller)."""
    from comparisons.experiments.common import fit_promp, policy, robust_gains

    st = FIXED_SETTINGS[role] if setting is None else setting
    p = fit_promp(times, values, int(st["n_basis"]), float(st["shrinkage"]), str(st["shrinkage_target"]))
    robust = fraction != OFF
    return policy(p, JOINT_POLICY_DT if role == "joint" else POLICY_DT, robust,
                  robust_gains(p.duration, float(fraction)) if robust else None)


def left_policy(dl, setting: dict[str, Any] | None = None, fraction: float | str = FIXED_KSC) -> Any:
    """The left heel's controller over the whole timeline (``dl``: a DemoSet of :func:`demonstrate`)."""
    return controller("left", *primitive_data("left", dl=dl), setting, fraction)


def right_policy(dr, setting: dict[str, Any] | None = None, fraction: float | str = FIXED_KSC) -> Any:
    """The right grasp frame's controller over its own movement (:func:`primitive_data`)."""
    return controller("right", *primitive_data("right", dr=dr), setting, fraction)


def learn_from(fixed: RobotModel, free: RobotModel, dl, dr, left: Any = None, right: Any = None,
               joint_setting: dict[str, Any] | None = None, fraction: float | str = FIXED_KSC) -> Learned:
    """The two hand ProMPs, the joint prior of the pair's demonstrations (``dl``, ``dr``: DemoSets of
    :func:`demonstrate`) and their controllers (module docstring).  ``left``, ``right``: the hands'
    controllers if already fitted on ``dl``, ``dr`` (:func:`left_policy`, :func:`right_policy`; a trial fits
    each once for the three combinations that share it); ``joint_setting``, ``fraction``: the joint prior's
    ProMP setting and every K^SC's (:func:`controller`; the hands' default to the same)."""
    left = left_policy(dl, fraction=fraction) if left is None else left
    right = right_policy(dr, fraction=fraction) if right is None else right
    joint = controller("joint", *primitive_data("joint", dl, dr), joint_setting, fraction)
    return Learned(left, right, joint,
                   {"left": np.array(dl.meta["target_world"]), "right": np.array(dr.meta["target_world"])})


def feet_margins(free: RobotModel, fixed: RobotModel, d) -> list[float]:
    """Per demonstration of ``d``: the smallest margin (cm, > 0 inside) of its CoM in the feet's polygon at home."""
    feet = convex_hull(support_points(sole_contacts(), free, sc.free_posture(sc.home(fixed))))
    return [100 * min(polygon_margin(feet, c) for c in cs) for cs in d.channels["com"]]


def learn(fixed: RobotModel, free: RobotModel, contact: str, obj: str, n: int, rng: np.random.Generator,
          record_dt: float = 0.01, ik_dt: float = 0.002, whole_body: tuple[str, ...] = (),
          objects: dict[str, np.ndarray] | None = None) -> Learned:
    """Demonstrate both tasks (``n`` each, :func:`demonstrate`; ``whole_body``: the sides demonstrated by the
    whole-body teacher) and :func:`learn_from` them, with each demonstration's smallest CoM margin in the feet
    (``demo_com_margin_cm``, :func:`feet_margins`)."""
    dl = demonstrate(fixed, free, "left", contact, n, rng, record_dt, ik_dt, "left" in whole_body, objects)
    dr = demonstrate(fixed, free, "right", obj, n, rng, record_dt, ik_dt, "right" in whole_body, objects)
    out = learn_from(fixed, free, dl, dr)
    out.demo_com_margin_cm = {d.meta["side"]: feet_margins(free, fixed, d) for d in (dl, dr)}
    return out


@dataclass
class Outcome:
    """One closed-loop run (module docstring)."""

    ok: bool
    reason: str
    t_end: float
    left_error_cm: float
    right_error_cm: float
    touch_s: float | None
    min_support_margin_cm: float
    hand_normal_force_n: float
    fell: bool
    com_track: np.ndarray  # (k, 2) m, every 10 ms
    hand_track: np.ndarray  # (k, 6) m, every 10 ms: the heel frame's and the grasp frame's positions
    floor_touch: tuple[float, str] | None = None  # (t, link): the first link other than the feet on the floor
    q_track: np.ndarray | None = None  # (k, nq), (k, nv): the state every 10 ms
    qd_track: np.ndarray | None = None

    def summary(self) -> dict[str, Any]:
        return {k: v for k, v in self.__dict__.items() if not k.endswith("_track")}


def reproduce(fixed: RobotModel, free: RobotModel, learned: Learned, prior: str = "joint", support: bool = True,
              polygon: bool = True, solver: Any = "bayes", duration: float = HORIZON, dt: float = 1e-3,
              limits: bool = True) -> Outcome:
    """Run the combination in pybullet (module docstring) and measure it."""
    import robots
    from robots.geometry import Floor
    from robots.touch import TouchSwitch
    from tasks import (
        FrameAxisCoordinates,
        FrameCoordinates,
        JointProMPPrior,
        PosturePrior,
        ProMPTask,
        StackedCoordinates,
    )
    from wbc.blas import blas_threads
    from wbc.controller import WholeBodyController
    from wbc.loop import Observer, run
    from wbc.support import SupportPolygonLimits

    def pose(frame: str) -> StackedCoordinates:
        return StackedCoordinates([FrameCoordinates(free, frame), FrameAxisCoordinates(free, frame, "z")])

    q_home = sc.free_posture(sc.home(fixed))
    if prior == "joint":
        prior_task = JointProMPPrior(learned.joint, base_std=10.0)
    elif prior == "posture":
        std = np.full(free.nv, 0.1)
        std[:6] = 10.0
        free_joints = ("torso", "l_shoulder", "l_elbow", "l_wrist", "r_shoulder", "r_elbow", "r_wrist")
        std[[6 + i for i, n in enumerate(free.joint_names[6:]) if n.startswith(free_joints)]] = 100.0
        prior_task = PosturePrior(q_home, kp=10.0, cov=np.diag(std**2))
    else:
        raise UnknownNameError("prior", prior, ["joint", "posture"])
    hand = heel_contact(fixed)
    contacts = sole_contacts() + ([hand] if support else [])
    robot_limits = ["robot"] if limits else []
    polygon_limits = [SupportPolygonLimits(contacts, margin=SUPPORT_MARGIN)] if polygon else []
    limit_list: Any = (robot_limits + polygon_limits) or None
    tasks = [ProMPTask(pose(bd.HEEL), learned.left, name="left"),
             ProMPTask(pose(sc.GRASP_FRAME), learned.right, name="right", start=sc.RIGHT_DELAY)]
    ctl = WholeBodyController(free, prior_task, tasks, solver, contacts=contacts, force_objective="torques",
                              limits=limit_list)

    class Watch(Observer):
        """Every step: the CoM's margin in the active contacts' polygon, the heel's planned normal force, and
        whether a link other than the feet touches the floor (a fall); every 10 ms the CoM and the hands."""

        def __init__(self) -> None:
            self.margin, self.force, self.com, self.hands, self.floor_touch = np.inf, 0.0, [], [], None
            self.qs, self.qds = [], []

        def step(self, k: int, step: Any, q: np.ndarray, qd: np.ndarray) -> None:
            c = free.com_position(q)
            poly = convex_hull(support_points(contacts, free, q))
            self.margin = min(self.margin, polygon_margin(poly, c))
            self.force = max(self.force, float(step.normal_forces.get("left_heel", 0.0)))
            if k % 10 == 0:
                self.qs.append(q.copy())
                self.qds.append(qd.copy())
                self.com.append(c[:2])
                self.hands.append(np.concatenate([free.frame_position(q, bd.HEEL),
                                                  free.frame_position(q, sc.GRASP_FRAME)]))
                if self.floor_touch is None:
                    for link, lc in plant.contact_forces().items():
                        if link not in FEET_LINKS and any(p.other == floor for p in lc.points):
                            self.floor_touch = (float(step.t), link)
                            break

    watch = Watch()
    with blas_threads(1), robots.BulletPlant(free, dt=dt, floor=Floor(friction=sc.SOLE_MU)) as plant:
        q0 = plant.place_on_floor(q_home, clearance=0.0)
        floor = plant.world.floor_id
        centre, size, top = sc.table_in_world()
        plant.add_table(centre, size, top, friction=sc.HAND_MU)
        observers: list[Any] = [watch]
        switch = None
        if support:
            switch = TouchSwitch(plant, hand, link="l_hand", on_force=TOUCH_ON, allow_off=False)
            observers.append(switch)
        out = run(ctl, plant, q0, None, duration, observers=observers, on_violation="record")
        q = plant.q.copy()
    fell = watch.floor_touch is not None or "UnsupportedMotionError" in out.reason
    return Outcome(bool(out.ok and not fell), out.reason, float(out.t_end),
                   100 * float(np.linalg.norm(free.frame_position(q, bd.HEEL) - learned.targets["left"])),
                   100 * float(np.linalg.norm(free.frame_position(q, sc.GRASP_FRAME) - learned.targets["right"])),
                   None if switch is None or not switch.events else float(switch.events[0][0]),
                   100 * float(watch.margin), watch.force, fell, np.array(watch.com), np.array(watch.hands),
                   watch.floor_touch, np.array(watch.qs), np.array(watch.qds))


def main(argv: list[str] | None = None) -> None:
    from .icub_palm import load_fixed, load_free

    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("contact", choices=list(sc.CONTACTS))
    ap.add_argument("object", choices=list(sc.OBJECTS))
    ap.add_argument("--demos", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--prior", choices=["joint", "posture"], default="joint")
    ap.add_argument("--no-support", action="store_true", help="no hand contact (the ablation)")
    ap.add_argument("--no-polygon", action="store_true", help="no support-polygon limit on the CoM")
    ap.add_argument("--whole-body", default="", help="sides demonstrated with the legs: left, right, left,right")
    ap.add_argument("--objects", default=None,
                    help='"third": the objects of rule 2, third version (icub-contacts\'); or a JSON file '
                         '{object: [x, y, z] world}; default the scenario\'s second-version OBJECTS')
    a = ap.parse_args(argv)
    fixed = load_fixed()
    free = load_free(fixed)
    objects = None
    if a.objects == "third":
        from .icub_balance_whole import OBJECTS_WORLD

        objects = {k: v - sc.ROOT_IN_WORLD for k, v in OBJECTS_WORLD.items()}
    elif a.objects:
        import json

        with open(a.objects) as fh:
            objects = {k: np.asarray(v, float) - sc.ROOT_IN_WORLD for k, v in json.load(fh).items()}
    learned = learn(fixed, free, a.contact, a.object, a.demos, np.random.default_rng(a.seed),
                    whole_body=tuple(x for x in a.whole_body.split(",") if x), objects=objects)
    for side, m in learned.demo_com_margin_cm.items():
        print(f"{side} demonstrations: smallest CoM margin in the feet's polygon {min(m):.2f} … {max(m):.2f} cm")
    out = reproduce(fixed, free, learned, a.prior, not a.no_support, not a.no_polygon)
    for k, v in out.summary().items():
        print(f"{k}: {v:.3f}" if isinstance(v, float) else f"{k}: {v}")


if __name__ == "__main__":
    main()
