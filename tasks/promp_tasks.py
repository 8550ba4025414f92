"""Tasks driven by ProMP controllers, or any :class:`~tasks.policy.Policy` (Sec. III-A/B).

* :class:`JointProMPPrior`: the joint-space controller gives the prior
  ``N(K y + k, Σ_u)`` over ``q̈`` with ``y = [q, q̇]`` (Eq. 3, Eq. 4 left).
* :class:`ProMPTask`: a controller over :class:`~tasks.coordinates.Coordinates`
  gives ``ẍ ~ N(μ_ẍ, Σ_ẍ)`` at ``y = [x, J q̇]``; as a constraint ``A = J``,
  ``b = μ_ẍ − J̇ q̇``, ``Σ = Σ_ẍ`` (Eq. 5).  :class:`FrameProMPTask` on
  coordinates of a frame (an end effector, the hip), :class:`CoMProMPTask` on
  the centre of mass.

Live changes (docs/loop.md, "Live changes"): :meth:`ProMPTask.condition` conditions the running
primitive on a via-point (Eq. 1 conditioned, :meth:`wbc.promp.ProMP.condition`) and rebuilds its
controller's gains (Eq. 3) through the policy's ``with_promp``; :meth:`ProMPTask.set_target` is the
via-point at the primitive's end; ``cov_scale`` scales ``Σ_ẍ`` (the task's precision).  The prior
:class:`JointProMPPrior` conditions the same way.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from wbc import Gaussian, SoftConstraint
from wbc.errors import InputError, ShapeError
from wbc.plan import FramePolicyLaw, JointPolicyLaw
from wbc.robot import RobotModel

from .base import ConstraintTask, PriorTask
from .coordinates import CoMCoordinates, Coordinates, FrameCoordinates
from .policy import Policy, check_policy_dims, policy_dims, policy_law

__all__ = ["CoMProMPTask", "FrameProMPTask", "JointProMPPrior", "PreparedPolicy", "ProMPTask", "TaskViaPoint"]


class TaskViaPoint(NamedTuple):
    """A via-point of a running primitive: ``y_t[dims] ~ N(y, cov)`` at run time ``t`` (s); ``dims`` indexes
    the state ``[x, ẋ]`` (None: the positions); ``target`` marks the one :meth:`_Conditioned.set_target` set."""

    t: float
    y: np.ndarray
    cov: Any
    dims: tuple[int, ...] | None
    target: bool = False


class PreparedPolicy(NamedTuple):
    """A conditioned policy ready to run (:meth:`_Conditioned.prepare`): made for ``task`` when its policy
    as given was ``base`` and its via-points ``after``, to run with ``via``."""

    task: Any
    base: Any
    after: tuple[TaskViaPoint, ...]
    via: tuple[TaskViaPoint, ...]
    policy: Any
    law: Any


def _is_number(v: object) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool) and bool(np.isfinite(v))


class _Conditioned:
    """What a ProMP-driven task shares for live changes: the policy as given (``base``), the via-points added
    since, and the policy conditioned on them, which the task runs.

    The running policy is always ``base.with_promp(base.promp.condition_on(via-points))`` — the same
    numbers as a task built from scratch with that conditioned ProMP's controller.  A policy without
    ``promp`` and ``with_promp`` (a user's own law) cannot be conditioned (:class:`InputError`).
    """

    name: str
    start: float = 0.0
    _what: str

    def _set_policy(self, policy: Policy, dim: int | None) -> None:
        if dim is not None:
            check_policy_dims(policy, dim, self._what)
        law = policy_law(policy, self._what)
        self._base_policy = self._policy = policy
        self._law = law
        self._validated = bool(getattr(policy, "covariance_validated", False))
        self._dims = policy_dims(policy)
        self._via: tuple[TaskViaPoint, ...] = ()
        self._rev = getattr(self, "_rev", 0) + 1

    @property
    def revision(self) -> Any:
        """Changes whenever the law the task runs does (a new policy, a via-point installed, its covariance
        scale, its start or end): the controller's plan (:mod:`wbc.plan`) is rebuilt at the next step."""
        return (self._rev, self.start, getattr(self, "end", None))

    @property
    def policy(self) -> Policy:
        """The policy the task runs (conditioned on :attr:`via_points`).  Assigning a new policy checks it
        as the constructor does and drops the via-points."""
        return self._policy

    @policy.setter
    def policy(self, policy: Policy) -> None:
        self._set_policy(policy, getattr(self, "dim", None))

    @property
    def via_points(self) -> tuple[TaskViaPoint, ...]:
        """The via-points the running policy is conditioned on, in the order given (run time)."""
        return self._via

    def prepare(self, t: float, y: ArrayLike, cov: ArrayLike = 0.0, dims: Sequence[int] | None = None, *,
                target: bool = False) -> PreparedPolicy:
        """What :meth:`condition` (``target=False``) or :meth:`set_target` (``target=True``, ``t`` given)
        would install, computed without installing it: the gain tables are rebuilt here, so a real-time
        loop can call this outside the loop (another thread) and :meth:`install` the result between two
        steps, which costs an assignment.  Reads the task, never changes it."""
        via = (tuple(v for v in self._via if not v.target) if target else self._via) \
            + (self._via_point(t, y, cov, dims, target),)
        return self._prepared(via)

    def install(self, prepared: PreparedPolicy) -> None:
        """Run the policy that :meth:`prepare` built; refused (:class:`InputError`) if the task's via-points
        changed since it was prepared (it would drop that change) or it was prepared for another task."""
        if prepared.task is not self or prepared.base is not self._base_policy or prepared.after is not self._via:
            raise InputError(f"{self._what}: this prepared policy was made for "
                             f"{'another task' if prepared.task is not self else 'an earlier state of the task'}; "
                             f"prepare it again")
        self._policy, self._law, self._via = prepared.policy, prepared.law, prepared.via
        self._validated = bool(getattr(prepared.policy, "covariance_validated", False))
        self._rev += 1

    def condition(self, t: float, y: ArrayLike, cov: ArrayLike = 0.0, dims: Sequence[int] | None = None) -> None:
        """Condition the running primitive on ``y_t[dims] ~ N(y, cov)`` at run time ``t`` (s; the
        primitive's own clock is ``t − start``), and recompute its controller's gains.

        ``dims`` indexes the state ``[x, ẋ]`` (default: the positions), ``y`` and ``cov`` have
        ``len(dims)`` entries (``cov`` 0: a hard via-point).  Via-points accumulate: the policy becomes
        the one of the ProMP given at construction conditioned on all of them at once
        (:meth:`wbc.promp.ProMP.condition_on`).  The whole gain table is computed again (it follows the
        closed loop's moments from the primitive's start), a cost of the order of the controller's
        construction.  The mean moves before ``t`` too, at the present included: the robot, on the old
        mean, is then off the new one by that shift, which the gains (or robust tracking, Eq. 10–12)
        take up.  Refused (nothing changes) for a time outside the primitive's run or bad values."""
        self.install(self.prepare(t, y, cov, dims))

    def set_target(self, target: ArrayLike, cov: ArrayLike = 0.0, *, t: float | None = None) -> None:
        """The primitive's goal: its positions at run time ``t`` (default: its end, ``start + duration``)
        conditioned on ``target`` within ``cov`` — :meth:`condition` on the positions, but a second
        ``set_target`` replaces the first instead of adding to it (other via-points stay)."""
        promp = self._promp_or_raise()
        t = self.start + promp.duration if t is None else t
        self.install(self.prepare(t, target, cov, None, target=True))

    def clear_via_points(self) -> None:
        """Back to the policy given at construction (or last assigned)."""
        self.install(self._prepared(()))

    def _promp_or_raise(self) -> Any:
        base = self._base_policy
        promp = getattr(base, "promp", None)
        if promp is None or not callable(getattr(base, "with_promp", None)):
            raise InputError(f"{self._what}: its policy {type(base).__name__} cannot be conditioned (it needs a "
                             f"ProMP, policy.promp, and policy.with_promp(promp): wbc.promp.ProMPController and "
                             f"RobustController have both)")
        return promp

    def _via_point(self, t: float, y: ArrayLike, cov: ArrayLike, dims: Sequence[int] | None, target: bool) -> TaskViaPoint:
        promp = self._promp_or_raise()
        end = self.start + promp.duration
        if not (_is_number(t) and self.start <= t <= end):
            raise InputError(f"{self._what}: a via-point's time must be within the primitive's run "
                             f"[{self.start:.6g}, {end:.6g}] s (run time), got {t!r}")
        dims = None if dims is None else tuple(int(i) for i in np.atleast_1d(np.asarray(dims)))
        vp = promp.via_point(float(t) - self.start, y, cov, dims)  # checks y, cov, dims (named)
        return TaskViaPoint(float(t), vp.value, vp.cov, dims, target)

    def _prepared(self, via: tuple[TaskViaPoint, ...]) -> PreparedPolicy:
        base = self._base_policy
        if via:
            promp = self._promp_or_raise()
            conditioned = promp.condition_on([promp.via_point(v.t - self.start, v.y, v.cov, v.dims) for v in via])
            policy = base.with_promp(conditioned)
        else:
            policy = base
        return PreparedPolicy(self, base, self._via, via, policy, policy_law(policy, self._what))


class JointProMPPrior(_Conditioned, PriorTask):
    """The joint-space prior from a controller over all ``nv`` joints, ``N(K y + k, Σ_u)`` at ``y = [q, q̇]``.

    On a free-flyer base (``nq = nv + 1``) a controller over the ``nv − 6`` joints alone (a ProMP learned from
    joint demonstrations) is padded with a prior on the base's six accelerations, ``N(0, base_std² I)``
    (m/s², rad/s²; default 10: wide, the contacts decide how the base moves):
    ``N([0, K y_j + k], blockdiag(base_std² I, Σ_u))`` with ``y_j = [q[7:], q̇[6:]]``.
    """

    def __init__(self, policy: Policy, name: str = "joint_promp", base_std: float = 10.0):
        self.name = name
        self._what = f"prior {name!r}"
        self._set_policy(policy, None)
        if not (isinstance(base_std, (int, float, np.integer, np.floating)) and np.isfinite(base_std) and base_std > 0):
            raise InputError(f"prior {name!r}: base_std must be a positive number, got {base_std!r}")
        self.base_std = float(base_std)

    def check_robot(self, robot: RobotModel) -> None:
        """The policy is over the robot's ``nv`` joints (or its ``nv − 6`` joints on a free-flyer base)."""
        d, nv = self._dims, robot.nv
        if d is not None and d != nv and not (d == nv - 6 and robot.nq == nv + 1):
            raise ShapeError(f"{self._what}: the joint ProMP has {d} dimensions but the robot has {nv} joints")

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

    def plan_law(self) -> JointPolicyLaw | None:
        """The prior as the controller's plan evaluates it (:mod:`wbc.plan`): the policy's law over all
        joints, for a policy whose covariances are validated by construction; else None (the plan then asks
        :meth:`prior`).  The plan compiles it on a fixed base only (the free base's padding is :meth:`prior`'s)."""
        if not self._validated or type(self).prior is not JointProMPPrior.prior:
            return None
        return JointPolicyLaw(self._law)


class ProMPTask(_Conditioned, ConstraintTask):
    """A controller on coordinates, as ``A = J``, ``b = μ_ẍ − J̇ q̇``, ``Σ = s Σ_ẍ`` (Eq. 5).

    ``cov_scale`` ``s`` (default 1: the policy's own ``Σ_ẍ``, the same numbers) scales the task's
    covariance: above 1 the task yields more to the others, below 1 less; change it between steps with
    :meth:`set_cov_scale`.
    """

    def __init__(self, coordinates: Coordinates, policy: Policy, name: str = "promp", start: float = 0.0,
                 end: float | None = None, *, cov_scale: float = 1.0):
        self.coordinates = coordinates
        self.name = name
        what = f"task {name!r} on {coordinates.label}"
        self._what = what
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
        self._set_policy(policy, coordinates.dim)
        self._cov_scale = 1.0
        self.set_cov_scale(cov_scale)

    @property
    def cov_scale(self) -> float:
        """``s`` of ``Σ = s Σ_ẍ`` (1: the policy's covariance)."""
        return self._cov_scale

    def set_cov_scale(self, scale: float) -> None:
        """Scale the task's covariance by ``scale`` > 0 from the next step on (1: the policy's own)."""
        if not (_is_number(scale) and scale > 0):
            raise InputError(f"{self._what}: cov_scale must be a positive number, got {scale!r}")
        self._cov_scale = float(scale)
        self._rev += 1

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
        if self._cov_scale != 1.0:
            cov = self._cov_scale * cov
        if self._validated:
            return SoftConstraint.from_validated(J, mean - drift, cov, self.name)
        return SoftConstraint(J, mean - drift, cov, self.name)

    def plan_law(self) -> FramePolicyLaw | None:
        """The task as the controller's plan evaluates it (:mod:`wbc.plan`): a :class:`wbc.plan.FramePolicyLaw`
        on world position rows of a frame, for a policy whose covariances are validated by construction (a
        ProMP controller, with robust tracking or without); else None (the plan then asks
        :meth:`constraint`).  The same law and the same operations as :meth:`constraint`."""
        c, cls = self.coordinates, type(self)
        if (c.__class__ is not FrameCoordinates or c.relative_to is not None or not self._validated
                or cls.constraint is not ProMPTask.constraint):
            return None
        return FramePolicyLaw(c.frame, c._sel, c.dim, self._law, self.start, self.end, self._cov_scale)

    def error(self, robot: RobotModel, q: np.ndarray, qd: np.ndarray, t: float) -> np.ndarray | None:
        """``x − μ_x(t)`` (m) against the mean of the policy's ProMP (``policy.promp``, if it has one),
        ``t − start`` clipped to the ProMP's duration; None before the task's start."""
        promp = getattr(self._policy, "promp", None)
        if promp is None or t < self.start:
            return None
        t = t - self.start
        d = self.coordinates.dim
        return self.coordinates.position(robot, q) - promp.mean(min(max(t, 0.0), promp.duration))[:d]


class FrameProMPTask(ProMPTask):
    """A :class:`ProMPTask` on coordinates ``coords`` (among x, y, z) of ``frame``; named ``<frame>_promp``
    by default."""

    def __init__(self, robot: RobotModel, frame: str, policy: Policy, coords: str | Sequence[int] = "xyz",
                 name: str | None = None, start: float = 0.0, *, cov_scale: float = 1.0):
        super().__init__(FrameCoordinates(robot, frame, coords), policy, name or f"{frame}_promp", start,
                         cov_scale=cov_scale)


class CoMProMPTask(ProMPTask):
    """A :class:`ProMPTask` on the centre of mass (coordinates among x, y, z)."""

    def __init__(self, policy: Policy, coords: str | Sequence[int] = (0, 1, 2), name: str = "com_promp",
                 start: float = 0.0, *, cov_scale: float = 1.0):
        super().__init__(CoMCoordinates(coords), policy, name, start, cov_scale=cov_scale)
