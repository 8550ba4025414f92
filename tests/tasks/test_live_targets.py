"""Live targets: a task changed between steps gives exactly what a task built with the new values gives.

Posture (prior and task): ``set_target`` of the target, the gains and the covariance.  ProMP tasks and the
joint ProMP prior: ``condition`` / ``set_target`` condition the running primitive (Eq. 1 conditioned) and
rebuild its gains (Eq. 3) through ``policy.with_promp``; ``set_cov_scale`` scales its covariance.
"""

from types import SimpleNamespace

import numpy as np
import pytest

import robots
from tasks import FrameProMPTask, JointProMPPrior, PosturePrior, PostureTask
from wbc.controller import WholeBodyController
from wbc.errors import ConfigError, InputError, ShapeError
from wbc.loop import Observer, run
from wbc.promp import ProMP, RobustController

from ._policies import ConstantPolicy

DT = 5e-3
#: the equivalence tests' control period: the rebuilt gain tables cost per grid step, and 20 ms makes 50
COARSE = 2e-2
Q0 = np.array([0.0, 0.5, 0.0, -1.2, 0.0, 0.9, 0.0])
#: the demonstrations' goals spread around X0 + SHIFT
SHIFT = np.array([0.08, 0.06, -0.05])


@pytest.fixture(scope="module")
def iiwa():
    return robots.load("kuka_iiwa")


