"""Orientation, pose, rotation-vector, relative-frame and gaze coordinates: finite-difference checks of
``J`` and ``J̇ q̇`` on random configurations of every preset robot, and the PD law on SO(3)."""

import numpy as np
import pytest

import robots
from tasks import (
    ExpertPDTask,
    FrameCoordinates,
    FrameGazeCoordinates,
    FrameOrientationCoordinates,
    FramePoseCoordinates,
    FrameRotationVectorCoordinates,
    PDTask,
    ProMPTask,
    StackedCoordinates,
)
from wbc import so3
from wbc.errors import InputError, ShapeError

from ._policies import ConstantPolicy

# (robot, keywords, a frame, a second frame to be relative to)
ROBOTS = {
    "planar7": ("planar7", {}, "ee", "link_3"),
    "planar_two_arm": ("planar_two_arm", {}, "left_ee", "right_ee"),
    "kuka_iiwa": ("kuka_iiwa", {}, "ee", "lbr_iiwa_link_3"),
    "icub": ("icub", {}, "l_hand", "r_hand"),
    "icub_floating": ("icub", {"floating_base": True}, "l_hand", "head"),
}
_cache: dict = {}


def load(key):
    if key not in _cache:
        name, kw, *_ = ROBOTS[key]
        _cache[key] = robots.load(name, **kw)
    return _cache[key]


def path(robot, q, qd, qdd):
    """``s -> q ⊕ (s q̇ + s²/2 q̈)``: velocity q̇ and acceleration q̈ at s = 0 (on a free base too)."""
    return lambda s: robot.integrate(q, s * qd + 0.5 * s * s * qdd)


def fd_vector(f, g, h=1e-4):
    """First and second central differences of ``f(g(s))`` at s = 0."""
    a, b, c = f(g(h)), f(g(0.0)), f(g(-h))
    return (a - c) / (2 * h), (a - 2 * b + c) / (h * h)


def fd_rotation(Rof, g, h=1e-4):
    """ω and ω̇ of a rotation path from ``ψ(s) = log(R(s) R(0)ᵀ)``: ψ'(0) = ω and ψ''(0) = ω̇
    (``ψ̇ = J_l(ψ)⁻¹ ω``, and ``d/ds J_l(ψ)⁻¹ ω = −½ ψ̇ × ω = 0`` at s = 0)."""
    R0 = Rof(g(0.0))
    return fd_vector(lambda R: so3.log(R @ R0.T), lambda s: Rof(g(s)), h)


def random_state(robot, rng):
    return robot.random_configuration(rng), rng.standard_normal(robot.nv), rng.standard_normal(robot.nv)


# measured: with h = 1e-4 the first differences agree to ~1e-8 and the second to ~1e-6 (icub, |q̇| ~ 6);
# the tolerances leave a factor ~10–50 for the truncation error, a wrong term is O(1)
TOL1, TOL2 = 1e-6, 5e-5


def _check_vector(coords, robot, rng, n=2):
    for _ in range(n):
        q, qd, qdd = random_state(robot, rng)
        x, J, drift = coords.terms(robot, q, qd)
        np.testing.assert_allclose(x, coords.position(robot, q), atol=1e-12)
        first, second = fd_vector(lambda qq: coords.position(robot, qq), path(robot, q, qd, qdd))
        scale = max(1.0, np.abs(second).max())
        np.testing.assert_allclose(J @ qd, first, atol=TOL1 * scale)
        np.testing.assert_allclose(J @ qdd + drift, second, atol=TOL2 * scale)


