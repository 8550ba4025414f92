"""wbc.so3: exp and log (at and near π), the left Jacobian, its inverse and its derivative, means, parsing."""

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from wbc import so3
from wbc.errors import InputError, ShapeError

# angles that exercise every branch: 0, the Taylor series (< 0.1), the plain formulas, the near-π branch
# (within 1e-2 of π) and π itself
ANGLES = [0.0, 1e-12, 1e-6, 0.05, 0.0999, 0.1001, 1.0, 2.5, np.pi - 0.0101, np.pi - 0.0099, np.pi - 1e-4,
          np.pi - 1e-8, np.pi]


def _unit(rng):
    n = rng.standard_normal(3)
    return n / np.linalg.norm(n)


def _same_rotation_vector(a, b, atol):
    """Equal, or both of angle π and opposite (the same rotation)."""
    if np.allclose(a, b, atol=atol):
        return True
    return abs(np.linalg.norm(a) - np.pi) < 1e-6 and np.allclose(a, -b, atol=atol)


@pytest.mark.parametrize("theta", ANGLES)
def test_exp_and_log_agree_with_pinocchio_and_invert_each_other_at_and_near_pi(theta):
    """exp equals pin.exp3 to 1e-15; log(exp(φ)) = φ to 1e-13 (± at exactly π).  Within 1e-2 of π the
    skew part of R is ~1e-2 and θ/sin θ·w would lose digits: the symmetric-part branch keeps 1e-14."""
    rng = np.random.default_rng(int(theta * 1e6) % 2**32)
    for _ in range(5):
        phi = theta * _unit(rng)
        R = so3.exp(phi)
        np.testing.assert_allclose(R, pin.exp3(phi), atol=1e-15)
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-15)
        back = so3.log(R)
        assert _same_rotation_vector(back, phi, 1e-13), (theta, back, phi)
        np.testing.assert_allclose(so3.exp(back), R, atol=1e-14)


def test_log_is_the_shortest_rotation_just_past_pi():
    """A rotation by π + ε about n is the rotation by π − ε about −n: log returns the latter."""
    n = _unit(np.random.default_rng(1))
    for eps in (1e-9, 1e-5, 1e-2):
        phi = so3.log(so3.exp((np.pi + eps) * n))
        np.testing.assert_allclose(phi, -(np.pi - eps) * n, atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3), st.floats(0.0, np.pi - 1e-9))
def test_log_of_exp_is_the_identity_below_pi(v, theta):
    n = np.asarray(v)
    if np.linalg.norm(n) < 1e-3:
        return
    phi = theta * n / np.linalg.norm(n)
    np.testing.assert_allclose(so3.log(so3.exp(phi)), phi, atol=5e-13)


@pytest.mark.parametrize("theta", [0.0, 1e-7, 0.05, 0.0999, 0.1001, 1.0, 3.0, np.pi, 4.0, 6.0])
def test_left_jacobian_is_the_derivative_of_exp_and_its_inverse_and_derivative_match(theta):
    """``[J_l(φ) δ]× ≈ (exp(φ + hδ) − exp(φ − hδ)) exp(φ)ᵀ / 2h`` (central differences, h = 1e-6);
    ``J_l⁻¹ J_l = I``; ``d/dt J_l⁻¹`` along φ̇ against central differences of ``J_l⁻¹(φ + s φ̇)``
    (h = 1e-5, truncation ~1e-10 against the asserted 1e-7)."""
    rng = np.random.default_rng(7)
    phi = theta * _unit(rng)
    for _ in range(3):
        d = rng.standard_normal(3)
        h = 1e-6
        D = (so3.exp(phi + h * d) - so3.exp(phi - h * d)) / (2 * h) @ so3.exp(phi).T
        np.testing.assert_allclose(D, so3.skew(so3.left_jacobian(phi) @ d), atol=1e-8)
        np.testing.assert_allclose(so3.left_jacobian_inverse(phi) @ so3.left_jacobian(phi), np.eye(3), atol=1e-12)
        h = 1e-5
        fd = (so3.left_jacobian_inverse(phi + h * d) - so3.left_jacobian_inverse(phi - h * d)) / (2 * h)
        np.testing.assert_allclose(so3.left_jacobian_inverse_dot(phi, d), fd, atol=1e-7)
    np.testing.assert_allclose(so3.left_jacobian(phi), pin.Jexp3(-phi), atol=1e-12)  # J_l(φ) = J_r(−φ)


