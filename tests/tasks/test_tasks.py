"""Tasks turn robot state into (A, b, Σ): checked against finite differences."""

import numpy as np
import pytest

import robots
from tasks import CoMPDTask, ExpertPDTask, FrameProMPTask, FunctionTask, JointLimits, PosturePrior, PostureTask
from wbc.errors import InputError, ShapeError, UnknownNameError

from ._policies import ConstantPolicy


@pytest.fixture(scope="module")
def planar7():
    return robots.load("planar7")


@pytest.fixture(scope="module")
def iiwa():
    return robots.load("kuka_iiwa")


def second_derivative_of_position(robot, frame, q, qd, qdd, h=1e-4):
    """p̈ by central differences along q(s) = q + s qd + s²/2 qdd."""
    p = lambda s: robot.frame_position(q + s * qd + 0.5 * s * s * qdd, frame)
    return (p(h) - 2 * p(0.0) + p(-h)) / (h * h)


@pytest.mark.parametrize("robot_name", ["planar7", "kuka_iiwa"])
def test_expert_task_constraint_realizes_the_desired_acceleration(robot_name, request):
    robot = request.getfixturevalue("planar7" if robot_name == "planar7" else "iiwa")
    rng = np.random.default_rng(0)
    frame = "ee"
    planar = robot_name == "planar7"
    rows = [0, 1] if planar else [0, 1, 2]
    target = np.array([0.3, 0.2, 0.5])[rows]
    kp, kd = 50.0, 9.0
    task = ExpertPDTask(robot, frame, target=target, kp=kp, kd=kd, cov=1e-3, coords="xy" if planar else "xyz")
    for _ in range(3):
        q = robot.random_configuration(rng)
        qd = rng.standard_normal(robot.nv)
        c = task.constraint(robot, q, qd, 0.0)
        J = robot.frame_jacobian(q, frame)[rows]
        np.testing.assert_allclose(c.A, J)
        # Any q̈ with A q̈ = b gives the commanded Cartesian acceleration (Eq. 5), written out here
        # independently of the task: ẍ = kp (x* − x) − kd ẋ.
        qdd = np.linalg.lstsq(c.A, c.b, rcond=None)[0]
        x = robot.frame_position(q, frame)[rows]
        xdd_des = kp * (target - x) - kd * (J @ qd)
        xdd = second_derivative_of_position(robot, frame, q, qd, qdd)[rows]
        np.testing.assert_allclose(xdd, xdd_des, atol=1e-4 * max(1, np.abs(xdd_des).max()))


def test_frame_promp_task_uses_task_space_state(planar7):
    rng = np.random.default_rng(1)
    pol = ConstantPolicy(2, rng)
    task = FrameProMPTask(planar7, "ee", pol, coords="xy")
    q = planar7.random_configuration(rng)
    qd = rng.standard_normal(7)
    c = task.constraint(planar7, q, qd, 0.3)
    J = planar7.frame_jacobian(q, "ee")[:2]
    y = np.concatenate([planar7.frame_position(q, "ee")[:2], J @ qd])
    np.testing.assert_allclose(c.A, J)
    np.testing.assert_allclose(c.b, pol.K @ y + pol.k - planar7.frame_jdot_qd(q, qd, "ee")[:2])
    np.testing.assert_allclose(c.cov, pol.S)


