"""The planned step (wbc.plan, the controller's fused route) against the general path, bit for bit.

The plan evaluates the compiled tasks' laws on stacked rows with the tasks' own operations in the tasks'
order, and calls the cascade and the inverse dynamics directly: its numbers must be those of
``WholeBodyController._general_step`` (every task's own ``constraint``, the backend's ``solve``) exactly —
``np.array_equal``, no tolerance — on random states, for every backend, with and without limits, on fixed
bases and on the floating iCub with contacts.
"""

from __future__ import annotations

import numpy as np
import pytest

import robots
from tasks import ExpertPDTask, FunctionTask, PosturePrior
from wbc.controller import WholeBodyController
from wbc.errors import InputError
from wbc.solvers import make_solver

BACKENDS = (("bayes", {}), ("qp", {"backend": "daqp"}), ("strict", {}), ("damped", {"lam": 1e-2}), ("hqp", {}))
FRAMES = {"planar7": (("ee", "xy"),), "planar_two_arm": (("left_ee", "xy"), ("right_ee", "xy"), ("hip", "x")),
          "kuka_iiwa": (("ee", "xyz"),), "icub": (("left_hand", "xyz"), ("right_hand", "xz"))}


@pytest.fixture(scope="module", params=sorted(FRAMES))
def robot(request):
    return robots.load(request.param)


from comparisons.bench.control import nominal as _nominal  # noqa: E402  (a posture away from limits)


def _controller(robot, solver, limits, extra=()):
    q0 = _nominal(robot)
    tasks = []
    for i, (frame, coords) in enumerate(FRAMES[robot.name]):
        rows = ["xyz".index(c) for c in coords]
        x = robot.frame_position(q0, frame)[rows]
        kp = 100.0 if i else np.linspace(50.0, 150.0, len(rows))
        tasks.append(ExpertPDTask(robot, frame, target=x + 0.05, kp=kp, cov=1e-3 * (1 + i), coords=coords,
                                  name=frame, target_velocity=0.1 * np.ones(len(rows))))
    tasks += list(extra)
    return WholeBodyController(robot, PosturePrior(q0, kp=10.0, cov=1.0), tasks, make_solver(*solver[:1], **solver[1]),
                               limits="robot" if limits else None, dt=1e-3)


def _states(robot, n, seed):
    rng = np.random.default_rng(seed)
    q0 = _nominal(robot)
    lo, hi = robot.position_limits
    return [(np.clip(q0 + 0.3 * rng.standard_normal(robot.nv), lo, hi), 0.5 * rng.standard_normal(robot.nv),
             float(rng.uniform(0, 2))) for _ in range(n)]


def _planned_and_general(ctrl, q, qd, t):
    """``ctrl.step`` (checked to have taken the plan: the general path not called) and the general path."""
    general = ctrl._general_step
    calls = []
    ctrl._general_step = lambda *a: calls.append(a) or general(*a)
    try:
        planned = ctrl.step(q, qd, t)
    finally:
        del ctrl._general_step
    assert not calls, "the planned step fell back to the general path"
    return planned, general(q, qd, t)


def _same(a, b):
    """Two control steps with the same numbers, to the bit (and the same diagnostics)."""
    assert np.array_equal(a.qdd, b.qdd) and np.array_equal(a.u, b.u)
    assert np.array_equal(a.result.cov, b.result.cov)
    assert np.array_equal(a.prior.mean, b.prior.mean) and np.array_equal(a.prior.cov, b.prior.cov)
    assert [c.name for c in a.constraints] == [c.name for c in b.constraints]
    assert [c.hard for c in a.constraints] == [c.hard for c in b.constraints]
    for c, d in zip(a.constraints, b.constraints):
        assert np.array_equal(c.A, d.A) and np.array_equal(c.b, d.b) and np.array_equal(c.cov, d.cov)
    assert [x.as_dict() for x in a.result.diagnostics] == [x.as_dict() for x in b.result.diagnostics]
    assert a.result.info.keys() == b.result.info.keys()
    if (a.forces is None) != (b.forces is None):
        raise AssertionError("forces on one path only")
    if a.forces is not None:
        assert np.array_equal(a.forces, b.forces)


@pytest.mark.parametrize("limits", [False, True])
@pytest.mark.parametrize("solver", BACKENDS, ids=[b[0] for b in BACKENDS])
def test_planned_step_equals_general_path(robot, solver, limits):
    ctrl = _controller(robot, solver, limits)
    assert ctrl.plan.all_compiled
    for q, qd, t in _states(robot, 6, 1):
        _same(*_planned_and_general(ctrl, q, qd, t))


