"""The controller and the loop: tasks → solver → q̈ → torques (Eq. 14) in the plant."""

import numpy as np
import pytest

import robots
from tasks import ExpertPDTask, FunctionTask, PosturePrior
from wbc import make_solver
from wbc.controller import WholeBodyController
from wbc.errors import ConfigError
from wbc.loop import Observer, run
from wbc.recorder import Recorder
from wbc.solvers import Solver

#: every test here on both kernels of the cascade (tests/conftest.py)
pytestmark = pytest.mark.usefixtures("kernel")


@pytest.fixture(scope="module")
def planar7():
    return robots.load("planar7")


def q_start(robot):
    return np.full(robot.nv, 0.3)


def reaching_controller(robot, solver="bayes", target=(2.0, 3.0, 0.0), kp=25.0, **kw):
    prior = PosturePrior(q_start(robot), kp=1.0, kd=2.0, cov=10.0)
    ee = ExpertPDTask(robot, "ee", target=list(target)[:2], kp=kp, kd=2 * np.sqrt(kp), cov=1e-4, coords="xy")
    return WholeBodyController(robot, prior, [ee], solver, **kw), ee


@pytest.mark.parametrize("solver", ["bayes", "strict", "damped"])
def test_reaching_in_the_kinematic_plant(planar7, solver):
    ctrl, ee = reaching_controller(planar7, solver)
    plant = robots.KinematicPlant(planar7, dt=1e-3)
    rec = Recorder()
    out = run(ctrl, plant, q_start(planar7), None, 3.0, rec, mode="acceleration")
    assert out.ok, out.reason
    err = np.linalg.norm(ee.error(planar7, out.q, out.qd, out.t_end))
    assert err < 1e-3
    data = rec.arrays()
    assert data["q"].shape == (3000, 7) and "task_error/ee_expert" in data


def test_torque_controlled_reaching_in_pybullet(planar7):
    ctrl, ee = reaching_controller(planar7, "bayes")
    with robots.BulletPlant(planar7, dt=1e-3) as plant:
        out = run(ctrl, plant, q_start(planar7), None, 3.0, None, mode="torque")
    assert out.ok, out.reason
    assert np.linalg.norm(ee.error(planar7, out.q, out.qd, out.t_end)) < 2e-3


def test_kinematic_and_torque_modes_agree(planar7):
    """The same controller in both plants: end-effector paths within 1 mm.

    pybullet's semi-implicit Euler leads the exact integration by dt/2 · ẋ
    (0.5 mm per m/s at 1 kHz), so the movement is a moderate one: a 2.3 m
    reach with ωn = 2 rad/s peaks at about 1.8 m/s.
    """
    paths = []
    for Plant, mode in [(robots.KinematicPlant, "acceleration"), (robots.BulletPlant, "torque")]:
        ctrl, _ = reaching_controller(planar7, "bayes", kp=4.0)
        rec = Recorder()
        plant = Plant(planar7, dt=1e-3)
        out = run(ctrl, plant, q_start(planar7), None, 1.0, rec, mode=mode)
        plant.close()
        assert out.ok, out.reason
        qs = rec.arrays()["q"]
        paths.append(np.array([planar7.frame_position(q, "ee") for q in qs[::10]]))
    speed = np.linalg.norm(np.diff(paths[0], axis=0), axis=1).max() / 0.01
    assert 0.5 < speed < 2.0
    assert np.abs(paths[0] - paths[1]).max() < 1e-3


def test_torque_is_inverse_dynamics_of_the_commanded_acceleration(planar7):
    ctrl, _ = reaching_controller(planar7, "bayes", dt=1e-3)
    q = q_start(planar7)
    qd = np.linspace(-0.2, 0.2, 7)
    step = ctrl.step(q, qd, 0.0)
    np.testing.assert_allclose(step.u, planar7.inverse_dynamics(q, qd, step.qdd), atol=1e-9)
    M = planar7.mass_matrix(q)
    np.testing.assert_allclose(step.u_cov, M @ step.result.cov @ M.T)


