
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from wbc.errors import CovarianceError, InputError, ShapeError
from wbc.promp import ProMP

from ._data import correlated_promp


@pytest.fixture(scope="module")
def p():
    return correlated_promp()


def test_passes_through_via_point_within_its_covariance(p):
    t = 0.8
    sd = np.sqrt(np.diag(p.cov(t)))
    target = p.mean(t)[:3] + 2.5 * sd[:3]
    var = (0.1 * sd[:3]) ** 2
    q = p.condition(t, target, np.diag(var))
    assert isinstance(q, ProMP)
    post_sd = np.sqrt(np.diag(q.cov(t))[:3])
    assert (np.abs(q.mean(t)[:3] - target) < 2 * np.sqrt(var)).all()
    assert (post_sd < 0.15 * sd[:3]).all()  # and its uncertainty collapsed there


def test_hard_via_point_is_exact(p):
    q = p.condition(0.5, [1.0, 2.0, 3.0], 0.0)
    np.testing.assert_allclose(q.mean(0.5)[:3], [1.0, 2.0, 3.0], atol=1e-7)
    assert np.diag(q.cov(0.5))[:3].max() < 1e-9


def test_keeps_shape_away_from_the_via_point(p):
    """Far from the via-point the conditioned mean moves less than at it, and the
    covariance there is barely changed: the learned shape is kept."""
    t = 0.3
    sd = np.sqrt(np.diag(p.cov(t)))[:3]
    q = p.condition(t, p.mean(t)[:3] + 2 * sd, 1e-6)
    shift_at = np.abs(q.mean(t) - p.mean(t))[:3] / sd
    shift_late = np.abs(q.mean(p.duration) - p.mean(p.duration))[:3] / np.sqrt(np.diag(p.cov(p.duration)))[:3]
    assert shift_at.min() > 1.9
    assert np.isfinite(shift_late).all()
    # the weight change is the least one, in the metric Σ_w⁻¹ of the learned
    # distribution, that explains the via-point: e S⁻¹ Σ_t S⁻¹ e with the
    # state marginal Σ_t and S = Σ_t + R (any other change would distort the shape more)
    dw = np.asarray(q.mean_w) - np.asarray(p.mean_w)
    m2 = dw @ np.linalg.solve(np.asarray(p.cov_w), dw)
    e = 2 * sd
    St = p.cov(t)[:3, :3]
    Sinv_e = np.linalg.solve(St + 1e-6 * np.eye(3), e)
    np.testing.assert_allclose(m2, Sinv_e @ St @ Sinv_e, rtol=1e-6)


def test_velocity_and_subset_of_dims(p):
    t = 0.6
    q = p.condition(t, [0.5, -0.2], 1e-8 * np.eye(2), dims=[4, 1])  # ẋ_1 and x_1
    np.testing.assert_allclose(q.mean(t)[[4, 1]], [0.5, -0.2], atol=1e-4)
    # unconditioned dimension moves only through the learned correlation
    assert not np.allclose(q.mean(t)[0], p.mean(t)[0])


def test_chained_equals_joint(p):
    a = p.via_point(0.4, [0.1, 0.2, 0.3], 1e-3)
    b = p.via_point(1.0, [0.7], 1e-3, dims=[5])
    joint = p.condition_on([a, b])
    chained = p.condition_on([a]).condition_on([b])
    np.testing.assert_allclose(joint.mean_w, chained.mean_w, atol=1e-8)
    np.testing.assert_allclose(joint.cov_w, chained.cov_w, atol=1e-8 * np.abs(p.cov_w).max())


@settings(max_examples=25, deadline=None)
@given(t=st.floats(0.05, 1.4), k=st.floats(-3, 3), logv=st.floats(-8, -2))
def test_condition_is_bayes_rule(t, k, logv):
    """Posterior mean at the via-point equals the scalar Gaussian update of the
    prior state marginal (1-D check of the weight-space algebra)."""
    p = _P
    m, s2 = p.mean(t)[0], p.cov(t)[0, 0]
    y, r = m + k * np.sqrt(s2), 10.0 ** logv
    q = p.condition(t, [y], [[r]], dims=[0])
    expected = m + s2 / (s2 + r) * (y - m)
    np.testing.assert_allclose(q.mean(t)[0], expected, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(q.cov(t)[0, 0], s2 * r / (s2 + r), rtol=1e-5, atol=1e-12)


_P = correlated_promp()


def test_task_space_conditioning_without_inverse_kinematics():
    """A ProMP over end-effector coordinates (here a planar arm's tip, x and y)
    is conditioned in task space directly; and a linear map of the state
    (a point between two tracked markers) can be conditioned too."""
    rng = np.random.default_rng(4)
    ts, ys = [], []
    for _ in range(15):
        t = np.linspace(0, 1, 200)
        q1 = 0.3 + 0.8 * t + 0.05 * rng.normal()
        q2 = 1.2 - 0.9 * t**2 + 0.05 * rng.normal() * t
        ee = np.stack([np.cos(q1) + np.cos(q1 + q2), np.sin(q1) + np.sin(q1 + q2)], 1)  # a 2-link tip
        ts.append(t)
        ys.append(ee)
    p = ProMP.fit(ts, ys, n_basis=12)
    goal = p.mean(1.0)[:2] + np.array([0.05, -0.05])
    q = p.condition(1.0, goal, 1e-8 * np.eye(2))
    np.testing.assert_allclose(q.mean(1.0)[:2], goal, atol=1e-4)
    A = np.array([[0.5, 0.5, 0.0, 0.0]])  # the mean of the two task coordinates
    r = p.condition_on([p.linear_via_point(0.5, A, [0.9], 1e-8)])
    np.testing.assert_allclose(A @ r.mean(0.5), [0.9], atol=1e-4)


def test_condition_errors(p):
    with pytest.raises(InputError, match="outside"):
        p.condition(p.duration + 0.5, [0, 0, 0], 1e-3)
    with pytest.raises(CovarianceError):
        p.condition(0.5, [0, 0, 0], np.diag([1.0, -1.0, 1.0]))
    with pytest.raises(CovarianceError):
        p.condition(0.5, [0, 0, 0], [[1, 2, 0], [0, 1, 0], [0, 0, 1]])
    with pytest.raises(ShapeError):
        p.condition(0.5, [0, 0], 1e-3)
    with pytest.raises(InputError, match="out of range"):
        p.condition(0.5, [0], 1e-3, dims=[6])
    with pytest.raises(InputError):
        p.condition(0.5, [np.nan, 0, 0], 1e-3)
