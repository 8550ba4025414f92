"""Joint-space posture: as the prior, or as a constraint.

``q̈_des = K_p (q* − q) − K_d q̇`` over all joints (or a subset).
:class:`PosturePrior` gives ``N(q̈_des, Σ)`` as the joint-space prior (what
holds the joints no task asks for); :class:`PostureTask` gives ``A = S`` (the
selection of joints), ``b = q̈_des``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from wbc import Gaussian, SoftConstraint
from wbc.errors import InputError, ShapeError
from wbc.plan import JointPDLaw
from wbc.robot import RobotModel
from wbc.validation import as_covariance, as_vector

from .base import ConstraintTask, PriorTask


def _posture_gain(value: object, key: str) -> float:
    if not (isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
            and np.isfinite(value) and value >= 0):
        raise InputError(f"posture {key} must be a non-negative number, got {value!r}")
    return float(value)


class _PosturePD:
    """``q̈_des = K_p (q* − q) − K_d q̇``; ``kd=None`` is critical damping, ``2 √kp``, and follows ``kp``."""

    def __init__(self, target: ArrayLike, kp: float, kd: float | None, joints: Sequence[int] | None, nv: int | None):
        target = np.array(as_vector(target, "posture target"))
        self.joints = None if joints is None else np.asarray(joints, dtype=int)
        if self.joints is not None and (self.joints.ndim != 1 or (self.joints < 0).any()
                                        or len(set(self.joints.tolist())) != len(self.joints)):
            raise InputError(f"posture joints must be distinct non-negative indices, got {joints!r}")
        d = target.shape[0]
        if self.joints is not None and len(self.joints) != d:
            raise InputError(f"posture target has {d} entries but {len(self.joints)} joints are selected")
        self.target = target
        self._critical = True
        self.update(None, kp, kd)

    def update(self, target: ArrayLike | None, kp: float | None, kd: float | None) -> None:
        """New target (same length), ``kp`` (1/s²), ``kd`` (1/s); None keeps a value (``kd`` left at critical
        damping follows a new ``kp``).  Everything is checked before anything changes."""
        new_target = self.target
        if target is not None:
            new_target = np.array(as_vector(target, "posture target"))
            if new_target.shape != self.target.shape:
                raise ShapeError(f"posture target has {self.target.shape[0]} entries, the new one {new_target.shape[0]}")
        new_kp = self.kp if kp is None else _posture_gain(kp, "kp")
        critical = self._critical if kd is None else False
        new_kd = 2.0 * np.sqrt(new_kp) if critical else (self.kd if kd is None else _posture_gain(kd, "kd"))
        self.target, self.kp, self.kd, self._critical = new_target, new_kp, new_kd, critical

    def accel(self, q: np.ndarray, qd: np.ndarray, robot: RobotModel | None = None) -> np.ndarray:
        if self.joints is None:
            if q.shape[0] != self.target.shape[0]:
                raise InputError(f"posture target has {self.target.shape[0]} entries but q has {q.shape[0]}")
            if q.shape[0] != qd.shape[0]:  # a free-flyer base: the error on the manifold, q* ⊖ q (nv,)
                difference = getattr(robot, "difference", None)
                if difference is None:
                    raise InputError(f"posture over nq = {q.shape[0]} coordinates and nv = {qd.shape[0]} velocities "
                                     "needs a robot with difference(q0, q1) (robots.PinocchioRobot has it)")
                return self.kp * difference(q, self.target) - self.kd * qd
            return self.kp * (self.target - q) - self.kd * qd
        return self.kp * (self.target - q[self.joints]) - self.kd * qd[self.joints]


class _PostureGains:
    """``target``, ``kp``, ``kd`` of a posture prior or task, read from its :class:`_PosturePD` ``pd``."""

    pd: "_PosturePD"

    @property
    def target(self) -> np.ndarray:
        """The posture ``q*`` (of the selected joints), rad (a copy; change it with ``set_target``)."""
        return self.pd.target.copy()

    @property
    def kp(self) -> float:
        """Position gain, 1/s²."""
        return self.pd.kp

    @property
    def kd(self) -> float:
        """Velocity gain, 1/s."""
        return self.pd.kd


class PosturePrior(_PostureGains, PriorTask):
    """``N(K_p (q* − q) − K_d q̇, Σ)`` as the joint-space prior (all joints)."""

    def __init__(self, target: ArrayLike, kp: float = 10.0, kd: float | None = None, cov: ArrayLike = 1.0,
                 name: str = "posture"):
        self.pd = _PosturePD(target, kp, kd, None, None)
        self.name = name
        self._cov_spec, self._cov = self._initial_cov(cov)
        self.revision = 0

    def _initial_cov(self, cov: ArrayLike) -> tuple[ArrayLike, np.ndarray]:
        n = self.pd.target.shape[0]
        c = np.asarray(cov, dtype=float) if not callable(cov) else None
        # on a free-flyer base the target has nq = nv + 1 entries and a vector or matrix cov has nv
        return cov, self._make_cov(n - 1 if c is not None and c.ndim >= 1 and c.shape[0] == n - 1 else n, cov)

    def _make_cov(self, nv: int, spec: ArrayLike | None = None) -> np.ndarray:
        c = np.array(as_covariance(self._cov_spec if spec is None else spec, "posture cov", nv))
        c.flags.writeable = False  # shared by every step's Gaussian / constraint
        return c

    def set_target(self, target: ArrayLike | None = None, *, kp: float | None = None, kd: float | None = None,
                   cov: ArrayLike | None = None) -> None:
        """Change the posture ``q*`` (rad, as many entries as before), the gains ``kp`` (1/s²), ``kd`` (1/s)
        or the covariance ``cov`` ((rad/s²)²) between steps; what is not given is kept, and a ``kd`` left
        at its default (critical damping, ``2 √kp``) follows a new ``kp``.  The next step is the one a
        prior built with these values gives (``tests/tasks/test_live_targets.py``).  Everything is
        checked before anything changes: a refused change leaves the prior as it was."""
        cov_spec, cov_m = (self._cov_spec, self._cov) if cov is None else self._initial_cov(cov)
        self.pd.update(target, kp, kd)
        self._cov_spec, self._cov = cov_spec, cov_m
        self.revision += 1

    def plan_law(self) -> JointPDLaw | None:
        """The prior as the controller's plan evaluates it (:mod:`wbc.plan`): a :class:`wbc.plan.JointPDLaw`
        when the target and the covariance are over the same joints (a fixed base), else None (the plan
        then asks :meth:`prior`).  The law of ``_PosturePD.accel``."""
        pd = self.pd
        if (pd.joints is not None or self._cov.shape != (pd.target.shape[0],) * 2
                or type(self).prior is not PosturePrior.prior or type(pd) is not _PosturePD):
            return None
        return JointPDLaw(pd.target, pd.kp, pd.kd, self._cov)

    def check_robot(self, robot: RobotModel) -> None:
        """The target has the robot's ``nq`` entries (:class:`ShapeError`)."""
        if self.pd.target.shape[0] != robot.nq:
            raise ShapeError(f"posture prior {self.name!r}: the target has {self.pd.target.shape[0]} entries but the "
                             f"robot {getattr(robot, 'name', '')!r} has nq = {robot.nq}")

    def prior(self, robot: RobotModel, q: np.ndarray, qd: np.ndarray, t: float) -> Gaussian:
        """The prior over the ``nv`` accelerations (on a free-flyer base the target has ``nq = nv + 1``
        entries and a scalar ``cov`` is sized for ``nv`` at the first step)."""
        if self._cov.shape[0] != qd.shape[0]:
            self._cov = self._make_cov(qd.shape[0])
        return Gaussian.from_validated(self.pd.accel(q, qd, robot), self._cov)  # the covariance is checked at construction