def test_mass_weighted_prior_with_a_hard_task_is_the_dynamically_consistent_inverse(planar7):
    """Appendix / Sec. IV-A: Σq = M⁻¹ with Σx → 0 is strict weighting='mass'."""
    prior = PosturePrior(q_start(planar7), kp=1.0, kd=2.0)
    ee = ExpertPDTask(planar7, "ee", target=[2.0, 3.0], kp=25.0, cov=0.0, coords="xy")
    q, qd = q_start(planar7), np.zeros(7)
    a = WholeBodyController(planar7, prior, [ee], "bayes", prior_covariance="mass", limits=None).step(q, qd, 0.0)
    b = WholeBodyController(planar7, prior, [ee], make_solver("strict", weighting="mass"), limits=None).step(q, qd, 0.0)
    np.testing.assert_allclose(a.qdd, b.qdd, atol=1e-8)


def test_a_fault_mid_rollout_stops_cleanly_and_keeps_the_recording(planar7):
    def breaks_at_50ms(robot, q, qd, t):
        A = np.zeros((1, robot.nv))
        A[0, 0] = 1.0
        return A, [np.nan if t >= 0.05 else 0.0], [[1.0]]

    prior = PosturePrior(q_start(planar7), kp=1.0)
    ctrl = WholeBodyController(planar7, prior, [FunctionTask("flaky", breaks_at_50ms)], "bayes")
    rec = Recorder()
    out = run(ctrl, robots.KinematicPlant(planar7, dt=1e-3), q_start(planar7), None, 1.0, rec, mode="acceleration")
    assert not out.ok
    assert "flaky" in out.reason and "NaN" in out.reason and "t = 0.05" in out.reason
    assert len(rec) == out.steps == 50


def test_controller_configuration_errors(planar7):
    prior = PosturePrior(q_start(planar7))
    ee = ExpertPDTask(planar7, "ee", target=[2.0, 3.0], coords="xy")
    from tasks import JointLimits
    from wbc.solvers.bayes import BayesSolver

    class NoLimits(BayesSolver):  # a backend that does not take limits
        name = "no_limits"
        accepts_limits = False

    with pytest.raises(ConfigError, match="limits need a backend"):
        WholeBodyController(planar7, prior, [ee], NoLimits(), limits=JointLimits(dt=1e-3))
    for name in ("bayes", "damped", "strict", "qp", "hqp"):  # every built-in backend takes them
        WholeBodyController(planar7, prior, [ee], name, limits=JointLimits(dt=1e-3))
    with pytest.raises(ConfigError, match="unique"):
        WholeBodyController(planar7, prior, [ee, ee], "bayes")
    with pytest.raises(ConfigError, match="unknown solver"):
        WholeBodyController(planar7, prior, [ee], "newton")
    ctrl = WholeBodyController(planar7, prior, [ee], "bayes")
    from wbc.errors import ShapeError

    with pytest.raises(ShapeError, match="q must have 7"):
        ctrl.step(np.zeros(6), np.zeros(7), 0.0)


@pytest.fixture(scope="module")
def iiwa():
    return robots.load("kuka_iiwa")


def iiwa_tasks(robot, cov):
    q0 = np.array([0.0, 0.4, 0.0, -1.4, 0.0, 1.0, 0.0])
    prior = PosturePrior(q0, kp=4.0, cov=np.diag(np.linspace(0.5, 2.0, 7)))
    reach = ExpertPDTask(robot, "ee", target=[0.55, 0.25, 0.35], kp=40.0, cov=cov, name="reach")
    elbow = ExpertPDTask(robot, "lbr_iiwa_link_4", target=[0.0, 0.1], kp=10.0, cov=cov, coords="xy", name="elbow")
    return q0, prior, [reach, elbow]


