"""Rotations: the exponential and logarithm of SO(3), their Jacobians, means, and target parsing.

Conventions (the same as pinocchio's ``exp3``/``log3``):

* ``[φ]×`` is the skew matrix of ``φ`` (``[φ]× v = φ × v``); ``exp(φ) = exp([φ]×)`` is the
  rotation by ``θ = |φ|`` (rad) about ``φ/θ`` (Rodrigues); ``log`` is its inverse with
  ``θ ∈ [0, π]``.
* A world-frame angular velocity ``ω`` (rad/s) moves a rotation as ``Ṙ = [ω]× R``.  Writing
  ``R = exp(φ) R_ref`` (the rotation vector ``φ`` of ``R`` in the tangent space at ``R_ref``,
  world axes), ``ω = J_l(φ) φ̇`` with the *left Jacobian*

      J_l(φ) = I + (1 − cos θ)/θ² [φ]× + (θ − sin θ)/θ³ [φ]×²,
      J_l(φ)⁻¹ = I − ½ [φ]× + c(θ) [φ]×²,   c(θ) = (1 − (θ/2) cot(θ/2)) / θ²,

  (``c`` is smooth on ``[0, 2π)``: 1/12 at 0, 1/π² at π), and ``J_r(φ) = J_l(−φ) = J_l(φ)ᵀ``.
* Quaternions are ``(x, y, z, w)``, scalar last (pinocchio's ``coeffs()``, scipy's
  ``as_quat()``); a quaternion must have unit norm to 1e-6 (it is refused otherwise, not
  silently normalised: a wrong convention or a corrupt file shows there first).

The logarithm is exact to rounding up to and at ``θ = π``: the angle comes from
``atan2(|vee(R − Rᵀ)|/2, (tr R − 1)/2)`` and, within 1e-2 rad of π, the axis from the symmetric
part ``(R + Rᵀ)/2 = cos θ I + (1 − cos θ) n nᵀ`` (the skew part vanishes there).  At exactly π the
two rotation vectors ``±π n`` are the same rotation; either may be returned.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np
from numpy.typing import ArrayLike

from .errors import InputError, ShapeError

__all__ = ["as_rotation", "chordal_mean", "cross", "exp", "karcher_mean", "left_jacobian", "left_jacobian_inverse",
           "left_jacobian_inverse_dot", "log", "quaternion_to_rotation", "rotation_to_quaternion", "skew",
           "UNIT_TOL"]

#: Tolerance on ``|q| − 1`` of a quaternion and on ``|RᵀR − I|`` of a rotation matrix.
UNIT_TOL = 1e-6
_NEAR_PI = 1e-2    # rad: within this of π, the log's axis comes from the symmetric part
_SMALL = 1e-1      # rad: below this, the Jacobians' coefficients come from their Taylor series


def skew(v: ArrayLike) -> np.ndarray:
    """``[v]×``, (3, 3): ``[v]× w = v × w``."""
    v = np.asarray(v, dtype=float)
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def cross(a: ArrayLike, b: ArrayLike) -> np.ndarray:
    """``a × b`` (3,) for two 3-vectors: the same arithmetic as ``np.cross``, ~20× faster at this size."""
    a0, a1, a2 = np.asarray(a, dtype=float).tolist()
    b0, b1, b2 = np.asarray(b, dtype=float).tolist()
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def exp(phi: ArrayLike) -> np.ndarray:
    """``exp([φ]×)``, (3, 3): Rodrigues, ``I + sin θ/θ [φ]× + (1 − cos θ)/θ² [φ]×²``."""
    x, y, z = np.asarray(phi, dtype=float).reshape(3).tolist()  # scalar arithmetic: ~10× faster than numpy's
    t2 = x * x + y * y + z * z
    if t2 < _SMALL**2:  # Taylor series, error below θ⁸/9! ~ 3e-14 at θ = 0.1
        a = 1.0 - t2 / 6.0 * (1.0 - t2 / 20.0 * (1.0 - t2 / 42.0))
        b = 0.5 * (1.0 - t2 / 12.0 * (1.0 - t2 / 30.0 * (1.0 - t2 / 56.0)))
    else:
        t = math.sqrt(t2)
        a, b = math.sin(t) / t, (1.0 - math.cos(t)) / t2
    # I + a K + b K², K² = φφᵀ − θ² I
    return np.array([
        [1.0 + b * (x * x - t2), b * x * y - a * z, b * x * z + a * y],
        [b * x * y + a * z, 1.0 + b * (y * y - t2), b * y * z - a * x],
        [b * x * z - a * y, b * y * z + a * x, 1.0 + b * (z * z - t2)],
    ])


def log(R: ArrayLike) -> np.ndarray:
    """The rotation vector ``φ`` (3,) with ``exp(φ) = R``, ``|φ| ∈ [0, π]`` (rad); exact near and at π."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = np.asarray(R, dtype=float).tolist()
    wx, wy, wz = 0.5 * (r21 - r12), 0.5 * (r02 - r20), 0.5 * (r10 - r01)  # sin θ n
    s, c = math.sqrt(wx * wx + wy * wy + wz * wz), 0.5 * (r00 + r11 + r22 - 1.0)
    theta = math.atan2(s, c)
    if s < 1e-300:  # the identity (or exactly π, handled below)
        if c > 0:
            return np.array([wx, wy, wz])
    elif math.pi - theta > _NEAR_PI:
        f = theta / s
        return np.array([f * wx, f * wy, f * wz])
    # near π: n nᵀ = ((R + Rᵀ)/2 − cos θ I) / (1 − cos θ); the largest column is the best conditioned
    ct = math.cos(theta)
    B = (0.5 * (np.array([[r00, r01, r02], [r10, r11, r12], [r20, r21, r22]]) + np.array(
        [[r00, r10, r20], [r01, r11, r21], [r02, r12, r22]])) - ct * np.eye(3)) / (1.0 - ct)
    k = int(np.argmax(np.diag(B)))
    n = B[:, k] / math.sqrt(max(B[k, k], 1e-300))
    n /= np.linalg.norm(n)
    if n @ np.array([wx, wy, wz]) < 0:  # the skew part carries the sign (sin θ n); at exactly π either is right
        n = -n
    return theta * n