class PostureTask(_PostureGains, ConstraintTask):
    """Posture as a soft constraint on selected joints, ``A = S``."""

    def __init__(self, target: ArrayLike, kp: float = 10.0, kd: float | None = None, cov: ArrayLike = 1.0,
                 joints: Sequence[int] | None = None, name: str = "posture"):
        self.pd = _PosturePD(target, kp, kd, joints, None)
        self.name = name
        self._cov = self._make_cov(cov)

    def _make_cov(self, cov: ArrayLike) -> np.ndarray:
        c = np.array(as_covariance(cov, "posture cov", self.pd.target.shape[0]))
        c.flags.writeable = False  # shared by every step's Gaussian / constraint
        return c

    def set_target(self, target: ArrayLike | None = None, *, kp: float | None = None, kd: float | None = None,
                   cov: ArrayLike | None = None) -> None:
        """As :meth:`PosturePrior.set_target`: a new ``q*`` of the selected joints (rad), ``kp``, ``kd``,
        ``cov``; the joints selected stay."""
        cov_m = self._cov if cov is None else self._make_cov(cov)
        self.pd.update(target, kp, kd)
        self._cov = cov_m

    def check_robot(self, robot: RobotModel) -> None:
        """The selected joints exist on the robot (all ``nq`` entries without a selection; :class:`ShapeError`)."""
        if self.pd.joints is None:
            if self.pd.target.shape[0] != robot.nq:
                raise ShapeError(f"posture task {self.name!r}: the target has {self.pd.target.shape[0]} entries but "
                                 f"the robot has nq = {robot.nq}")
        elif self.pd.joints.size and int(self.pd.joints.max()) >= robot.nv:
            raise ShapeError(f"posture task {self.name!r}: joint index {int(self.pd.joints.max())} but the robot has "
                             f"{robot.nv} joints")

    def constraint(self, robot: RobotModel, q: np.ndarray, qd: np.ndarray, t: float) -> SoftConstraint:
        idx = np.arange(robot.nv) if self.pd.joints is None else self.pd.joints
        if idx.size and idx.max() >= robot.nv:
            raise InputError(f"posture task {self.name!r}: joint index {int(idx.max())} but the robot has {robot.nv} joints")
        A = np.zeros((len(idx), robot.nv))
        A[np.arange(len(idx)), idx] = 1.0
        return SoftConstraint.from_validated(A, self.pd.accel(q, qd, robot), self._cov, self.name)

    def error(self, robot: RobotModel, q: np.ndarray, qd: np.ndarray, t: float) -> np.ndarray:
        idx = slice(None) if self.pd.joints is None else self.pd.joints
        return q[idx] - self.pd.target
