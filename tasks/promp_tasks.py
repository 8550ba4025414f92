"""Tasks driven by ProMP controllers (Sec. III-A/B).

* :class:`JointProMPPrior`: the joint-space ProMP's controller gives the prior
  ``N(K y + k, Σ_u)`` over ``q̈`` with ``y = [q, q̇]`` (Eq. 3, Eq. 4 left).
* :class:`FrameProMPTask`: a ProMP over coordinates of a frame (an
  end-effector, the hip) gives ``ẍ ~ N(K y + k, Σ_u)`` with ``y = [x, J q̇]``;
  as a constraint ``A = J``, ``b = μ_ẍ − J̇ q̇``, ``Σ = Σ_ẍ`` (Eq. 5).
* :class:`CoMProMPTask`: the same on the centre of mass.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from wbc import Gaussian, SoftConstraint
from wbc.errors import InputError, ShapeError
from wbc.robot import RobotModel

from .base import (ConstraintTask, FrameCoordinates, PriorTask, check_policy_dim, policy_cov_validated,
                   policy_dims, policy_distribution, select_rows)


def _policy_cov_at(policy: Any, t: float) -> np.ndarray | None:
    gains = getattr(policy, "gains", None)
    return None if gains is None else np.asarray(gains(t)[2])


class JointProMPPrior(PriorTask):
    """The joint-space prior from a ProMP controller over all ``nv`` joints."""

    def __init__(self, policy: Any, name: str = "joint_promp"):
        self.policy = policy
        self.name = name
        self._trusted = policy_cov_validated(policy)

    def prior(self, robot: RobotModel, q: np.ndarray, qd: np.ndarray, t: float) -> Gaussian:
        d = policy_dims(self.policy)
        if d is not None and d != robot.nv:
            raise ShapeError(f"{self.name}: the joint ProMP has {d} dimensions but the robot has {robot.nv} joints")
        mean, cov = policy_distribution(self.policy, t, np.concatenate([q, qd]))
        if self._trusted:  # the policy's covariances were validated when it was built
            return Gaussian.from_validated(mean, cov)
        return Gaussian(mean, cov)

    def covariance(self, t: float) -> np.ndarray | None:
        return _policy_cov_at(self.policy, t)


class FrameProMPTask(ConstraintTask):
    """A ProMP controller on coordinates of a frame, as ``A = J``, ``b = μ_ẍ − J̇ q̇`` (Eq. 5)."""

    def __init__(self, robot: RobotModel, frame: str, policy: Any, coords: str | Sequence[int] = "xyz",
                 name: str | None = None):
        self.coords = FrameCoordinates(robot, frame, coords)
        self.policy = policy
        self.name = name or f"{frame}_promp"
        if not self.coords.linear:
            raise InputError(f"task {self.name!r}: a ProMP task needs position coordinates (x, y, z), got {coords!r}")
        check_policy_dim(policy, self.coords.dim, f"task {self.name!r} on frame {frame!r}")
        self._trusted = policy_cov_validated(policy)

    def constraint(self, robot: RobotModel, q: np.ndarray, qd: np.ndarray, t: float) -> SoftConstraint:
        x, J, drift = self.coords.terms(robot, q, qd)
        mean, cov = policy_distribution(self.policy, t, np.concatenate([x, J @ qd]))
        if self._trusted:  # the policy's covariances were validated when it was built
            return SoftConstraint.from_validated(J, mean - drift, cov, self.name)
        return SoftConstraint(J, mean - drift, cov, self.name)

    def error(self, robot: RobotModel, q: np.ndarray, qd: np.ndarray, t: float) -> np.ndarray | None:
        promp = getattr(self.policy, "promp", None)
        if promp is None:
            return None
        return self.coords.position(robot, q) - promp.mean(min(max(t, 0.0), promp.duration))[: self.coords.dim]

    def covariance(self, t: float) -> np.ndarray | None:
        return _policy_cov_at(self.policy, t)


class CoMProMPTask(ConstraintTask):
    """A ProMP controller on the centre of mass (coordinates among x, y, z)."""

    def __init__(self, policy: Any, coords: Sequence[int] = (0, 1, 2), name: str = "com_promp"):
        self.rows = select_rows(coords)
        if not (self.rows < 3).all():
            raise InputError(f"task {name!r}: the centre of mass has coordinates x, y, z (0, 1, 2), got {coords!r}")
        self.policy = policy
        self.name = name
        check_policy_dim(policy, len(self.rows), f"task {name!r}")
        self._trusted = policy_cov_validated(policy)

    def constraint(self, robot: RobotModel, q: np.ndarray, qd: np.ndarray, t: float) -> SoftConstraint:
        J = robot.com_jacobian(q)[self.rows]
        y = np.concatenate([robot.com_position(q)[self.rows], J @ qd])
        mean, cov = policy_distribution(self.policy, t, y)
        b = mean - robot.com_jdot_qd(q, qd)[self.rows]
        if self._trusted:
            return SoftConstraint.from_validated(J, b, cov, self.name)
        return SoftConstraint(J, b, cov, self.name)

    def covariance(self, t: float) -> np.ndarray | None:
        return _policy_cov_at(self.policy, t)
