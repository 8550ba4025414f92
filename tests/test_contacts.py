"""Contacts: the cones against what they stand for, and contact-consistent torques on a free-base iCub.

Physics that can fail: in static equilibrium the normal forces carry the weight (Σ f_n = m g), every force lies
in its cone, the unactuated rows of M q̈ + h − J_cᵀ f vanish, the torques stay within their limits, a motion
friction cannot carry is moved to the closest one it can (two stages) or refused by name.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.optimize as so
from scipy.spatial.transform import Rotation

import robots
from tasks import CoMPDTask, PosturePrior
from wbc.contact_forces import UnsupportedMotionError, stack_contacts, supporting_forces
from wbc.contacts import PointContact, SurfaceContact, friction_pyramid
from wbc.controller import WholeBodyController
from wbc.errors import ConfigError, InputError, UnknownNameError

SOLE = dict(length=0.12, width=0.05)


# ---------------------------------------------------------------------- the cones
def _corner_wrench_map(X: float, Y: float) -> np.ndarray:
    """(6, 12): the wrench about the centre of four corner forces (x, y, z each), local frame."""
    corners = [np.array([sx * X, sy * Y, 0.0]) for sx in (1, -1) for sy in (1, -1)]
    cols = []
    for p in corners:
        for e in np.eye(3):
            cols.append(np.r_[e, np.cross(p, e)])
    return np.array(cols).T


def _corner_pyramids(m: float) -> np.ndarray:
    P = np.zeros((20, 12))
    for i in range(4):
        for j, r in enumerate(([1, 0, -m], [-1, 0, -m], [0, 1, -m], [0, -1, -m], [0, 0, -1])):
            P[5 * i + j, 3 * i:3 * i + 3] = r
    return P


@pytest.mark.parametrize("seed", [0, 1])
def test_surface_cone_is_the_wrench_set_of_corner_forces_in_their_pyramids(seed):
    """Every sum of corner forces in the 4-facet pyramids meets the 17 rows (tight: some row reaches 0), and
    every wrench meeting the rows is such a sum (an LP finds the corner forces) — in a rotated frame too."""
    rng = np.random.default_rng(seed)
    L, W, mu = 0.2, 0.08, 0.7
    c = SurfaceContact("sole", mu=mu, length=L, width=W)
    R = Rotation.random(random_state=seed).as_matrix()
    C, d = c.force_rows(R)
    assert C.shape == (17, 6)
    B = np.zeros((6, 6))
    B[:3, :3] = B[3:, 3:] = R  # local wrench -> world
    Wmap = B @ _corner_wrench_map(L / 2, W / 2)
    m = mu / math.sqrt(2)
    worst = -np.inf
    for _ in range(500):
        fz = rng.uniform(0, 1, 4)
        ft = rng.uniform(-1, 1, (4, 2)) * m * fz[:, None]
        w = Wmap @ np.c_[ft, fz].ravel()
        worst = max(worst, float((C @ w - d).max()))
    assert worst <= 1e-12
    # vertices of the corner pyramids reach the boundary
    fs = np.zeros(12)
    fs[[0, 2]] = (m, 1.0)
    assert abs(float((C @ (Wmap @ fs) - d).max())) < 1e-12
    P = _corner_pyramids(m)
    tested = 0
    for _ in range(4000):
        wl = rng.normal(size=6) * [1, 1, 1, 0.05, 0.05, 0.05]
        wl[2] = abs(wl[2]) + 0.2
        w = B @ wl
        if (C @ w - d).max() > 0:
            continue
        tested += 1
        res = so.linprog(np.zeros(12), A_ub=P, b_ub=np.zeros(20), A_eq=Wmap, b_eq=w, bounds=[(None, None)] * 12)
        assert res.status == 0, (wl, C @ w - d)
    assert tested >= 30
    # and a wrench just outside a row has no corner forces
    fs[[0, 2]] = (m * 1.01, 1.0)
    res = so.linprog(np.zeros(12), A_ub=P, b_ub=np.zeros(20), A_eq=Wmap, b_eq=Wmap @ fs, bounds=[(None, None)] * 12)
    assert res.status == 2


@pytest.mark.parametrize("facets", [3, 4, 8])
def test_point_pyramid_is_inscribed_in_the_coulomb_cone(facets):
    mu = 0.6
    P = friction_pyramid(mu, facets)
    rng = np.random.default_rng(facets)
    inside = 0
    for _ in range(3000):
        f = rng.normal(size=3)
        f[2] = abs(f[2])
        if (P @ f).max() <= 0:
            inside += 1
            assert math.hypot(f[0], f[1]) <= mu * f[2] * (1 + 1e-12)
    assert inside > 50
    # the pyramid's edges touch the cone: θ = π/k is a vertex direction at |f_t| = μ f_n
    th = math.pi / facets
    v = np.array([mu * math.cos(th), mu * math.sin(th), 1.0])
    assert abs((P @ v)[:facets]).min() < 1e-12 and (P @ v).max() <= 1e-12


def test_point_contact_normal_need_not_be_vertical():
    n = np.array([0.0, 1.0, 1.0]) / math.sqrt(2)
    c = PointContact("hand", mu=0.5, normal=n, f_min=2.0)
    C, d = c.force_rows(np.eye(3))
    assert (C @ (10 * n) - d).max() < 0  # a push along the normal is admissible
    assert (C @ (-10 * n) - d).max() > 0  # a pull is not
    assert (C @ (1.0 * n) - d).max() > 0  # below f_min
    assert c.normal_force(3 * n, np.eye(3)) == pytest.approx(3.0)


@pytest.mark.parametrize("kw, match", [
    (dict(mu=0.0, **SOLE), "mu must"), (dict(mu=float("nan"), **SOLE), "mu must"),
    (dict(mu=0.5, f_min=-1.0, **SOLE), "f_min"), (dict(mu=0.5), "length"),
    (dict(mu=0.5, length=0.0, width=0.05), "length"), (dict(mu=0.5, length=0.1, width=-1), "width"),
    (dict(mu=0.5, length=0.1, width=0.05, cov=np.ones((3, 3))), "cov"),
    (dict(mu=0.5, length=0.1, width=0.05, cov=-np.eye(6)), "positive semi-definite"),
])
def test_bad_surface_contacts_are_refused_by_name(kw, match):
    with pytest.raises(InputError, match=match):
        SurfaceContact("sole", **kw)


def test_bad_point_contacts_are_refused_by_name():
    with pytest.raises(InputError, match="facets"):
        PointContact("hand", mu=0.5, facets=2)
    with pytest.raises(InputError, match="normal"):
        PointContact("hand", mu=0.5, normal=(0, 0, 0))


# ---------------------------------------------------------------------- on the free-base iCub
@pytest.fixture(scope="module")
def icub():
    import icub_models

    return robots.from_urdf(icub_models.get_model_file("iCubGazeboV2_7"), fixed_base=False,
                            frames={"left_foot": "l_sole", "right_foot": "r_sole", "left_hand": "l_hand"})


def standing(r) -> np.ndarray:
    """The joints at 0 (inside their limits), soles flat on z = 0."""
    q = r.neutral()
    lo, hi = r.position_limits
    q[7:] = np.clip(0.0, lo[6:] + 0.05, hi[6:] - 0.05)
    q[2] -= r.frame_position(q, "left_foot")[2]
    return q


def feet(**kw):
    return [SurfaceContact("left_foot", mu=0.8, **SOLE, **kw), SurfaceContact("right_foot", mu=0.8, **SOLE, **kw)]


CASES = [("bayes", "two_stage"), ("damped", "two_stage"), ("qp", "two_stage"), ("strict", "two_stage"),
         ("hqp", "two_stage"), ("qp", "joint"), ("hqp", "joint")]


@pytest.mark.parametrize("solver, form", CASES)
def test_static_equilibrium_the_soles_carry_the_weight(icub, solver, form):
    q = standing(icub)
    contacts = feet()
    ctl = WholeBodyController(icub, PosturePrior(q, kp=10.0), [CoMPDTask(icub.com_position(q), kp=50.0)], solver,
                              contacts=contacts, contact_formulation=form, dt=1e-3, force_std=1e4)
    st = ctl.step(q, np.zeros(icub.nv), 0.0)
    mg = icub.total_mass * 9.81
    fz = sum(st.normal_forces.values())
    # two stages: q̈ = 0 exactly, so the forces carry m g to rounding; one QP: the force prior (σ_f = 1e4 N)
    # trades a q̈ of ~1e-7 rad/s² for smaller forces, and hqp stops at its tolerances
    tol = 1e-9 if form == "two_stage" else 1e-6
    assert fz == pytest.approx(mg, rel=tol)
    s = st.contact_stack
    assert (s.C @ st.forces - s.d).max() <= 1e-9 * mg
    assert np.abs(st.u[:6]).max() <= 1e-6 * mg  # Newton-Euler: no force on the unactuated base
    assert set(st.contact_forces) == {"left_foot", "right_foot"}
    assert (np.abs(st.u[6:]) <= icub.torque_limits[6:] * (1 + 1e-9)).all()


def test_two_stage_forces_realise_the_commanded_motion(icub):
    """Moving (q̇ ≠ 0, a CoM target off centre): M q̈ + h − J_cᵀ f has zero base rows, the soles do not
    accelerate (J_c q̈ + J̇_c q̇ = 0), and the forces are the least-norm ones (a QP over f alone agrees)."""
    q = standing(icub)
    rng = np.random.default_rng(3)
    qd = np.zeros(icub.nv)
    qd[6:] = 0.1 * rng.normal(size=icub.nv - 6)
    J = np.vstack([icub.frame_jacobian(q, f) for f in ("left_foot", "right_foot")])
    qd -= np.linalg.pinv(J) @ (J @ qd)  # feet at rest
    target = icub.com_position(q) + [0.01, 0.005, -0.01]
    ctl = WholeBodyController(icub, PosturePrior(q, kp=10.0), [CoMPDTask(target, kp=50.0)], "bayes",
                              contacts=feet(), dt=1e-3)
    st = ctl.step(q, qd, 0.0)
    M, h = icub.mass_matrix(q), icub.nonlinear_effects(q, qd)
    drift = np.concatenate([icub.frame_jdot_qd(q, qd, f) for f in ("left_foot", "right_foot")])
    assert np.abs(J @ st.qdd + drift).max() < 1e-8
    tau = M @ st.qdd + h - J.T @ st.forces
    np.testing.assert_allclose(tau, st.u, atol=1e-9)
    assert np.abs(tau[:6]).max() < 1e-7 * icub.total_mass * 9.81
    # the least forces: min |f|² s.t. the base rows, the cones and the torque rows, solved here by another QP
    # solver (quadprog) on the rows written out from the model (the unconstrained least-norm f leaves the cones
    # here, by 0.75 N: the cones are active, the check is not the pseudo-inverse's)
    import qpsolvers

    s = st.contact_stack
    Jb = J[:, :6].T
    f_ln = np.linalg.lstsq(Jb, M[:6] @ st.qdd + h[:6], rcond=None)[0]
    assert (s.C @ f_ln - s.d).max() > 0.1
    tau0 = (M @ st.qdd + h)[6:]
    Jj = J[:, 6:].T
    tmax = icub.torque_limits[6:]
    G = np.vstack([s.C, -Jj, Jj])
    hv = np.concatenate([s.d, tmax - tau0, tmax + tau0])
    f_ref = qpsolvers.solve_qp(np.eye(s.nf), np.zeros(s.nf), G, hv, Jb, M[:6] @ st.qdd + h[:6], solver="quadprog")
    np.testing.assert_allclose(st.forces, f_ref, atol=1e-6 * icub.total_mass * 9.81)


def test_a_motion_friction_cannot_carry_moves_to_the_closest_supported_one(icub):
    """A CoM acceleration of 5 m/s² forward needs |F_x| = m·5 > μ' F_z: stage (a)'s second QP gives the
    supported q̈ closest under the Gaussian, and some sole then sits on its friction facet."""
    q = standing(icub)
    mu = 0.3
    contacts = [SurfaceContact("left_foot", mu=mu, **SOLE), SurfaceContact("right_foot", mu=mu, **SOLE)]
    com = CoMPDTask(icub.com_position(q) + [0.1, 0.0, 0.0], kp=50.0)  # 5 m/s² asked
    ctl = WholeBodyController(icub, PosturePrior(q, kp=10.0), [com], "bayes", contacts=contacts, dt=1e-3)
    st = ctl.step(q, np.zeros(icub.nv), 0.0)
    assert st.result.info["support_moved"] > 0
    s = st.contact_stack
    assert (s.C @ st.forces - s.d).max() <= 1e-7 * icub.total_mass
    Fx = sum(f[0] for f in st.contact_forces.values())
    Fz = sum(f[2] for f in st.contact_forces.values())
    assert abs(Fx) == pytest.approx(mu / math.sqrt(2) * Fz, rel=1e-6)  # friction saturated, no more
    assert np.abs(st.u[:6]).max() < 1e-6 * icub.total_mass * 9.81


@pytest.mark.parametrize("form, solver", [("two_stage", "bayes"), ("joint", "qp")])
def test_an_unsupportable_motion_is_refused_by_name(icub, form, solver):
    """The CoM asked, as a hard task, to accelerate sideways at 5 m/s² on soles with μ = 0.1."""
    q = standing(icub)
    contacts = [SurfaceContact("left_foot", mu=0.1, **SOLE), SurfaceContact("right_foot", mu=0.1, **SOLE)]
    com = CoMPDTask(icub.com_position(q) + [0.0, 0.1, 0.0], kp=50.0, cov=0.0)
    ctl = WholeBodyController(icub, PosturePrior(q, kp=10.0), [com], solver, contacts=contacts,
                              contact_formulation=form, dt=1e-3)
    with pytest.raises(UnsupportedMotionError, match="left_foot, right_foot"):
        ctl.step(q, np.zeros(icub.nv), 0.0)


def test_contacts_switch_on_and_off_between_steps(icub):
    q = standing(icub)
    contacts = feet()
    ctl = WholeBodyController(icub, PosturePrior(q, kp=10.0), [], "bayes", contacts=contacts, dt=1e-3)
    assert len(ctl.step(q, np.zeros(icub.nv), 0.0).constraints) == 2
    contacts[1].active = False
    st = ctl.step(q, np.zeros(icub.nv), 0.0)
    assert list(st.contact_forces) == ["left_foot"] and len(st.constraints) == 1
    contacts[1].active = True
    assert set(ctl.step(q, np.zeros(icub.nv), 0.0).contact_forces) == {"left_foot", "right_foot"}


def test_without_contacts_a_free_base_falls_freely(icub):
    """No contact: the base rows M_b q̈ + h_b = 0 hold (nothing pushes), the CoM falls at g."""
    q = standing(icub)
    ctl = WholeBodyController(icub, PosturePrior(q, kp=10.0), [], "bayes", dt=1e-3)
    st = ctl.step(q, np.zeros(icub.nv), 0.0)
    assert st.contact_forces == {} and np.abs(st.u[:6]).max() < 1e-6
    com_acc = icub.com_jacobian(q) @ st.qdd + icub.com_jdot_qd(q, np.zeros(icub.nv))
    np.testing.assert_allclose(com_acc, icub.gravity, atol=1e-6)


def test_supporting_forces_without_contacts_on_a_fixed_base_are_empty():
    arm = robots.load("kuka_iiwa")
    q = np.zeros(arm.nv)
    s = stack_contacts([], arm, q, q, None)
    M, h = arm.mass_matrix(q), arm.nonlinear_effects(q, q)
    assert supporting_forces(q, M, h, s).shape == (0,)


def test_controller_contact_configuration_errors(icub):
    q = standing(icub)
    prior = PosturePrior(q)
    with pytest.raises(ConfigError, match="contact_formulation"):
        WholeBodyController(icub, prior, [], "bayes", contacts=feet(), contact_formulation="one")
    with pytest.raises(ConfigError, match="qp, hqp"):
        WholeBodyController(icub, prior, [], "bayes", contacts=feet(), contact_formulation="joint")
    with pytest.raises(ConfigError, match="unique"):
        WholeBodyController(icub, prior, [], "bayes", contacts=[feet()[0], feet()[0]])
    with pytest.raises(ConfigError, match="Contact objects"):
        WholeBodyController(icub, prior, [], "bayes", contacts=["left_foot"])
    with pytest.raises(ConfigError, match="force_std"):
        WholeBodyController(icub, prior, [], "qp", contacts=feet(), contact_formulation="joint", force_std=0)
    with pytest.raises(UnknownNameError, match="nowhere"):  # at construction, not at the first step
        WholeBodyController(icub, prior, [], "bayes", contacts=[SurfaceContact("nowhere", mu=1, **SOLE)], dt=1e-3)


def test_the_joint_qp_tends_to_the_two_stage_one_as_the_force_prior_widens(icub):
    """Formulation (b) with qp is Eq. 13 over (q̈, f) plus |f|²/σ_f²: with no inequality active its q̈ differs
    from formulation (a)'s (qp, then the least forces) by O(1/σ_f²) — ×100 closer per decade of σ_f."""
    from wbc import make_solver

    q = standing(icub)
    rng = np.random.default_rng(0)
    qd = np.zeros(icub.nv)
    qd[6:] = 0.2 * rng.normal(size=icub.nv - 6)
    J = np.vstack([icub.frame_jacobian(q, f) for f in ("left_foot", "right_foot")])
    qd -= np.linalg.pinv(J) @ (J @ qd)
    tasks = [CoMPDTask(icub.com_position(q) + [0.01, 0.0, 0.0], kp=50.0)]

    def qdd(solver, form, force_std=1e3):
        ctl = WholeBodyController(icub, PosturePrior(q, kp=10.0), tasks, solver, contacts=feet(), limits=None,
                                  contact_formulation=form, force_std=force_std, dt=1e-3)
        return ctl.step(q, qd, 0.0).qdd

    ref = qdd("qp", "two_stage")
    np.testing.assert_allclose(qdd(make_solver("bayes", covariance="posterior"), "two_stage"), ref, atol=1e-10)
    e3 = np.abs(qdd("qp", "joint", 1e3) - ref).max()
    e4 = np.abs(qdd("qp", "joint", 1e4) - ref).max()
    assert 1e-9 < e4 < e3 < 1e-3
    assert 80 < e3 / e4 < 125, (e3, e4)