@pytest.mark.parametrize("solver", BACKENDS, ids=[b[0] for b in BACKENDS])
def test_a_hard_pd_task_is_hard_on_the_plan(solver):
    """A PD task with ``cov = 0`` under a soft one: the plan knows it is hard when it is built (the step
    then does not ask its covariance), and the step equals the general path's."""
    robot = robots.load("planar_two_arm")
    q0 = _nominal(robot)
    hard = ExpertPDTask(robot, "hip", target=robot.frame_position(q0, "hip")[:1] + 0.02, kp=50.0, cov=0.0,
                        coords="x", name="hip_hard")
    ctrl = _controller(robot, solver, False, extra=(hard,))
    assert ctrl.plan.all_compiled
    for q, qd, t in _states(robot, 4, 3):
        a, b = _planned_and_general(ctrl, q, qd, t)
        _same(a, b)
        assert [c.hard for c in a.constraints] == [False, False, False, True]


def test_function_task_and_timed_target_take_the_general_path_inside_the_plan(robot):
    """A FunctionTask between compiled tasks, and a target that moves with time (evaluated per step)."""
    frame = FRAMES[robot.name][0][0]

    def wrist(rob, q, qd, t):
        J = rob.frame_jacobian(q, frame)[1:2]
        return J, -5.0 * (J @ qd) - rob.frame_jdot_qd(q, qd, frame)[1:2], [[1e-2]]

    moving = ExpertPDTask(robot, frame, target=lambda t: np.array([0.3 + 0.1 * np.sin(t)]), coords="x",
                          cov=lambda t: np.array([[1e-3 + t]]), name="moving")
    for solver in (("bayes", {}), ("qp", {"backend": "daqp"})):
        ctrl = _controller(robot, solver, True, extra=[FunctionTask("wrist", wrist), moving])
        assert ctrl.plan.compiled[-2:] == (False, True)
        for q, qd, t in _states(robot, 4, 2):
            _same(*_planned_and_general(ctrl, q, qd, t))


def test_live_changes_rebuild_the_plan():
    """add_task, set_target (through the task), set_prior: the next planned step is the general path's."""
    robot = robots.load("kuka_iiwa")
    ctrl = _controller(robot, ("bayes", {}), True)
    q, qd, t = _states(robot, 1, 3)[0]
    plan = ctrl.plan
    ctrl.tasks[0].set_target(np.array([0.2, 0.1, 0.5]), kp=30.0)
    _same(*_planned_and_general(ctrl, q, qd, t))
    assert ctrl.plan is not plan
    ctrl.add_task(ExpertPDTask(robot, "ee", target=np.array([0.4]), coords="z", name="z"), 0)
    assert ctrl.plan.tasks[0].name == "z"
    _same(*_planned_and_general(ctrl, q, qd, t))
    ctrl.set_prior(PosturePrior(np.zeros(robot.nq), kp=3.0, cov=0.5))
    ctrl.prior_task.set_target(kd=1.0)
    _same(*_planned_and_general(ctrl, q, qd, t))
    ctrl.remove_task("z")
    _same(*_planned_and_general(ctrl, q, qd, t))


def test_floating_icub_with_contacts_every_backend():
    from comparisons.bench.control import floating_problem, floating_states

    robot = robots.load("icub", floating_base=True)
    q0, contacts, tasks, _, _ = floating_problem(robot)
    states = floating_states(robot, q0, ("l_sole", "r_sole", "l_hand"), 3, 4)
    for name, opts, form in (("bayes", {}, "two_stage"), ("qp", {"backend": "daqp"}, "two_stage"),
                             ("qp", {"backend": "daqp"}, "joint"), ("hqp", {}, "joint"), ("damped", {}, "two_stage")):
        ctrl = WholeBodyController(robot, PosturePrior(q0, kp=10.0, cov=1.0), tasks, make_solver(name, **opts),
                                   contacts=contacts, contact_formulation=form, dt=1e-3)
        assert ctrl.plan.compiled == (True,) and ctrl.plan.prior_law is None  # a free base: the prior's own
        for q, qd in states:
            _same(*_planned_and_general(ctrl, q, qd, 0.5))


def test_non_finite_state_is_named_as_before():
    robot = robots.load("planar7")
    ctrl = _controller(robot, ("bayes", {}), False)
    q, qd, t = _states(robot, 1, 5)[0]
    q[3] = np.nan
    with pytest.raises(InputError, match=r"q"):
        ctrl.step(q, qd, t)
    with pytest.raises(InputError, match="finite time"):
        ctrl.step(np.zeros(robot.nq), qd, float("inf"))


def test_calls_per_step_counts_python_and_builtin_calls():
    from comparisons.bench.control import calls_per_step

    def f(q, qd):
        len(q), len(qd)  # two builtins
        return q @ qd    # an operator: not a call

    assert calls_per_step(f, [(np.ones(3), np.ones(3))] * 4) == 3.0