def test_backends_agree_where_the_theory_says_they_must(iiwa):
    """On one robot state: qp = bayes(posterior) for soft tasks; hqp = strict for hard ones; bayes(αI) → strict."""
    rng = np.random.default_rng(0)
    q0, prior, soft = iiwa_tasks(iiwa, 1e-2)
    q = q0 + 0.05 * rng.standard_normal(7)
    qd = 0.1 * rng.standard_normal(7)
    step = lambda solver, tasks, **kw: WholeBodyController(iiwa, prior, tasks, solver, limits=None,
                                                           **kw).step(q, qd, 0.0).qdd
    post = step(make_solver("bayes", covariance="posterior"), soft)
    np.testing.assert_allclose(step(make_solver("qp", backend="daqp"), soft), post, rtol=1e-7, atol=1e-7)
    # One task: the marginal and the posterior cascade have the same mean.
    np.testing.assert_allclose(step("bayes", soft[:1]), step(make_solver("bayes", covariance="posterior"), soft[:1]),
                               atol=1e-10)
    _, _, hard = iiwa_tasks(iiwa, 0.0)
    strict = step("strict", hard)
    np.testing.assert_allclose(step("hqp", hard), strict, rtol=1e-6, atol=1e-6)
    _, _, tiny = iiwa_tasks(iiwa, 1e-9)
    # Table I with Σq = prior cov: bayes with Σx → 0 is the prior-weighted strict hierarchy.
    np.testing.assert_allclose(step("bayes", tiny), step(make_solver("strict", weighting="prior"), hard),
                               rtol=1e-5, atol=1e-5)


def test_qp_keeps_a_joint_inside_its_position_limit(planar7):
    """A reach that would bend joint 0 past a (tightened) limit of 0.35 rad: qp with JointLimits stops at the limit."""
    from tasks import JointLimits

    lo, hi = planar7.position_limits
    q0 = q_start(planar7)
    prior = PosturePrior(q0, kp=1.0, kd=2.0, cov=10.0)
    ee = ExpertPDTask(planar7, "ee", target=[-2.0, 3.0], kp=9.0, cov=1e-4, coords="xy")
    limits = JointLimits(dt=1e-3, horizon=0.05)
    tight_hi = hi.copy()  # the same robot with joint 0 limited to [−0.35, 0.35] rad
    tight_hi[0] = 0.35
    tight_lo = lo.copy()
    tight_lo[0] = -0.35

    class Limited:
        def __getattr__(self, name):
            return getattr(planar7, name)

        @property
        def position_limits(self):
            return tight_lo, tight_hi

    robot = Limited()
    free = run(WholeBodyController(planar7, prior, [ee], "qp"), robots.KinematicPlant(planar7, dt=1e-3), q0, None, 2.0,
               rec_free := Recorder(), mode="acceleration")
    lim = run(WholeBodyController(robot, prior, [ee], "qp", limits=limits), robots.KinematicPlant(planar7, dt=1e-3),
              q0, None, 2.0, rec_lim := Recorder(), mode="acceleration")
    assert free.ok and lim.ok, (free.reason, lim.reason)
    assert rec_free.arrays()["q"][:, 0].max() > 0.4  # unconstrained, the reach bends joint 0 past 0.35 rad
    assert rec_lim.arrays()["q"][:, 0].max() <= 0.35 + 1e-6


