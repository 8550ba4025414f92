"""The control loop's fast paths give what the checked, protocol-only paths give, and refuse what they refuse.

* ``SoftConstraint.from_validated`` / ``Gaussian.from_validated``: cheap checks, and on anything unexpected
  the full validation with its message;
* the robot's optional ``update``, ``frame_state`` and ``inverse_dynamics``: the controller on a robot that
  has only the protocol's methods commands the same q̈ and u;
* ``ControlStep.M`` computed when read.
"""

import numpy as np
import pytest

import robots
from tasks import ExpertPDTask, PosturePrior
from wbc import Gaussian, SoftConstraint, make_solver
from wbc.controller import WholeBodyController
from wbc.errors import InputError, NonFiniteError, ShapeError

#: every test here on both kernels of the cascade (tests/conftest.py)
pytestmark = pytest.mark.usefixtures("kernel")

PROTOCOL = ("name", "nq", "nv", "frames", "joint_names", "frame_position", "frame_rotation", "frame_jacobian",
            "frame_jdot_qd", "com_position", "com_jacobian", "com_jdot_qd", "mass_matrix", "nonlinear_effects",
            "position_limits", "velocity_limits", "torque_limits")


class ProtocolOnly:
    """A robot that exposes the RobotModel protocol and nothing else (no fused passes, no rnea)."""

    def __init__(self, robot):
        self._r = robot

    def __getattr__(self, key):
        if key not in PROTOCOL:
            raise AttributeError(key)
        return getattr(self._r, key)


@pytest.fixture(scope="module")
def iiwa():
    return robots.load("kuka_iiwa")


def test_from_validated_equals_the_constructor_and_falls_back_to_its_checks():
    rng = np.random.default_rng(0)
    A, b, C = rng.standard_normal((3, 7)), rng.standard_normal(3), np.diag([1.0, 2.0, 0.0])
    fast, full = SoftConstraint.from_validated(A, b, C, "t"), SoftConstraint(A, b, C, "t")
    for key in ("A", "b", "cov", "name", "hard"):
        assert np.array_equal(getattr(fast, key), getattr(full, key))
    assert SoftConstraint.from_validated(A, b, np.zeros((3, 3)), "h").hard
    with pytest.raises(NonFiniteError, match="'t'.*b"):
        SoftConstraint.from_validated(A, np.array([0.0, np.nan, 1.0]), C, "t")
    with pytest.raises(NonFiniteError, match="'t'"):
        SoftConstraint.from_validated(A, np.array([0.0, np.inf, 1.0]), C, "t")
    with pytest.raises(ShapeError, match="'t'"):
        SoftConstraint.from_validated(A, b[:2], C, "t")
    with pytest.raises(ShapeError, match="'t'"):
        SoftConstraint.from_validated(A, b, C[:2, :2], "t")
    # large but finite entries are accepted, as by the constructor
    big = np.array([1e100, 0.0, 0.0])
    assert np.array_equal(SoftConstraint.from_validated(A, big, C, "t").b, big)


def test_gaussian_from_validated_checks_the_mean():
    C = np.eye(3)
    g = Gaussian.from_validated(np.ones(3), C)
    assert g.dim == 3 and g.cov is C
    with pytest.raises(NonFiniteError, match="mean"):
        Gaussian.from_validated(np.array([1.0, np.nan, 0.0]), C)
    with pytest.raises(ShapeError):
        Gaussian.from_validated(np.ones(2), C)


