"""placo's DynamicsSolver through comparisons.placo_dynamics: its solution in our conventions satisfies the
Newton-Euler equation of OUR pinocchio model, its forces lie in its cone, and the QP written on our model
(placo_qp, solved by daqp) has the same solution — which pins down what placo minimises."""

import numpy as np
import pytest

pytest.importorskip("placo")
icub_models = pytest.importorskip("icub_models")
qpsolvers = pytest.importorskip("qpsolvers")

import robots
from comparisons.placo_dynamics import (
    FRICTION_FACETS,
    TORQUE_COST,
    PlacoDynamics,
    check_contacts,
    contact_drift,
    contact_jacobian,
    placo_dynamics,
    placo_dynamics_us,
    placo_qp,
    split_solution,
)
from wbc.errors import (
    InfeasibleError,
    InputError,
    NonFiniteError,
    ShapeError,
    UnknownNameError,
)

SOLES = [{"kind": "planar", "frame": f, "length": 0.1, "width": 0.05, "mu": 0.5} for f in ("l_sole", "r_sole")]
HAND = {"kind": "point", "frame": "l_hand", "mu": 0.3}  # a table under the left hand, normal +z


@pytest.fixture(scope="module")
def icub():
    return robots.from_urdf(icub_models.get_model_file("iCubGazeboV2_7"), fixed_base=False)


@pytest.fixture(scope="module")
def standing(icub):
    """The neutral posture with the root raised so that both soles are flat (local z up) at z = 0."""
    q = icub.neutral()
    q[2] -= icub.frame_position(q, "l_sole")[2]
    for f in ("l_sole", "r_sole"):
        assert abs(icub.frame_position(q, f)[2]) < 1e-12
        assert icub.frame_rotation(q, f)[:, 2] @ [0, 0, 1] > 1 - 1e-12
    return q


def posture(q, weight=1.0):
    return {"kind": "posture", "target": q[7:], "kp": 100.0, "weight": weight}


def newton_euler_residual(robot, q, qd, contacts, res):
    """max |M q̈ + h − Sᵀτ − J_cᵀ f| with our model's M, h and LOCAL_WORLD_ALIGNED J_c."""
    cs = check_contacts(robot, contacts)
    M, h = robot.mass_matrix(q), robot.nonlinear_effects(q, qd)
    Jc = contact_jacobian(robot, q, cs)
    tau = np.concatenate([np.zeros(6), res.tau])
    return np.abs(M @ res.qdd + h - tau - Jc.T @ np.concatenate(res.forces)).max()


def cone_violation(robot, q, contacts, res):
    """Largest violation of placo's cone (f_n ≥ 0, |f_t| ≤ μ f_n per axis, CoP in the rectangle), N or N·m."""
    worst = 0.0
    for c, f in zip(check_contacts(robot, contacts), res.forces):
        R = robot.frame_rotation(q, c.frame) if c.kind == "planar" else c.R
        fl = R.T @ f[:3]
        g = [-fl[2], abs(fl[0]) - c.mu * fl[2], abs(fl[1]) - c.mu * fl[2]]
        if c.kind == "planar":
            ml = R.T @ f[3:]
            g += [abs(ml[1]) - c.length / 2 * fl[2], abs(ml[0]) - c.width / 2 * fl[2]]
        worst = max(worst, *g)
    return worst


def same_qp(robot, q, qd, contacts, tasks, **options):
    """placo's QP written on our model, solved by daqp: (q̈, forces, number of active inequality rows)."""
    p = placo_qp(robot, q, qd, contacts, tasks, **options)
    x = qpsolvers.solve_qp(p["P"], p["c"], p["G"], p["h"], p["A"], p["b"], solver="daqp")
    assert x is not None
    qdd, forces = split_solution(robot, contacts, x)
    active = int(np.sum(p["G"] @ x - p["h"] > -1e-9))
    return qdd, forces, active


def assert_same_as_placo(robot, q, qd, contacts, tasks, res, **options):
    qdd, forces, active = same_qp(robot, q, qd, contacts, tasks, **options)
    # measured: q̈ agrees to ≤ 5e-13 rad/s², forces to ≤ 1e-9 N, 9e-8 N in the static case whose stiff posture
    # (weight 1e3) leaves the forces to a 1e-6 smaller torque cost (placo: QR elimination + eiquadprog; here daqp)
    np.testing.assert_allclose(qdd, res.qdd, rtol=0, atol=1e-9)
    for a, b in zip(forces, res.forces):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-6)
    return active