def test_samples_under_limits_are_the_gaussians_inside_and_projected_outside(planar7):
    """sample=True with limits: a sample inside the limits is commanded as drawn; one outside is replaced by
    the feasible q̈ closest to it in the Gaussian's metric, so no sampled command breaks a limit."""
    from tasks import JointLimits
    from wbc.solvers.limited import SAMPLE_FLOOR, mode_under_limits
    from wbc.solvers.qp_backends import QPBackend

    prior = PosturePrior(q_start(planar7), cov=1e4)  # wide: samples reach far past the effort limits
    ee = ExpertPDTask(planar7, "ee", target=[2.0, 3.0], coords="xy", cov=1e-2)
    lim = JointLimits(dt=1e-3)
    q, qd = q_start(planar7), np.zeros(7)
    ctrl = WholeBodyController(planar7, prior, [ee], "bayes", limits=lim, sample=True, rng=3)
    twin = np.random.default_rng(3)  # draws the same samples as the controller
    inside = outside = 0
    for _ in range(40):
        step = ctrl.step(q, qd, 0.0)
        drawn = step.result.gaussian.sample(twin)
        limits = lim.limits(planar7, q, qd)
        assert limits.satisfied_by(step.qdd, 1e-9)
        if limits.satisfied_by(drawn):
            inside += 1
            assert np.array_equal(step.qdd, drawn)
        else:
            outside += 1
            ref = mode_under_limits(drawn, step.result.cov, limits, QPBackend("daqp"), SAMPLE_FLOOR)[0]
            np.testing.assert_allclose(step.qdd, ref, rtol=1e-9, atol=1e-9)
    assert inside and outside


def test_a_task_fault_propagates_after_the_recorded_steps(planar7):
    prior = PosturePrior(q_start(planar7))
    ee = ExpertPDTask(planar7, "ee", target=[2.0, 3.0], coords="xy")
    with pytest.raises(ConfigError, match="task 0 must have a name and a constraint"):
        WholeBodyController(planar7, prior, [object()], "bayes")

    def raises_key_error(robot, q, qd, t):
        if t > 0.01:
            raise KeyError("sensor dropped out")
        return np.zeros((1, robot.nv)), [0.0], [[1.0]]

    ctrl = WholeBodyController(planar7, prior, [ee, FunctionTask("sensor", raises_key_error)], "bayes")
    rec = Recorder()
    # not a project error: a programming or sensor fault propagates (wbc.loop's fault policy), the steps
    # finished before it stay recorded
    with pytest.raises(KeyError, match="sensor dropped out"):
        run(ctrl, robots.KinematicPlant(planar7, dt=1e-3), q_start(planar7), None, 0.1, rec, mode="acceleration")
    assert len(rec) == 11


class _Recording(Solver):
    """A backend that records what the controller hands it per step (and solves like bayes)."""

    name = "recording"
    options: dict = {}

    def __init__(self, accepts_limits: bool, needs_mass: bool):
        super().__init__()
        self.accepts_limits = accepts_limits
        self._needs_mass = needs_mass
        self.seen: list[set[str]] = []

    @property
    def needs_mass_matrix(self) -> bool:
        return self._needs_mass

    def solve(self, prior, constraints, **per_step):
        self.seen.append(set(per_step))
        return make_solver("bayes").solve(prior, constraints)


@pytest.mark.parametrize("accepts_limits", [True, False])
@pytest.mark.parametrize("needs_mass", [True, False])
def test_the_controller_asks_the_backend_what_it_takes_not_its_name(planar7, accepts_limits, needs_mass):
    """Capabilities are the backend's declarations (``accepts_limits``, ``needs_mass_matrix``): a backend of
    any name that accepts limits gets them, one that needs M gets it, and the others get neither."""
    from tasks import JointLimits

    prior = PosturePrior(q_start(planar7))
    ee = ExpertPDTask(planar7, "ee", target=[2.0, 3.0], coords="xy")
    solver = _Recording(accepts_limits, needs_mass)
    limits = JointLimits(dt=1e-3)
    if not accepts_limits:
        with pytest.raises(ConfigError, match="limits need a backend that accepts them"):
            WholeBodyController(planar7, prior, [ee], solver, limits=limits)
    ctrl = WholeBodyController(planar7, prior, [ee], solver, limits=limits if accepts_limits else None)
    ctrl.step(q_start(planar7), np.zeros(7), 0.0)
    expected = ({"limits"} if accepts_limits else set()) | ({"mass_matrix"} if needs_mass else set())
    assert solver.seen == [expected]