def _c_coefficients(t2: float, t: float) -> tuple[float, float]:
    """``c(θ)`` of ``J_l⁻¹`` and ``c'(θ)/θ``."""
    if t < _SMALL:  # c = 1/12 + θ²/720 + θ⁴/30240 + θ⁶/1209600 + ...
        c = 1.0 / 12.0 + t2 / 720.0 + t2 * t2 / 30240.0 + t2**3 / 1209600.0
        dc = 2.0 / 720.0 + 4.0 * t2 / 30240.0 + 6.0 * t2 * t2 / 1209600.0
        return c, dc
    h = 0.5 * t
    g = h / math.tan(h)                         # (θ/2) cot(θ/2)
    dg = 0.5 / math.tan(h) - 0.25 * t / math.sin(h) ** 2
    c = (1.0 - g) / t2
    return c, (-dg / t2 - 2.0 * (1.0 - g) / (t2 * t)) / t


def left_jacobian(phi: ArrayLike) -> np.ndarray:
    """``J_l(φ)`` (3, 3): ``ω = J_l(φ) φ̇`` for ``R = exp(φ) R_ref`` (world-frame ``ω``)."""
    phi = np.asarray(phi, dtype=float)
    t2 = float(phi @ phi)
    K = skew(phi)
    if t2 < _SMALL**2:
        a = 0.5 * (1.0 - t2 / 12.0 * (1.0 - t2 / 30.0 * (1.0 - t2 / 56.0)))
        b = (1.0 - t2 / 20.0 * (1.0 - t2 / 42.0 * (1.0 - t2 / 72.0))) / 6.0
    else:
        t = np.sqrt(t2)
        a, b = (1.0 - np.cos(t)) / t2, (t - np.sin(t)) / (t2 * t)
    return np.eye(3) + a * K + b * (K @ K)


def left_jacobian_inverse(phi: ArrayLike) -> np.ndarray:
    """``J_l(φ)⁻¹ = I − ½[φ]× + c(θ)[φ]×²`` (3, 3): ``φ̇ = J_l(φ)⁻¹ ω``; finite for ``θ < 2π``."""
    phi = np.asarray(phi, dtype=float)
    t2 = float(phi @ phi)
    _check_below_2pi(t2)
    c, _ = _c_coefficients(t2, math.sqrt(t2))
    out = c * np.outer(phi, phi) - 0.5 * skew(phi)  # [φ]×² = φφᵀ − θ² I
    out[np.diag_indices(3)] += 1.0 - c * t2
    return out


def left_jacobian_inverse_dot(phi: ArrayLike, phi_dot: ArrayLike) -> np.ndarray:
    """``d/dt J_l(φ)⁻¹`` along ``φ̇`` (3, 3), in 1/s:
    ``−½[φ̇]× + (c'(θ)/θ)(φᵀφ̇)[φ]×² + c(θ)([φ̇]×[φ]× + [φ]×[φ̇]×)``, evaluated with
    ``[a]×[b]× = b aᵀ − (a·b) I``."""
    phi, phi_dot = np.asarray(phi, dtype=float), np.asarray(phi_dot, dtype=float)
    t2 = float(phi @ phi)
    _check_below_2pi(t2)
    c, dc = _c_coefficients(t2, math.sqrt(t2))
    pd = float(phi @ phi_dot)
    P = np.outer(phi, phi_dot)
    out = (dc * pd) * np.outer(phi, phi) + c * (P + P.T) - 0.5 * skew(phi_dot)
    out[np.diag_indices(3)] -= dc * pd * t2 + 2.0 * c * pd
    return out