@pytest.mark.parametrize("key", list(ROBOTS))
def test_orientation_and_pose_rows_match_finite_differences_on_every_robot(key):
    """Orientation: ``ω = J q̇`` and ``ω̇ = J q̈ + J̇ q̇`` (the angular part of pinocchio's classical
    acceleration, LOCAL_WORLD_ALIGNED) against differences of ``log(R(s) R(0)ᵀ)``; pose: both parts."""
    robot, (_, _, frame, _) = load(key), ROBOTS[key]
    rng = np.random.default_rng(10)
    ori, pose = FrameOrientationCoordinates(robot, frame), FramePoseCoordinates(robot, frame)
    for _ in range(2):
        q, qd, qdd = random_state(robot, rng)
        g = path(robot, q, qd, qdd)
        R, Jw, dw = ori.terms(robot, q, qd)
        np.testing.assert_allclose(R, robot.frame_rotation(q, frame))
        first, second = fd_rotation(lambda qq: robot.frame_rotation(qq, frame), g)
        scale = max(1.0, np.abs(second).max())
        np.testing.assert_allclose(Jw @ qd, first, atol=TOL1 * scale)
        np.testing.assert_allclose(Jw @ qdd + dw, second, atol=TOL2 * scale)
        T, J, d = pose.terms(robot, q, qd)
        np.testing.assert_allclose(T[:3, :3], R)
        np.testing.assert_allclose(J[3:], Jw)
        np.testing.assert_allclose(d[3:], dw)
        pfirst, psecond = fd_vector(lambda qq: robot.frame_position(qq, frame), g)
        np.testing.assert_allclose(J[:3] @ qd, pfirst, atol=TOL1 * scale)
        np.testing.assert_allclose(J[:3] @ qdd + d[:3], psecond, atol=TOL2 * scale)


@pytest.mark.parametrize("key", list(ROBOTS))
def test_relative_frame_coordinates_match_finite_differences_on_every_robot(key):
    """One frame in another, both moving: ``p = R_bᵀ (p_f − p_b)`` and ``R = R_bᵀ R_f``, velocities in b's axes."""
    robot, (_, _, frame, other) = load(key), ROBOTS[key]
    rng = np.random.default_rng(11)
    _check_vector(FrameCoordinates(robot, frame, "xyz", relative_to=other), robot, rng)
    pose = FramePoseCoordinates(robot, frame, relative_to=other)
    for _ in range(2):
        q, qd, qdd = random_state(robot, rng)
        g = path(robot, q, qd, qdd)
        T, J, d = pose.terms(robot, q, qd)
        Rb, pb = robot.frame_rotation(q, other), robot.frame_position(q, other)
        np.testing.assert_allclose(T[:3, 3], Rb.T @ (robot.frame_position(q, frame) - pb), atol=1e-12)
        np.testing.assert_allclose(T[:3, :3], Rb.T @ robot.frame_rotation(q, frame), atol=1e-12)
        np.testing.assert_allclose(pose.position(robot, q), T, atol=1e-12)
        pf, ps = fd_vector(lambda qq: pose.position(robot, qq)[:3, 3], g)
        rf, rs = fd_rotation(lambda qq: pose.position(robot, qq)[:3, :3], g)
        scale = max(1.0, np.abs(ps).max(), np.abs(rs).max())
        np.testing.assert_allclose(J @ qd, np.concatenate([pf, rf]), atol=TOL1 * scale)
        np.testing.assert_allclose(J @ qdd + d, np.concatenate([ps, rs]), atol=TOL2 * scale)


@pytest.mark.parametrize("key", list(ROBOTS))
def test_rotation_vector_and_gaze_coordinates_match_finite_differences_on_every_robot(key):
    """``φ = log(R R_refᵀ)`` with ``R_ref`` 2.5 rad away from the frame (J_l⁻¹ far from I) and a gaze point
    0.5 m from the frame; the same for the rotation vector relative to another frame."""
    robot, (_, _, frame, other) = load(key), ROBOTS[key]
    rng = np.random.default_rng(12)
    q0 = robot.random_configuration(rng)
    ref = so3.exp(2.5 * np.array([0.6, 0.0, 0.8])) @ robot.frame_rotation(q0, frame)
    _check_vector(FrameRotationVectorCoordinates(robot, frame, ref), robot, rng)
    _check_vector(FrameRotationVectorCoordinates(robot, frame, relative_to=other), robot, rng)
    point = robot.frame_position(q0, frame) + np.array([0.3, -0.2, 0.346])
    gaze = FrameGazeCoordinates(robot, frame, point, axis="x")
    _check_vector(gaze, robot, rng)
    x = gaze.position(robot, q0)
    a = robot.frame_rotation(q0, frame)[:, 0]
    u = (point - robot.frame_position(q0, frame)) / np.linalg.norm(point - robot.frame_position(q0, frame))
    np.testing.assert_allclose(x, a - u)