def test_static_two_soles(icub, standing):
    q, qd = standing, np.zeros(icub.nv)
    # a stiff posture (weight 1e3 against placo's torque cost 1e-3) keeps q̈ ≈ 0: Σ f_z = m g to 2e-8 relative
    # (measured); with weight 1 placo trades 2e-5 of m g for smaller torques (the CoM then accelerates)
    tasks = [posture(q, weight=1e3)]
    res = placo_dynamics(icub, q, qd, SOLES, tasks)
    mg = icub.total_mass * 9.81
    fz = sum(f[2] for f in res.forces)
    assert abs(fz - mg) < 1e-6 * mg
    # exactly: Newton's law for the whole robot, Σ f = m (c̈ − g)
    cdd = icub.com_jacobian(q) @ res.qdd + icub.com_jdot_qd(q, qd)
    np.testing.assert_allclose(sum(f[:3] for f in res.forces), icub.total_mass * (cdd - icub.gravity), atol=1e-8)
    assert cone_violation(icub, q, SOLES, res) < 1e-9
    assert newton_euler_residual(icub, q, qd, SOLES, res) < 1e-8
    assert_same_as_placo(icub, q, qd, SOLES, tasks, res)


def test_static_with_a_hand_on_a_table(icub, standing):
    q, qd = standing, np.zeros(icub.nv)
    contacts = [*SOLES, HAND]
    tasks = [posture(q)]
    res = PlacoDynamics(icub, contacts, tasks).solve(q, qd)
    assert res.forces[2].shape == (3,)
    assert res.forces[2][2] > 0.1  # the hand carries some of the arm (0.59 N measured)
    assert cone_violation(icub, q, contacts, res) < 1e-9
    assert newton_euler_residual(icub, q, qd, contacts, res) < 1e-8
    Jc = contact_jacobian(icub, q, check_contacts(icub, contacts))
    assert np.abs(Jc @ res.qdd).max() < 1e-10  # at rest the drift is 0: no contact accelerates
    active = assert_same_as_placo(icub, q, qd, contacts, tasks, res)
    assert active >= 1  # the hand's friction (|f_x| = μ f_z) is on its bound


def test_hand_on_a_wall(icub, standing):
    """A point contact whose normal is not +z (R_world_surface): the same QP, the same cone."""
    q, qd = standing, np.zeros(icub.nv)
    contacts = [*SOLES, {"kind": "point", "frame": "l_hand", "mu": 0.5, "normal": (0.0, 1.0, 0.0)}]
    tasks = [posture(q), {"kind": "position", "frame": "r_hand", "target": icub.frame_position(q, "r_hand") + 0.03,
                          "kp": 50.0, "weight": 1.0}]
    res = PlacoDynamics(icub, contacts, tasks).solve(q, qd)
    assert cone_violation(icub, q, contacts, res) < 1e-9
    assert newton_euler_residual(icub, q, qd, contacts, res) < 1e-8
    assert_same_as_placo(icub, q, qd, contacts, tasks, res)


def contact_consistent_velocity(robot, q, contacts, rng):
    """A random q̇ (base and joints) under which no contact frame moves: projected on the null space of J_c."""
    Jc = contact_jacobian(robot, q, check_contacts(robot, contacts))
    v = rng.standard_normal(robot.nv) * 0.5
    return v - np.linalg.pinv(Jc) @ (Jc @ v)