# ---------------------------------------------------------------------- review: torque limits, no active contact
@pytest.mark.parametrize("solver", ["bayes", "qp"])
def test_torque_limits_hold_when_no_contact_is_active(solver):
    """The controller takes the torque rows out of the limits once it has contacts (they are enforced in the force
    stage, with the forces). With every contact inactive the force stage must still enforce them: the iiwa asked a
    torque ~19× its effort limit gets ≤ τ_max with an inactive contact, as without contacts."""
    from tasks import ExpertPDTask

    arm = robots.load("kuka_iiwa")
    q0 = np.array([0.0, 0.6, 0.0, -1.2, 0.0, 0.9, 0.0])
    task = ExpertPDTask(arm, "ee", arm.frame_position(q0, "ee") + [0.5, 0.5, 0.5], kp=5000.0, cov=1e-6)
    u = {}
    for contacts in ((), [PointContact("ee", mu=0.8, active=False)]):
        ctl = WholeBodyController(arm, PosturePrior(q0, kp=5.0), [task], solver, contacts=contacts, dt=1e-3)
        st = ctl.step(q0, np.zeros(arm.nv), 0.0)
        u[len(contacts)] = st.u
        assert (np.abs(st.u) <= arm.torque_limits * (1 + 1e-6)).all(), np.abs(st.u).max()
    assert np.abs(u[0]).max() == pytest.approx(arm.torque_limits.max(), rel=1e-6)  # the limit is active


