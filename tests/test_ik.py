"""The velocity-level mode (wbc.ik, tasks.ik): differential IK over every backend.

References computed another way: the textbook damped least-squares step written out with numpy; the
error's first-order contraction ``1 − α`` per step; finite differences of a frame's position along
``q ⊕ ε v`` (the integration and the Jacobian agree on what a velocity is, on the free-flyer iCub);
``pin.integrate`` called directly; runs that break the limits when the limits are off.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import robots
from robots.presets import icub_standing_configuration
from tasks import ExpertPDTask
from tasks.ik import FrameVelocityTask, PostureVelocityPrior, ProMPVelocityTask, velocity_task
from wbc import make_solver
from wbc.errors import ConfigError, InputError, NonFiniteError, ShapeError
from wbc.ik import DifferentialIK, VelocityLimits, integrate, run_ik, solve_ik

BACKENDS = ("bayes", "qp", "strict", "damped", "hqp")


@pytest.fixture(scope="module")
def iiwa():
    return robots.load("kuka_iiwa")


@pytest.fixture(scope="module")
def planar():
    return robots.load("planar7")


@pytest.fixture(scope="module")
def icub():
    return robots.load("icub", floating_base=True)


def _tip(robot):
    return {"kuka_iiwa": "ee", "planar7": "ee"}.get(robot.name, robot.frames[-1])


def _reachable(robot, frame, seed):
    """A start and a target position that another configuration inside the limits reaches."""
    rng = np.random.default_rng(seed)
    q0 = robot.random_configuration(rng, margin=0.3)
    q1 = robot.random_configuration(rng, margin=0.3)
    return q0, robot.frame_position(q1, frame)


# ------------------------------------------------------------------ one step against the textbook formula
@pytest.mark.parametrize("lam", [1e-4, 1e-1])
def test_one_damped_step_is_the_damped_least_squares_velocity(iiwa, lam):
    """One task, ``damped`` (Σv = I, Σx = λI), zero prior mean, limits off:
    ``v = Jᵀ (J Jᵀ + λI)⁻¹ α (x* − x)/dt`` — the Bayesian update of ``N(0, I)`` by ``J v ~ N(b, λI)``."""
    rng = np.random.default_rng(3)
    frame, dt, alpha = "ee", 0.02, 0.7
    for _ in range(3):
        q = iiwa.random_configuration(rng)
        target = iiwa.frame_position(q, frame) + rng.normal(scale=0.05, size=3)
        task = FrameVelocityTask(iiwa, frame, target, gain=alpha)
        v = solve_ik(iiwa, q, [task], dt, make_solver("damped", lam=lam), limits=None)
        J = iiwa.frame_jacobian(q, frame)[:3]
        e = target - iiwa.frame_position(q, frame)
        ref = J.T @ np.linalg.solve(J @ J.T + lam * np.eye(3), alpha * e / dt)
        np.testing.assert_allclose(v, ref, rtol=1e-9, atol=1e-12 * np.abs(ref).max())


def test_one_damped_step_with_a_posture_prior_moves_from_its_mean(iiwa):
    """With a prior mean ``μ = β (q* − q)/dt``: ``v = μ + Jᵀ (J Jᵀ + λI)⁻¹ (b − J μ)``."""
    rng = np.random.default_rng(4)
    frame, dt, lam = "ee", 0.01, 1e-2
    q, qstar = iiwa.random_configuration(rng), iiwa.random_configuration(rng)
    target = iiwa.frame_position(q, frame) + np.array([0.02, -0.01, 0.03])
    prior = PostureVelocityPrior(qstar, gain=0.2)
    v = solve_ik(iiwa, q, [FrameVelocityTask(iiwa, frame, target)], dt, make_solver("damped", lam=lam),
                 prior=prior, limits=None)
    J = iiwa.frame_jacobian(q, frame)[:3]
    mu = 0.2 * (qstar - q) / dt
    b = (target - iiwa.frame_position(q, frame)) / dt
    ref = mu + J.T @ np.linalg.solve(J @ J.T + lam * np.eye(3), b - J @ mu)
    np.testing.assert_allclose(v, ref, rtol=1e-9, atol=1e-12 * np.abs(ref).max())


def test_inactive_limits_leave_the_damped_step_unchanged(iiwa):
    """Far from every limit (a 1 mm step of 0.1 s), the limited cascade returns the unlimited mean."""
    q = np.zeros(iiwa.nq) + 0.3
    target = iiwa.frame_position(q, "ee") + 1e-3
    task = FrameVelocityTask(iiwa, "ee", target, gain=1.0)
    free = solve_ik(iiwa, q, [task], 0.1, "damped", limits=None)
    limited = solve_ik(iiwa, q, [task], 0.1, "damped")
    np.testing.assert_allclose(limited, free, rtol=1e-9, atol=1e-12)


def test_the_error_contracts_by_one_minus_the_gain_per_step(iiwa):
    """An exact solve removes a fraction α of the error per step, to first order: the ratio of the errors
    after and before one step is ``1 − α + O(|e|)``.  Checked as that: the deviation from ``1 − α`` shrinks
    tenfold with a tenfold smaller error (measured 0.10000 for α = 0.3 and 0.8 at 1 mm → 0.1 mm, tolerance
    0.095–0.105), and at 10 µm it is below 1e-4 (measured 8e-6 and 6e-5)."""
    q = np.full(iiwa.nq, 0.4)
    direction = np.array([1.0, -0.5, 0.5])

    def deviation(alpha, size):
        task = FrameVelocityTask(iiwa, "ee", iiwa.frame_position(q, "ee") + size * direction, gain=alpha, cov=1e-10)
        ik = DifferentialIK(iiwa, [task], "qp")
        e0 = np.linalg.norm(task.error(iiwa, q, 0.0))
        e1 = np.linalg.norm(task.error(iiwa, ik.integrate(q, ik.step(q, 0.01).v, 0.01), 0.0))
        return e1 / e0 - (1 - alpha)

    for alpha in (0.3, 0.8):
        assert 0.095 < deviation(alpha, 1e-4) / deviation(alpha, 1e-3) < 0.105
        assert abs(deviation(alpha, 1e-5)) < 1e-4


def test_a_pd_task_in_first_order_form_gives_the_same_step(iiwa):
    """velocity_task(ExpertPDTask) keeps the coordinates, target and name: the same step as a FrameVelocityTask."""
    q = np.full(iiwa.nq, 0.2)
    target = iiwa.frame_position(q, "ee")[[0, 2]] + 0.01
    pd = ExpertPDTask(iiwa, "ee", target, coords="xz")
    a = solve_ik(iiwa, q, [velocity_task(pd, gain=0.5)], 0.01, "bayes")
    b = solve_ik(iiwa, q, [FrameVelocityTask(iiwa, "ee", target, gain=0.5, coords="xz", name="ee_expert")],
                 0.01, "bayes")
    np.testing.assert_array_equal(a, b)
    assert velocity_task(pd).name == "ee_expert"


# ------------------------------------------------------------------ convergence, every backend
@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("robot_name", ["kuka_iiwa", "planar7"])
def test_a_position_task_converges_under_every_backend(robot_name, backend, iiwa, planar):
    """Integrated kinematically at 100 Hz for 1 s with the robot's limits on, the tip reaches a target that
    a configuration inside the limits reaches (0.8 m away on the iiwa, 5.4 m on planar7) to 1e-9 m
    (tolerance set after seeing 1.3e-15 m or better on every backend; λ = 1e-6 for ``damped``), below
    0.1 mm within 35 steps (measured 24 and 29), with the speed limits active on the way (the first
    steps ask for more) and no limit broken."""
    robot = {"kuka_iiwa": iiwa, "planar7": planar}[robot_name]
    frame = _tip(robot)
    coords = "xyz" if robot_name == "kuka_iiwa" else "xy"
    q0, target = _reachable(robot, frame, seed=11)
    target = target[:3] if coords == "xyz" else target[:2]
    solver = make_solver("damped", lam=1e-6) if backend == "damped" else make_solver(backend)
    ik = DifferentialIK(robot, [FrameVelocityTask(robot, frame, target, gain=0.5, coords=coords)], solver)
    run = run_ik(ik, q0, 0.01, 1.0)
    assert run.ok, run.reason
    assert run.steps == 100 and run.q.shape == (101, robot.nq)
    err = np.linalg.norm(run.errors[ik.tasks[0].name], axis=1)
    assert err[0] > 0.5
    assert err[-1] < 1e-9
    assert np.argmax(err < 1e-4) <= 35
    assert run.worst_speed_ratio > 1 - 1e-9


# ------------------------------------------------------------------ limits
def _limit_breaking_run(robot, backend, limits):
    """A posture prior pulling every joint 1 rad past its upper limit, in a few steps, beside a reachable
    tip task, 1 s at 100 Hz: unlimited, the null space carries the joints past their limits at high speed."""
    lo, hi = robot.position_limits
    prior = PostureVelocityPrior(hi + 1.0, gain=0.5, cov=1.0)
    q0, target = _reachable(robot, "ee", seed=5)
    coords = "xy" if robot.name == "planar7" else "xyz"
    task = FrameVelocityTask(robot, "ee", target[:len(coords)], gain=0.5, coords=coords)
    solver = make_solver("damped", lam=1e-6) if backend == "damped" else make_solver(backend)
    ik = DifferentialIK(robot, [task], solver, prior=prior, limits=limits)
    return run_ik(ik, q0, 0.01, 1.0)


@pytest.mark.parametrize("robot_name", ["kuka_iiwa", "planar7"])
def test_without_limits_the_limit_test_run_breaks_them(robot_name, iiwa, planar):
    run = _limit_breaking_run({"kuka_iiwa": iiwa, "planar7": planar}[robot_name], "qp", None)
    assert not run.ok
    assert run.worst_position_excess > 0.5 and run.worst_speed_ratio > 2


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("robot_name", ["kuka_iiwa", "planar7"])
def test_position_and_speed_limits_hold_along_the_run_under_every_backend(robot_name, backend, iiwa, planar):
    """The same run with the robot's limits on: no reached position past a bound (beyond 1e-9 rad), no
    commanded speed past its limit (beyond 1e-9 relative), and the limits were active: some joint ends within
    1e-3 rad of a bound (γ = 0.5 halves the distance at each step), some step ran a joint at its top speed,
    and the tip task is still met to 1e-3 m (measured ≤ 1.1e-4 m on the iiwa, 3e-6 m on planar7; λ = 1e-6
    for ``damped``: its default 1e-2 (m/s)² leaves 3 cm against the posture's pull)."""
    robot = {"kuka_iiwa": iiwa, "planar7": planar}[robot_name]
    run = _limit_breaking_run(robot, backend, "robot")
    assert run.ok, run.reason
    assert run.worst_position_excess <= 1e-9 and run.worst_speed_ratio <= 1 + 1e-9
    lo, hi = robot.position_limits
    assert (run.q.min(axis=0) >= lo - 1e-9).all() and (run.q.max(axis=0) <= hi + 1e-9).all()
    assert (np.abs(run.v) <= robot.velocity_limits * (1 + 1e-9)).all()
    assert np.minimum(run.q[-1] - lo, hi - run.q[-1]).min() < 1e-3
    assert run.worst_speed_ratio > 1 - 1e-9
    assert np.linalg.norm(run.errors["ee_ik"][-1]) < 1e-3


def test_the_position_bound_halves_the_distance_to_the_limit(planar):
    """One joint 0.1 rad below its upper limit, driven up hard: after one step it is 0.05 rad below (γ = 0.5)."""
    lo, hi = planar.position_limits
    q = 0.5 * (lo + hi)
    q[2] = hi[2] - 0.1
    lim = VelocityLimits(velocity=False).velocity_limits(planar, q, 0.01)
    assert lim.ub[2] == pytest.approx(0.5 * 0.1 / 0.01)
    assert lim.lb[2] == pytest.approx(0.5 * (lo[2] - q[2]) / 0.01)


def test_outside_its_range_a_joint_is_pulled_back_no_faster_than_its_speed_limit(planar):
    lo, hi = planar.position_limits
    q = 0.5 * (lo + hi)
    q[0] = hi[0] + 10.0
    lim = VelocityLimits().velocity_limits(planar, q, 0.01)
    vmax = planar.velocity_limits[0]
    assert lim.lb[0] == -vmax and lim.ub[0] == -vmax


# ------------------------------------------------------------------ floating base
def test_on_the_free_flyer_icub_the_integration_and_the_jacobian_agree(icub):
    """``(x(q ⊕ ε v) − x(q ⊖ ε v)) / 2ε = J v`` for a hand, with ``⊕`` what the loop integrates with:
    a task's Jacobian and the integration mean the same velocity (pinocchio's base twist in the base frame)."""
    rng = np.random.default_rng(2)
    q = icub.random_configuration(rng)
    v = rng.normal(size=icub.nv)
    eps = 1e-6
    for frame in ("l_hand", "r_sole"):
        fd = (icub.frame_position(integrate(icub, q, v, eps), frame)
              - icub.frame_position(integrate(icub, q, -v, eps), frame)) / (2 * eps)
        np.testing.assert_allclose(fd, icub.frame_jacobian(q, frame)[:3] @ v, atol=1e-7)


def test_the_free_flyer_icub_reaches_with_its_hand_through_pin_integrate(icub):
    """A hand task alone on the floating iCub (the base free to move), 100 steps: every step is
    ``pin.integrate(model, q, dt v)`` to rounding, the base quaternion stays unit to 1e-12, the base
    moves, and the hand reaches its target (a 10 cm move) to 1e-6 m."""
    q0 = icub_standing_configuration(icub)
    target = icub.frame_position(q0, "l_hand") + np.array([0.05, 0.05, 0.07])
    ik = DifferentialIK(icub, [FrameVelocityTask(icub, "l_hand", target, gain=0.5)], "qp")
    steps = []
    run = run_ik(ik, q0, 0.01, 1.0, observer=lambda k, s: steps.append(s))
    assert run.ok, run.reason
    assert run.q.shape == (101, icub.nv + 1)
    for k in (0, 1, 50, 99):
        np.testing.assert_allclose(run.q[k + 1], pin.integrate(icub.model, run.q[k], 0.01 * run.v[k]),
                                   rtol=0, atol=1e-14)
    np.testing.assert_allclose(np.linalg.norm(run.q[:, 3:7], axis=1), 1.0, atol=1e-12)
    assert np.linalg.norm(run.q[-1, :3] - q0[:3]) > 1e-3 or np.abs(run.q[-1, 3:6]).max() > 1e-3
    assert np.linalg.norm(run.errors["l_hand_ik"][-1]) < 1e-6
    assert len(steps) == 100


def test_on_the_free_flyer_icub_a_base_speed_bound_keeps_the_hard_soles_in_place(icub):
    """Both soles as hard position tasks (``cov=0``) and a right-hand task (14 cm away, α = 0.3: a first
    step of 4 m/s) over a posture prior, ``bayes``, 100 steps.  The joints' speed limits cut that demand, and
    the free base, which the robot leaves unlimited, takes up the rest: its first step turns it at 43 rad/s
    and the soles, held to first order only, slide 1 cm (asserted > 5 mm: the reason for ``base_speed``).
    With ``VelocityLimits(base_speed=2)`` they slide at most 0.3 mm (asserted < 1 mm).  Both runs end with
    the soles back to 1e-8 m (measured 2e-9 and 1e-10 m) and the hand on its target to 1e-5 m (1.4e-7 m)."""
    q0 = icub_standing_configuration(icub)
    tasks = [FrameVelocityTask(icub, s, icub.frame_position(q0, s), cov=0, name=s) for s in ("l_sole", "r_sole")]
    tasks.append(FrameVelocityTask(icub, "r_hand", icub.frame_position(q0, "r_hand") + [0.1, 0.0, 0.1], gain=0.3))
    slide = {}
    for base_speed in (None, 2.0):
        ik = DifferentialIK(icub, tasks, "bayes", prior=PostureVelocityPrior(q0, 0.05),
                            limits=VelocityLimits(base_speed=base_speed))
        run = run_ik(ik, q0, 0.01, 1.0)
        assert run.ok, run.reason
        slide[base_speed] = max(np.linalg.norm(run.errors[s], axis=1).max() for s in ("l_sole", "r_sole"))
        for sole in ("l_sole", "r_sole"):
            assert np.linalg.norm(run.errors[sole][-1]) < 1e-8
        assert np.linalg.norm(run.errors["r_hand_ik"][0]) > 0.1
        assert np.linalg.norm(run.errors["r_hand_ik"][-1]) < 1e-5
        if base_speed is not None:
            assert np.abs(run.v[:, :6]).max() <= base_speed * (1 + 1e-9)
    assert slide[None] > 5e-3
    assert slide[2.0] < 1e-3


def test_a_posture_prior_on_the_free_flyer_uses_the_manifold_difference(icub):
    rng = np.random.default_rng(8)
    q, qstar = icub.random_configuration(rng), icub.random_configuration(rng)
    g = PostureVelocityPrior(qstar, gain=1.0).velocity_prior(icub, q, 0.0, 0.5)
    np.testing.assert_allclose(icub.difference(icub.integrate(q, 0.5 * g.mean), qstar), 0.0, atol=1e-9)


# ------------------------------------------------------------------ bad input
@pytest.mark.parametrize("dt", [0.0, -0.01, math.nan, math.inf, True, "0.01"])
def test_a_bad_period_is_refused_by_name(iiwa, dt):
    ik = DifferentialIK(iiwa, [FrameVelocityTask(iiwa, "ee", [0.3, 0.0, 0.8])])
    with pytest.raises(InputError, match="dt must be"):
        ik.step(np.zeros(7), dt)
    with pytest.raises(InputError, match="dt must be"):
        run_ik(ik, np.zeros(7), dt, 1.0)
    with pytest.raises(InputError, match="dt must be"):
        integrate(iiwa, np.zeros(7), np.zeros(7), dt)


def test_a_bad_state_is_refused_by_name(iiwa):
    ik = DifferentialIK(iiwa, [FrameVelocityTask(iiwa, "ee", [0.3, 0.0, 0.8])])
    q = np.zeros(7)
    q[3] = np.nan
    with pytest.raises(NonFiniteError, match="q holds NaN"):
        ik.step(q, 0.01)
    with pytest.raises(NonFiniteError, match="q0 holds NaN"):
        run_ik(ik, q, 0.01, 1.0)
    with pytest.raises(ShapeError, match="q must have 7"):
        ik.step(np.zeros(6), 0.01)
    with pytest.raises(InputError, match="t must be"):
        ik.step(np.zeros(7), 0.01, t=math.nan)
    with pytest.raises(InputError, match="duration"):
        run_ik(ik, np.zeros(7), 0.01, -1.0)


def test_bad_configuration_is_refused_by_name(iiwa):
    pd = ExpertPDTask(iiwa, "ee", [0.3, 0.0, 0.8])
    with pytest.raises(ConfigError, match="velocity_task"):
        DifferentialIK(iiwa, [pd])
    with pytest.raises(ConfigError, match="gain"):
        FrameVelocityTask(iiwa, "ee", [0.3, 0.0, 0.8], gain=0.0)
    with pytest.raises(ConfigError, match="gain"):
        VelocityLimits(gain=1.5)
    with pytest.raises(ConfigError, match="base_speed"):
        VelocityLimits(base_speed=-1.0)
    with pytest.raises(ConfigError, match="free-flyer"):
        VelocityLimits(base_speed=1.0).velocity_limits(iiwa, np.zeros(7), 0.01)
    with pytest.raises(ConfigError, match="unique"):
        DifferentialIK(iiwa, [FrameVelocityTask(iiwa, "ee", [0.3, 0, 0.8])] * 2)
    with pytest.raises(ConfigError, match="limits"):
        DifferentialIK(iiwa, [], limits="joint")
    with pytest.raises(InputError, match="target has 3 entries"):
        PostureVelocityPrior(np.zeros(3)).velocity_prior(iiwa, np.zeros(7), 0.0, 0.01)


# ------------------------------------------------------------------ property: the bounds hold on random problems


@pytest.mark.parametrize("backend", BACKENDS)
@settings(max_examples=15)
@given(seed=st.integers(0, 2**32 - 1), dt=st.floats(1e-3, 0.1), gain=st.floats(0.05, 1.0),
       inside=st.booleans())
def test_every_backends_velocity_meets_the_bounds_on_random_problems(planar, backend, seed, dt, gain, inside):
    """Random state (inside the limits, or anywhere within 0.5 rad past them), random target (often out of
    reach), random step and gains, a posture prior pulling elsewhere: ``v`` meets ``lb ≤ v ≤ ub`` to the
    QP's rounding (1e-6 relative), and from a state inside the limits ``q + dt v`` is inside them too."""
    rng = np.random.default_rng(seed)
    lo, hi = planar.position_limits
    q = rng.uniform(lo, hi) if inside else rng.uniform(lo - 0.5, hi + 0.5)
    target = rng.uniform(-8, 8, 2)
    prior = PostureVelocityPrior(rng.uniform(lo - 1, hi + 1), gain=float(rng.uniform(0, 1)))
    ik = DifferentialIK(planar, [FrameVelocityTask(planar, "ee", target, gain=gain, coords="xy")], backend, prior=prior)
    step = ik.step(q, dt)
    assert step.limits.satisfied_by(step.v, rtol=1e-6), step.limits.violation(step.v)
    if inside:
        q1 = ik.integrate(q, step.v, dt)
        assert (q1 >= lo - 1e-9).all() and (q1 <= hi + 1e-9).all()


# ------------------------------------------------------------------ ProMP tasks in first-order form
def _line_promp(robot, q0, rng, n_demos=8):
    """A ProMP over the iiwa tip's position: straight 15 cm moves in 1 s with a smooth-step profile, the end
    point spread by 1 cm between demonstrations."""
    from wbc.promp import ProMP

    x0 = robot.frame_position(q0, "ee")
    times = [np.linspace(0, 1, 101)] * n_demos
    s = 3 * times[0] ** 2 - 2 * times[0] ** 3
    demos = [x0 + np.outer(s, np.array([0.0, 0.1, -0.1]) + rng.normal(scale=0.01, size=3)) for _ in range(n_demos)]
    return ProMP.fit(times, demos, n_basis=8)


def test_a_promp_task_in_first_order_form_follows_the_primitives_mean(iiwa):
    """``velocity_task(FrameProMPTask)``: one step's constraint is ``b = μ_ẋ(t) + α (μ_x(t) − x)/dt`` and
    ``Σ = Σ_ẋẋ(t)`` (checked against the ProMP directly), and a 1.2 s run from the primitive's start follows its
    mean to 1 mm (measured 0.35 mm, at the start: the fitted mean's offset from the demonstrations' common
    start point) and ends on its final mean to 0.1 mm (measured 4e-8 m).  Inactive (None) before its start."""
    from tasks import FrameProMPTask

    rng = np.random.default_rng(0)
    q0 = np.array([0.0, 0.4, 0.0, -1.4, 0.0, 1.0, 0.0])
    promp = _line_promp(iiwa, q0, rng)
    pd = FrameProMPTask(iiwa, "ee", promp.controller(0.01), name="line")
    task = velocity_task(pd, gain=0.5)
    assert task.name == "line" and velocity_task(pd).gain == 1.0
    q = q0 + 0.01
    c = task.velocity_constraint(iiwa, q, 0.3, 0.01)
    y, S = promp.mean(0.3), promp.cov(0.3)
    np.testing.assert_allclose(c.b, y[3:] + 0.5 * (y[:3] - iiwa.frame_position(q, "ee")) / 0.01, rtol=1e-12)
    np.testing.assert_allclose(c.cov, S[3:, 3:], rtol=1e-12)
    np.testing.assert_allclose(c.A, iiwa.frame_jacobian(q, "ee")[:3], rtol=1e-12)
    run = run_ik(DifferentialIK(iiwa, [task], "bayes", prior=PostureVelocityPrior(q0, 0.05)), q0, 0.01, 1.2)
    assert run.ok, run.reason
    err = np.linalg.norm(run.errors["line"], axis=1)
    assert err.max() < 1e-3 and err[-1] < 1e-4
    late = ProMPVelocityTask(task.coordinates, promp, start=0.5, name="late")
    assert late.velocity_constraint(iiwa, q0, 0.4, 0.01) is None and late.error(iiwa, q0, 0.4) is None


def test_a_task_that_starts_later_has_nan_errors_before_it_and_the_run_keeps_its_rows_aligned(iiwa):
    rng = np.random.default_rng(1)
    q0 = np.array([0.0, 0.4, 0.0, -1.4, 0.0, 1.0, 0.0])
    promp = _line_promp(iiwa, q0, rng)
    late = ProMPVelocityTask(FrameVelocityTask(iiwa, "ee", [0, 0, 0]).coordinates, promp, start=0.2, name="late")
    run = run_ik(DifferentialIK(iiwa, [late], "qp"), q0, 0.01, 0.5)
    e = run.errors["late"]
    assert e.shape == (51, 3)
    assert np.isnan(e[:20]).all() and np.isfinite(e[20:]).all()
    np.testing.assert_array_equal(run.q[:21], np.broadcast_to(q0, (21, 7)))  # nothing moves before the start
    with pytest.raises(InputError, match="t0"):
        run_ik(DifferentialIK(iiwa, [late], "qp"), q0, 0.01, 0.5, t0=math.nan)


def test_a_pose_task_in_first_order_form_uses_the_rotation_error():
    """velocity_task on an ExpertPDTask with coords="pose": the rows are [p* − p; log(R* Rᵀ)] α/dt (the PD task's
    own difference), so a step from a rotated start turns the frame towards its target (it once subtracted
    4×4 matrices)."""
    from wbc import so3

    robot = robots.load("kuka_iiwa")
    q = np.array([0.0, 0.4, 0.0, -1.4, 0.0, 1.0, 0.0])
    T = np.eye(4)
    T[:3, :3] = so3.exp(np.array([0.0, 0.0, 0.3])) @ robot.frame_rotation(q, "ee")
    T[:3, 3] = robot.frame_position(q, "ee")
    vt = velocity_task(ExpertPDTask(robot, "ee", target=T, coords="pose"), gain=0.5)
    c = vt.velocity_constraint(robot, q, 0.0, 0.01)
    np.testing.assert_allclose(c.b, 0.5 / 0.01 * np.r_[0.0, 0.0, 0.0, 0.0, 0.0, 0.3], atol=1e-9)
    np.testing.assert_allclose(vt.error(robot, q, 0.0), -np.r_[0.0, 0.0, 0.0, 0.0, 0.0, 0.3], atol=1e-9)
