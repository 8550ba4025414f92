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
from wbc.errors import InputError, ShapeError
from wbc.robot import RobotModel

from .base import ConstraintTask, PriorTask
from .coordinates import CoMCoordinates, Coordinates, FrameCoordinates
from .policy import Policy, check_policy_dims, policy_dims, policy_law

__all__ = ["CoMProMPTask", "FrameProMPTask", "JointProMPPrior", "ProMPTask"]


class JointProMPPrior(PriorTask):
    """The joint-space prior from a controller over all ``nv`` joints, ``N(K y + k, Σ_u)`` at ``y = [q, q̇]``.

    On a free-flyer base (``nq = nv + 1``) a controller over the ``nv − 6`` joints alone (a ProMP learned from
    joint demonstrations) is padded with a prior on the base's six accelerations, ``N(0, base_std² I)``
    (m/s², rad/s²; default 10: wide, the contacts decide how the base moves):
    ``N([0, K y_j + k], blockdiag(base_std² I, Σ_u))`` with ``y_j = [q[7:], q̇[6:]]``.
    """

    def __init__(self, policy: Policy, name: str = "joint_promp", base_std: float = 10.0):
        self.policy = policy
        self.name = name
        self._law = policy_law(policy, f"prior {name!r}")
        self._validated = bool(getattr(policy, "covariance_validated", False))
        self._dims = policy_dims(policy)
        if not (isinstance(base_std, (int, float, np.integer, np.floating)) and np.isfinite(base_std) and base_std > 0):
            raise InputError(f"prior {name!r}: base_std must be a positive number, got {base_std!r}")
        self.base_std = float(base_std)

    def prior(self, robot: RobotModel, q: np.ndarray, qd: np.ndarray, t: float) -> Gaussian:
        d = self._dims
        nv = robot.nv
        if d is not None and d == nv - 6 and q.shape[0] == nv + 1:  # a free base: the joints' prior, padded
            mean_j, cov_j = self._law(t, np.concatenate([q[7:], qd[6:]]))
            mean = np.concatenate([np.zeros(6), mean_j])
            cov = np.zeros((nv, nv))
            cov[:6, :6] = self.base_std**2 * np.eye(6)
            cov[6:, 6:] = cov_j
        else:
            if d is not None and d != nv:
                raise ShapeError(f"{self.name}: the joint ProMP has {d} dimensions but the robot has {nv} joints")
            mean, cov = self._law(t, np.concatenate([q, qd]))
        if self._validated:
            return Gaussian.from_validated(mean, cov)
        return Gaussian(mean, cov)


class ProMPTask(ConstraintTask):
    """A controller on coordinates, as ``A = J``, ``b = μ_ẍ − J̇ q̇``, ``Σ = Σ_ẍ`` (Eq. 5)."""

    def __init__(self, coordinates: Coordinates, policy: Policy, name: str = "promp", start: float = 0.0,
                 end: float | None = None):
        self.coordinates = coordinates
        self.policy = policy
        self.name = name
        what = f"task {name!r} on {coordinates.label}"
        if not (isinstance(start, (int, float, np.integer, np.floating)) and not isinstance(start, bool)
                and np.isfinite(start)):
            raise InputError(f"{what}: start must be a finite time in seconds, got {start!r}")
        #: s: when the task starts: before it the task is inactive (:meth:`constraint` returns None) and from
        #: it on its policy runs on its own clock ``t − start`` (a primitive that begins later in the run)
        self.start = float(start)
        if end is not None and not (isinstance(end, (int, float, np.integer, np.floating)) and not isinstance(end, bool)
                                    and end > self.start):
            raise InputError(f"{what}: end must be a time in seconds after start ({self.start}), got {end!r}")
        #: s: when the task ends (None: never): from it on the task is inactive again (a primitive that hands over)
        self.end = None if end is None else float(end)
        if not getattr(coordinates, "vector", True):
            raise InputError(f"{what}: a policy needs vector coordinates (y = [x, ẋ]); for an orientation use "
                             "FrameRotationVectorCoordinates (the tangent space at a reference, docs/promp.md)")
        check_policy_dims(policy, coordinates.dim, what)
        self._law = policy_law(policy, what)
        self._validated = bool(getattr(policy, "covariance_validated", False))

    @property
    def dim(self) -> int:
        """The task's number of rows (its coordinates')."""
        return self.coordinates.dim

    def constraint(self, robot: RobotModel, q: np.ndarray, qd: np.ndarray, t: float) -> SoftConstraint | None:
        """The soft constraint at ``(q, q̇, t)``, or None outside ``[start, end)`` (the controller leaves it out)."""
        if t < self.start or (self.end is not None and t >= self.end):
            return None
        t = t - self.start
        x, J, drift = self.coordinates.terms(robot, q, qd)
        mean, cov = self._law(t, np.concatenate([x, J @ qd]))
        if self._validated:
            return SoftConstraint.from_validated(J, mean - drift, cov, self.name)
        return SoftConstraint(J, mean - drift, cov, self.name)

    def error(self, robot: RobotModel, q: np.ndarray, qd: np.ndarray, t: float) -> np.ndarray | None:
        """``x − μ_x(t)`` (m) against the mean of the policy's ProMP (``policy.promp``, if it has one),
        ``t − start`` clipped to the ProMP's duration; None before the task's start."""
        promp = getattr(self.policy, "promp", None)
        if promp is None or t < self.start:
            return None
        t = t - self.start
        d = self.coordinates.dim
        return self.coordinates.position(robot, q) - promp.mean(min(max(t, 0.0), promp.duration))[:d]


class FrameProMPTask(ProMPTask):
    """A :class:`ProMPTask` on coordinates ``coords`` (among x, y, z) of ``frame``; named ``<frame>_promp``
    by default."""

    def __init__(self, robot: RobotModel, frame: str, policy: Policy, coords: str | Sequence[int] = "xyz",
                 name: str | None = None, start: float = 0.0):
        super().__init__(FrameCoordinates(robot, frame, coords), policy, name or f"{frame}_promp", start)


class CoMProMPTask(ProMPTask):
    """A :class:`ProMPTask` on the centre of mass (coordinates among x, y, z)."""

    def __init__(self, policy: Policy, coords: str | Sequence[int] = (0, 1, 2), name: str = "com_promp",
                 start: float = 0.0):
        super().__init__(CoMCoordinates(coords), policy, name, start)