def test_the_rotation_vector_chart_maps_back_and_forth():
    robot = load("kuka_iiwa")
    rng = np.random.default_rng(13)
    ref = so3.exp(rng.standard_normal(3))
    c = FrameRotationVectorCoordinates(robot, "ee", ref)
    for _ in range(3):
        R = so3.exp(rng.standard_normal(3)) @ ref
        np.testing.assert_allclose(c.to_rotation(c.to_vector(R)), R, atol=1e-13)
    q = robot.random_configuration(rng)
    np.testing.assert_allclose(c.to_rotation(c.position(robot, q)), robot.frame_rotation(q, "ee"), atol=1e-13)


def _commanded_equals_the_law(robot, task, coords, q, qd, Rstar, kp, kd, w_star, dw_star):
    """Any q̈ meeting the task's constraint gives ω̇ = ω̇* + kd (ω* − ω) + kp log(R* Rᵀ) (finite differences)."""
    c = task.constraint(robot, q, qd, 0.0)
    qdd = np.linalg.lstsq(c.A, c.b, rcond=None)[0]
    R, Jw, _ = coords.terms(robot, q, qd)
    law = dw_star + kd * (w_star - Jw @ qd) + kp * so3.log(Rstar @ R.T)
    _, second = fd_rotation(lambda qq: coords.position(robot, qq), path(robot, q, qd, qdd))
    np.testing.assert_allclose(second, law, atol=TOL2 * max(1.0, np.abs(law).max()))


def test_an_orientation_pd_task_commands_the_so3_law_whatever_form_the_target_takes():
    """coords="orientation": the target as a matrix, a quaternion (x, y, z, w) or a 4×4 pose gives the same
    constraint, and q̈ from it realises the law of the docstring; a target 3 rad away (near π) too."""
    import pinocchio as pin

    robot = load("kuka_iiwa")
    rng = np.random.default_rng(14)
    q, qd, _ = random_state(robot, rng)
    Rstar = so3.exp(3.0 * np.array([0.0, 0.6, 0.8])) @ robot.frame_rotation(q, "ee")
    T = np.eye(4)
    T[:3, :3] = Rstar
    w_star, dw_star = np.array([0.1, -0.2, 0.3]), np.array([1.0, 0.0, -1.0])
    tasks = [ExpertPDTask(robot, "ee", form, kp=20.0, kd=5.0, coords="orientation", target_velocity=w_star,
                          target_acceleration=dw_star) for form in (Rstar, pin.Quaternion(Rstar).coeffs(), T)]
    b = [t.constraint(robot, q, qd, 0.0).b for t in tasks]
    np.testing.assert_allclose(b[1], b[0], atol=1e-12)
    np.testing.assert_allclose(b[2], b[0], atol=1e-12)
    assert tasks[0].constraint(robot, q, qd, 0.0).A.shape == (3, robot.nv)
    _commanded_equals_the_law(robot, tasks[0], tasks[0].coordinates, q, qd, Rstar, 20.0, 5.0, w_star, dw_star)
    err = tasks[0].error(robot, q, qd, 0.0)
    np.testing.assert_allclose(np.linalg.norm(err), 3.0, atol=1e-12)  # the angle to the target


def test_a_pose_pd_task_has_the_position_rows_then_the_orientation_rows():
    """coords="pose" = the position task stacked on the orientation task (A, b), for every target form."""
    import pinocchio as pin

    robot = load("kuka_iiwa")
    rng = np.random.default_rng(15)
    q, qd, _ = random_state(robot, rng)
    p, R = np.array([0.5, 0.1, 0.4]), so3.exp(rng.standard_normal(3))
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, p
    pos = ExpertPDTask(robot, "ee", p, kp=30.0, kd=9.0).constraint(robot, q, qd, 0.0)
    ori = ExpertPDTask(robot, "ee", R, kp=30.0, kd=9.0, coords="orientation").constraint(robot, q, qd, 0.0)
    for form in (T, pin.SE3(R, p), np.concatenate([p, pin.Quaternion(R).coeffs()]), (p, R)):
        c = ExpertPDTask(robot, "ee", form, kp=30.0, kd=9.0, coords="pose").constraint(robot, q, qd, 0.0)
        np.testing.assert_allclose(c.A, np.vstack([pos.A, ori.A]), atol=1e-14)
        np.testing.assert_allclose(c.b, np.concatenate([pos.b, ori.b]), atol=1e-12)
    assert c.cov.shape == (6, 6)


