"""Hand-written controllers as tasks (Sec. V-B: "an expert designed two feedback controllers").

* :class:`PDTask`: a PD attractor on any :class:`~tasks.coordinates.Coordinates`,
  ``ẍ_des = ẍ* + K_d (ẋ* − ẋ) + K_p (x* ⊖ x)`` (on SO(3) ``x* ⊖ x = log(R* Rᵀ)``), with its own covariance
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
from wbc.plan import FramePDLaw
from wbc.robot import RobotModel
from wbc.validation import as_covariance, as_float_array, as_vector

from .base import ConstraintTask
from .coordinates import (
    CoMCoordinates,
    Coordinates,
    FrameCoordinates,
    FrameOrientationCoordinates,
    FramePoseCoordinates,
)

__all__ = ["CoMPDTask", "ExpertPDTask", "FunctionTask", "PDTask"]

CovarianceSpec = ArrayLike | Callable[[float], ArrayLike]
TargetSpec = ArrayLike | Callable[[float], ArrayLike]
_UNSET: Any = object()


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


def _check_integral_bound(k: np.ndarray, kp: np.ndarray, kd: np.ndarray, name: str) -> None:
    """An integral gain ``k`` (d,) keeps ``s³ + kd s² + kp s + ki`` stable (Routh–Hurwitz), with diagonal gains."""
    if not (np.array_equal(kp, np.diag(np.diag(kp))) and np.array_equal(kd, np.diag(np.diag(kd)))):
        raise InputError(f"{name}: an integral term needs diagonal kp and kd")
    bound = np.diag(kp) * np.diag(kd)
    bad = np.flatnonzero(k >= bound)
    if bad.size:
        raise InputError(
            f"{name} ki = {k[bad].tolist()} makes the loop s³ + kd s² + kp s + ki unstable on coordinates "
            f"{bad.tolist()}: it needs ki < kp·kd = {bound[bad].tolist()} (Routh–Hurwitz)")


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
    """A PD attractor on coordinates with its own covariance, as ``A = J``, ``b = ẍ_des − J̇ q̇`` (Eq. 5),

        ẍ_des = ẍ* + K_d (ẋ* − ẋ) + K_p (x* ⊖ x),      ẋ = J q̇,

    with ``x* ⊖ x = x* − x`` on vector coordinates.  On an orientation
    (:class:`~tasks.coordinates.FrameOrientationCoordinates`; the angular rows of a pose) ``ẋ = ω``
    is the world-frame angular velocity (rad/s) and the law is the PD on SO(3)

        ω̇_des = ω̇* + K_d (ω* − ω) + K_p log(R* Rᵀ),

    ``log(R* Rᵀ)`` the rotation vector (rad, world axes) that turns ``R`` into ``R*`` along the
    shortest geodesic (:func:`wbc.so3.log`).  With scalar gains and a constant target,
    ``V = ½ k_p θ² + ½ |ω|²`` (``θ = |log(R* Rᵀ)| < π``) decreases as ``V̇ = −k_d |ω|²``
    (``d/dt ½θ² = −log(R* Rᵀ)ᵀ ω`` because ``J_l(φ)⁻¹ φ = φ``), so the orientation converges to
    ``R*`` from anywhere but the set θ = π, where the error's direction flips; it is the law of
    placo's dynamics ``OrientationTask``.  The pose rows are ``[position; orientation]``.

    Parameters
    ----------
    coordinates : Coordinates
        Where ``x``, ``J`` and ``J̇ q̇`` come from (``d`` coordinates).
    target : (d,) or callable t -> (d,)
        Desired position x* (m), in the form the coordinates take
        (:meth:`~tasks.coordinates.Coordinates.check_target`: a rotation matrix, a quaternion
        ``(x, y, z, w)`` or a 4×4 pose for an orientation; a 4×4 pose, ``[p, quaternion]`` or
        ``(p, R)`` for a pose), or a function of time returning one.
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
    returned read-only): for a target that moves, pass a function of time, or
    change it between steps with :meth:`set_target` (``task.target = x`` is the
    same as ``task.set_target(x)``).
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
        self._target = self._timed_target(target)
        self._target_velocity = self._timed_vector(np.zeros(d) if target_velocity is None else target_velocity,
                                                   "target velocity")
        self._target_acceleration = self._timed_vector(np.zeros(d) if target_acceleration is None
                                                       else target_acceleration, "target acceleration")
        self._cov = _Timed(cov, lambda v: as_covariance(v, f"task {name!r} cov", d))
        self.revision = 0

    def _timed_target(self, spec: TargetSpec) -> _Timed:
        what = f"task {self.name!r} target"
        return _Timed(spec, lambda v: self.coordinates.check_target(v, what))

    def _timed_vector(self, spec: TargetSpec, kind: str) -> _Timed:
        what, d = f"task {self.name!r} {kind}", self.coordinates.dim
        return _Timed(spec, lambda v: as_vector(v, what, d))

    def set_target(self, target: TargetSpec = _UNSET, *, velocity: TargetSpec | None = None,
                   acceleration: TargetSpec | None = None, kp: ArrayLike | None = None, kd: ArrayLike | None = None,
                   cov: CovarianceSpec | None = None) -> None:
        """Change the target (x*, or a function of time), and any of ``velocity`` (ẋ*), ``acceleration``
        (ẍ*), ``kp``, ``kd`` and ``cov``, between control steps; what is not given stays as it was (a new
        ``kp`` keeps the old ``kd``: pass both for critical damping).  Everything is validated as in the
        constructor, and all of it before anything changes: a bad value raises and leaves the task as it
        was (a function of time is checked at every call, as in the constructor).  The integrated error of an
        integral term is kept (it estimates a model error, not the target).
        """
        d = self.coordinates.dim
        new_target = None if target is _UNSET else self._timed_target(target)
        new_v = None if velocity is None else self._timed_vector(velocity, "target velocity")
        new_a = None if acceleration is None else self._timed_vector(acceleration, "target acceleration")
        new_cov = None if cov is None else _Timed(cov, lambda v: as_covariance(v, f"task {self.name!r} cov", d))
        Kp = self._kp_matrix if kp is None else _gain(kp, d, f"{self.name} kp")
        Kd = self._kd_matrix if kd is None else _gain(kd, d, f"{self.name} kd")
        if self._ki is not None:
            _check_integral_bound(self._ki, Kp, Kd, self.name)
        if kp is not None:
            self.kp = Kp
        if kd is not None:
            self.kd = Kd
        if new_target is not None:
            self._target = new_target
        if new_v is not None:
            self._target_velocity = new_v
        if new_a is not None:
            self._target_acceleration = new_a
        if new_cov is not None:
            self._cov = new_cov
        self.revision = getattr(self, "revision", 0) + 1

    def plan_law(self) -> FramePDLaw | None:
        """The task as the controller's plan evaluates it (:mod:`wbc.plan`): a :class:`wbc.plan.FramePDLaw`
        on world position rows of a frame with diagonal gains and no integral term, else None (the plan
        then asks :meth:`constraint`).  The same law as :meth:`desired_acceleration` minus the drift."""
        c, cls = self.coordinates, type(self)
        if (c.__class__ is not FrameCoordinates or c.relative_to is not None or self._ki is not None
                or self._kp.ndim != 1 or self._kd.ndim != 1 or cls.constraint is not PDTask.constraint
                or cls.desired_acceleration is not PDTask.desired_acceleration):
            return None  # another law (a subclass's own constraint), or one the plan does not stack

        def spec(timed: _Timed) -> Any:
            return timed if timed.fn is not None else timed.const

        return FramePDLaw(c.frame, c._sel, self._kp, self._kd, spec(self._target), spec(self._target_velocity),
                          spec(self._target_acceleration), spec(self._cov))

    @property
    def target(self) -> _Timed:
        """x* as a function of time (``task.target(t)``); ``task.target = x`` is ``task.set_target(x)``."""
        return self._target

    @target.setter
    def target(self, value: TargetSpec) -> None:
        self.set_target(value)

    @property
    def target_velocity(self) -> _Timed:
        """ẋ* as a function of time; assigning is ``set_target(velocity=...)``."""
        return self._target_velocity

    @target_velocity.setter
    def target_velocity(self, value: TargetSpec) -> None:
        self.set_target(velocity=value)

    @property
    def target_acceleration(self) -> _Timed:
        """ẍ* as a function of time; assigning is ``set_target(acceleration=...)``."""
        return self._target_acceleration

    @target_acceleration.setter
    def target_acceleration(self, value: TargetSpec) -> None:
        self.set_target(acceleration=value)

    @property
    def kp(self) -> np.ndarray:
        """Position gain, (d, d) in 1/s²."""
        return self._kp_matrix

    @kp.setter
    def kp(self, value: ArrayLike) -> None:
        self._kp_matrix = _gain(value, self.coordinates.dim, f"{self.name} kp")
        self._kp = _diagonal_or_matrix(self._kp_matrix)
        self.revision = getattr(self, "revision", 0) + 1

    @property
    def kd(self) -> np.ndarray:
        """Velocity gain, (d, d) in 1/s."""
        return self._kd_matrix

    @kd.setter
    def kd(self, value: ArrayLike) -> None:
        self._kd_matrix = _gain(value, self.coordinates.dim, f"{self.name} kd")
        self._kd = _diagonal_or_matrix(self._kd_matrix)
        self.revision = getattr(self, "revision", 0) + 1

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
            _check_integral_bound(k, self._kp_matrix, self._kd_matrix, self.name)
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
        """``ẍ_des = ẍ* + K_d (ẋ* − ẋ) + K_p (x* ⊖ x)`` at time ``t`` (s), position ``x`` (m), velocity ``ẋ`` (m/s)."""
        return (self._target_acceleration(t) + _apply(self._kp, self.coordinates.difference(self._target(t), x))
                + _apply(self._kd, self._target_velocity(t) - xd))

    def constraint(self, robot: RobotModel, q: np.ndarray, qd: np.ndarray, t: float) -> SoftConstraint:
        x, J, drift = self.coordinates.terms(robot, q, qd)
        a = self.desired_acceleration(t, x, J.dot(qd))
        if self._ki is not None:
            a = a + self._integral_term(t, self.coordinates.difference(self._target(t), x))
        # the covariance is validated by _Timed (once, or at every call if time-varying)
        return SoftConstraint.from_validated(J, a - drift, self._cov(t), self.name)

    def error(self, robot: RobotModel, q: np.ndarray, qd: np.ndarray, t: float) -> np.ndarray:
        """``x − x*`` (m), ``−(x* ⊖ x)`` in general (on SO(3) ``−log(R* Rᵀ)``, rad: its norm is the angle)."""
        return -self.coordinates.difference(self._target(t), self.coordinates.position(robot, q))