def test_supporting_forces_without_contacts_check_the_torque_limits():
    """No contact, fixed base: no forces to find, but a q̈ whose torque M q̈ + h is past τ_max is not realised."""
    arm = robots.load("kuka_iiwa")
    q = np.zeros(arm.nv)
    M, h = arm.mass_matrix(q), arm.nonlinear_effects(q, q)
    s = stack_contacts([], arm, q, q, arm.torque_limits)
    assert supporting_forces(np.zeros(arm.nv), M, h, s).shape == (0,)
    big = np.linalg.solve(M, 2 * arm.torque_limits)
    assert supporting_forces(big, M, h, s) is None


# ---------------------------------------------------------------------- review: redundant hard contacts
@pytest.fixture(scope="module")
def icub_corners():
    """The free-base iCub with a frame at each corner of each sole (SOLE's rectangle about l_sole / r_sole)."""
    import icub_models

    X, Y = SOLE["length"] / 2, SOLE["width"] / 2
    frames = {f"{side}_{i}": (f"{side[0]}_sole", (sx * X, sy * Y, 0.0))
              for side in ("left", "right") for i, (sx, sy) in enumerate(((1, 1), (-1, 1), (-1, -1), (1, -1)))}
    return robots.from_urdf(icub_models.get_model_file("iCubGazeboV2_7"), fixed_base=False,
                            frames={"left_foot": "l_sole", **frames})


