"""Tasks over coordinate sources: one PD task and one ProMP task, whatever ``x, J, J̇ q̇`` are."""

import numpy as np
import pytest

import robots
from tasks import (
    CoMCoordinates,
    CoMPDTask,
    CoMProMPTask,
    Coordinates,
    ExpertPDTask,
    FrameCoordinates,
    FrameProMPTask,
    PDTask,
    ProMPTask,
)
from wbc.errors import InputError
from wbc.promp import ProMP

from ._policies import ConstantPolicy


@pytest.fixture(scope="module")
def two_arm():
    return robots.load("planar_two_arm")


@pytest.fixture(scope="module")
def iiwa():
    return robots.load("kuka_iiwa")


class Midpoint(Coordinates):
    """The midpoint of two frames' positions (x, y): a new kind of coordinate in a few lines."""

    dim = 2
    label = "the midpoint of the hands"

    def __init__(self, a: str, b: str):
        self.a, self.b = a, b

    def terms(self, robot, q, qd):
        (pa, Ja, da), (pb, Jb, db) = (robot.frame_state(q, qd, f) for f in (self.a, self.b))
        return 0.5 * (pa + pb)[:2], 0.5 * (Ja + Jb)[:2], 0.5 * (da + db)[:2]

    def position(self, robot, q):
        return 0.5 * (robot.frame_position(q, self.a) + robot.frame_position(q, self.b))[:2]


def second_derivative(f, q, qd, qdd, h=1e-4):
    """d²/ds² f(q + s q̇ + s²/2 q̈) at s = 0 by central differences."""
    g = lambda s: f(q + s * qd + 0.5 * s * s * qdd)
    return (g(h) - 2 * g(0.0) + g(-h)) / (h * h)


def test_a_new_kind_of_coordinate_drives_both_task_families(two_arm):
    """A PD task and a ProMP task on the midpoint of the two hands: any q̈ meeting the constraint
    moves the midpoint with the commanded acceleration (finite differences, Eq. 5)."""
    rng = np.random.default_rng(0)
    mid = Midpoint("left_ee", "right_ee")
    target, kp, kd = np.array([0.2, 3.5]), 30.0, 7.0
    pd = PDTask(mid, target, kp=kp, kd=kd, cov=1e-3, name="mid")
    policy = ConstantPolicy(2, rng)
    promp = ProMPTask(mid, policy, name="mid_promp")
    for _ in range(3):
        q = two_arm.random_configuration(rng)
        qd = rng.standard_normal(two_arm.nv)
        x, J = mid.position(two_arm, q), 0.5 * (two_arm.frame_jacobian(q, "left_ee")
                                                 + two_arm.frame_jacobian(q, "right_ee"))[:2]
        y = np.concatenate([x, J @ qd])
        for task, commanded in ((pd, kp * (target - x) - kd * (J @ qd)), (promp, policy.K @ y + policy.k)):
            c = task.constraint(two_arm, q, qd, 0.0)
            qdd = np.linalg.lstsq(c.A, c.b, rcond=None)[0]
            xdd = second_derivative(lambda qq: mid.position(two_arm, qq), q, qd, qdd)
            np.testing.assert_allclose(xdd, commanded, atol=1e-4 * max(1.0, np.abs(commanded).max()))
        np.testing.assert_allclose(pd.error(two_arm, q, qd, 0.0), x - target)


def test_the_named_tasks_are_the_two_tasks_on_frames_and_the_com(two_arm):
    pol = ConstantPolicy(2, np.random.default_rng(1))
    assert isinstance(ExpertPDTask(two_arm, "hip", [0, 3], coords="xy"), PDTask)
    assert isinstance(CoMPDTask([0, 3], coords="xy"), PDTask)
    assert isinstance(FrameProMPTask(two_arm, "hip", pol, coords="xy"), ProMPTask)
    assert isinstance(CoMProMPTask(pol, coords="xy"), ProMPTask)