@pytest.mark.parametrize("with_hand", [False, True])
def test_dynamic_com_task(icub, standing, with_hand):
    rng = np.random.default_rng(3)
    q = standing.copy()
    contacts = [*SOLES, HAND] if with_hand else SOLES
    qd = contact_consistent_velocity(icub, q, contacts, rng)
    cs = check_contacts(icub, contacts)
    assert np.abs(contact_jacobian(icub, q, cs) @ qd).max() < 1e-12
    assert np.abs(qd[:6]).max() > 0.05  # the base moves too: placo reads q̇'s base part as we do
    c0 = icub.com_position(q)
    tasks = [{"kind": "com", "target": c0 + [0.02, -0.01, -0.01], "velocity": [0.05, 0.0, 0.0], "kp": 100.0,
              "weight": 10.0},
             {"kind": "orientation", "frame": "chest", "target": icub.frame_rotation(q, "chest"), "kp": 50.0},
             posture(q, weight=0.1)]
    res = PlacoDynamics(icub, contacts, tasks).solve(q, qd)
    assert newton_euler_residual(icub, q, qd, contacts, res) < 1e-8
    # the contacts do not accelerate, with OUR J_c and J̇q̇ (classical drift)
    acc = contact_jacobian(icub, q, cs) @ res.qdd + contact_drift(icub, q, qd, cs)
    assert np.abs(acc).max() < 1e-8
    assert np.abs(contact_drift(icub, q, qd, cs)).max() > 1e-3  # ... and that drift is not zero
    assert cone_violation(icub, q, contacts, res) < 1e-9
    cdd = icub.com_jacobian(q) @ res.qdd + icub.com_jdot_qd(q, qd)
    np.testing.assert_allclose(sum(f[:3] for f in res.forces), icub.total_mass * (cdd - icub.gravity), atol=1e-8)
    assert_same_as_placo(icub, q, qd, contacts, tasks, res)


@pytest.mark.parametrize("shift", [(0.05, 0.0, 0.0), (0.0, 0.05, 0.0)])
def test_active_cop_and_friction_limits(icub, standing, shift):
    """A CoM task pulling hard: CoP limits (forward) or a lifted foot (sideways) are active, and the QP on our
    model still finds placo's solution: the inequality rows are placo's."""
    q, qd = standing, np.zeros(icub.nv)
    tasks = [{"kind": "com", "target": icub.com_position(q) + shift, "kp": 400.0, "weight": 10.0}, posture(q)]
    res = PlacoDynamics(icub, SOLES, tasks).solve(q, qd)
    assert cone_violation(icub, q, SOLES, res) < 1e-9
    active = assert_same_as_placo(icub, q, qd, SOLES, tasks, res)
    assert active >= 2  # measured: 2 (forward: both |m_y| = length/2 f_z), 10 (sideways: r_sole unloaded)


def test_torque_limits(icub, standing):
    """placo's torque limits are set to our model's: with the ankles' effort limits halved below what the free
    solution needs, they are active, respected, and the QP on our model (same limits) finds the same point."""
    q, qd = standing, np.zeros(icub.nv)
    tasks = [{"kind": "com", "target": icub.com_position(q) + [0.0, 0.0, -0.05], "kp": 4000.0, "weight": 10.0},
             posture(q)]
    free = PlacoDynamics(icub, SOLES, tasks).solve(q, qd)
    names = list(icub.actuated_joint_names)
    ankles = {j: {"effort": 0.5 * abs(free.tau[names.index(j)])} for j in ("l_ankle_pitch", "r_ankle_pitch")}
    assert min(v["effort"] for v in ankles.values()) > 0.1  # N·m: the free solution needs them (11.5 measured)
    weak = robots.from_urdf(icub_models.get_model_file("iCubGazeboV2_7"), fixed_base=False, limit_overrides=ankles)
    limited = PlacoDynamics(weak, SOLES, tasks, torque_limits=True).solve(q, qd)
    lim = weak.torque_limits[6:]
    assert np.all(np.abs(limited.tau) <= lim + 1e-9)
    for j, v in ankles.items():
        assert abs(limited.tau[names.index(j)]) == pytest.approx(v["effort"], rel=1e-9)  # on the bound
    assert newton_euler_residual(weak, q, qd, SOLES, limited) < 1e-8
    assert cone_violation(weak, q, SOLES, limited) < 1e-9
    assert_same_as_placo(weak, q, qd, SOLES, tasks, limited, torque_limits=True)


def test_alias_frames_and_scaled_inertia(icub, standing):
    """An alias frame of ours is placo's link; a robot built with inertia_scale is the same robot in placo (its
    mass matrix is checked at construction); an offset frame placo cannot have is refused by name."""
    path = icub_models.get_model_file("iCubGazeboV2_7")
    r = robots.from_urdf(path, fixed_base=False, inertia_scale=1.3,
                         frames={"left_hand": "l_hand", "tip": ("l_hand", (0.0, 0.0, 0.05))})
    q, qd = standing, np.zeros(r.nv)
    contacts = [*SOLES, {**HAND, "frame": "left_hand"}]
    res = PlacoDynamics(r, contacts, [posture(q, weight=1e3)]).solve(q, qd)
    assert newton_euler_residual(r, q, qd, contacts, res) < 1e-8
    fz = sum(f[2] for f in res.forces)
    assert abs(fz - 9.81 * r.total_mass) < 1e-6 * 9.81 * r.total_mass  # 1.3 × the iCub's 33.06 kg
    with pytest.raises(InputError, match="offset frame"):
        PlacoDynamics(r, SOLES, [{"kind": "position", "frame": "tip", "target": np.zeros(3), "kp": 1.0}])


