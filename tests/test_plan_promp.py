"""ProMP tasks on the plan (wbc.plan's policy laws) against the general path, bit for bit.

A :class:`tasks.JointProMPPrior` and :class:`tasks.FrameProMPTask` with a validated policy (a ProMP controller,
plain or with robust tracking, Eq. 3 and Eq. 10–12) take the plan's compiled route; their numbers must be
those of the tasks' own ``prior`` / ``constraint`` and the backend's ``solve`` exactly (``np.array_equal``) —
on random states, inside and outside a task's ``[start, end)``, with a covariance scale, for every backend,
with and without limits, and after a live change (a via-point, a new scale), which rebuilds the plan.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import pytest

import robots
from tasks import FrameProMPTask, FunctionTask, JointProMPPrior
from tasks.policy import policy_law
from wbc.controller import WholeBodyController
from wbc.plan import FramePolicyLaw, JointPolicyLaw
from wbc.promp import ProMP
from wbc.promp.robust import RobustController
from wbc.solvers import make_solver

from tests.test_plan import BACKENDS, _nominal, _planned_and_general, _same

DT = 1e-2  # the controllers' grid (s): coarse, so that building them is cheap
FRAMES = {"kuka_iiwa": (("ee", "xyz"),), "planar_two_arm": (("left_ee", "xy"), ("right_ee", "y"))}


def _promp(values0: np.ndarray, seed: int, n_basis: int = 6) -> ProMP:
    """A ProMP from 8 smooth demonstrations around ``values0`` (d,), 1 s long (Σ_w shrunk to its diagonal:
    full rank, so that ``qp`` can invert the prior)."""
    return _fitted(tuple(values0.tolist()), seed, n_basis)


@lru_cache(maxsize=None)
def _fitted(values0: tuple[float, ...], seed: int, n_basis: int) -> ProMP:
    values0 = np.asarray(values0)
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, 60)
    demos = []
    for _ in range(8):
        a, b = rng.normal(0.0, 0.05, (2, values0.shape[0]))
        demos.append(values0 + np.outer(np.sin(np.pi * t), a) + np.outer(t, b) + 1e-3 * rng.standard_normal(
            (t.shape[0], values0.shape[0])))
    return ProMP.fit([t] * 8, demos, n_basis=n_basis, shrinkage=0.5, shrinkage_target="diagonal")


_POLICIES: dict[tuple[int, bool], object] = {}


def _policy(promp: ProMP, robust: bool):
    """The ProMP's controller at DT (robust tracking around it if asked), built once per ProMP."""
    key = (id(promp), robust)
    if key not in _POLICIES:
        ctrl = promp.controller(DT)
        _POLICIES[key] = RobustController(ctrl, K_sc=(25.0, 10.0)) if robust else ctrl
    return _POLICIES[key]


def _controller(robot, solver, limits, robust):
    q0 = _nominal(robot)
    prior = JointProMPPrior(_policy(_promp(q0, 1), robust), name="joint")
    tasks = []
    for i, (frame, coords) in enumerate(FRAMES[robot.name]):
        rows = ["xyz".index(c) for c in coords]
        x0 = robot.frame_position(q0, frame)[rows]
        # the second task is active on [0.2, 0.7) s only, with its covariance scaled
        kw = {"start": 0.2, "cov_scale": 3.0} if i else {}
        task = FrameProMPTask(robot, frame, _policy(_promp(x0, 2 + i), robust), coords=coords, name=frame, **kw)
        if i:
            task.end = 0.7
        tasks.append(task)
    return WholeBodyController(robot, prior, tasks, make_solver(solver[0], **solver[1]),
                               limits="robot" if limits else None, dt=DT)


def _states(robot, times, seed):
    rng = np.random.default_rng(seed)
    q0 = _nominal(robot)
    lo, hi = robot.position_limits
    return [(np.clip(q0 + 0.1 * rng.standard_normal(robot.nv), lo, hi), 0.3 * rng.standard_normal(robot.nv),
             float(t)) for t in times]


TIMES = (0.0, 0.1, 0.25, 0.69, 0.7, 0.95, 1.4)  # before, inside and after the second task's window, past T


@pytest.fixture(scope="module", params=sorted(FRAMES))
def robot(request):
    return robots.load(request.param)


