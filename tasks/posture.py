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
from wbc.errors import InputError
from wbc.robot import RobotModel
from wbc.validation import as_covariance, as_vector

from .base import ConstraintTask, PriorTask


class _PosturePD:
    def __init__(self, target: ArrayLike, kp: float, kd: float | None, joints: Sequence[int] | None, nv: int | None):
        self.target = np.array(as_vector(target, "posture target"))
        self.joints = None if joints is None else np.asarray(joints, dtype=int)
        if self.joints is not None and (self.joints.ndim != 1 or (self.joints < 0).any()
                                        or len(set(self.joints.tolist())) != len(self.joints)):
            raise InputError(f"posture joints must be distinct non-negative indices, got {joints!r}")
        d = self.target.shape[0]
        if self.joints is not None and len(self.joints) != d:
            raise InputError(f"posture target has {d} entries but {len(self.joints)} joints are selected")
        for key, v in (("kp", kp), ("kd", kd)):
            if v is not None and not (isinstance(v, (int, float, np.integer, np.floating)) and np.isfinite(v) and v >= 0):
                raise InputError(f"posture {key} must be a non-negative number, got {v!r}")
        self.kp = float(kp)
        self.kd = 2.0 * np.sqrt(self.kp) if kd is None else float(kd)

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


class PosturePrior(PriorTask):
    """``N(K_p (q* − q) − K_d q̇, Σ)`` as the joint-space prior (all joints)."""

    def __init__(self, target: ArrayLike, kp: float = 10.0, kd: float | None = None, cov: ArrayLike = 1.0,
                 name: str = "posture"):
        self.pd = _PosturePD(target, kp, kd, None, None)
        self.name = name
        self._cov_spec = cov
        n = self.pd.target.shape[0]
        c = np.asarray(cov, dtype=float) if not callable(cov) else None
        # on a free-flyer base the target has nq = nv + 1 entries and a vector or matrix cov has nv
        self._cov = self._make_cov(n - 1 if c is not None and c.ndim >= 1 and c.shape[0] == n - 1 else n)

    def _make_cov(self, nv: int) -> np.ndarray:
        c = np.array(as_covariance(self._cov_spec, "posture cov", nv))
        c.flags.writeable = False  # shared by every step's Gaussian / constraint
        return c

    def prior(self, robot: RobotModel, q: np.ndarray, qd: np.ndarray, t: float) -> Gaussian:
        """The prior over the ``nv`` accelerations (on a free-flyer base the target has ``nq = nv + 1``
        entries and a scalar ``cov`` is sized for ``nv`` at the first step)."""
        if self._cov.shape[0] != qd.shape[0]:
            self._cov = self._make_cov(qd.shape[0])
        return Gaussian.from_validated(self.pd.accel(q, qd, robot), self._cov)  # the covariance is checked at construction


class PostureTask(ConstraintTask):
    """Posture as a soft constraint on selected joints, ``A = S``."""

    def __init__(self, target: ArrayLike, kp: float = 10.0, kd: float | None = None, cov: ArrayLike = 1.0,
                 joints: Sequence[int] | None = None, name: str = "posture"):
        self.pd = _PosturePD(target, kp, kd, joints, None)
        self.name = name
        self._cov = np.array(as_covariance(cov, "posture cov", self.pd.target.shape[0]))
        self._cov.flags.writeable = False  # shared by every step's Gaussian / constraint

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
