import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from wbc.errors import ConfigError
from wbc.promp import GaussianBasis


def test_partition_of_unity_and_shapes():
    b = GaussianBasis(10)
    z = np.linspace(-0.2, 1.2, 57)
    out = b(z, 2)
    assert out.shape == (3, 57, 10)
    np.testing.assert_allclose(out[0].sum(axis=1), 1.0, atol=1e-14)
    np.testing.assert_allclose(out[1].sum(axis=1), 0.0, atol=1e-9)   # derivative of a constant
    np.testing.assert_allclose(out[2].sum(axis=1), 0.0, atol=1e-7)


@settings(max_examples=40, deadline=None)
@given(n=st.integers(2, 30), width=st.floats(0.3, 3.0), z=st.floats(-0.1, 1.1))
def test_analytic_derivatives_match_finite_differences(n, width, z):
    b = GaussianBasis(n, width)
    h = 1e-5
    phi = lambda zz: b(np.array([zz]), 0)[0, 0]
    d1 = (phi(z + h) - phi(z - h)) / (2 * h)
    d2 = (phi(z + h) - 2 * phi(z) + phi(z - h)) / h**2
    out = b(np.array([z]), 2)[:, 0]
    scale1 = max(1.0, np.abs(out[1]).max())
    scale2 = max(1.0, np.abs(out[2]).max())
    np.testing.assert_allclose(out[1], d1, atol=1e-6 * scale1 * n * n / width**2)
    np.testing.assert_allclose(out[2], d2, atol=2e-3 * scale2)


def test_time_derivatives_are_per_second():
    b = GaussianBasis(8)
    t = np.array([0.3, 1.1])
    T = 2.0
    ph = b(t / T, 2)
    ti = b.in_time(t, T, 2)
    np.testing.assert_allclose(ti[1], ph[1] / T)
    np.testing.assert_allclose(ti[2], ph[2] / T**2)


def test_far_outside_no_nan():
    out = GaussianBasis(20, 0.5)(np.array([-50.0, 60.0]), 2)
    assert np.isfinite(out).all()


@pytest.mark.parametrize("kw", [{"n_basis": 1}, {"n_basis": 2.5}, {"n_basis": 5, "width": 0.0},
                                {"n_basis": 5, "width": float("nan")}])
def test_bad_basis(kw):
    with pytest.raises(ConfigError):
        GaussianBasis(**kw)
