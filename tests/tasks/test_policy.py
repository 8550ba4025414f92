"""The policy protocol (tasks.policy): what a task reads from a controller, asked of the object."""

import numpy as np
import pytest

import robots
from tasks import FrameProMPTask, JointProMPPrior, PDTask, ProMPTask
from wbc.errors import CovarianceError, InputError, ShapeError
from wbc.promp import ProMPController, RobustController

from ..promp._data import correlated_demos, quiet_fit
from ._policies import ConstantPolicy


@pytest.fixture(scope="module")
def planar7():
    return robots.load("planar7")


@pytest.fixture(scope="module")
def ee_controller():
    return quiet_fit(*correlated_demos(n=8, d=2, seed=2), n_basis=8).controller(1e-2)


def _state(robot, seed):
    rng = np.random.default_rng(seed)
    return robot.random_configuration(rng), rng.standard_normal(robot.nv)


class Counted:
    """A user's wrapper that counts calls; ``gains(*args)`` passes them on, so its signature says
    nothing about the state — the attribute does."""

    def __init__(self, inner):
        self.inner = inner
        self.n_dims = inner.n_dims
        self.state_dependent = inner.state_dependent
        self.calls = 0

    def gains(self, *args):
        self.calls += 1
        return self.inner.gains(*args)


def test_the_engine_controllers_declare_the_protocol():
    assert ProMPController.state_dependent is False and RobustController.state_dependent is True
    assert ProMPController.covariance_validated and RobustController.covariance_validated


def test_whether_gains_take_the_state_is_asked_of_the_policy(planar7, ee_controller):
    """A robust policy behind a wrapper whose signature hides the state (a counting, caching or
    timing decorator) gets gains(t, y); reading the signature called gains(t) and failed."""
    robust = RobustController(ee_controller)
    wrapped = Counted(robust)
    task = FrameProMPTask(planar7, "ee", wrapped, coords="xy")
    q, qd = _state(planar7, 0)
    c = task.constraint(planar7, q, qd, 0.3)
    y = np.concatenate([planar7.frame_position(q, "ee")[:2], planar7.frame_jacobian(q, "ee")[:2] @ qd])
    K, k, S = robust.gains(0.3, y)
    np.testing.assert_allclose(c.b, K @ y + k - planar7.frame_jdot_qd(q, qd, "ee")[:2], rtol=1e-12)
    np.testing.assert_array_equal(c.cov, S)
    assert wrapped.calls == 1


def test_a_policy_with_gains_of_t_only_keeps_working(planar7):
    """No n_dims, no state_dependent, no covariance_validated: gains(t), checked at every step."""

    class Bare:
        def __init__(self):
            self.inner = ConstantPolicy(2, np.random.default_rng(5))

        def gains(self, t):
            return self.inner.gains(t)

    pol = Bare()
    task = FrameProMPTask(planar7, "ee", pol, coords="xy")
    q, qd = _state(planar7, 1)
    c = task.constraint(planar7, q, qd, 0.0)
    J = planar7.frame_jacobian(q, "ee")[:2]
    y = np.concatenate([planar7.frame_position(q, "ee")[:2], J @ qd])
    np.testing.assert_allclose(c.b, pol.inner.K @ y + pol.inner.k - planar7.frame_jdot_qd(q, qd, "ee")[:2])
    # its covariance is not trusted: a non-PSD one is named
    pol.inner.S = np.diag([1.0, -1.0])
    with pytest.raises(CovarianceError, match="ee_promp"):
        task.constraint(planar7, q, qd, 0.0)


def test_a_policy_given_by_its_distribution(planar7):
    """A law that is not linear in y: distribution(t, y) -> (mean, cov)."""

    class Saturated:
        n_dims = 2

        def distribution(self, t, y):
            return np.tanh(-y[:2] - y[2:]), [[0.1, 0.0], [0.0, 0.2]]

    task = FrameProMPTask(planar7, "ee", Saturated(), coords="xy")
    q, qd = _state(planar7, 2)
    c = task.constraint(planar7, q, qd, 0.0)
    J = planar7.frame_jacobian(q, "ee")[:2]
    x = planar7.frame_position(q, "ee")[:2]
    np.testing.assert_allclose(c.b, np.tanh(-x - J @ qd) - planar7.frame_jdot_qd(q, qd, "ee")[:2])
    np.testing.assert_array_equal(c.cov, np.diag([0.1, 0.2]))


def test_an_object_that_is_no_policy_is_refused_by_name(planar7):
    with pytest.raises(InputError, match=r"task 'ee_promp' on frame 'ee'.*gains\(t\).*distribution\(t, y\).*"
                                         r"Controller has neither"):
        class Controller:
            n_dims = 2

        FrameProMPTask(planar7, "ee", Controller(), coords="xy")
    with pytest.raises(InputError, match="prior 'joint'.*has neither"):
        JointProMPPrior(object(), name="joint")


def test_gains_of_the_wrong_shape_are_named(planar7):
    """A user's gains are checked (the engine's are trusted): K of (d, d) instead of (d, 2d)."""

    class Square:
        def gains(self, t):
            return np.eye(2), np.zeros(2), np.eye(2)

    task = FrameProMPTask(planar7, "ee", Square(), coords="xy")
    q, qd = _state(planar7, 3)
    with pytest.raises(ShapeError, match="ee_promp.*gain K must have 4 columns"):
        task.constraint(planar7, q, qd, 0.0)

    class Pair:
        def gains(self, t):
            return np.zeros((2, 4)), np.zeros(2)

    with pytest.raises(InputError, match=r"gains must return \(K, k, Sigma_u\)"):
        FrameProMPTask(planar7, "ee", Pair(), coords="xy").constraint(planar7, q, qd, 0.0)


def test_a_task_reports_its_covariance_through_its_constraint(planar7, ee_controller):
    """Σ over time is what each step's constraint carries (recorded as ``task_cov``), for a
    state-dependent policy too; no task has a separate ``covariance(t)`` (it called gains(t) and
    raised TypeError for every robust policy)."""
    robust = RobustController(ee_controller)
    task = FrameProMPTask(planar7, "ee", robust, coords="xy")
    q, qd = _state(planar7, 4)
    np.testing.assert_array_equal(task.constraint(planar7, q, qd, 0.5).cov, ee_controller.gains(0.5)[2])
    for cls in (PDTask, ProMPTask, JointProMPPrior):
        assert not hasattr(cls, "covariance")