def test_the_placo_peer_takes_the_robots_limits_through_the_controller(planar7):
    """placo's solve takes lb, ub, G, h: the controller gives them (it refused placo by name before)."""
    from comparisons.placo_peer import PlacoSolver
    from tasks import JointLimits

    prior = PosturePrior(q_start(planar7))
    ee = ExpertPDTask(planar7, "ee", target=[2.0, 3.0], coords="xy")
    ctrl = WholeBodyController(planar7, prior, [ee], PlacoSolver(), limits=JointLimits(dt=1e-3))
    ref = WholeBodyController(planar7, prior, [ee], make_solver("qp"), limits=JointLimits(dt=1e-3))
    q, qd = q_start(planar7), np.zeros(7)
    np.testing.assert_allclose(ctrl.step(q, qd, 0.0).qdd, ref.step(q, qd, 0.0).qdd, rtol=1e-6, atol=1e-8)


# --------------------------------------------------------------------------- the robot's limits, on by default


class _Worst(Observer):
    """The worst ratio of |u|, |q̇| to the robot's limits over a run, and where q went."""

    def __init__(self, robot):
        self.robot, self.u, self.qd, self.q_out = robot, 0.0, 0.0, 0.0
        self.limited_at = self.active_at = None

    def state(self, k, t, q, qd):
        lo, hi = self.robot.position_limits
        self.qd = max(self.qd, float(np.max(np.abs(qd) / self.robot.velocity_limits)))
        self.q_out = max(self.q_out, float(np.max(np.maximum(lo - q, q - hi))))

    def step(self, k, step, q, qd):
        self.u = max(self.u, float(np.max(np.abs(step.u) / self.robot.torque_limits)))
        info = step.result.info
        if self.active_at is None and (info.get("active_limits", 0) > 0 or info.get("qp_calls", 0) > 0):
            self.active_at = step.t
        if self.limited_at is None and "reach" in step.result.limited:
            self.limited_at = step.t


@pytest.mark.parametrize("solver", ["bayes", "damped", "strict", "qp", "hqp"])
def test_an_unreachable_target_keeps_every_limit_in_every_mode(solver):
    """iiwa, 1 kHz, torque control on the rigid-body plant: a precise reach (σ² = 1e-4) to a target 3 m away.
    With the robot's limits (the default) no command passes an effort limit and no joint its speed or
    position limit; the reach is flagged as cut by the limits within 0.1 s of a limit becoming active.
    With limits=None the same run commands many times the effort limit (the test can fail)."""
    iiwa = robots.load("kuka_iiwa")
    q0 = np.array([0.0, 0.5, 0.0, -1.0, 0.0, 0.8, 0.0])
    far = iiwa.frame_position(q0, "ee") + np.array([3.0, 0.0, 0.0])

    def go(limits, duration=0.3):
        reach = ExpertPDTask(iiwa, "ee", target=far, kp=100.0, cov=1e-4, name="reach")
        kw = {} if limits == "robot" else {"limits": limits}
        ctrl = WholeBodyController(iiwa, PosturePrior(q0, kp=10.0, cov=1.0), [reach], solver, **kw)
        worst = _Worst(iiwa)
        out = run(ctrl, robots.KinematicPlant(iiwa, dt=1e-3), q0, None, duration, observers=[worst])
        return out, worst

    out, worst = go("robot")
    assert out.steps == 300
    assert worst.u <= 1.0 + 1e-6 and worst.qd <= 1.0 + 1e-6 and worst.q_out <= 1e-9, (worst.u, worst.qd, worst.q_out)
    assert worst.active_at is not None and worst.limited_at is not None
    assert worst.limited_at - worst.active_at <= 0.1
    _, free = go(None, 0.01)  # 10 ms: longer, the unlimited run overflows
    assert free.u > 1.0


