"""Tasks driven by ProMP controllers, or any :class:`~tasks.policy.Policy` (Sec. III-A/B).

* :class:`JointProMPPrior`: the joint-space controller gives the prior
  ``N(K y + k, Σ_u)`` over ``q̈`` with ``y = [q, q̇]`` (Eq. 3, Eq. 4 left).
* :class:`ProMPTask`: a controller over :class:`~tasks.coordinates.Coordinates`
  gives ``ẍ ~ N(μ_ẍ, Σ_ẍ)`` at ``y = [x, J q̇]``; as a constraint ``A = J``,
  ``b = μ_ẍ − J̇ q̇``, ``Σ = Σ_ẍ`` (Eq. 5).  :class:`FrameProMPTask` on
  coordinates of a frame (an end effector, the hip), :class:`CoMProMPTask` on
  the centre of mass.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from wbc import Gaussian, SoftConstraint
from wbc.errors import ShapeError
from wbc.robot import RobotModel

from .base import ConstraintTask, PriorTask
from .coordinates import CoMCoordinates, Coordinates, FrameCoordinates
from .policy import Policy, check_policy_dims, policy_dims, policy_law

__all__ = ["CoMProMPTask", "FrameProMPTask", "JointProMPPrior", "ProMPTask"]


class JointProMPPrior(PriorTask):
    """The joint-space prior from a controller over all ``nv`` joints, ``N(K y + k, Σ_u)`` at ``y = [q, q̇]``."""

    def __init__(self, policy: Policy, name: str = "joint_promp"):
        self.policy = policy
        self.name = name
        self._law = policy_law(policy, f"prior {name!r}")
        self._validated = bool(getattr(policy, "covariance_validated", False))
        self._dims = policy_dims(policy)

    def prior(self, robot: RobotModel, q: np.ndarray, qd: np.ndarray, t: float) -> Gaussian:
        d = self._dims
        if d is not None and d != robot.nv:
            raise ShapeError(f"{self.name}: the joint ProMP has {d} dimensions but the robot has {robot.nv} joints")
        mean, cov = self._law(t, np.concatenate([q, qd]))
        if self._validated:
            return Gaussian.from_validated(mean, cov)
        return Gaussian(mean, cov)


class ProMPTask(ConstraintTask):
    """A controller on coordinates, as ``A = J``, ``b = μ_ẍ − J̇ q̇``, ``Σ = Σ_ẍ`` (Eq. 5)."""

    def __init__(self, coordinates: Coordinates, policy: Policy, name: str = "promp"):
        self.coordinates = coordinates
        self.policy = policy
        self.name = name
        what = f"task {name!r} on {coordinates.label}"
        check_policy_dims(policy, coordinates.dim, what)
        self._law = policy_law(policy, what)
        self._validated = bool(getattr(policy, "covariance_validated", False))

    def constraint(self, robot: RobotModel, q: np.ndarray, qd: np.ndarray, t: float) -> SoftConstraint:
        x, J, drift = self.coordinates.terms(robot, q, qd)
        mean, cov = self._law(t, np.concatenate([x, J @ qd]))
        if self._validated:
            return SoftConstraint.from_validated(J, mean - drift, cov, self.name)
        return SoftConstraint(J, mean - drift, cov, self.name)

    def error(self, robot: RobotModel, q: np.ndarray, qd: np.ndarray, t: float) -> np.ndarray | None:
        """``x − μ_x(t)`` (m) against the mean of the policy's ProMP (``policy.promp``, if it has one),
        ``t`` clipped to the ProMP's duration."""
        promp = getattr(self.policy, "promp", None)
        if promp is None:
            return None
        d = self.coordinates.dim
        return self.coordinates.position(robot, q) - promp.mean(min(max(t, 0.0), promp.duration))[:d]


class FrameProMPTask(ProMPTask):
    """A :class:`ProMPTask` on coordinates ``coords`` (among x, y, z) of ``frame``; named ``<frame>_promp``
    by default."""

    def __init__(self, robot: RobotModel, frame: str, policy: Policy, coords: str | Sequence[int] = "xyz",
                 name: str | None = None):
        super().__init__(FrameCoordinates(robot, frame, coords), policy, name or f"{frame}_promp")


class CoMProMPTask(ProMPTask):
    """A :class:`ProMPTask` on the centre of mass (coordinates among x, y, z)."""

    def __init__(self, policy: Policy, coords: str | Sequence[int] = (0, 1, 2), name: str = "com_promp"):
        super().__init__(CoMCoordinates(coords), policy, name)