def test_bad_orientation_targets_are_refused_with_the_convention_named():
    robot = load("kuka_iiwa")
    with pytest.raises(InputError, match=r"norm .*\(x, y, z, w\)"):
        ExpertPDTask(robot, "ee", [0.0, 0.0, 0.0, 0.9], coords="orientation")
    with pytest.raises(InputError, match="not a rotation"):
        ExpertPDTask(robot, "ee", 2 * np.eye(3), coords="orientation")
    with pytest.raises(ShapeError, match="4×4 pose"):
        ExpertPDTask(robot, "ee", np.zeros(3), coords="pose")
    with pytest.raises(InputError, match="coords=\"orientation\" or \"pose\""):
        ExpertPDTask(robot, "ee", np.zeros(3), coords="wz")
    bad = ExpertPDTask(robot, "ee", lambda t: np.eye(3) * (1 + t), coords="orientation")  # a function of time
    bad.constraint(robot, np.zeros(7), np.zeros(7), 0.0)
    with pytest.raises(InputError, match="target is not a rotation"):
        bad.constraint(robot, np.zeros(7), np.zeros(7), 0.5)
    with pytest.raises(InputError, match="relative to itself"):
        FrameCoordinates(robot, "ee", relative_to="ee")
    with pytest.raises(InputError, match="StackedCoordinates stacks vector"):
        StackedCoordinates([FrameCoordinates(robot, "ee"), FrameOrientationCoordinates(robot, "ee")])
    with pytest.raises(InputError, match="vector"):
        ProMPTask(FrameOrientationCoordinates(robot, "ee"), ConstantPolicy(3, np.random.default_rng(0)))


def _abc(c):
    return c.A, c.b, c.cov


def test_set_target_changes_only_what_it_is_given_and_equals_a_task_built_with_it():
    robot = load("kuka_iiwa")
    rng = np.random.default_rng(16)
    q, qd, _ = random_state(robot, rng)
    R0, R1 = so3.exp(rng.standard_normal(3)), so3.exp(rng.standard_normal(3))
    task = ExpertPDTask(robot, "ee", R0, kp=10.0, coords="orientation", cov=1e-2)
    task.set_target(R1)
    fresh = ExpertPDTask(robot, "ee", R1, kp=10.0, coords="orientation", cov=1e-2)
    for a, b in zip(_abc(task.constraint(robot, q, qd, 0.0)), _abc(fresh.constraint(robot, q, qd, 0.0))):
        np.testing.assert_array_equal(a, b)
    task.set_target(kp=40.0, kd=3.0, cov=1e-4, velocity=[0.1, 0.0, 0.0])
    fresh = ExpertPDTask(robot, "ee", R1, kp=40.0, kd=3.0, coords="orientation", cov=1e-4,
                         target_velocity=[0.1, 0.0, 0.0])
    for a, b in zip(_abc(task.constraint(robot, q, qd, 0.0)), _abc(fresh.constraint(robot, q, qd, 0.0))):
        np.testing.assert_array_equal(a, b)
    # plain assignment is set_target; a bad value raises a named error and changes nothing
    task.target = R0
    np.testing.assert_array_equal(task.target(0.0), so3.as_rotation(R0))
    before = task.constraint(robot, q, qd, 0.0).b
    with pytest.raises(InputError, match="kp must not be negative"):
        task.set_target(R1, kp=-1.0)
    with pytest.raises(InputError, match="target is not a rotation"):
        task.target = np.zeros((3, 3))
    np.testing.assert_array_equal(task.constraint(robot, q, qd, 0.0).b, before)
    # a position task: assignment used to fail at the next step with a raw TypeError
    pos = ExpertPDTask(robot, "ee", [0.5, 0.0, 0.5])
    pos.target = [0.4, 0.1, 0.5]
    np.testing.assert_array_equal(pos.target(3.0), [0.4, 0.1, 0.5])
    with pytest.raises(ShapeError, match="target"):
        pos.target = [0.4, 0.1]
    # a target that is a function of time still works, set either way
    pos.set_target(lambda t: [0.4 + t, 0.1, 0.5])
    np.testing.assert_allclose(pos.target(0.25), [0.65, 0.1, 0.5])
    # the integral term's stability bound is checked against new gains
    integ = ExpertPDTask(robot, "ee", [0.5, 0.0, 0.5], kp=100.0, kd=20.0, ki=500.0)
    with pytest.raises(InputError, match="Routh"):
        integ.set_target(kd=1.0)


