"""Our qp backend with contacts (the joint (q̈, f) formulation) against placo's DynamicsSolver, same problem.

placo 0.10.2 minimises ½ Σ w_t |A_t q̈ − b_t|² + ½ w_τ |τ_j|² + ½ ε |x|² over x = (q̈, f) with hard contacts, the
unactuated rows as an equality and its cones (docs/peers.md). Posed on our side: the posture as the prior with
covariance 1/w on the joints (placo has no posture on the base: ours there is 1/ε), tasks with covariance 1/w,
``torque_std`` = w_τ^(-1/2), ``force_std`` = ε^(-1/2). placo's planar contact bounds |f_x|, |f_y| ≤ μ f_z; ours
μ/√2 (inscribed): our μ is √2 times placo's, so that the friction rows coincide. The cases keep the rows that only
one of the two has (our yaw-friction rows) inactive; the cone and CoP rows are then the same problem.
Each case checks that placo's forces meet our rows too: then both solutions lie in both feasible sets (ours is
inside placo's), and the two are the optimum of one problem. Where placo's solution breaks one of our yaw rows it
is a different problem (a CoM pushed towards a sole's edge with the hand on the table: 0.57 N apart, measured),
and no such case is asserted here.

Tolerance: q̈ to 1e-5 rad/s² and forces to 1e-6 of the largest force. Measured: standing still 2.7e-10
rad/s², 1.5e-8 N; reaching while moving 3.4e-8 rad/s², 2.0e-7 N; leaning on the hand 1.5e-6 rad/s², 9.6e-6 N
(of 178 N). (Reaching at kp = 100 instead of 10, placo's forces break one of our yaw rows by 0.0145 N: another
problem, 6.8e-6 rad/s² and 0.014 N apart.) Our own three QP backends agree to 5e-8 N on such problems; the rest is placo's solver
(eiquadprog after eliminating the equalities, ε = 1e-8 on every unknown) against ours on a problem whose forces
are fixed by ε alone in some directions.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("placo")
icub_models = pytest.importorskip("icub_models")

import robots
from comparisons.placo_dynamics import TORQUE_COST, PlacoDynamics
from tasks import CoMPDTask, ExpertPDTask, PosturePrior
from wbc.contacts import PointContact, SurfaceContact
from wbc.controller import WholeBodyController

L, W, MU = 0.1, 0.05, 0.5
EPS = 1e-8  # placo's regularisation of every unknown


@pytest.fixture(scope="module")
def icub():
    return robots.from_urdf(icub_models.get_model_file("iCubGazeboV2_7"), fixed_base=False)


def standing(r) -> np.ndarray:
    q = r.neutral()
    lo, hi = r.position_limits
    q[7:] = np.clip(0.0, lo[6:] + 0.05, hi[6:] - 0.05)
    q[2] -= r.frame_position(q, "l_sole")[2]
    return q


def ours_and_placo(r, q, qd, hand_target=None, hand_contact=False, posture_w=1.0, task_w=1e3, kp=100.0,
                   com_target=None, com_kp=50.0):
    placo_contacts = [{"kind": "planar", "frame": f, "length": L, "width": W, "mu": MU} for f in ("l_sole", "r_sole")]
    contacts = [SurfaceContact(f, mu=math.sqrt(2) * MU, length=L, width=W) for f in ("l_sole", "r_sole")]
    if hand_contact:
        placo_contacts.append({"kind": "point", "frame": "l_hand", "mu": 0.3})
        contacts.append(PointContact("l_hand", mu=0.3 / math.cos(math.pi / 4)))
    placo_tasks = [{"kind": "posture", "target": q[7:], "kp": kp, "weight": posture_w}]
    tasks = []
    if hand_target is not None:
        placo_tasks.append({"kind": "position", "frame": "r_hand", "target": hand_target, "kp": kp, "weight": task_w})
        tasks.append(ExpertPDTask(r, "r_hand", hand_target, kp=kp, cov=1.0 / task_w, name="r_hand"))
    if com_target is not None:
        placo_tasks.append({"kind": "com", "target": com_target, "kp": com_kp, "weight": task_w})
        tasks.append(CoMPDTask(com_target, kp=com_kp, cov=1.0 / task_w))
    cov = np.diag(np.r_[np.full(6, 1.0 / EPS), np.full(r.nv - 6, 1.0 / posture_w)])
    ctl = WholeBodyController(r, PosturePrior(q, kp=kp, cov=cov), tasks, "qp", contacts=contacts, limits=None,
                              contact_formulation="joint", force_std=EPS ** -0.5, torque_std=TORQUE_COST ** -0.5)
    ours = ctl.step(q, qd, 0.0)
    theirs = PlacoDynamics(r, placo_contacts, placo_tasks).solve(q, qd)
    return ours, theirs


def _compare(ours, theirs):
    s = ours.contact_stack
    f_placo = np.concatenate([theirs.forces[theirs.frames.index(c.name)] for c in s.contacts])
    assert (s.C @ f_placo - s.d).max() <= 1e-9 * np.abs(f_placo).max(), "placo's forces leave our cone: another problem"
    dq = float(np.abs(ours.qdd - theirs.qdd).max())
    f_ours = ours.contact_forces
    df = max(float(np.abs(f_ours[name] - f).max()) for name, f in zip(theirs.frames, theirs.forces))
    scale_f = max(float(np.abs(f).max()) for f in theirs.forces)
    return dq, df, scale_f


def test_standing_still_same_accelerations_and_forces(icub):
    q = standing(icub)
    ours, theirs = ours_and_placo(icub, q, np.zeros(icub.nv))
    dq, df, sf = _compare(ours, theirs)
    assert dq < 1e-5 and df < 1e-6 * sf, (dq, df, sf)


def test_reaching_while_moving_same_accelerations_and_forces(icub):
    q = standing(icub)
    rng = np.random.default_rng(1)
    qd = np.zeros(icub.nv)
    qd[6:] = 0.2 * rng.normal(size=icub.nv - 6)
    J = np.vstack([icub.frame_jacobian(q, f) for f in ("l_sole", "r_sole")])
    qd -= np.linalg.pinv(J) @ (J @ qd)
    target = icub.frame_position(q, "r_hand") + [-0.05, 0.02, 0.03]
    ours, theirs = ours_and_placo(icub, q, qd, hand_target=target, kp=10.0)
    dq, df, sf = _compare(ours, theirs)
    assert dq < 1e-5 and df < 1e-6 * sf, (dq, df, sf)


def test_leaning_on_a_hand_same_accelerations_and_forces(icub):
    """The CoM asked down 5 cm (kp = 50) with the left hand on a table: the hand carries ~23 N."""
    q = standing(icub)
    ours, theirs = ours_and_placo(icub, q, np.zeros(icub.nv), hand_contact=True, kp=10.0,
                                  com_target=icub.com_position(q) + [0.0, 0.0, -0.05])
    assert ours.normal_forces["l_hand"] > 10.0
    dq, df, sf = _compare(ours, theirs)
    assert dq < 1e-5 and df < 1e-6 * sf, (dq, df, sf)
    assert set(ours.contact_forces) == {"l_sole", "r_sole", "l_hand"}