@pytest.mark.parametrize("solver, form", [("bayes", "two_stage"), ("qp", "joint"), ("hqp", "joint")])
def test_soles_as_four_corner_points_carry_the_weight(icub_corners, solver, form):
    """Each sole as four point contacts at its corners (a common model): 24 contact rows of which 12 are
    independent. The hard rows are consistent, so the step must succeed in both formulations (the joint one had
    refused it: a redundant hard task is flagged ill-conditioned although its residual is ~1e-12), and the
    corners carry m g."""
    r = icub_corners
    q = standing(r)
    corners = [PointContact(f"{side}_{i}", mu=0.8) for side in ("left", "right") for i in range(4)]
    ctl = WholeBodyController(r, PosturePrior(q, kp=10.0), [CoMPDTask(r.com_position(q), kp=50.0)], solver,
                              contacts=corners, contact_formulation=form, dt=1e-3, force_std=1e4)
    st = ctl.step(q, np.zeros(r.nv), 0.0)
    mg = r.total_mass * 9.81
    assert sum(st.normal_forces.values()) == pytest.approx(mg, rel=1e-6)
    assert np.abs(st.u[:6]).max() <= 1e-6 * mg
    s = st.contact_stack
    assert (s.C @ st.forces - s.d).max() <= 1e-9 * mg