def test_task_errors_name_what_is_wrong(planar7):
    rng = np.random.default_rng(2)
    with pytest.raises(UnknownNameError, match="unknown frame 'hand'; valid: .*ee"):
        ExpertPDTask(planar7, "hand", target=[0, 0, 0])
    with pytest.raises(ShapeError, match="policy has 3 dimensions but the task has 2 coordinates"):
        FrameProMPTask(planar7, "ee", ConstantPolicy(3, rng), coords="xy")
    with pytest.raises(UnknownNameError, match="coordinate"):
        ExpertPDTask(planar7, "ee", target=[0, 0], coords="xq")
    with pytest.raises(ShapeError, match="target"):
        ExpertPDTask(planar7, "ee", target=[0, 0, 0], coords="xy")
    with pytest.raises(InputError, match="must not be negative"):
        ExpertPDTask(planar7, "ee", target=[0, 0], kp=-1.0, coords="xy")
    with pytest.raises(InputError, match="position coordinates"):
        FrameProMPTask(planar7, "ee", ConstantPolicy(1, rng), coords="wz")
    with pytest.raises(InputError, match="x, y, z"):
        CoMPDTask(target=[0.0], coords=(5,))
    with pytest.raises(InputError, match="distinct non-negative"):
        PostureTask([0.0, 0.0], joints=[1, 1])


def test_com_task_matches_finite_differences(iiwa):
    """A q̈ meeting the CoM constraint gives the CoM the PD acceleration, by finite differences."""
    rng = np.random.default_rng(3)
    target = np.array([0.0, 0.0, 0.5])
    task = CoMPDTask(target=target, kp=10.0, kd=4.0)
    q = iiwa.random_configuration(rng)
    qd = rng.standard_normal(iiwa.nv)
    c = task.constraint(iiwa, q, qd, 0.0)
    qdd = np.linalg.lstsq(c.A, c.b, rcond=None)[0]
    h = 1e-4
    com = lambda s: iiwa.com_position(q + s * qd + 0.5 * s * s * qdd)
    fd = (com(h) - 2 * com(0.0) + com(-h)) / h**2
    commanded = 10.0 * (target - iiwa.com_position(q)) - 4.0 * (iiwa.com_jacobian(q) @ qd)
    np.testing.assert_allclose(fd, commanded, atol=1e-4 * max(1.0, np.abs(commanded).max()))


def test_posture_prior_and_task(planar7):
    target = np.linspace(-0.5, 0.5, 7)
    q = np.zeros(7)
    qd = np.ones(7) * 0.1
    g = PosturePrior(target, kp=4.0, kd=1.0, cov=0.5).prior(planar7, q, qd, 0.0)
    np.testing.assert_allclose(g.mean, 4.0 * target - 0.1)
    c = PostureTask(target[:2], kp=4.0, kd=1.0, joints=[0, 1]).constraint(planar7, q, qd, 0.0)
    assert c.A.shape == (2, 7) and c.A[0, 0] == 1 and c.A[1, 1] == 1 and c.A.sum() == 2


def test_function_task_is_a_few_lines(planar7):
    def keep_last_joint_still(robot, q, qd, t):
        A = np.zeros((1, robot.nv))
        A[0, -1] = 1.0
        return A, [-5.0 * qd[-1]], [[1e-3]]

    c = FunctionTask("still", keep_last_joint_still).constraint(planar7, np.zeros(7), np.ones(7), 0.0)
    assert c.name == "still" and c.b[0] == -5.0
    with pytest.raises(InputError, match="'broken'.*must return \\(A, b, cov\\)"):
        FunctionTask("broken", lambda r, q, qd, t: (np.eye(7), np.zeros(7))).constraint(planar7, np.zeros(7), np.zeros(7), 0.0)


def test_joint_limits_bounds(planar7):
    lim = JointLimits(dt=1e-3, horizon=0.01, acceleration=100.0)
    lo, hi = planar7.position_limits
    q = np.clip(np.zeros(7), lo, hi)
    qd = np.zeros(7)
    L = lim.limits(planar7, q, qd)
    assert (L.lb <= L.ub).all()
    assert (L.ub <= 100.0).all() and (L.lb >= -100.0).all()
    # At the upper position limit and moving towards it, q̈ must brake.
    q2 = hi - 1e-4
    qd2 = np.full(7, 0.5)
    L2 = lim.limits(planar7, np.where(np.isfinite(q2), q2, 0.0), qd2)
    finite = np.isfinite(hi)
    assert (L2.ub[finite] < 0).all()
    with pytest.raises(InputError):
        JointLimits(dt=0.0)