@pytest.mark.parametrize("solver", ["bayes", "qp", "strict", "damped", "hqp"])
def test_optional_robot_methods_change_nothing(iiwa, solver):
    """The same controller on the full robot and on a protocol-only view of it: the same q̈ and u."""
    q0 = np.full(iiwa.nv, 0.3)
    x0 = iiwa.frame_position(q0, "ee")

    def ctrl(robot):
        prior = PosturePrior(q0, kp=10.0, cov=1.0)
        ee = ExpertPDTask(iiwa, "ee", target=x0 + 0.05, kp=100.0, cov=1e-3)
        wrist = ExpertPDTask(iiwa, "lbr_iiwa_link_4", target=[0.0, 0.1], kp=50.0, cov=1e-2, coords="xz")
        return WholeBodyController(robot, prior, [ee, wrist], solver, dt=1e-3)

    fast, slow = ctrl(iiwa), ctrl(ProtocolOnly(robots.load("kuka_iiwa")))  # own model: no shared caches
    rng = np.random.default_rng(1)
    for _ in range(5):
        q, qd = q0 + 0.1 * rng.standard_normal(iiwa.nv), rng.standard_normal(iiwa.nv)
        a, b = fast.step(q, qd, 0.0), slow.step(q, qd, 0.0)
        np.testing.assert_allclose(a.qdd, b.qdd, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(a.u, b.u, rtol=1e-12, atol=1e-8 * max(1.0, np.abs(b.u).max()))
        np.testing.assert_allclose(a.M, iiwa.mass_matrix(q), rtol=0, atol=0)
        np.testing.assert_allclose(a.u_cov, b.u_cov, rtol=1e-9, atol=1e-12)


def test_lazy_mass_matrix_is_that_of_the_step_state(iiwa):
    q0 = np.full(iiwa.nv, 0.3)
    ctrl = WholeBodyController(iiwa, PosturePrior(q0, kp=10.0, cov=1.0),
                               [ExpertPDTask(iiwa, "ee", target=[0.1, 0.0, 1.0], kp=100.0, cov=1e-3)], dt=1e-3)
    q = q0.copy()
    step = ctrl.step(q, np.zeros(iiwa.nv), 0.0)
    M_expected = iiwa.mass_matrix(q0)
    q += 0.5  # the caller reuses its buffer; the robot's cache moves on
    ctrl.step(q, np.zeros(iiwa.nv), 0.001)
    np.testing.assert_array_equal(step.M, M_expected)


def test_nonfinite_state_and_task_values_are_refused_by_name(iiwa):
    q0 = np.full(iiwa.nv, 0.3)
    target = {"x": np.array([0.1, 0.0, 1.0])}
    ee = ExpertPDTask(iiwa, "ee", target=lambda t: target["x"], kp=100.0, cov=1e-3, name="reach")
    ctrl = WholeBodyController(iiwa, PosturePrior(q0, kp=10.0, cov=1.0), [ee])
    bad = q0.copy()
    bad[2] = np.nan
    with pytest.raises(NonFiniteError, match="q"):
        ctrl.step(bad, np.zeros(iiwa.nv), 0.0)
    with pytest.raises(NonFiniteError, match="qd"):
        ctrl.step(q0, np.full(iiwa.nv, np.inf), 0.0)
    target["x"] = np.array([0.1, np.nan, 1.0])
    with pytest.raises(NonFiniteError, match="reach"):
        ctrl.step(q0, np.zeros(iiwa.nv), 0.0)
    with pytest.raises(InputError, match="t must be"):
        ctrl.step(q0, np.zeros(iiwa.nv), float("nan"))


def test_expert_gains_are_validated_properties(iiwa):
    task = ExpertPDTask(iiwa, "ee", target=[0.1, 0.0, 1.0], kp=100.0, cov=1e-3)
    with pytest.raises(ValueError):
        task.kp[0, 0] = 1.0  # read-only: assign a new gain instead
    q, qd = np.full(iiwa.nv, 0.3), np.zeros(iiwa.nv)
    b100 = task.constraint(iiwa, q, qd, 0.0).b
    task.kp = [[400.0, 0, 0], [0, 400.0, 0], [0, 0, 400.0]]  # a full matrix
    b400 = task.constraint(iiwa, q, qd, 0.0).b
    drift = iiwa.frame_jdot_qd(q, qd, "ee")[:3]
    np.testing.assert_allclose(b400 + drift, 4.0 * (b100 + drift), rtol=1e-12)
    with pytest.raises(InputError, match="negative"):
        task.kp = -1.0
    with pytest.raises(ShapeError):
        task.kd = np.ones((2, 2))


def test_from_validated_takes_any_input_the_constructor_takes():
    c = SoftConstraint.from_validated([[1.0, 0.0]], [1.0], [[1.0]], "t")
    assert c.A.shape == (1, 2) and not c.hard
    assert SoftConstraint.from_validated(np.ones((1, 2)), np.ones(1), 1e-3, "t").cov.shape == (1, 1)
    assert Gaussian.from_validated([0.0, 1.0], np.eye(2)).dim == 2
    with pytest.raises(ShapeError, match="'t'"):
        SoftConstraint.from_validated(np.ones(3), np.ones(1), 1.0, "t")


def test_a_hard_frame_task_runs_under_every_qp_backend(iiwa):
    """Jacobians from the robot reach the QP layer (daqp needs writeable buffers)."""
    from tasks import JointLimits

    q0 = np.full(iiwa.nv, 0.3)
    for backend in ("daqp", "quadprog", "proxqp"):
        for limits in (None, JointLimits(dt=1e-3)):
            reach = ExpertPDTask(iiwa, "ee", iiwa.frame_position(q0, "ee") + 0.1, kp=50.0, cov=0.0)
            ctrl = WholeBodyController(iiwa, PosturePrior(q0), [reach], make_solver("qp", backend=backend),
                                       limits=limits)
            step = ctrl.step(q0, np.zeros(iiwa.nv), 0.0)
            c = step.constraints[0]
            np.testing.assert_allclose(c.A @ step.qdd, c.b, atol=1e-6)


def test_controller_configuration_is_read_only_and_steps_are_dataclasses(iiwa):
    import dataclasses

    q0 = np.full(iiwa.nv, 0.3)
    ctrl = WholeBodyController(iiwa, PosturePrior(q0), [ExpertPDTask(iiwa, "ee", [0.1, 0.0, 1.0])], dt=1e-3)
    for attr, value in (("robot", iiwa), ("solver", "qp"), ("prior_covariance", "mass"), ("sample", True),
                        ("tasks", ()), ("limits", None)):
        with pytest.raises(AttributeError):
            setattr(ctrl, attr, value)
    step = ctrl.step(q0, np.zeros(iiwa.nv), 0.0)
    later = dataclasses.replace(step, t=1.0)
    assert later.t == 1.0 and np.array_equal(later.M, step.M) and np.array_equal(step.q, q0)
    step.result.cov = np.eye(iiwa.nv)  # results stay assignable
    assert np.array_equal(step.result.cov, np.eye(iiwa.nv))


def test_com_gains_are_validated_properties():
    from tasks import CoMPDTask

    task = CoMPDTask([0.0, 0.0, 0.5], kp=[10.0, 20.0, 30.0])
    np.testing.assert_array_equal(task.kd, np.diag(2 * np.sqrt([10.0, 20.0, 30.0])))
    with pytest.raises(ValueError):
        task.kp[0, 0] = 1.0
    with pytest.raises(InputError, match="negative"):
        task.kd = [-1.0, 0.0, 0.0]


def test_a_replaced_step_recomputes_its_lazy_mass_matrix(iiwa):
    import dataclasses

    q0 = np.full(iiwa.nv, 0.3)
    ctrl = WholeBodyController(iiwa, PosturePrior(q0), [ExpertPDTask(iiwa, "ee", [0.1, 0.0, 1.0])], limits=None)  # no torque rows: M is lazy
    step = ctrl.step(q0, np.zeros(iiwa.nv), 0.0)
    _ = step.M
    other = dataclasses.replace(step, q=q0 + 0.4)
    np.testing.assert_array_equal(other.M, iiwa.mass_matrix(q0 + 0.4))
    np.testing.assert_array_equal(step.M, iiwa.mass_matrix(q0))


def test_unpickled_arrays_keep_the_fast_paths(iiwa):
    """pickle rebuilds an array's dtype object: ``dtype == float64`` without ``dtype is float64``.  Such arrays
    (a ProMP library loaded from a pickle, a trial's data sent to a worker process or a Ray task) take the
    fast paths, not the full validation: the constraint keeps the arrays it is given (the constructor would
    copy the covariance), the Gaussian too, the robot reads the state as given, and the controller's
    planned step commands what it commands on the same numbers built here."""
    import pickle

    def thaw(x):
        y = pickle.loads(pickle.dumps(x))
        assert y.dtype == np.float64 and y.dtype is not np.dtype(np.float64)
        return y

    A, b, cov = thaw(np.ones((2, 3))), thaw(np.ones(2)), thaw(np.eye(2))
    c = SoftConstraint.from_validated(A, b, cov, "t")
    assert c.A is A and c.b is b and c.cov is cov
    g = Gaussian.from_validated(b, cov)
    assert g.mean is b and g.cov is cov
    q0 = np.clip(np.full(iiwa.nv, 0.3), *iiwa.position_limits)
    q, qd = thaw(q0), thaw(np.full(iiwa.nv, 0.1))
    assert iiwa._q(q) is q and iiwa._qd(qd) is qd
    ctl = WholeBodyController(iiwa, PosturePrior(q0, kp=10.0, cov=1.0),
                              [ExpertPDTask(iiwa, "ee", target=iiwa.frame_position(q0, "ee") + 0.05, kp=100.0,
                                            cov=1e-3)], make_solver("bayes"), dt=1e-3)
    calls = []
    general = ctl._general_step
    ctl._general_step = lambda *a: calls.append(a) or general(*a)
    u = ctl.step(q, qd, 0.0).u
    assert not calls  # the plan took the step
    assert u.tobytes() == ctl.step(q0.copy(), np.full(iiwa.nv, 0.1), 0.0).u.tobytes()
