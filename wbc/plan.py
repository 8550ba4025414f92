"""The control step as a plan compiled once and executed per step (issue 15; docs/solvers.md, "The plan").

The controller turns its prior and tasks into a :class:`Plan` at construction and at every live change
(``add_task``, ``remove_task``, ``replace_task``, ``move_task``, ``set_prior``; a task's own
``set_target`` shows in its ``revision`` and rebuilds the plan at the next step).  Validation happens then;
the step trusts the plan.  A task takes part in the compiled route when it describes itself by a law the
plan knows (``plan_law()``):

* :class:`FramePDLaw` — rows ``r`` of a frame's world position under a PD law with diagonal gains,

      b = ẍ* + K_p (x* − x) + K_d (ẋ* − J q̇) − J̇ q̇,      A = J[r],           (Eq. 5)

  the law of :class:`tasks.PDTask` (``desired_acceleration`` minus the drift), evaluated for all such
  tasks at once on their stacked rows;
* :class:`JointPDLaw` — the prior ``N(K_p (q* − q) − K_d q̇, Σ)`` of :class:`tasks.PosturePrior` on a
  fixed base;
* :class:`FramePolicyLaw` — rows ``r`` of a frame's world position under a policy (a ProMP controller, with
  robust tracking or without, Eq. 3 and Eq. 10–12): at ``y = [x, J q̇]``,

      ẍ ~ N(μ_ẍ(t − t₀, y), Σ_ẍ),   A = J[r],   b = μ_ẍ − J̇ q̇,   Σ = s Σ_ẍ          (Eq. 5)

  the law of :class:`tasks.ProMPTask` on a frame, active on ``[t₀, t₁)``;
* :class:`JointPolicyLaw` — the prior ``N(μ(t, [q, q̇]), Σ)`` of :class:`tasks.JointProMPPrior` on a fixed
  base.

A policy law is the task's own resolved law (:func:`tasks.policy.policy_law`), called on the same arrays:
the plan saves the task's wrappers, the state checks and the solver's input checks, not the law's
arithmetic.  Every other task (a :class:`tasks.FunctionTask`, a CoM task, any subclass the plan cannot
compile) is asked through its own ``constraint(robot, q, qd, t)`` at its place in the priority order: the
general path.

Per step (:meth:`Plan.terms`): one kinematic pass over every frame the compiled tasks read (the robot's
``frame_pass``: pinocchio's forward kinematics, joint Jacobians and per-frame getters, or the protocol's
``frame_state`` per frame), one gather of the frames' rows into the stacked ``x``, ``J̇ q̇``, one
vectorised evaluation of the PD laws, the prior's law, and the constraints in priority order.  The
numbers are those of the tasks' own methods, bit for bit: every operation is the task's, element-wise on
the stacked rows (an element-wise IEEE operation does not depend on its neighbours), and ``J q̇`` is the
same product on the same array (``tests/test_plan.py`` holds the two together).

A non-finite value anywhere (a NaN state, an overflowing target) makes :meth:`Plan.terms` return None and
the controller runs the general path, which names what is wrong.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .constraints import SoftConstraint
from .gaussian import Gaussian
from .kernels import PLAN

__all__ = ["FramePDLaw", "FramePolicyLaw", "JointPDLaw", "JointPolicyLaw", "Plan", "build_plan"]

#: ``(t, y) -> (μ_ẍ, Σ_ẍ)``: a policy's law at time ``t`` (s, the policy's own clock) and state ``y = [x, ẋ]``.
PolicyLaw = Callable[[float, np.ndarray], tuple[np.ndarray, np.ndarray]]

_INF = float("inf")
_new = object.__new__
_empty = np.empty


@dataclass(frozen=True, eq=False)
class FramePDLaw:
    """A task's PD law on rows of a frame's world-aligned position, as the plan evaluates it.

    ``frame``: the robot frame; ``rows``: the rows among x, y, z (a slice or an index array, as the task
    indexes its frame's position, Jacobian and drift); ``kp``, ``kd``: the diagonal gains (d,) in 1/s²,
    1/s; ``target``, ``velocity``, ``acceleration`` (d,) in m, m/s, m/s² and ``cov`` (d, d) in (m/s²)²:
    constant arrays (validated, read-only), or callables of time returning validated arrays (evaluated
    per step).
    """

    frame: str
    rows: slice | np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    target: np.ndarray | Callable[[float], np.ndarray]
    velocity: np.ndarray | Callable[[float], np.ndarray]
    acceleration: np.ndarray | Callable[[float], np.ndarray]
    cov: np.ndarray | Callable[[float], np.ndarray]

    @property
    def dim(self) -> int:
        return int(self.kp.shape[0])


@dataclass(frozen=True, eq=False)
class JointPDLaw:
    """The prior ``N(K_p (q* − q) − K_d q̇, Σ)`` over all joints of a fixed base (``nq = nv``).

    ``target`` (nv,) rad; ``kp`` 1/s², ``kd`` 1/s (numbers); ``cov`` (nv, nv) (rad/s²)², validated."""

    target: np.ndarray
    kp: float
    kd: float
    cov: np.ndarray


@dataclass(frozen=True, eq=False)
class FramePolicyLaw:
    """A task's policy on rows of a frame's world-aligned position, as the plan evaluates it (module docstring).

    ``frame``, ``rows`` as :class:`FramePDLaw`; ``law(t − start, y)`` gives ``(μ_ẍ, Σ_ẍ)`` at
    ``y = [x[rows], (J q̇)[rows]]`` ((d,) in m/s², (d, d) in (m/s²)², the covariance PSD by the policy's
    construction: ``covariance_validated``); the task is active for ``start ≤ t`` (and ``t < end`` unless
    ``end`` is None); ``cov_scale`` multiplies ``Σ_ẍ`` unless it is 1.
    """

    frame: str
    rows: slice | np.ndarray
    dim: int
    law: PolicyLaw
    start: float = 0.0
    end: float | None = None
    cov_scale: float = 1.0


@dataclass(frozen=True, eq=False)
class JointPolicyLaw:
    """The prior ``N(μ, Σ) = law(t, [q, q̇])`` of a policy over all joints of a fixed base (``nq = nv``): ``μ``
    (nv,) rad/s², ``Σ`` (nv, nv) (rad/s²)², PSD by the policy's construction."""

    law: PolicyLaw


def _law(obj: Any) -> Any:
    fn = getattr(obj, "plan_law", None)
    return fn() if callable(fn) else None


def _revision(obj: Any) -> Any:
    return getattr(obj, "revision", None)


class Plan:
    """The compiled form of a prior and a task list for one robot (module docstring).

    Built by :func:`build_plan`; :meth:`terms` evaluates it at a state.  ``compiled`` (bool per task, in
    priority order) says which tasks take the compiled route; ``all_compiled``: every task and the prior.
    """

    def __init__(self, robot: Any, prior: Any, tasks: Sequence[Any]):
        self.robot = robot
        self.prior_task = prior
        self.tasks = tuple(tasks)
        nv = robot.nv
        self.nv = nv
        plaw = _law(prior)
        if isinstance(plaw, JointPDLaw):
            if not (robot.nq == nv and plaw.target.shape == (nv,) and plaw.cov.shape == (nv, nv)):
                plaw = None
        elif not (isinstance(plaw, JointPolicyLaw) and robot.nq == nv):
            plaw = None
        self.prior_law: JointPDLaw | JointPolicyLaw | None = plaw
        laws = [_law(t) for t in self.tasks]
        frame_pass = getattr(robot, "frame_pass", None)
        # a frame law needs the robot's frames (checked by the task's check_robot at its joining)
        laws = [law if isinstance(law, (FramePDLaw, FramePolicyLaw)) and law.frame in robot.frames else None
                for law in laws]
        self.compiled = tuple(law is not None for law in laws)
        self.all_compiled = all(self.compiled) and plaw is not None
        # what the step checks for a change made through a task itself (set_target): its revision counter
        self.revisions = tuple((obj, _revision(obj)) for obj in (prior, *self.tasks) if _revision(obj) is not None)
        frames: list[str] = []
        for law in laws:
            if law is not None and law.frame not in frames:
                frames.append(law.frame)
        self.frames = tuple(frames)
        self._pass = self._rnea = None
        if frames and frame_pass is not None:
            self._pass, self._rnea = frame_pass(self.frames)
        elif frame_pass is not None:
            self._rnea = frame_pass(())[1]
        # per policy task: (index in priority order, frame index, rows, law, start, end, cov_scale, name)
        self._policies = [(k, self.frames.index(law.frame), law.rows, law.law, law.start, law.end, law.cov_scale,
                           task.name) for k, (task, law) in enumerate(zip(self.tasks, laws))
                          if isinstance(law, FramePolicyLaw)]
        laws = [law if isinstance(law, FramePDLaw) else None for law in laws]
        # the stacked rows of the PD tasks: task i's rows are [i0, i1) of x, J̇ q̇, the targets and the gains
        m = sum(law.dim for law in laws if law is not None)
        self.m = m
        self._T, self._V, self._Acc = np.zeros(m), np.zeros(m), np.zeros(m)
        self._Kp, self._Kd = np.zeros(m), np.zeros(m)
        self._X, self._XD, self._DR = np.zeros(m), np.zeros(m), np.zeros(m)
        # per compiled task: (index in priority order, frame index, rows, i0, i1, name, cov or None)
        self._entries: list[tuple[int, int, Any, int, int, str, Any]] = []
        # the time-varying parts: (buffer, i0, i1, function)
        self._timed: list[tuple[np.ndarray, int, int, Callable[[float], np.ndarray]]] = []
        self._timed_cov: list[tuple[int, Callable[[float], np.ndarray]]] = []
        i0 = 0
        for k, (task, law) in enumerate(zip(self.tasks, laws)):
            if law is None:
                continue
            i1 = i0 + law.dim
            self._Kp[i0:i1], self._Kd[i0:i1] = law.kp, law.kd
            for buf, spec in ((self._T, law.target), (self._V, law.velocity), (self._Acc, law.acceleration)):
                if callable(spec):
                    self._timed.append((buf, i0, i1, spec))
                else:
                    buf[i0:i1] = spec
            cov = None if callable(law.cov) else law.cov
            if cov is None:
                self._timed_cov.append((len(self._entries), law.cov))
            self._entries.append((k, self.frames.index(law.frame), law.rows, i0, i1, task.name, cov))
            i0 = i1
        self._Js: list[Any] = [None] * len(self._entries)
        # for wbc._plan.gather: per PD task (frame index, its rows as ints, i0)
        # (np.arange(3)[r]: the rows r selects, whatever its form — a slice, indices, a boolean mask)
        self._spec = tuple((f, tuple(int(i) for i in np.arange(3)[r]), i0) for _, f, r, i0, _, _, _ in self._entries)
        self._kernel = PLAN if self._pass is not None else None
        # SoftConstraint.hard of a constant covariance, known here (None: read when asked, the cov changes)
        self._hard = [None if e[6] is None else not e[6].any() for e in self._entries]
        self._general = [(k, t) for k, (t, c) in enumerate(zip(self.tasks, self.compiled)) if not c]
        self._ntasks = len(self.tasks)
        #: whether any part takes the compiled route (else the controller goes the general path whole)
        self.any_compiled = bool(self._entries) or bool(self._policies) or plaw is not None
        #: whether some task takes the general path (its own ``constraint``)
        self.general = bool(self._general)
        #: whether the plan runs the robot's kinematic pass itself (``frame_pass``: the robot's caches are
        #: then those of the state, as after ``robot.update(q, qd)``)
        self.kinematics = bool(self.frames) and self._pass is not None

    def rnea(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray | None:
        """``u = M q̈ + C q̇ + G`` through the plan's own pass (None if the robot has no ``frame_pass``)."""
        r = self._rnea
        return None if r is None else r(q, qd, qdd)

    def terms(self, q: np.ndarray, qd: np.ndarray, t: float
              ) -> tuple[Gaussian, list[SoftConstraint]] | None:
        """The prior and the constraints (priority order, inactive tasks left out) at ``(q, q̇, t)``, from
        a trusted state (float64 arrays of the robot's shapes); None when a value is not finite."""
        robot = self.robot
        entries = self._entries
        frames: Any = None
        if self.frames:
            frames = self._pass(q, qd) if self._pass is not None else self._protocol_states(q, qd)
        kernel = self._kernel
        law = self.prior_law
        prior: Gaussian | None = None  # set here when the kernel computes the posture prior's mean
        for buf, i0, i1, fn in self._timed:  # the PD tasks' targets that are functions of time
            buf[i0:i1] = fn(t)
        if kernel is not None:  # wbc._plan: the gather and the laws in one call, the same numbers
            if entries:
                XD, Js = self._XD, self._Js
                for j, (_, f, r, i0, i1, _, _) in enumerate(entries):
                    J = Js[j] = frames[f][1][r]
                    XD[i0:i1] = J @ qd  # numpy's product, as the task computes it
            pd = law.__class__ is JointPDLaw
            try:
                laws = kernel.laws(frames, self._spec, self._X, self._DR, self._XD, self._Acc, self._Kp, self._T,
                                   self._Kd, self._V, (law.kp, law.target, q, law.kd, qd) if pd else None)
            except (TypeError, ValueError, AttributeError, IndexError):
                # a robot's frame_pass whose states the kernel cannot read (not pinocchio's objects, not float64):
                # this plan takes the numpy route from now on, the same numbers
                self._kernel = None
                return self.terms(q, qd, t)
            if laws is None:
                return None
            B, mean = laws
            if pd:
                prior = _new(Gaussian)
                prior.mean, prior.cov = mean, law.cov
        else:
            if entries:
                X, DR, XD = self._X, self._DR, self._XD
                Js = self._Js
                if self._pass is not None:
                    for j, (_, f, r, i0, i1, _, _) in enumerate(entries):
                        pl, J6, acc = frames[f]
                        X[i0:i1] = pl.translation[r]
                        DR[i0:i1] = acc.vector[r]
                        J = Js[j] = J6[r]
                        XD[i0:i1] = J @ qd
                else:
                    self._gather_protocol(frames, qd)
                # ẍ_des − J̇ q̇ with ẍ_des = ẍ* + K_p (x* − x) + K_d (ẋ* − ẋ): tasks.PDTask's order of operations
                B = self._Acc + self._Kp * (self._T - X) + self._Kd * (self._V - XD) - DR
                s = B @ B
                if not s < _INF:
                    return None
        if prior is not None:
            pass  # the posture prior came with the laws
        elif law is not None:
            if law.__class__ is JointPolicyLaw:
                mean, cov = law.law(t, np.concatenate([q, qd]))
            else:
                mean, cov = law.kp * (law.target - q) - law.kd * qd, law.cov
            s = mean @ mean
            if not s < _INF:
                return None
            prior = _new(Gaussian)
            prior.mean, prior.cov = mean, cov
        else:
            prior = self.prior_task.prior(robot, q, qd, t)
            if prior.dim != self.nv:
                return None  # the general path names the mismatch
        out: list[Any] = [None] * self._ntasks
        hard = self._hard
        for j, (k, _, _, i0, i1, name, cov) in enumerate(entries):
            c = out[k] = _new(SoftConstraint)
            c.A, c.b, c.cov, c.name, c._hard = Js[j], B[i0:i1], cov, name, hard[j]
        for j, fn in self._timed_cov:
            out[entries[j][0]].cov = fn(t)
        inactive = False
        if self._policies:
            native = self._pass is not None
            for k, f, r, fn, start, end, scale, name in self._policies:
                if t < start or (end is not None and t >= end):
                    inactive = True
                    continue  # out[k] stays None: the task takes no part at t
                st = frames[f]
                if native:
                    pl, J6, acc = st
                    x, J, drift = pl.translation[r], J6[r], acc.vector[r]
                else:
                    x, J, drift = st[0][r], st[1][r], st[2][r]
                mean, cov = fn(t - start, np.concatenate([x, J @ qd]))  # tasks.ProMPTask.constraint's order
                if scale != 1.0:
                    cov = scale * cov
                b = mean - drift
                s = b @ b
                if not s < _INF:
                    return None
                c = out[k] = _new(SoftConstraint)
                c.A, c.b, c.cov, c.name, c._hard = J, b, cov, name, None
        if not self._general:
            return prior, ([c for c in out if c is not None] if inactive else out)
        for k, task in self._general:
            out[k] = task.constraint(robot, q, qd, t)
        return prior, [c for c in out if c is not None]

    def _protocol_states(self, q: np.ndarray, qd: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """The frames through the protocol (a robot without ``frame_pass``): ``frame_state`` or the three
        per-frame methods, as :mod:`tasks.coordinates` reads them: ``(p, J, J̇ q̇)`` per frame."""
        robot = self.robot
        fs = getattr(robot, "frame_state", None)
        states = []
        for f in self.frames:
            if fs is not None:
                states.append(fs(q, qd, f))
            else:
                states.append((robot.frame_position(q, f), robot.frame_jacobian(q, f), robot.frame_jdot_qd(q, qd, f)))
        return states

    def _gather_protocol(self, states: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray]], qd: np.ndarray) -> None:
        """The PD tasks' rows from the protocol's frame states (:meth:`_protocol_states`)."""
        for j, (_, f, r, i0, i1, _, _) in enumerate(self._entries):
            p, J6, a = states[f]
            self._X[i0:i1] = p[r]
            self._DR[i0:i1] = a[r]
            J = self._Js[j] = J6[r]
            self._XD[i0:i1] = J @ qd


def build_plan(robot: Any, prior: Any, tasks: Sequence[Any]) -> Plan:
    """The plan of ``prior`` and ``tasks`` (highest priority first) on ``robot``: checked tasks (the
    controller's construction checks them first)."""
    return Plan(robot, prior, tasks)