@pytest.mark.parametrize("robust", [False, True], ids=["plain", "robust"])
@pytest.mark.parametrize("limits", [False, True])
@pytest.mark.parametrize("solver", BACKENDS, ids=[b[0] for b in BACKENDS])
def test_promp_tasks_take_the_plan_and_equal_the_general_path(robot, solver, limits, robust):
    ctrl = _controller(robot, solver, limits, robust)
    assert ctrl.plan.all_compiled and isinstance(ctrl.plan.prior_law, JointPolicyLaw)
    for q, qd, t in _states(robot, TIMES, 3):
        planned, general = _planned_and_general(ctrl, q, qd, t)
        _same(planned, general)
        if len(ctrl.tasks) > 1:
            assert ("right_ee" in [c.name for c in planned.constraints]) == (0.2 <= t < 0.7)


def test_live_changes_of_a_promp_task_rebuild_the_plan():
    """A via-point (condition), a new covariance scale, a new end: each rebuilds the plan, and the next planned
    step equals the general path's."""
    robot = robots.load("planar_two_arm")
    ctrl = _controller(robot, ("bayes", {}), True, True)
    q, qd, t = _states(robot, (0.3,), 4)[0]
    left, right = ctrl.tasks
    for change in (lambda: left.condition(0.8, left.coordinates.position(robot, q) + 0.02),
                   lambda: right.set_cov_scale(0.5), lambda: setattr(right, "end", 0.25),
                   lambda: ctrl.prior_task.condition(0.9, _nominal(robot))):
        plan = ctrl.plan
        change()
        _same(*_planned_and_general(ctrl, q, qd, t))
        assert ctrl.plan is not plan
    assert "right_ee" not in [c.name for c in ctrl.step(q, qd, t).constraints]  # its window ended at 0.25 s


def test_what_the_plan_does_not_compile_goes_through_the_task():
    """A policy whose covariance is not validated by construction, relative coordinates, a subclass with its
    own constraint, a free base's padded prior: no policy law; the step still equals the general path."""

    class Unvalidated:
        n_dims = 2
        covariance_validated = False

        def gains(self, t):
            return np.zeros((2, 4)), np.ones(2), np.eye(2)

    class Own(FrameProMPTask):
        def constraint(self, robot, q, qd, t):
            return super().constraint(robot, q, qd, t)

    robot = robots.load("planar_two_arm")
    q0 = _nominal(robot)
    x0 = robot.frame_position(q0, "left_ee")[:2]
    assert FrameProMPTask(robot, "left_ee", Unvalidated(), coords="xy").plan_law() is None
    assert Own(robot, "left_ee", _policy(_promp(x0, 5), True), coords="xy").plan_law() is None
    law = FrameProMPTask(robot, "left_ee", _policy(_promp(x0, 5), True), coords="xy").plan_law()
    assert isinstance(law, FramePolicyLaw) and law.dim == 2
    ctrl = WholeBodyController(robot, JointProMPPrior(_policy(_promp(q0, 1), False)),
                               [Own(robot, "left_ee", _policy(_promp(x0, 5), True), coords="xy", name="own"),
                                FunctionTask("fn", lambda r, q, qd, t: (np.eye(robot.nv)[:1], np.zeros(1), [[1.0]]))],
                               make_solver("bayes"), limits="robot", dt=DT)
    assert ctrl.plan.compiled == (False, False) and ctrl.plan.prior_law is not None
    for q, qd, t in _states(robot, (0.1, 0.5), 6):
        _same(*_planned_and_general(ctrl, q, qd, t))
    icub = robots.load("icub", floating_base=True)
    prior = JointProMPPrior(_policy(_promp(np.zeros(icub.nv - 6), 7), False))
    assert isinstance(prior.plan_law(), JointPolicyLaw)
    from wbc.plan import build_plan
    assert build_plan(icub, prior, []).prior_law is None  # the padding of a free base is the prior's own


def test_the_policy_law_is_the_tasks_own():
    """The plan calls the task's resolved law: the same function policy_law gives, the same numbers."""
    robot = robots.load("kuka_iiwa")
    x0 = robot.frame_position(_nominal(robot), "ee")
    pol = _policy(_promp(x0, 8), True)
    task = FrameProMPTask(robot, "ee", pol)
    law = task.plan_law()
    y = np.concatenate([x0 + 0.01, 0.1 * np.ones(3)])
    ref = policy_law(pol, "ref")
    for t in (0.0, 0.3, 2.0):
        for a, b in zip(law.law(t, y), ref(t, y)):
            assert np.array_equal(a, b)