def test_limits_are_on_by_default_and_off_with_none(planar7):
    from wbc.joint_limits import JointLimits

    prior = PosturePrior(q_start(planar7))
    ee = ExpertPDTask(planar7, "ee", target=[2.0, 3.0], coords="xy")
    ctrl = WholeBodyController(planar7, prior, [ee])
    assert isinstance(ctrl.limits, JointLimits) and ctrl.limits.torque and ctrl.limits.dt is None
    with pytest.raises(ConfigError, match="control period"):
        ctrl.step(q_start(planar7), np.zeros(7), 0.0)
    ctrl.bind_period(1e-3)
    assert ctrl.dt == 1e-3 and ctrl.limits.dt == 1e-3 and ctrl.limits.horizon == pytest.approx(1e-2)
    ctrl.step(q_start(planar7), np.zeros(7), 0.0)
    with pytest.raises(ConfigError, match="plant"):
        ctrl.bind_period(2e-3)
    assert WholeBodyController(planar7, prior, [ee], limits=None).limits is None
    with pytest.raises(ConfigError, match="'robot'"):
        WholeBodyController(planar7, prior, [ee], limits="joint")
    WholeBodyController(planar7, prior, [ee], sample=True, limits=None)


def test_a_robot_without_limits_gets_infinite_bounds_on_every_backend(planar7):
    """Continuous joints or missing limits (±inf in the model): the limits are infinite and every backend,
    quadprog included, solves the unlimited problem."""

    class Unlimited:
        def __init__(self, robot):
            self._r = robot

        def __getattr__(self, name):
            return getattr(self._r, name)

        position_limits = property(lambda self: (np.full(self._r.nv, -np.inf), np.full(self._r.nv, np.inf)))
        velocity_limits = property(lambda self: np.full(self._r.nv, np.inf))
        torque_limits = property(lambda self: np.full(self._r.nv, np.inf))

    robot = Unlimited(planar7)
    prior = PosturePrior(q_start(planar7), cov=1.0)
    ee = ExpertPDTask(planar7, "ee", target=[2.0, 3.0], coords="xy", cov=1e-3)
    ref = WholeBodyController(robot, prior, [ee], "bayes", limits=None).step(q_start(planar7), np.zeros(7), 0.0)
    for solver in ("bayes", "damped", "strict", make_solver("qp", backend="quadprog"), "qp", "hqp"):
        step = WholeBodyController(robot, prior, [ee], solver, dt=1e-3).step(q_start(planar7), np.zeros(7), 0.0)
        assert np.isfinite(step.qdd).all()
        if solver == "bayes":
            assert np.array_equal(step.qdd, ref.qdd)


@pytest.mark.parametrize("solver", ["bayes", "damped", "strict", "qp", "hqp"])
def test_a_joint_too_fast_to_brake_brakes_as_hard_as_its_efforts_allow(solver):
    """iiwa joint 0 at 9 rad/s, 0.01 rad before its stop: the position damper asks q̈ ≈ −8000 rad/s², the
    effort limits allow far less.  The torque rows win, the bounds give way (by the least total amount),
    the command stays within every effort limit and brakes the joint, and the step says so."""
    from wbc.joint_limits import JointLimits

    iiwa = robots.load("kuka_iiwa")
    lo, hi = iiwa.position_limits
    q = np.array([0.0, 0.5, 0.0, -1.0, 0.0, 0.8, 0.0])
    q[0] = hi[0] - 0.01
    qd = np.zeros(7)
    qd[0] = 9.0
    reach = ExpertPDTask(iiwa, "ee", target=iiwa.frame_position(q, "ee"), kp=100.0, cov=1e-4, name="reach")
    ctrl = WholeBodyController(iiwa, PosturePrior(q, kp=10.0, cov=1.0), [reach], solver, dt=1e-3)
    lim = JointLimits(dt=1e-3).limits(iiwa, q, qd)
    assert lim.ub[0] < -5000  # what the damper asks
    step = ctrl.step(q, qd, 0.0)
    assert step.result.info["bounds_widened"] > 0
    assert np.all(np.abs(step.u) <= iiwa.torque_limits * (1 + 1e-6))
    assert step.qdd[0] < -100.0  # braking
    assert np.isfinite(step.qdd).all()