def test_left_jacobian_inverse_refuses_the_singularity_at_two_pi():
    with pytest.raises(InputError, match="singular at 2π"):
        so3.left_jacobian_inverse(np.array([0.0, 0.0, 2 * np.pi]))


def test_quaternions_are_x_y_z_w_like_pinocchio_and_non_unit_ones_are_refused():
    rng = np.random.default_rng(2)
    for _ in range(5):
        R = so3.exp(3.0 * _unit(rng))
        quat = pin.Quaternion(R).coeffs()  # (x, y, z, w)
        np.testing.assert_allclose(so3.quaternion_to_rotation(quat), R, atol=1e-14)
        np.testing.assert_allclose(so3.quaternion_to_rotation(-quat), R, atol=1e-14)  # the double cover
        np.testing.assert_allclose(so3.quaternion_to_rotation(so3.rotation_to_quaternion(R)), R, atol=1e-14)
    with pytest.raises(InputError, match=r"norm 2.*\(x, y, z, w\), scalar last"):
        so3.quaternion_to_rotation([0.0, 0.0, 0.0, 2.0])
    with pytest.raises(ShapeError, match="shape \\(4,\\)"):
        so3.quaternion_to_rotation([0.0, 0.0, 1.0])


def test_as_rotation_takes_the_three_forms_and_refuses_what_is_not_a_rotation():
    rng = np.random.default_rng(3)
    R = so3.exp(2.0 * _unit(rng))
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, [1.0, 2.0, 3.0]
    for form in (R, pin.Quaternion(R).coeffs(), T, pin.SE3(R, np.ones(3))):
        np.testing.assert_allclose(so3.as_rotation(form), R, atol=1e-14)
    with pytest.raises(InputError, match="not a rotation.*det"):
        so3.as_rotation(np.diag([1.0, 1.0, -1.0]))           # a reflection
    with pytest.raises(InputError, match="not a rotation"):
        so3.as_rotation(1.01 * R)
    with pytest.raises(InputError, match="last row"):
        so3.as_rotation(np.ones((4, 4)))
    with pytest.raises(ShapeError, match="rotation matrix"):
        so3.as_rotation(np.eye(2))
    with pytest.raises(InputError, match="NaN"):
        so3.as_rotation(np.full((3, 3), np.nan))


def test_the_karcher_mean_zeroes_the_mean_log_and_is_invariant_to_a_common_rotation():
    """Σ log(R_i R̄ᵀ) = 0 at the mean; the mean of {G R_i} is G R̄; for a spread of 0.3 rad the
    chordal mean differs from it but by less than the spread."""
    rng = np.random.default_rng(4)
    center = so3.exp(2.9 * _unit(rng))  # near π from the identity: no chart at I would do
    Rs = [so3.exp(0.3 * rng.standard_normal(3)) @ center for _ in range(40)]
    Rm = so3.karcher_mean(Rs)
    np.testing.assert_allclose(np.mean([so3.log(R @ Rm.T) for R in Rs], axis=0), 0.0, atol=1e-11)
    G = so3.exp(_unit(rng))
    np.testing.assert_allclose(so3.karcher_mean([G @ R for R in Rs]), G @ Rm, atol=1e-10)
    assert np.linalg.norm(so3.log(so3.chordal_mean(Rs) @ Rm.T)) < 0.05


def test_cross_is_numpys_cross_bit_for_bit():
    rng = np.random.default_rng(5)
    for _ in range(20):
        a, b = rng.standard_normal(3), rng.standard_normal(3)
        np.testing.assert_array_equal(so3.cross(a, b), np.cross(a, b))