def test_pd_on_a_generic_coordinate_keeps_the_vector_arithmetic_bit_for_bit():
    """The error of vector coordinates is still x* − x, exactly: PDTask on FrameCoordinates equals the
    literal law."""
    robot = load("planar_two_arm")
    rng = np.random.default_rng(17)
    q, qd, _ = random_state(robot, rng)
    c = FrameCoordinates(robot, "left_ee", "xyz", relative_to="right_ee")
    task = PDTask(c, [0.1, 0.2, 0.0], kp=7.0, kd=3.0)
    x, J, drift = c.terms(robot, q, qd)
    b = 7.0 * (np.array([0.1, 0.2, 0.0]) - x) + 3.0 * (0.0 - J @ qd) - drift
    np.testing.assert_array_equal(task.constraint(robot, q, qd, 0.0).b, b)


def test_a_pose_pd_task_converges_on_the_iiwa_from_random_starts():
    """Closed loop (controller, bayes, kinematic plant at 5 ms): to a random reachable pose (the forward
    kinematics of a random configuration) from a random start 0.6–1.2 m and 1–2.5 rad away, with a weak
    posture prior.  The robot's limits are off here (the loop only records where the arm passes them): the
    law's convergence is what is tested, and the limited solve costs ~20× more per step.  Measured after 3 s
    on these three seeds: below 2e-5 m and 2.2e-5 rad; asserted 1e-3 m and 1e-2 rad.  (With the limits on,
    six seeds from the same generator: five reach below 2e-5 m, one stops 6.2 cm short at a joint limit.)"""
    from tasks import PosturePrior
    from wbc.controller import WholeBodyController
    from wbc.loop import run

    robot = load("kuka_iiwa")
    rng = np.random.default_rng(18)
    for _ in range(3):
        q_goal, q0 = robot.random_configuration(rng, margin=0.4), robot.random_configuration(rng, margin=0.4)
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = robot.frame_rotation(q_goal, "ee"), robot.frame_position(q_goal, "ee")
        task = ExpertPDTask(robot, "ee", T, kp=25.0, coords="pose", cov=1e-4, name="pose")
        ctl = WholeBodyController(robot, PosturePrior(q0, kp=1.0, cov=10.0), [task], "bayes", limits=None)
        out = run(ctl, robots.KinematicPlant(robot, dt=0.005), q0, None, 3.0, mode="acceleration",
                  on_violation="record")
        assert out.steps == 600
        e = task.error(robot, out.q, out.qd, 3.0)
        assert np.linalg.norm(e[:3]) < 1e-3 and np.linalg.norm(e[3:]) < 1e-2, e


def test_a_controller_step_after_set_target_equals_one_built_with_the_new_target():
    """A live target change: the step of a controller whose pose task was retargeted equals, bit for bit,
    the step of a controller built with the new target."""
    from tasks import PosturePrior
    from wbc.controller import WholeBodyController

    robot = load("kuka_iiwa")
    rng = np.random.default_rng(19)
    q, qd, _ = random_state(robot, rng)
    T0, T1 = np.eye(4), np.eye(4)
    T0[:3, 3], T1[:3, :3], T1[:3, 3] = [0.5, 0.0, 0.5], so3.exp([0.0, 2.0, 0.5]), [0.4, 0.3, 0.3]
    prior = PosturePrior(q, kp=1.0, cov=10.0)
    task = ExpertPDTask(robot, "ee", T0, coords="pose", name="pose")
    live = WholeBodyController(robot, prior, [task], "bayes", limits=None)
    live.step(q, qd, 0.0)
    task.set_target(T1, kp=30.0)
    built = WholeBodyController(robot, prior, [ExpertPDTask(robot, "ee", T1, kp=30.0, kd=20.0, coords="pose",
                                                            name="pose")], "bayes", limits=None)
    np.testing.assert_array_equal(live.step(q, qd, 0.01).qdd, built.step(q, qd, 0.01).qdd)


def _kinematic_pd_rollout(robot, task, q0, duration=3.0, dt=0.005):
    from tasks import PosturePrior
    from wbc.controller import WholeBodyController
    from wbc.loop import run

    ctl = WholeBodyController(robot, PosturePrior(q0, kp=1.0, cov=10.0), [task], "bayes", limits=None)
    out = run(ctl, robots.KinematicPlant(robot, dt=dt), q0, None, duration, mode="acceleration",
              on_violation="record")
    return out.q, out.qd