def test_sampling_with_the_joint_formulation_is_refused(icub):
    """The joint (q̈, f) step returns the QP's optimum and never drew a sample: sample=True was silently the mean."""
    q = standing(icub)
    with pytest.raises(ConfigError, match="sample"):
        WholeBodyController(icub, PosturePrior(q), [], "qp", contacts=feet(), contact_formulation="joint",
                            sample=True, rng=0)
    # two stages sample (the force stage then runs at the sample)
    ctl = WholeBodyController(icub, PosturePrior(q), [], "qp", contacts=feet(), sample=True, rng=0, dt=1e-3)
    a, b = (ctl.step(q, np.zeros(icub.nv), 0.0).qdd for _ in range(2))
    assert np.abs(a - b).max() > 0


def test_a_recorded_run_survives_a_contact_switching_on():
    """A contact that goes on mid-run adds its constraint and diagnostics to the steps; the recorder wants the same
    channels at every step (it raised 'channels differ from the first step'): an inactive contact's channels hold
    NaN."""
    from tasks import ExpertPDTask
    from wbc.loop import Observer, run
    from wbc.recorder import Recorder

    arm = robots.load("kuka_iiwa")
    q0 = np.array([0.0, 0.6, 0.0, -1.2, 0.0, 0.9, 0.0])
    tool = PointContact("ee", mu=0.8, active=False)

    class Switch(Observer):
        def state(self, k, t, q, qd):
            if k == 5:
                tool.active = True

    task = ExpertPDTask(arm, "ee", arm.frame_position(q0, "ee"), kp=30.0, cov=1e-3)
    ctl = WholeBodyController(arm, PosturePrior(q0, kp=5.0), [task], "bayes", contacts=[tool])
    rec = Recorder()
    with robots.KinematicPlant(arm, dt=1e-3) as plant:
        out = run(ctl, plant, q0, None, 0.01, sink=rec, observers=[Switch()])
    assert out.ok, out.reason
    cond = rec["cond/ee"]
    assert cond.shape == (10,) and np.isnan(cond[:5]).all() and np.isfinite(cond[5:]).all()
    assert np.isnan(rec["task_cov/ee"][:5]).all() and (rec["task_cov/ee"][5:] == 0).all()  # hard once on
    assert np.isfinite(rec["cond/ee_expert"]).all()