def test_joint_limits_never_exceed_the_acceleration_limit(planar7):
    """An over-speed joint brakes at the acceleration limit (500 rad/s² against a limit of 100 once)."""
    v = planar7.velocity_limits
    q = np.zeros(7)
    qd = v + 0.5
    for position in (True, False):
        L = JointLimits(dt=1e-3, acceleration=100.0, position=position).limits(planar7, q, qd)
        assert (L.lb >= -100.0 - 1e-12).all() and (L.ub <= 100.0 + 1e-12).all()
        assert (L.ub <= -100.0 + 1e-9).all()  # braking as hard as allowed
    with pytest.raises(InputError, match="acceleration must be a positive"):
        JointLimits(dt=1e-3, acceleration=-1.0)
    with pytest.raises(InputError, match="acceleration has 3 entries"):
        JointLimits(dt=1e-3, acceleration=np.ones(3)).limits(planar7, q, np.zeros(7))


def test_joint_promp_prior_on_a_free_base_pads_the_base_rows():
    """A controller over the 32 joints on the floating iCub: the joints' N(K y_j + k, Σ) with y_j = [q[7:], q̇[6:]],
    the base N(0, base_std² I); the fixed-base shape check still names a wrong size."""
    from tasks import JointProMPPrior

    robot = robots.load("icub", floating_base=True)
    rng = np.random.default_rng(0)
    pol = ConstantPolicy(32, rng)
    prior = JointProMPPrior(pol, base_std=3.0)
    q = robots.presets.icub_standing_configuration(robot)
    qd = 0.1 * rng.standard_normal(robot.nv)
    g = prior.prior(robot, q, qd, 0.0)
    K, k, S = pol.gains(0.0)
    np.testing.assert_allclose(g.mean[6:], K @ np.concatenate([q[7:], qd[6:]]) + k, atol=1e-12)
    np.testing.assert_array_equal(g.mean[:6], 0.0)
    np.testing.assert_allclose(g.cov[:6, :6], 9.0 * np.eye(6))
    np.testing.assert_allclose(g.cov[6:, 6:], S)
    assert not g.cov[:6, 6:].any()
    with pytest.raises(ShapeError, match="31 dimensions"):
        JointProMPPrior(ConstantPolicy(31, rng)).prior(robot, q, qd, 0.0)
    with pytest.raises(InputError, match="base_std"):
        JointProMPPrior(pol, base_std=0.0)


def test_joint_limits_on_a_free_base():
    """The floating iCub: the base's six rows unbounded, the joints' bounds those of the fixed iCub at the same joint
    state, and the torque rows −τ ≤ M_j q̈ + h_j ≤ τ of the actuated rows at the robot's true configuration."""
    free = robots.load("icub", floating_base=True)
    fixed = robots.load("icub")
    q = robots.presets.icub_standing_configuration(free)
    rng = np.random.default_rng(0)
    qd = 0.1 * rng.standard_normal(free.nv)
    lim = JointLimits(dt=1e-3).limits(free, q, qd)
    assert np.isinf(lim.lb[:6]).all() and np.isinf(lim.ub[:6]).all()
    ref = JointLimits(dt=1e-3, torque=False).limits(fixed, q[7:], qd[6:])
    np.testing.assert_allclose(lim.lb[6:], ref.lb, atol=1e-9)
    np.testing.assert_allclose(lim.ub[6:], ref.ub, atol=1e-9)
    M, h = free.mass_matrix(q), free.nonlinear_effects(q, qd)
    tau = free.torque_limits[6:]
    nj = free.nv - 6
    np.testing.assert_allclose(lim.G, np.concatenate([M[6:], -M[6:]]), atol=1e-12)
    np.testing.assert_allclose(lim.h, np.concatenate([tau - h[6:], tau + h[6:]]), atol=1e-9)
    assert lim.G.shape == (2 * nj, free.nv)