def test_com_pd_task_tracks_a_target_velocity(iiwa):
    """The CoM PD law has the target velocity and feed-forward of the frame's:
    ẍ = ẍ* + kd (ẋ* − ẋ) + kp (x* − x) (it had neither)."""
    rng = np.random.default_rng(3)
    xs = lambda t: np.array([0.1 * t, 0.0, 0.5])
    vs = lambda t: np.array([0.1, 0.0, 0.0])
    a = np.array([0.0, 0.2, 0.0])
    task = CoMPDTask(target=xs, kp=10.0, kd=4.0, target_velocity=vs, target_acceleration=a)
    q = iiwa.random_configuration(rng)
    qd = rng.standard_normal(iiwa.nv)
    c = task.constraint(iiwa, q, qd, 0.7)
    qdd = np.linalg.lstsq(c.A, c.b, rcond=None)[0]
    fd = second_derivative(iiwa.com_position, q, qd, qdd)
    commanded = a + 4.0 * (vs(0.7) - iiwa.com_jacobian(q) @ qd) + 10.0 * (xs(0.7) - iiwa.com_position(q))
    np.testing.assert_allclose(fd, commanded, atol=1e-4 * max(1.0, np.abs(commanded).max()))


def test_com_promp_task_reports_its_error(iiwa):
    """Like the frame's ProMP task, the CoM's reports x − μ_x(t) (it reported nothing)."""
    rng = np.random.default_rng(4)
    t = np.linspace(0, 1, 50)
    demos = [np.stack([0.1 * t + 0.01 * rng.standard_normal(), 0.0 * t, 0.5 + 0.0 * t + 0.01 * k], 1) for k in range(6)]
    p = ProMP.fit([t] * 6, demos, n_basis=6)
    task = CoMProMPTask(p.controller(0.01))
    q = iiwa.random_configuration(rng)
    np.testing.assert_allclose(task.error(iiwa, q, np.zeros(iiwa.nv), 0.4), iiwa.com_position(q) - p.mean(0.4)[:3])


def test_coordinates_refuse_what_they_cannot_give(two_arm):
    with pytest.raises(InputError, match="frame 'hip' has position coordinates x, y, z"):
        FrameCoordinates(two_arm, "hip", "wz")
    with pytest.raises(InputError, match="centre of mass has position coordinates"):
        CoMCoordinates((0, 4))
    c = FrameCoordinates(two_arm, "hip", "xz")  # rows that are not a slice
    x, J, drift = c.terms(two_arm, np.zeros(two_arm.nv), np.ones(two_arm.nv))
    assert x.shape == (2,) and J.shape == (2, two_arm.nv) and drift.shape == (2,)
    np.testing.assert_array_equal(J, two_arm.frame_jacobian(np.zeros(two_arm.nv), "hip")[[0, 2]])


@pytest.mark.parametrize("axis", ["x", "z"])
def test_frame_axis_coordinates_match_finite_differences(iiwa, axis):
    """``a = R e_k``: unit norm, ``ȧ = J q̇`` and ``ä = J q̈ + J̇ q̇`` along q + s q̇ + s²/2 q̈ (central
    differences, h = 1e-4: truncation ~1e-8 against asserted 1e-5)."""
    from tasks import FrameAxisCoordinates

    rng = np.random.default_rng(3)
    c = FrameAxisCoordinates(iiwa, "ee", axis)
    for _ in range(3):
        q, qd, qdd = iiwa.random_configuration(rng), rng.standard_normal(iiwa.nv), rng.standard_normal(iiwa.nv)
        a, J, drift = c.terms(iiwa, q, qd)
        assert abs(np.linalg.norm(a) - 1.0) < 1e-12
        np.testing.assert_allclose(a, c.position(iiwa, q))
        h = 1e-5
        first = (c.position(iiwa, q + h * qd) - c.position(iiwa, q - h * qd)) / (2 * h)
        np.testing.assert_allclose(J @ qd, first, atol=1e-6)
        np.testing.assert_allclose(J @ qdd + drift, second_derivative(lambda x: c.position(iiwa, x), q, qd, qdd),
                                   atol=1e-5)


def test_frame_axis_coordinates_on_a_floating_base():
    """The same on the floating-base Go2 along the manifold path q ⊕ (s q̇ + s²/2 q̈)."""
    from tasks import FrameAxisCoordinates

    go2 = robots.load("go2")
    rng = np.random.default_rng(4)
    frame = go2.frames[-1]
    c = FrameAxisCoordinates(go2, frame, "z")
    q = go2.random_configuration(rng)
    qd, qdd = rng.standard_normal(go2.nv), rng.standard_normal(go2.nv)
    _, J, drift = c.terms(go2, q, qd)
    g = lambda s: c.position(go2, go2.integrate(q, s * qd + 0.5 * s * s * qdd))
    h = 1e-4
    np.testing.assert_allclose(J @ qd, (g(h) - g(-h)) / (2 * h), atol=1e-6)
    np.testing.assert_allclose(J @ qdd + drift, (g(h) - 2 * g(0.0) + g(-h)) / h**2, atol=1e-4)