def test_a_nested_limit_set_hands_its_torque_rows_to_the_force_stage(icub):
    """limits=[LimitSet([JointLimits()])] is the same limit as limits=[JointLimits()]: the torque rows leave the
    backend's limits (they ignore the forces) and the force stage enforces them with the forces."""
    from wbc.joint_limits import JointLimits
    from wbc.limit_set import LimitSet

    q = standing(icub)
    qd = np.zeros(icub.nv)
    steps = []
    for limits in ([JointLimits()], [LimitSet([JointLimits()])]):
        ctl = WholeBodyController(icub, PosturePrior(q, kp=10.0), [CoMPDTask(icub.com_position(q), kp=50.0)], "bayes",
                                  contacts=feet(), limits=limits, dt=1e-3)
        assert ctl.limits.limits(icub, q, qd).G is None
        st = ctl.step(q, qd, 0.0)
        assert st.contact_stack.tau_max is not None
        steps.append(st)
    np.testing.assert_array_equal(steps[0].qdd, steps[1].qdd)
    np.testing.assert_array_equal(steps[0].forces, steps[1].forces)


def test_the_joint_formulation_widens_the_bounds_as_the_two_stage_one_does_without_contacts():
    """iiwa joint 0 at 9 rad/s, 0.01 rad before its stop (tests/test_controller.py's case), with a tool contact
    (not touching yet): the damper asks more than the efforts allow. Without contacts the torque rows win and the
    bounds give way; the joint (q̈, f) step raised InfeasibleError instead. Now the same rule: bounds widened,
    efforts within limits."""
    from tasks import ExpertPDTask

    iiwa = robots.load("kuka_iiwa")
    lo, hi = iiwa.position_limits
    q = np.array([0.0, 0.5, 0.0, -1.0, 0.0, 0.8, 0.0])
    q[0] = hi[0] - 0.01
    qd = np.zeros(7)
    qd[0] = 9.0
    reach = ExpertPDTask(iiwa, "ee", target=iiwa.frame_position(q, "ee"), kp=100.0, cov=1e-4, name="reach")
    ctl = WholeBodyController(iiwa, PosturePrior(q, kp=10.0, cov=1.0), [reach], "qp", dt=1e-3,
                              contacts=[PointContact("ee", mu=0.8, active=False)], contact_formulation="joint")
    st = ctl.step(q, qd, 0.0)
    assert st.result.info["bounds_widened"] > 0
    assert np.all(np.abs(st.u) <= iiwa.torque_limits * (1 + 1e-6))
    assert st.qdd[0] < -100.0  # braking
    ref = WholeBodyController(iiwa, PosturePrior(q, kp=10.0, cov=1.0), [reach], "qp", dt=1e-3).step(q, qd, 0.0)
    assert st.qdd[0] == pytest.approx(ref.qdd[0], rel=1e-3)  # as hard as without contacts