def test_a_gaze_task_points_the_axis_at_the_point_and_a_relative_pose_task_holds_the_hands():
    """Closed loop (kinematic, 3 s): the iiwa's tool z axis turns to a point 1 rad off its line of sight
    (|a − u| from 0.96 to 6e-6, measured); the two-arm robot brings its left hand to a pose in the right
    hand's frame while both hands move (from 4.1 m and 2.9 rad to 2e-5 m and 2e-5 rad).  Asserted: 1e-3."""
    iiwa = load("kuka_iiwa")
    q0 = np.array([0.0, 0.4, 0.0, -1.4, 0.0, 1.0, 0.0])
    R, p = iiwa.frame_rotation(q0, "ee"), iiwa.frame_position(q0, "ee")
    point = p + 0.5 * (so3.exp(1.0 * R[:, 0]) @ R[:, 2])   # 1 rad from the z axis
    gaze = PDTask(FrameGazeCoordinates(iiwa, "ee", point, "z"), np.zeros(3), kp=25.0, cov=1e-4, name="gaze")
    assert np.linalg.norm(gaze.error(iiwa, q0, np.zeros(7), 0.0)) > 0.9
    q, qd = _kinematic_pd_rollout(iiwa, gaze, q0)
    assert np.linalg.norm(gaze.error(iiwa, q, qd, 3.0)) < 1e-3

    two = load("planar_two_arm")
    rng = np.random.default_rng(20)
    q0, qg = two.random_configuration(rng, margin=0.5), two.random_configuration(rng, margin=0.5)
    T = FramePoseCoordinates(two, "left_ee", relative_to="right_ee").position(two, qg)
    hold = ExpertPDTask(two, "left_ee", T, kp=25.0, coords="pose", cov=1e-4, relative_to="right_ee",
                        name="hold")
    q, qd = _kinematic_pd_rollout(two, hold, q0)
    e = hold.error(two, q, qd, 3.0)
    assert np.linalg.norm(e[:3]) < 1e-3 and np.linalg.norm(e[3:]) < 1e-3, e


def test_the_orientation_rows_are_those_of_placos_dynamics_orientation_task_on_our_model():
    """An independent formation of placo's orientation rows (comparisons.placo_dynamics.task_rows, with
    ``pin.log3``): the same A and b, on the floating iCub with a target 3 rad away."""
    from comparisons.placo_dynamics import check_tasks, task_rows

    robot = load("icub_floating")
    rng = np.random.default_rng(21)
    q, qd, _ = random_state(robot, rng)
    Rstar = so3.exp(3.0 * np.array([0.48, 0.6, 0.64])) @ robot.frame_rotation(q, "r_hand")
    w, dw = np.array([0.3, 0.0, -0.2]), np.array([0.0, 1.0, 2.0])
    (spec,) = check_tasks(robot, [{"kind": "orientation", "frame": "r_hand", "target": Rstar, "kp": 40.0, "kd": 7.0,
                                   "velocity": w, "acceleration": dw}])
    A, b = task_rows(robot, q, qd, spec)
    c = ExpertPDTask(robot, "r_hand", Rstar, kp=40.0, kd=7.0, coords="orientation", target_velocity=w,
                     target_acceleration=dw).constraint(robot, q, qd, 0.0)
    np.testing.assert_allclose(c.A, A, atol=1e-14)
    np.testing.assert_allclose(c.b, b, atol=1e-10)


def test_the_integral_term_of_a_pose_task_integrates_the_so3_error():
    """``z += Δt (x* ⊖ x)``: on a pose, the position error and ``log(R* Rᵀ)``."""
    robot = load("kuka_iiwa")
    rng = np.random.default_rng(22)
    q, qd, _ = random_state(robot, rng)
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = so3.exp([0.5, -1.0, 2.0]), [0.4, 0.1, 0.6]
    task = ExpertPDTask(robot, "ee", T, coords="pose", kp=100.0, kd=20.0, ki=50.0)
    task.constraint(robot, q, qd, 0.0)
    task.constraint(robot, q, qd, 0.01)
    e = -task.error(robot, q, qd, 0.01)
    np.testing.assert_allclose(task.integral, 0.01 * e, atol=1e-15)
    np.testing.assert_allclose(e[3:], so3.log(T[:3, :3] @ robot.frame_rotation(q, "ee").T))