def _check_below_2pi(t2: float) -> None:
    if not t2 < (2 * np.pi - 1e-6) ** 2:
        raise InputError(f"a rotation vector of angle {np.sqrt(t2):.6g} rad: J_l⁻¹ is singular at 2π "
                         "(take the rotation vector from log, |φ| ≤ π)")


def quaternion_to_rotation(quat: ArrayLike, what: str = "quaternion") -> np.ndarray:
    """The rotation (3, 3) of a unit quaternion ``(x, y, z, w)`` (scalar last); a non-unit one is refused."""
    v = np.asarray(quat, dtype=float)
    if v.shape != (4,):
        raise ShapeError(f"{what} must be (x, y, z, w), shape (4,), got {v.shape}")
    if not np.isfinite(v).all():
        raise InputError(f"{what} holds NaN or inf")
    n = float(np.linalg.norm(v))
    if abs(n - 1.0) > UNIT_TOL:
        raise InputError(f"{what} {v.tolist()} has norm {n:.9g}, not 1 (to {UNIT_TOL:g}): a rotation's quaternion "
                         "is a unit (x, y, z, w), scalar last; normalise it yourself if that is what you meant")
    x, y, z, w = v / n
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def rotation_to_quaternion(R: ArrayLike) -> np.ndarray:
    """The unit quaternion ``(x, y, z, w)`` of a rotation, ``w ≥ 0``."""
    phi = log(R)
    t = float(np.linalg.norm(phi))
    v = np.concatenate([np.sin(0.5 * t) * (phi / t if t > 0 else phi), [np.cos(0.5 * t)]])
    return v if v[3] >= 0 else -v


def as_rotation(value: ArrayLike, what: str = "rotation") -> np.ndarray:
    """A rotation matrix (3, 3) from a rotation matrix, a unit quaternion ``(x, y, z, w)``, a 4×4
    homogeneous pose (its rotation) or a pinocchio ``SE3`` (its ``rotation``).

    A matrix must be orthonormal with determinant +1 to 1e-6 (``|RᵀR − I|``); it is then projected
    onto SO(3) (SVD) so that the logarithm of a target given to six digits is exact.
    """
    rot = getattr(value, "rotation", None)
    if rot is not None and not isinstance(value, np.ndarray):
        value = rot
    a = np.asarray(value, dtype=float)
    if a.shape == (4,):
        return quaternion_to_rotation(a, what)
    if a.shape == (4, 4):
        if not np.allclose(a[3], [0.0, 0.0, 0.0, 1.0], atol=UNIT_TOL):
            raise InputError(f"{what}: a 4×4 pose must have the last row (0, 0, 0, 1), got {a[3].tolist()}")
        a = a[:3, :3]
    if a.shape != (3, 3):
        raise ShapeError(f"{what} must be a rotation matrix (3, 3), a quaternion (x, y, z, w) (4,) or a 4×4 pose, "
                         f"got shape {a.shape}")
    if not np.isfinite(a).all():
        raise InputError(f"{what} holds NaN or inf")
    err = float(np.abs(a.T @ a - np.eye(3)).max())
    if err > UNIT_TOL or np.linalg.det(a) <= 0:
        raise InputError(f"{what} is not a rotation: |RᵀR − I| = {err:.3g} (tolerance {UNIT_TOL:g}), "
                         f"det = {np.linalg.det(a):.6g} (must be +1)")
    U, _, Vt = np.linalg.svd(a)
    return U @ Vt


def chordal_mean(rotations: Iterable[ArrayLike]) -> np.ndarray:
    """The rotation nearest (Frobenius) to the arithmetic mean of the matrices: ``U Vᵀ`` of its SVD
    (with the sign that makes the determinant +1)."""
    M = np.mean(np.asarray(list(rotations), dtype=float), axis=0)
    U, _, Vt = np.linalg.svd(M)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return U @ D @ Vt


def karcher_mean(rotations: Iterable[ArrayLike], tol: float = 1e-12, max_iter: int = 50) -> np.ndarray:
    """The Karcher (geodesic, Fréchet) mean: the ``R̄`` with ``Σ_i log(R_i R̄ᵀ) = 0``, by the fixed-point
    iteration ``R̄ ← exp(mean_i log(R_i R̄ᵀ)) R̄`` started at the chordal mean (it converges for data
    within a ball of radius π/2, i.e. any demonstrations of one movement)."""
    Rs = np.asarray(list(rotations), dtype=float)
    if Rs.ndim != 3 or Rs.shape[1:] != (3, 3) or len(Rs) == 0:
        raise ShapeError(f"karcher_mean takes a non-empty list of (3, 3) rotations, got shape {Rs.shape}")
    Rm = chordal_mean(Rs)
    for _ in range(max_iter):
        step = np.mean([log(R @ Rm.T) for R in Rs], axis=0)
        Rm = exp(step) @ Rm
        if np.linalg.norm(step) < tol:
            break
    return Rm