def test_stacked_coordinates_stack_their_parts(iiwa):
    from tasks import FrameAxisCoordinates, StackedCoordinates

    rng = np.random.default_rng(5)
    p, n = FrameCoordinates(iiwa, "ee"), FrameAxisCoordinates(iiwa, "ee")
    s = StackedCoordinates([p, n])
    q, qd = iiwa.random_configuration(rng), rng.standard_normal(iiwa.nv)
    x, J, d = s.terms(iiwa, q, qd)
    assert s.dim == 6 and x.shape == (6,) and J.shape == (6, iiwa.nv)
    for got, part in zip((x, J, d), zip(p.terms(iiwa, q, qd), n.terms(iiwa, q, qd))):
        np.testing.assert_allclose(got, np.concatenate(part) if got.ndim == 1 else np.vstack(part))
    with pytest.raises(InputError, match="StackedCoordinates"):
        StackedCoordinates([])
    with pytest.raises(Exception, match="axis"):
        FrameAxisCoordinates(iiwa, "ee", "w")


class TimedPolicy:
    """ẍ ~ N(t·1, 0.1 I): a policy whose output shows the clock it was asked at."""

    n_dims = 3

    def gains(self, t):
        return np.zeros((3, 6)), np.full(3, float(t)), 0.1 * np.eye(3)


def test_a_task_that_starts_later_is_absent_before_and_on_its_own_clock_after(iiwa):
    """``start``: before it the task emits nothing and the controller's step is the one without it; from it
    on the policy sees ``t − start``; its error is None before and measured on the same clock after."""
    from tasks import PosturePrior
    from wbc.controller import WholeBodyController

    rng = np.random.default_rng(6)
    q, qd = iiwa.random_configuration(rng), rng.standard_normal(iiwa.nv)
    late = ProMPTask(FrameCoordinates(iiwa, "ee"), TimedPolicy(), name="late", start=0.5)
    assert late.dim == 3
    assert late.constraint(iiwa, q, qd, 0.49) is None and late.error(iiwa, q, qd, 0.2) is None
    c = late.constraint(iiwa, q, qd, 0.8)
    *_, drift = FrameCoordinates(iiwa, "ee").terms(iiwa, q, qd)
    np.testing.assert_allclose(c.b, np.full(3, 0.3) - drift, atol=1e-12)  # the policy at 0.8 − 0.5
    prior = PosturePrior(q, kp=10.0, cov=1.0)
    with_late = WholeBodyController(iiwa, prior, [late], "bayes", limits=None)
    without = WholeBodyController(iiwa, prior, [], "bayes", limits=None)
    a, b = with_late.step(q, qd, 0.2), without.step(q, qd, 0.2)
    np.testing.assert_allclose(a.qdd, b.qdd, atol=0)
    assert [c.name for c in a.constraints] == []
    assert [c.name for c in with_late.step(q, qd, 0.6).constraints] == ["late"]
    with pytest.raises(InputError, match="start"):
        ProMPTask(FrameCoordinates(iiwa, "ee"), TimedPolicy(), start=float("nan"))
    # end: active on [start, end)
    window = ProMPTask(FrameCoordinates(iiwa, "ee"), TimedPolicy(), name="window", start=0.5, end=1.0)
    assert window.constraint(iiwa, q, qd, 0.99) is not None and window.constraint(iiwa, q, qd, 1.0) is None
    with pytest.raises(InputError, match="end"):
        ProMPTask(FrameCoordinates(iiwa, "ee"), TimedPolicy(), start=0.5, end=0.5)


def test_a_late_task_is_recorded_as_nan_until_it_starts(iiwa):
    import robots
    from tasks import PosturePrior
    from wbc.controller import WholeBodyController
    from wbc.loop import run
    from wbc.recorder import Recorder

    q0 = np.zeros(iiwa.nq)
    late = ProMPTask(FrameCoordinates(iiwa, "ee"), TimedPolicy(), name="late", start=0.01)
    ctl = WholeBodyController(iiwa, PosturePrior(q0, kp=10.0, cov=1.0), [late], "bayes", limits=None)
    rec = Recorder()
    run(ctl, robots.KinematicPlant(iiwa, dt=0.005), q0, None, 0.02, sink=rec, mode="acceleration")
    cov = rec["task_cov/late"]  # the same channel at every step: NaN before the start, the task's after
    assert cov.shape == (len(rec), 3, 3)
    assert np.isnan(cov[0]).all() and np.isfinite(cov[-1]).all()