def test_the_torque_objective_keeps_the_most_headroom(icub):
    """force_objective="torques": the same rows as the least forces, the objective Σ (τ_j/τ_max,j)²; its torques
    are no worse by that measure than the least forces' (optimality), and it matches quadprog on the same QP."""
    import quadprog

    from wbc.contact_forces import FORCE_REGULARIZATION, headroom_weights

    q = standing(icub)
    tasks = [CoMPDTask(icub.com_position(q) + [0.01, 0.02, 0.0], kp=30.0)]
    steps = {}
    for obj in ("forces", "torques"):
        ctl = WholeBodyController(icub, PosturePrior(q, kp=10.0), tasks, "bayes", contacts=feet(), dt=1e-3,
                                  force_objective=obj)
        steps[obj] = ctl.step(q, np.zeros(icub.nv), 0.0)
    a, b = steps["forces"], steps["torques"]
    assert "support_moved" not in a.result.info and "support_moved" not in b.result.info
    np.testing.assert_allclose(a.qdd, b.qdd, atol=1e-12)  # the same motion, other forces
    assert np.abs(a.forces - b.forces).max() > 1.0  # N: the objective matters (two soles: 6 free directions)
    w = headroom_weights(icub.torque_limits, 6)
    cost = lambda st: float(np.sum((w * st.u[6:]) ** 2))  # noqa: E731
    assert cost(b) < cost(a)
    s = b.contact_stack
    assert (s.C @ b.forces - s.d).max() <= 1e-9 * icub.total_mass * 9.81
    # the same QP by quadprog: min ½ fᵀHf + cᵀf, equalities J_bᵀ f = g_b, cones, torque rows
    M, h = icub.mass_matrix(q), icub.nonlinear_effects(q, np.zeros(icub.nv))
    g = M @ b.qdd + h
    JW = s.J[:, 6:] * w
    H = JW @ JW.T + FORCE_REGULARIZATION * np.eye(s.nf)
    c = -JW @ (w * g[6:])
    tm = icub.torque_limits[6:]
    Jj = s.J[:, 6:]
    A = np.vstack([s.J[:, :6].T, -s.C, Jj.T, -Jj.T])   # quadprog: Aᵀ... as rows, ≥ b
    bq = np.concatenate([g[:6], -s.d, g[6:] - tm, -g[6:] - tm])
    f_ref = quadprog.solve_qp(H, -c, A.T, bq, meq=6)[0]
    np.testing.assert_allclose(b.forces, f_ref, atol=1e-6 * icub.total_mass * 9.81)


def test_force_objective_is_checked(icub):
    q = standing(icub)
    with pytest.raises(ConfigError, match="force_objective"):
        WholeBodyController(icub, PosturePrior(q), [], "bayes", contacts=feet(), force_objective="least")
    with pytest.raises(ConfigError, match="two-stage"):
        WholeBodyController(icub, PosturePrior(q), [], "qp", contacts=feet(), contact_formulation="joint",
                            force_objective="torques")