def test_icub_bayes_step_is_at_most_25_calls():
    """Issue 15's target: the planned iCub ``bayes`` step of ``wbc bench control`` (both hands over a posture
    prior), at most 25 function calls as cProfile counts them (23 when this test was written; the general
    path takes 116).  The count is the compiled route's: on the numpy kernel (no C compiler, or
    ``WBC_KERNEL=numpy``) the step takes the general path and the test does not apply."""
    from comparisons.bench.control import calls_per_step, controller, nominal
    from wbc.solvers import cascade

    if cascade.KERNEL != "compiled":
        pytest.skip("the compiled kernel is not in use here (not built, or WBC_KERNEL=numpy)")
    robot = robots.load("icub")
    ctrl = controller(robot, make_solver("bayes"))
    rng = np.random.default_rng(0)
    states = [(nominal(robot) + 0.05 * rng.standard_normal(robot.nv), 0.1 * rng.standard_normal(robot.nv))
              for _ in range(5)]
    assert calls_per_step(lambda q, qd: ctrl.step(q, qd, 0.0), states) <= 25
    assert calls_per_step(lambda q, qd: ctrl._general_step(q, qd, 0.0), states) > 50


def test_qp_constant_covariance_factors_cached_give_the_same_bits():
    """``qp`` factors a constant covariance (a read-only array owning its data: a task's, the prior's) once;
    a step on the cached factors equals a step that computes them afresh, to the bit, and a per-step
    (writeable) covariance is never cached."""
    from wbc.solvers import qp as qp_module

    robot = robots.load("kuka_iiwa")
    ctrl = _controller(robot, ("qp", {"backend": "daqp"}), True)
    states = _states(robot, 3, 6)
    for q, qd, t in states:
        qp_module._CONSTANT.clear()
        fresh = ctrl.step(q, qd, t)
        assert len(qp_module._CONSTANT) == 2  # the prior's Σq⁻¹ and the task's Cholesky factor
        _same(ctrl.step(q, qd, t), fresh)
    writeable = np.eye(3)
    assert qp_module._cached(writeable, lambda a: object()) is not qp_module._cached(writeable, lambda a: object())


class _ProtocolRobot:
    """A robot with the protocol's methods only (no ``frame_pass``, ``frame_state``, ``update``,
    ``inverse_dynamics``): the plan reads its frames one method at a time."""

    _names = ("name", "nq", "nv", "frames", "joint_names", "frame_position", "frame_rotation", "frame_jacobian",
              "frame_jdot_qd", "com_position", "com_jacobian", "com_jdot_qd", "mass_matrix", "nonlinear_effects",
              "position_limits", "velocity_limits", "torque_limits", "frame_id", "neutral")

    def __init__(self, robot):
        self._robot = robot

    def __getattr__(self, name):
        if name not in self._names:
            raise AttributeError(name)
        return getattr(self._robot, name)


def test_a_robot_without_frame_pass_takes_the_plan_through_the_protocol():
    robot = _ProtocolRobot(robots.load("kuka_iiwa"))
    for solver in (("bayes", {}), ("hqp", {})):
        for limits in (False, True):
            ctrl = _controller(robot, solver, limits)
            assert ctrl.plan.all_compiled and not ctrl.plan.kinematics
            for q, qd, t in _states(robot, 3, 7):
                _same(*_planned_and_general(ctrl, q, qd, t))


def test_the_plans_compiled_laws_equal_its_numpy_route(robot):
    """``wbc._plan.laws`` (the gather, the PD laws and the posture mean in C) against the plan's numpy route
    on the same plan: the same prior and constraints, to the bit, with timed targets among the tasks; a
    non-finite value gives None on both routes."""
    from wbc import kernels

    if kernels.PLAN is None:
        pytest.skip("wbc._plan is not in use here (not built, or WBC_KERNEL=numpy)")
    q0 = _nominal(robot)
    frame, coords = FRAMES[robot.name][0]
    rows = ["xyz".index(c) for c in coords]
    moving = ExpertPDTask(robot, frame, target=lambda t: robot.frame_position(q0, frame)[rows] + 0.01 * t,
                          kp=30.0, cov=1e-2, coords=coords, name="moving")
    ctrl = _controller(robot, ("bayes", {}), False, extra=[moving])
    plan = ctrl._plan
    assert plan._kernel is kernels.PLAN and plan.all_compiled
    for q, qd, t in _states(robot, 6, 11):
        a = plan.terms(q, qd, t)
        plan._kernel = None
        try:
            b = plan.terms(q, qd, t)
        finally:
            plan._kernel = kernels.PLAN
        assert np.array_equal(a[0].mean, b[0].mean) and a[0].cov is b[0].cov
        assert [c.name for c in a[1]] == [c.name for c in b[1]]
        for c, d in zip(a[1], b[1], strict=True):
            assert c.A.tobytes() == d.A.tobytes() and c.b.tobytes() == d.b.tobytes() and np.array_equal(c.cov, d.cov)
    q, qd, _ = _states(robot, 1, 12)[0]
    plan._T[0] = np.inf  # an overflowing target
    try:
        assert plan.terms(q, qd, 0.0) is None
        plan._kernel = None
        assert plan.terms(q, qd, 0.0) is None
    finally:
        plan._kernel = kernels.PLAN
        ctrl._replan()
