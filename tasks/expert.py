"""Hand-written controllers as tasks (Sec. V-B: "an expert designed two feedback controllers").

* :class:`PDTask`: a PD attractor on any :class:`~tasks.coordinates.Coordinates`,
  ``ẍ_des = ẍ* + K_d (ẋ* − ẋ) + K_p (x* − x)``, with its own covariance
  (constant, or a function of time for a time-varying priority) and an
  optional integral term ``K_i ∫ (x* − x) dt`` (off by default) for a model
  that is wrong;
  :class:`ExpertPDTask` on coordinates of a frame, :class:`CoMPDTask` on the
  centre of mass.
* :class:`FunctionTask`: any user function ``(robot, q, qd, t) -> (A, b, Σ)``.

A new hand-written controller takes a few lines::

    def keep_wrist_level(robot, q, qd, t):
        J = robot.frame_jacobian(q, "ee")[5:6]          # angular z row
        w = J @ qd
        return J, -10.0 * w - robot.frame_jdot_qd(q, qd, "ee")[5:6], [[1e-2]]

    task = FunctionTask("wrist", keep_wrist_level)
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from wbc import SoftConstraint
from wbc.errors import InputError, ShapeError
from wbc.robot import RobotModel
from wbc.validation import as_covariance, as_float_array, as_vector

from .base import ConstraintTask
from .coordinates import CoMCoordinates, Coordinates, FrameCoordinates

__all__ = ["CoMPDTask", "ExpertPDTask", "FunctionTask", "PDTask"]

CovarianceSpec = ArrayLike | Callable[[float], ArrayLike]
TargetSpec = ArrayLike | Callable[[float], ArrayLike]


def _gain(value: ArrayLike, dim: int, name: str) -> np.ndarray:
    """A gain as a (dim, dim) matrix from a scalar, a diagonal or a matrix; finite and not negative."""
    a = as_float_array(value, name)
    if a.ndim == 0:
        a = float(a) * np.eye(dim)
    elif a.ndim == 1:
        a = np.diag(as_vector(a, name, dim))
    elif a.shape != (dim, dim):
        raise ShapeError(f"{name} must be a scalar, ({dim},) or ({dim}, {dim}), got {a.shape}")
    if not np.isfinite(a).all():
        raise InputError(f"{name} holds NaN or inf")
    a = np.array(a)
    a.flags.writeable = False  # change a gain by assigning a new one (it is validated again)
    if (np.diag(a) < 0).any():
        raise InputError(f"{name} must not be negative (a negative gain pushes away from the target), got diagonal "
                         f"{np.diag(a).tolist()}")
    return a


def _diagonal_or_matrix(K: np.ndarray) -> np.ndarray:
    """A diagonal gain as its (d,) diagonal (applied element-wise: the same numbers as ``K @ e``), else ``K``."""
    d = np.diag(K)
    out = d.copy() if np.array_equal(K, np.diag(d)) else K
    out.flags.writeable = False
    return out


def _apply(K: np.ndarray, e: np.ndarray) -> np.ndarray:
    """``K e`` for a gain from :func:`_diagonal_or_matrix`."""
    return K * e if K.ndim == 1 else K @ e


class _Timed:
    """A value that is either constant or a function of time.

    What it returns is never the caller's own writeable array: the constant is
    a read-only copy, a function's result is copied if it is writeable, so a
    constraint built from it (without a copy, :meth:`SoftConstraint.from_validated`)
    cannot change when the caller reuses its buffers.
    """

    def __init__(self, spec: Any, check: Callable[[Any], np.ndarray]):
        self.fn = spec if callable(spec) else None
        self.const = None
        if not callable(spec):
            self.const = np.array(check(spec))
            self.const.flags.writeable = False
        self.check = check

    def __call__(self, t: float) -> np.ndarray:
        if self.fn is None:
            return self.const
        out = self.fn(t)
        v = self.check(out)
        return v.copy() if v is out and v.flags.writeable else v


class PDTask(ConstraintTask):
    """A PD attractor on coordinates with its own covariance, as ``A = J``, ``b = ẍ_des − J̇ q̇`` (Eq. 5).

    Parameters
    ----------
    coordinates : Coordinates
        Where ``x``, ``J`` and ``J̇ q̇`` come from (``d`` coordinates).
    target : (d,) or callable t -> (d,)
        Desired position x* (m).
    kp, kd : scalar, (d,) or (d, d)
        Gains in 1/s² and 1/s (``kd`` defaults to critical damping, ``2 √kp``
        per coordinate); read-only properties afterwards, validated again when
        a new gain is assigned.  Diagonal gains are applied element-wise (the
        same numbers as the matrix product).
    cov : (d, d), (d,), scalar, or callable t -> one of those
        Covariance of the commanded acceleration ((m/s²)²): small is precise.
    target_velocity, target_acceleration : (d,) or callable t -> (d,), optional
        ẋ* (m/s) and the feed-forward ẍ* (m/s²); default 0 (a set-point).
    ki : scalar or (d,), keyword only
        Integral gain in 1/s³ (default 0: no integral term, and the task's
        arithmetic is the PD's, bit for bit).  With ``ki > 0`` the commanded
        acceleration gains ``K_i z``, ``z = ∫ (x* − x) dt`` (m·s), integrated
        over the control steps (``z += (t − t_prev)(x* − x)``, the error at
        the current step) and reset when time goes back (a new run) or by
        :meth:`reset_integral`.  On the task's coordinates (a double
        integrator under the controller) the closed loop is
        ``s³ + k_d s² + k_p s + k_i``, stable iff ``0 < k_i < k_p k_d``
        (Routh–Hurwitz); a larger ``ki`` is refused.  Why an integral term
        and not a torque observer: docs/robots.md, "Model mismatch".
    integral_max : scalar or (d,), keyword only
        Anti-windup: ``|K_i z|`` is held at most this many m/s² per
        coordinate (``z`` clipped; default unlimited).

    Constant targets and covariances are copied when the task is built (and
    returned read-only): for a target that moves, pass a function of time.
    """

    def __init__(self, coordinates: Coordinates, target: TargetSpec, kp: ArrayLike = 100.0, kd: ArrayLike | None = None,
                 cov: CovarianceSpec = 1e-3, name: str = "pd", target_velocity: TargetSpec | None = None,
                 target_acceleration: TargetSpec | None = None, *, ki: ArrayLike = 0.0,
                 integral_max: ArrayLike = np.inf):
        self.coordinates = coordinates
        self.name = name
        d = coordinates.dim
        self.kp = kp
        self.kd = 2.0 * np.sqrt(np.diag(self.kp)) if kd is None else kd
        self._set_integral(ki, integral_max)
        self.target = _Timed(target, lambda v: as_vector(v, f"task {name!r} target", d))
        self.target_velocity = _Timed(np.zeros(d) if target_velocity is None else target_velocity,
                                      lambda v: as_vector(v, f"task {name!r} target velocity", d))
        self.target_acceleration = _Timed(np.zeros(d) if target_acceleration is None else target_acceleration,
                                          lambda v: as_vector(v, f"task {name!r} target acceleration", d))
        self._cov = _Timed(cov, lambda v: as_covariance(v, f"task {name!r} cov", d))

    @property
    def kp(self) -> np.ndarray:
        """Position gain, (d, d) in 1/s²."""
        return self._kp_matrix

    @kp.setter
    def kp(self, value: ArrayLike) -> None:
        self._kp_matrix = _gain(value, self.coordinates.dim, f"{self.name} kp")
        self._kp = _diagonal_or_matrix(self._kp_matrix)

    @property
    def kd(self) -> np.ndarray:
        """Velocity gain, (d, d) in 1/s."""
        return self._kd_matrix

    @kd.setter
    def kd(self, value: ArrayLike) -> None:
        self._kd_matrix = _gain(value, self.coordinates.dim, f"{self.name} kd")
        self._kd = _diagonal_or_matrix(self._kd_matrix)

    def _set_integral(self, ki: ArrayLike, integral_max: ArrayLike) -> None:
        d = self.coordinates.dim
        K = _gain(ki, d, f"{self.name} ki")
        k = np.diag(K).copy()
        if not np.array_equal(K, np.diag(k)):
            raise InputError(f"{self.name} ki must be a scalar or a (d,) diagonal, got a full matrix")
        lim = as_float_array(integral_max, f"{self.name} integral_max")
        lim = np.full(d, float(lim)) if lim.ndim == 0 else as_vector(lim, f"{self.name} integral_max", d).copy()
        if np.isnan(lim).any() or (lim <= 0).any():
            raise InputError(f"{self.name} integral_max must be > 0 (m/s²), got {lim.tolist()}")
        if k.any():
            kp, kd = self._kp_matrix, self._kd_matrix
            if not (np.array_equal(kp, np.diag(np.diag(kp))) and np.array_equal(kd, np.diag(np.diag(kd)))):
                raise InputError(f"{self.name}: an integral term needs diagonal kp and kd")
            bound = np.diag(kp) * np.diag(kd)
            bad = np.flatnonzero(k >= bound)
            if bad.size:
                raise InputError(
                    f"{self.name} ki = {k[bad].tolist()} makes the loop s³ + kd s² + kp s + ki unstable on coordinates "
                    f"{bad.tolist()}: it needs ki < kp·kd = {bound[bad].tolist()} (Routh–Hurwitz)")
        self._ki = k if k.any() else None
        with np.errstate(divide="ignore"):
            self._z_max = np.where(k > 0, lim / np.where(k > 0, k, 1.0), np.inf)
        self._z = np.zeros(d)
        self._t_prev: float | None = None

    @property
    def ki(self) -> np.ndarray:
        """Integral gain, (d,) diagonal in 1/s³ (zeros: no integral term)."""
        return np.zeros(self.coordinates.dim) if self._ki is None else self._ki.copy()

    @property
    def integral(self) -> np.ndarray:
        """The integrated error ``z = ∫ (x* − x) dt`` (m·s) at the last step."""
        return self._z.copy()

    def reset_integral(self) -> None:
        """Forget the integrated error (a new run also resets it: time going back)."""
        self._z = np.zeros(self.coordinates.dim)
        self._t_prev = None

    def _integral_term(self, t: float, e: np.ndarray) -> np.ndarray:
        """``K_i z`` after integrating the error ``e = x* − x`` (m) up to time ``t`` (s)."""
        if self._t_prev is None or t < self._t_prev:
            self._z = np.zeros_like(e)
        else:
            self._z = np.clip(self._z + (t - self._t_prev) * e, -self._z_max, self._z_max)
        self._t_prev = t
        return self._ki * self._z

    def desired_acceleration(self, t: float, x: np.ndarray, xd: np.ndarray) -> np.ndarray:
        """``ẍ_des = ẍ* + K_d (ẋ* − ẋ) + K_p (x* − x)`` at time ``t`` (s), position ``x`` (m), velocity ``ẋ`` (m/s)."""
        return (self.target_acceleration(t) + _apply(self._kp, self.target(t) - x)
                + _apply(self._kd, self.target_velocity(t) - xd))

    def constraint(self, robot: RobotModel, q: np.ndarray, qd: np.ndarray, t: float) -> SoftConstraint:
        x, J, drift = self.coordinates.terms(robot, q, qd)
        a = self.desired_acceleration(t, x, J.dot(qd))
        if self._ki is not None:
            a = a + self._integral_term(t, self.target(t) - x)
        # the covariance is validated by _Timed (once, or at every call if time-varying)
        return SoftConstraint.from_validated(J, a - drift, self._cov(t), self.name)

    def error(self, robot: RobotModel, q: np.ndarray, qd: np.ndarray, t: float) -> np.ndarray:
        """``x − x*`` (m)."""
        return self.coordinates.position(robot, q) - self.target(t)


class ExpertPDTask(PDTask):
    """A :class:`PDTask` on coordinates ``coords`` (among x, y, z) of ``frame``; named ``<frame>_expert``
    by default."""

    def __init__(self, robot: RobotModel, frame: str, target: TargetSpec, kp: ArrayLike = 100.0,
                 kd: ArrayLike | None = None, cov: CovarianceSpec = 1e-3, coords: str | Sequence[int] = "xyz",
                 name: str | None = None, target_velocity: TargetSpec | None = None,
                 target_acceleration: TargetSpec | None = None, *, ki: ArrayLike = 0.0,
                 integral_max: ArrayLike = np.inf):
        super().__init__(FrameCoordinates(robot, frame, coords), target, kp, kd, cov, name or f"{frame}_expert",
                         target_velocity, target_acceleration, ki=ki, integral_max=integral_max)


class CoMPDTask(PDTask):
    """A :class:`PDTask` on the centre of mass (coordinates among x, y, z)."""

    def __init__(self, target: TargetSpec, kp: ArrayLike = 100.0, kd: ArrayLike | None = None,
                 cov: CovarianceSpec = 1e-3, coords: str | Sequence[int] = (0, 1, 2), name: str = "com",
                 target_velocity: TargetSpec | None = None, target_acceleration: TargetSpec | None = None, *,
                 ki: ArrayLike = 0.0, integral_max: ArrayLike = np.inf):
        super().__init__(CoMCoordinates(coords), target, kp, kd, cov, name, target_velocity, target_acceleration,
                         ki=ki, integral_max=integral_max)


class FunctionTask(ConstraintTask):
    """A task from a user function ``fn(robot, q, qd, t) -> (A, b, cov)``."""

    def __init__(self, name: str, fn: Callable[[RobotModel, np.ndarray, np.ndarray, float], tuple[Any, Any, Any]]):
        self.name = name
        self.fn = fn

    def constraint(self, robot: RobotModel, q: np.ndarray, qd: np.ndarray, t: float) -> SoftConstraint:
        out = self.fn(robot, q, qd, t)
        if not (isinstance(out, tuple | list) and len(out) == 3):
            raise InputError(f"task {self.name!r}: the function must return (A, b, cov), got {type(out).__name__}"
                             + (f" of length {len(out)}" if isinstance(out, tuple | list) else ""))
        A, b, cov = out
        return SoftConstraint(A, b, cov, self.name)
