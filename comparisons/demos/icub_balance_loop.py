"""One Sec. V-D combination reproduced in closed loop on the floating-base iCub (prototype of the experiment).

What this runs (``python -m comparisons.demos.icub_balance_loop CONTACT OBJECT [--demos N] [--prior joint|posture]
[--no-support] [--no-polygon]``): the floating-base iCub standing on pybullet's floor (μ = ``SOLE_MU``) at
1 kHz under torque control, the scenario's table in front of it
(:mod:`comparisons.demos.icub_balance_scenario`), and

* **demonstrations**, one arm at a time (:func:`comparisons.demos.icub_balance_demos.task_demos`): the left
  heel of the palm flat onto the table at ``CONTACT`` (0 to ≈ 2 s, then at rest), the right hand's grasp frame
  palm down to ``OBJECT``, starting ``RIGHT_DELAY`` = 2.1 s after the left (the teacher waits until the left
  hand is on the table), all on one timeline of ``HORIZON`` s;
* **ProMPs** (:func:`comparisons.experiments.common.fit_promp`, ρ = 0.5 towards the diagonal): per hand one
  6-D ProMP over the task frame's position and its z axis (the palm's normal,
  :class:`tasks.FrameAxisCoordinates`), ``N_BASIS`` basis functions over the horizon (the 20 per 2 s of
  icub-contacts); the joint-space prior a ProMP over the 32 joints from every demonstration of both tasks
  (``JOINT_N_BASIS``), padded with σ = 10 on the base (:class:`tasks.JointProMPPrior`) — the paper's kind —
  or, with ``prior="posture"``, icub-contacts' posture prior (σ 0.1 held / 100 free, rad/s²);
  controllers at ``POLICY_DT`` with robust tracking (Eq. 10–12);
* **contacts**: both soles (:class:`wbc.contacts.SurfaceContact`, the sole boxes) hard from the start, the
  left heel a SurfaceContact of the heel patch (μ = ``HAND_MU``) switched on by
  :class:`robots.touch.TouchSwitch` when pybullet reports ≥ 2 N on ``l_hand`` (``support=False``: no hand
  contact, the ablation); the two-stage force step with the headroom force objective;
* **limits**: the robot's, and (``polygon=True``) :class:`wbc.support.SupportPolygonLimits` (1 cm margin)
  over the active contacts.

Figures of a run (:class:`Outcome`): completed / why not, the hands' final errors to their targets (cm), the
touch time, the smallest CoM margin in the support polygon of the *active* contacts (cm), the largest heel
normal force (N), whether it fell: the root dropped ``FALL_DROP`` or tilted ``FALL_TILT``, or the controller
stopped because no contact forces could support the motion (the CoM outside the support: the robot tips).  Timing on the development machine
(2-core Xeon @ 2.0 GHz): ≈ 20 s of demonstrations (5 + 5), 45 s of controller tables, 25–35 s per 4.5 s run.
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
#: basis functions of the hand ProMPs over HORIZON (icub-contacts' 20 per 2 s), and of the joint prior
N_BASIS = round(20 * HORIZON / base.DURATION)
JOINT_N_BASIS = 15
#: s: the ProMP controllers' grid (looked up at the nearest step by the 1 kHz loop)
POLICY_DT = 0.005
SHRINKAGE = 0.5
#: N: the heel's touch switch
TOUCH_ON = 2.0
#: a fall: the root this far below its start (m), or its z axis this far from vertical (rad)
FALL_DROP = 0.10
FALL_TILT = 0.5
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


def learn(fixed: RobotModel, free: RobotModel, contact: str, obj: str, n: int, rng: np.random.Generator,
          record_dt: float = 0.01, ik_dt: float = 0.002) -> Learned:
    """Demonstrate both tasks (``n`` each, module docstring), fit the ProMPs, build their controllers."""
    from comparisons.experiments.common import fit_promp, policy

    dl = bd.task_demos(fixed, "left", contact, n, rng, record_dt, ik_dt, horizon=HORIZON)
    dr = bd.task_demos(fixed, "right", obj, n, rng, record_dt, ik_dt, frame=sc.GRASP_FRAME, palm_down=True,
                       start=sc.RIGHT_DELAY, horizon=HORIZON)
    pl = fit_promp(dl.times, _pose_rows(dl), N_BASIS, SHRINKAGE)
    pr = fit_promp(dr.times, _pose_rows(dr), N_BASIS, SHRINKAGE)
    pj = fit_promp(dl.times + dr.times, dl.channels["q"] + dr.channels["q"], JOINT_N_BASIS, SHRINKAGE)
    feet = convex_hull(support_points(sole_contacts(), free, sc.free_posture(sc.home(fixed))))
    margins = {d.meta["side"]: [100 * min(polygon_margin(feet, c) for c in cs) for cs in d.channels["com"]]
               for d in (dl, dr)}
    return Learned(policy(pl, POLICY_DT, True), policy(pr, POLICY_DT, True), policy(pj, POLICY_DT, True),
                   {"left": np.array(dl.meta["target_world"]), "right": np.array(dr.meta["target_world"])}, margins)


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

    def summary(self) -> dict[str, Any]:
        return {k: v for k, v in self.__dict__.items() if k != "com_track"}


def reproduce(fixed: RobotModel, free: RobotModel, learned: Learned, prior: str = "joint", support: bool = True,
              polygon: bool = True, solver: str = "bayes", duration: float = HORIZON) -> Outcome:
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
    limits: Any = ["robot", SupportPolygonLimits(contacts, margin=SUPPORT_MARGIN)] if polygon else "robot"
    tasks = [ProMPTask(pose(bd.HEEL), learned.left, name="left"), ProMPTask(pose(sc.GRASP_FRAME), learned.right,
                                                                            name="right")]
    ctl = WholeBodyController(free, prior_task, tasks, solver, contacts=contacts, force_objective="torques",
                              limits=limits)

    class Watch(Observer):
        def __init__(self) -> None:
            self.margin, self.force, self.com = np.inf, 0.0, []

        def step(self, k: int, step: Any, q: np.ndarray, qd: np.ndarray) -> None:
            c = free.com_position(q)
            poly = convex_hull(support_points(contacts, free, q))
            self.margin = min(self.margin, polygon_margin(poly, c))
            self.force = max(self.force, float(step.normal_forces.get("left_heel", 0.0)))
            if k % 10 == 0:
                self.com.append(c[:2])

    watch = Watch()
    with blas_threads(1), robots.BulletPlant(free, dt=1e-3, floor=Floor(friction=sc.SOLE_MU)) as plant:
        q0 = plant.place_on_floor(q_home, clearance=0.0)
        centre, size, top = sc.table_in_world()
        plant.add_table(centre, size, top, friction=sc.HAND_MU)
        observers: list[Any] = [watch]
        switch = None
        if support:
            switch = TouchSwitch(plant, hand, link="l_hand", on_force=TOUCH_ON, allow_off=False)
            observers.append(switch)
        out = run(ctl, plant, q0, None, duration, observers=observers, on_violation="record")
        q = plant.q.copy()
    drop = float(q0[2] - q[2])
    z = free.frame_rotation(q, "hip")[:, 2]  # root_link
    fell = (drop > FALL_DROP or float(np.arccos(np.clip(z[2], -1.0, 1.0))) > FALL_TILT
            or "UnsupportedMotionError" in out.reason)
    return Outcome(bool(out.ok and not fell), out.reason, float(out.t_end),
                   100 * float(np.linalg.norm(free.frame_position(q, bd.HEEL) - learned.targets["left"])),
                   100 * float(np.linalg.norm(free.frame_position(q, sc.GRASP_FRAME) - learned.targets["right"])),
                   None if switch is None or not switch.events else float(switch.events[0][0]),
                   100 * float(watch.margin), watch.force, fell, np.array(watch.com))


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
    a = ap.parse_args(argv)
    fixed = load_fixed()
    free = load_free(fixed)
    learned = learn(fixed, free, a.contact, a.object, a.demos, np.random.default_rng(a.seed))
    for side, m in learned.demo_com_margin_cm.items():
        print(f"{side} demonstrations: smallest CoM margin in the feet's polygon {min(m):.2f} … {max(m):.2f} cm")
    out = reproduce(fixed, free, learned, a.prior, not a.no_support, not a.no_polygon)
    for k, v in out.summary().items():
        print(f"{k}: {v:.3f}" if isinstance(v, float) else f"{k}: {v}")


if __name__ == "__main__":
    main()