def test_rank_deficient_hard_tasks_raise(icub, standing):
    """A hard posture on every joint on top of two planar contacts: 44 hard rows on 38 accelerations, which
    placo's QR elimination refuses — a named error, not a NaN."""
    q, qd = standing, np.zeros(icub.nv)
    with pytest.raises(InfeasibleError):
        PlacoDynamics(icub, SOLES, [{**posture(q), "hard": True}]).solve(q, qd)


def test_objective_data(icub, standing):
    pd = PlacoDynamics(icub, [*SOLES, HAND], [posture(standing)])
    obj = pd.objective
    assert obj["torque_cost"] == TORQUE_COST == pd.solver.torque_cost
    assert [c["friction_facets"] for c in obj["contacts"]] == [FRICTION_FACETS] * 3
    assert [c["inequality_rows"] for c in obj["contacts"]] == [9, 9, 5]
    assert obj["tasks"][0]["kd"] == pytest.approx(20.0)  # placo's default kd = 2 √kp
    assert len(obj["hard_equalities"]) == 4


def test_timing_helper(icub, standing):
    states = [(standing, np.zeros(icub.nv))] * 2
    us = placo_dynamics_us(icub, SOLES, [posture(standing)], states, repeat=1)
    assert np.isfinite(us) and us > 0


def test_bad_input(icub, standing):
    q, qd = standing, np.zeros(icub.nv)
    post = [posture(q)]
    with pytest.raises(UnknownNameError):
        PlacoDynamics(icub, [{"kind": "line", "frame": "l_sole", "mu": 0.5}], post)
    with pytest.raises(UnknownNameError):
        PlacoDynamics(icub, [{"kind": "point", "frame": "no_such_frame", "mu": 0.5}], post)
    with pytest.raises(InputError):
        PlacoDynamics(icub, [{"kind": "planar", "frame": "l_sole", "mu": 0.5, "length": 0.1}], post)  # no width
    with pytest.raises(InputError):
        PlacoDynamics(icub, [{"kind": "point", "frame": "l_hand", "mu": -1.0}], post)
    with pytest.raises(InputError):
        PlacoDynamics(icub, [{"kind": "point", "frame": "l_hand", "mu": 0.5, "normal": (0, 0, 0)}], post)
    with pytest.raises(InputError):
        PlacoDynamics(icub, [SOLES[0], SOLES[0]], post)
    with pytest.raises(UnknownNameError):
        PlacoDynamics(icub, SOLES, [{"kind": "joint", "target": q[7:], "kp": 1.0}])
    with pytest.raises(ShapeError):
        PlacoDynamics(icub, SOLES, [{"kind": "com", "target": [0.0, 0.0], "kp": 1.0}])
    with pytest.raises(InputError):
        PlacoDynamics(icub, SOLES, [{"kind": "orientation", "frame": "chest", "target": 2 * np.eye(3), "kp": 1.0}])
    with pytest.raises(UnknownNameError):
        PlacoDynamics(icub, SOLES, [{"kind": "posture", "target": {"no_joint": 0.0}, "kp": 1.0}])
    with pytest.raises(InputError):
        PlacoDynamics(icub, SOLES, [{"kind": "com", "target": [0.0, 0.0, 0.5]}])  # no kp
    pd = PlacoDynamics(icub, SOLES, post)
    bad = q.copy()
    bad[10] = np.nan
    with pytest.raises(NonFiniteError):
        pd.solve(bad, qd)
    with pytest.raises(ShapeError):
        pd.solve(q, qd[:-1])
    fixed = robots.from_urdf(icub_models.get_model_file("iCubGazeboV2_7"))
    with pytest.raises(InputError):
        PlacoDynamics(fixed, [], [{"kind": "posture", "target": np.zeros(fixed.nv), "kp": 1.0}])