def reach_demos(x0: np.ndarray, n: int = 10, seed: int = 0):
    """Minimum-jerk reaches of 1 s from near ``x0`` to goals spread (σ 2 cm) around ``x0 + SHIFT``."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, 101)
    s = 10 * t**3 - 15 * t**4 + 6 * t**5
    demos = []
    for _ in range(n):
        start = x0 + 0.002 * rng.standard_normal(3)
        goal = x0 + SHIFT + 0.02 * rng.standard_normal(3)
        bump = 0.01 * rng.standard_normal(3)
        demos.append(start + np.outer(s, goal - start) + np.outer(np.sin(np.pi * t), bump))
    return [t] * n, demos


@pytest.fixture(scope="module")
def reach(iiwa):
    x0 = iiwa.frame_position(Q0, "ee")
    ts, ys = reach_demos(x0)
    return x0, ProMP.fit(ts, ys, n_basis=10)


def states(robot, n=4, seed=3):
    rng = np.random.default_rng(seed)
    return [(Q0 + 0.2 * rng.standard_normal(robot.nv), rng.standard_normal(robot.nv)) for _ in range(n)]


def assert_same_constraint(a, b):
    assert np.array_equal(a.A, b.A) and np.array_equal(a.b, b.b) and np.array_equal(a.cov, b.cov)


# ------------------------------------------------------------------------------------------------ posture

def test_posture_prior_set_target_gives_the_prior_built_with_the_new_values(iiwa):
    prior = PosturePrior(Q0, kp=10.0, cov=1.0)
    new = Q0 + 0.3
    cases = [  # (set_target keywords, the constructor's keywords)
        ({"target": new}, {"kp": 10.0, "cov": 1.0}),
        ({"kp": 40.0}, {"kp": 40.0, "cov": 1.0}),                       # kd left at critical follows kp
        ({"kd": 3.0, "cov": [0.5] * 7}, {"kp": 40.0, "kd": 3.0, "cov": [0.5] * 7}),
        ({"kp": 90.0}, {"kp": 90.0, "kd": 3.0, "cov": [0.5] * 7}),      # an explicit kd stays
    ]
    for change, built in cases:
        prior.set_target(**change)
        fresh = PosturePrior(new, **built)
        for q, qd in states(iiwa):
            a, b = prior.prior(iiwa, q, qd, 0.0), fresh.prior(iiwa, q, qd, 0.0)
            assert np.array_equal(a.mean, b.mean) and np.array_equal(a.cov, b.cov)
    assert prior.kp == 90.0 and prior.kd == 3.0 and np.array_equal(prior.target, new)


def test_posture_task_set_target_gives_the_task_built_with_the_new_values(iiwa):
    task = PostureTask([0.1, -0.2], kp=20.0, cov=1e-2, joints=[1, 3], name="elbow")
    task.set_target([0.4, -0.5], kp=30.0, cov=[1e-3, 2e-3])
    fresh = PostureTask([0.4, -0.5], kp=30.0, cov=[1e-3, 2e-3], joints=[1, 3], name="elbow")
    for q, qd in states(iiwa):
        assert_same_constraint(task.constraint(iiwa, q, qd, 0.0), fresh.constraint(iiwa, q, qd, 0.0))
        assert np.array_equal(task.error(iiwa, q, qd, 0.0), fresh.error(iiwa, q, qd, 0.0))


def test_a_refused_posture_change_leaves_the_task_as_it_was(iiwa):
    prior = PosturePrior(Q0, kp=10.0)
    q, qd = states(iiwa, 1)[0]
    before = prior.prior(iiwa, q, qd, 0.0)
    with pytest.raises(ShapeError, match="7 entries, the new one 6"):
        prior.set_target(Q0[:6], kp=50.0)
    with pytest.raises(InputError, match="kd must be a non-negative number"):
        prior.set_target(Q0 + 1.0, kd=-1.0)
    with pytest.raises(InputError, match="posture cov"):
        prior.set_target(Q0 + 1.0, cov=-np.eye(7))
    with pytest.raises(InputError):
        prior.set_target([0.0] * 6 + [np.nan])
    after = prior.prior(iiwa, q, qd, 0.0)
    assert np.array_equal(before.mean, after.mean) and np.array_equal(before.cov, after.cov)
    prior.target[0] = 1.0  # a copy: the prior's own target stays
    assert np.array_equal(prior.target, Q0)


def test_posture_tasks_that_do_not_fit_the_robot_are_refused_when_they_join(iiwa):
    with pytest.raises(ShapeError, match="nq = 7"):
        WholeBodyController(iiwa, PosturePrior(np.zeros(5)), [], limits=None)
    ctl = WholeBodyController(iiwa, PosturePrior(Q0), [], limits=None)
    with pytest.raises(ShapeError, match="joint index 9"):
        ctl.add_task(PostureTask([0.0], joints=[9], name="wrong"))
    with pytest.raises(ShapeError, match="nq = 7"):
        ctl.set_prior(PosturePrior(np.zeros(5)))


# -------------------------------------------------------------------------------------------- ProMP tasks

def policies(promp: ProMP):
    """The two built-in policies, built from scratch for ``promp``."""
    plain = promp.controller(COARSE)
    return {"plain": plain, "robust": RobustController(plain, K_sc=(80.0, 18.0), beta=2.0)}


@pytest.mark.parametrize("kind", ["plain", "robust"])
def test_conditioning_a_running_promp_task_gives_the_task_built_with_the_conditioned_primitive(iiwa, reach, kind):
    x0, promp = reach
    start = 0.25
    task = FrameProMPTask(iiwa, "ee", policies(promp)[kind], name="ee", start=start)
    goal, via = x0 + SHIFT + [0.03, -0.02, 0.01], x0 + [0.05, 0.0, 0.0]
    task.set_target(goal, 1e-6)                                  # at the end of the run, start + 1 s
    vp_goal = promp.via_point(promp.duration, goal, 1e-6)
    fresh = FrameProMPTask(iiwa, "ee", policies(promp.condition(promp.duration, goal, 1e-6))[kind], name="ee",
                           start=start)
    for q, qd in states(iiwa):
        for t in (0.3, 0.7, 1.2):
            assert_same_constraint(task.constraint(iiwa, q, qd, t), fresh.constraint(iiwa, q, qd, t))
    # a via-point adds to the target; a second target replaces the first
    task.condition(start + 0.5, via, [1e-5, 1e-5, 1e-5])
    goal2 = goal + 0.01
    task.set_target(goal2, 1e-6)
    assert [v.target for v in task.via_points] == [False, True]
    both = promp.condition_on([promp.via_point(0.5, via, 1e-5), promp.via_point(promp.duration, goal2, 1e-6)])
    fresh = FrameProMPTask(iiwa, "ee", policies(both)[kind], name="ee", start=start)
    for q, qd in states(iiwa, seed=5):
        t = 0.9
        assert_same_constraint(task.constraint(iiwa, q, qd, t), fresh.constraint(iiwa, q, qd, t))
        np.testing.assert_array_equal(task.error(iiwa, q, qd, t), fresh.error(iiwa, q, qd, t))
    assert not np.allclose(vp_goal.value, goal2)
    task.clear_via_points()
    fresh = FrameProMPTask(iiwa, "ee", policies(promp)[kind], name="ee", start=start)
    q, qd = states(iiwa, 1)[0]
    assert_same_constraint(task.constraint(iiwa, q, qd, 0.6), fresh.constraint(iiwa, q, qd, 0.6))


def test_the_conditioned_primitive_and_its_controller_pass_the_via_point(iiwa, reach):
    """The conditioned ProMP's mean at the via time is the via-point (hard: to 1e-9 m), and so is the mean
    that its rebuilt controller propagates through the discrete plant (the design's contract: the closed
    loop reproduces the ProMP's moments; measured 5e-7 m here, asserted to 1e-5 m)."""
    x0, promp = reach
    task = FrameProMPTask(iiwa, "ee", promp.controller(DT), name="ee")
    via = x0 + [0.06, 0.02, -0.04]
    task.condition(0.6, via)
    p = task.policy.promp
    np.testing.assert_allclose(p.mean(0.6)[:3], via, atol=1e-9)
    assert np.abs(p.cov(0.6)[:3, :3]).max() < 1e-12
    ctrl = task.policy
    m, _ = ctrl.propagate()
    k = int(round(0.6 / DT))
    np.testing.assert_allclose(m[k, :3], via, atol=1e-5)
    assert np.linalg.norm(promp.mean(0.6)[:3] - via) > 0.02  # the change was one


class ChangeAt(Observer):
    """Call ``change()`` at the first state at or after ``t`` (s), before the control step from it."""

    def __init__(self, t, change):
        self.t, self.change, self.done = t, change, None

    def state(self, k, t, q, qd):
        if self.done is None and t >= self.t - 1e-12:
            self.change()
            self.done = t


def test_a_goal_moved_mid_run_is_reached_in_closed_loop(iiwa, reach):
    """The iiwa (kinematic plant, 5 ms) runs the reach ProMP (robust tracking) over a posture prior; at
    0.4 s its goal is set, 6 cm off the demonstrations' mean goal (3 σ).  The end effector ends 0.32 mm
    from it (measured; asserted 1 mm).  The control run sets the mean goal itself at 0.4 s and ends
    0.36 mm from that, 5.8 cm from the moved one (asserted > 5 cm).  (Left alone, the primitive ends
    3.9 cm from its mean goal: its 2 cm spread there leaves the posture prior a say; the hard via-point
    takes that say away.)"""
    x0, promp = reach
    mean_goal = promp.mean(promp.duration)[:3]
    moved = mean_goal + [0.03, -0.04, 0.03]

    def final_ee(goal):
        policy = RobustController(promp.controller(DT), K_sc=(100.0, 20.0))
        task = FrameProMPTask(iiwa, "ee", policy, name="ee")
        ctl = WholeBodyController(iiwa, PosturePrior(Q0, kp=5.0, cov=1.0), [task], "bayes", dt=DT)
        plant = robots.KinematicPlant(iiwa, dt=DT)
        change = ChangeAt(0.4, lambda: task.set_target(goal, 1e-8))
        out = run(ctl, plant, Q0, None, promp.duration, mode="acceleration", observers=[change])
        assert out.ok, out.reason
        assert change.done == pytest.approx(0.4) and len(task.via_points) == 1
        return iiwa.frame_position(out.q, "ee")

    to_moved, to_mean = final_ee(moved), final_ee(mean_goal)
    assert np.linalg.norm(to_moved - moved) < 1e-3
    assert np.linalg.norm(to_mean - mean_goal) < 1e-3
    assert np.linalg.norm(to_mean - moved) > 0.05


def test_the_joint_promp_prior_conditions_as_a_prior_built_with_the_conditioned_primitive(iiwa):
    rng = np.random.default_rng(2)
    t = np.linspace(0.0, 1.0, 101)
    demos = [Q0 + np.outer(t, 0.3 * rng.standard_normal(7)) for _ in range(12)]
    promp = ProMP.fit([t] * 12, demos, n_basis=8)
    prior = JointProMPPrior(promp.controller(COARSE), name="joints")
    goal = Q0 + 0.1
    prior.set_target(goal, 1e-6)
    fresh = JointProMPPrior(promp.condition(1.0, goal, 1e-6).controller(COARSE), name="joints")
    for q, qd in states(iiwa):
        a, b = prior.prior(iiwa, q, qd, 0.5), fresh.prior(iiwa, q, qd, 0.5)
        assert np.array_equal(a.mean, b.mean) and np.array_equal(a.cov, b.cov)
    with pytest.raises(ShapeError, match="7 dimensions but the robot has 3"):
        prior.check_robot(SimpleNamespace(nq=3, nv=3))


def test_cov_scale_scales_the_covariance_and_a_live_scale_equals_a_built_one(iiwa, reach):
    _, promp = reach
    pol = promp.controller(COARSE)
    task, one = FrameProMPTask(iiwa, "ee", pol, name="ee"), FrameProMPTask(iiwa, "ee", pol, name="ee")
    task.set_cov_scale(25.0)
    built = FrameProMPTask(iiwa, "ee", pol, name="ee", cov_scale=25.0)
    q, qd = states(iiwa, 1)[0]
    a, b, c = (x.constraint(iiwa, q, qd, 0.5) for x in (task, built, one))
    assert_same_constraint(a, b)
    assert np.array_equal(a.cov, 25.0 * c.cov) and np.array_equal(a.b, c.b)
    for bad in (0.0, -1.0, np.nan, True, "2"):
        with pytest.raises(InputError, match="cov_scale must be a positive number"):
            task.set_cov_scale(bad)
    assert task.cov_scale == 25.0


def test_assigning_a_policy_is_checked_and_takes_effect(iiwa, reach):
    _, promp = reach
    task = FrameProMPTask(iiwa, "ee", promp.controller(COARSE), name="ee")
    task.condition(0.5, promp.mean(0.5)[:3] + 0.01)
    other = policies(promp.condition(1.0, promp.mean(1.0)[:3] - 0.02))["robust"]
    task.policy = other
    assert task.via_points == () and task.policy is other
    fresh = FrameProMPTask(iiwa, "ee", other, name="ee")
    q, qd = states(iiwa, 1)[0]
    assert_same_constraint(task.constraint(iiwa, q, qd, 0.4), fresh.constraint(iiwa, q, qd, 0.4))
    with pytest.raises(ShapeError, match="the policy has 2 dimensions but the task has 3"):
        task.policy = ConstantPolicy(2, np.random.default_rng(0))
    assert task.policy is other


def test_bad_conditioning_is_refused_by_name_and_changes_nothing(iiwa, reach):
    x0, promp = reach
    task = FrameProMPTask(iiwa, "ee", promp.controller(COARSE), name="ee", start=0.5)
    q, qd = states(iiwa, 1)[0]
    before = task.constraint(iiwa, q, qd, 0.9)
    with pytest.raises(InputError, match=r"'ee'.*within the primitive's run \[0.5, 1.5\] s"):
        task.condition(0.2, x0)
    with pytest.raises(InputError, match="within the primitive's run"):
        task.set_target(x0, t=2.0)
    with pytest.raises(InputError, match="within the primitive's run"):
        task.condition(np.nan, x0)
    with pytest.raises(ShapeError):
        task.set_target(x0[:2])
    with pytest.raises(InputError, match="dims"):
        task.condition(1.0, [0.0], dims=[7])
    with pytest.raises(InputError, match="via-point cov"):
        task.set_target(x0, cov=-1.0)
    assert task.via_points == ()
    assert_same_constraint(task.constraint(iiwa, q, qd, 0.9), before)
    user = FrameProMPTask(iiwa, "ee", ConstantPolicy(3, np.random.default_rng(0)), name="user")
    with pytest.raises(InputError, match="ConstantPolicy cannot be conditioned"):
        user.set_target(x0)
    with pytest.raises(ConfigError, match="3 dimensions, the ProMP over 7"):
        promp.controller(COARSE).with_promp(ProMP.fit([np.linspace(0, 1, 20)] * 10,
                                                      [np.random.default_rng(i).standard_normal((20, 7))
                                                       for i in range(10)], n_basis=3))


def test_a_policy_prepared_off_the_loop_installs_as_condition_would(iiwa, reach):
    """prepare() builds what condition()/set_target() install, without touching the task; install() then
    costs an assignment.  A prepared policy made stale by a change in between is refused."""
    x0, promp = reach
    task = FrameProMPTask(iiwa, "ee", promp.controller(COARSE), name="ee")
    q, qd = states(iiwa, 1)[0]
    before = task.constraint(iiwa, q, qd, 0.5)
    prepared = task.prepare(1.0, x0 + SHIFT, 1e-6, target=True)
    assert task.via_points == ()
    assert_same_constraint(task.constraint(iiwa, q, qd, 0.5), before)  # nothing changed yet
    task.install(prepared)
    twin = FrameProMPTask(iiwa, "ee", promp.controller(COARSE), name="ee")
    twin.set_target(x0 + SHIFT, 1e-6)
    assert_same_constraint(task.constraint(iiwa, q, qd, 0.5), twin.constraint(iiwa, q, qd, 0.5))
    stale = task.prepare(0.5, x0, 1e-4)
    task.condition(0.3, x0, 1e-4)
    with pytest.raises(InputError, match="an earlier state of the task; prepare it again"):
        task.install(stale)
    with pytest.raises(InputError, match="another task"):
        twin.install(task.prepare(0.5, x0, 1e-4))