class ExpertPDTask(PDTask):
    """A :class:`PDTask` on a frame; named ``<frame>_expert`` by default.

    ``coords``: position rows among x, y, z (``"xyz"``, ``"xz"``, ``(0, 2)``:
    :class:`~tasks.coordinates.FrameCoordinates`), ``"orientation"`` (3 rows, the PD on SO(3):
    :class:`~tasks.coordinates.FrameOrientationCoordinates`; the target a rotation matrix, a quaternion
    ``(x, y, z, w)`` or a 4×4 pose) or ``"pose"`` (6 rows, position then orientation:
    :class:`~tasks.coordinates.FramePoseCoordinates`; the target a 4×4 pose, an ``SE3``,
    ``[x, y, z, qx, qy, qz, qw]`` or ``(p, R)``).  Gains, covariance, target velocity and
    acceleration have the task's ``d`` = 3 or 6 rows (angular ones in rad/s, rad/s², (rad/s²)²).
    ``relative_to``: the frame's position, orientation or pose in that frame of the robot (one hand in
    the other's frame), both moving.
    """

    def __init__(self, robot: RobotModel, frame: str, target: TargetSpec, kp: ArrayLike = 100.0,
                 kd: ArrayLike | None = None, cov: CovarianceSpec = 1e-3, coords: str | Sequence[int] = "xyz",
                 name: str | None = None, target_velocity: TargetSpec | None = None,
                 target_acceleration: TargetSpec | None = None, *, ki: ArrayLike = 0.0,
                 integral_max: ArrayLike = np.inf, relative_to: str | None = None):
        coordinates: Coordinates
        if isinstance(coords, str) and coords == "pose":
            coordinates = FramePoseCoordinates(robot, frame, relative_to)
        elif isinstance(coords, str) and coords == "orientation":
            coordinates = FrameOrientationCoordinates(robot, frame, relative_to)
        else:
            coordinates = FrameCoordinates(robot, frame, coords, relative_to)
        super().__init__(coordinates, target, kp, kd, cov, name or f"{frame}_expert",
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
