"""The whole-body controller: tasks → solver → Gaussian over q̈ → torques (Eq. 14).

At each control step: read ``q``, ``q̇``; ask the prior task for
``N(μ_q̈, Σ_q̈)`` and the constraint tasks for ``(A, b, Σ)`` (highest priority
first); call the configured solver backend; return the Gaussian over ``q̈`` and
the torque

    u = M(q) q̈ + C(q, q̇) q̇ + G(q)                                   (Eq. 14)

with ``q̈`` the mean of the combined Gaussian (or a sample of it), and the
torque covariance ``M Σ_q̈ Mᵀ``.  With ``prior_covariance="mass"`` the prior's
covariance is replaced by ``s M⁻¹`` — the mass-weighted variant of the
appendix and Sec. IV-A (Gauss' principle of least constraint; with hard tasks
it is the dynamically consistent operational-space controller).

The controller knows the robot only through :class:`wbc.robot.RobotModel`,
and tasks only through the small protocols below (``tasks`` implements them).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from .constraints import SoftConstraint
from .contact_forces import (
    ContactStack,
    UnsupportedMotionError,
    closest_supported,
    describe_unsupported,
    headroom_weights,
    joint_problem,
    stack_contacts,
    supporting_forces,
    unactuated_rows,
)
from .contacts import Contact
from .errors import ConfigError, InfeasibleError, InputError, UnknownNameError
from .gaussian import Gaussian
from .joint_limits import JointLimits
from .limit_set import LimitSet, has_torque_rows, without_torque_rows
from .linalg import spd_inverse
from .plan import Plan, build_plan
from .problem import Limits
from .robot import RobotModel
from .solvers import Solver, SolveResult, limit_backends, make_solver
from .solvers.base import hard_residual_tol, limits_of
from .solvers.bayes import BayesSolver
from .solvers.cascade import cascade, compiled_result
from .solvers.infeasibility import widen_bounds
from .solvers.limited import DAQP, SAMPLE_FLOOR, limited_mode, mode_under_limits
from .validation import FLOAT64 as _F64, as_vector

_INF = float("inf")
_ND, _FLOAT, _NPFLOAT = np.ndarray, float, np.float64
_empty = np.empty
#: The ways of computing contact-consistent torques (wbc.contact_forces): two stages, or one QP over (q̈, f).
CONTACT_FORMULATIONS = ("two_stage", "joint")
#: The backends that solve the joint (q̈, f) problem.
JOINT_BACKENDS = ("qp", "hqp")
#: How the two-stage formulation chooses among the forces that realise a q̈ (wbc.contact_forces.supporting_forces).
FORCE_OBJECTIVES = ("forces", "torques")
#: σ_f of the joint formulation's force prior, N (a weak pull of the forces towards zero).
DEFAULT_FORCE_STD = 1e3

class PriorSource(Protocol):
    name: str

    def prior(self, robot: RobotModel, q: np.ndarray, qd: np.ndarray, t: float) -> Gaussian: ...


class ConstraintSource(Protocol):
    name: str

    def constraint(self, robot: RobotModel, q: np.ndarray, qd: np.ndarray, t: float) -> SoftConstraint: ...


class LimitSource(Protocol):
    def limits(self, robot: RobotModel, q: np.ndarray, qd: np.ndarray) -> Limits: ...


def _check_task(task: Any, robot: RobotModel, what: str) -> None:
    """The constraint-task protocol (a string ``name``, ``constraint(robot, q, qd, t)``), and the task's own
    ``check_robot(robot)`` when it has one (optional: a task that knows its frames or joints says whether
    they exist on ``robot``)."""
    if not callable(getattr(task, "constraint", None)) or not isinstance(getattr(task, "name", None), str):
        raise ConfigError(f"{what} must have a name and a constraint(robot, q, qd, t) method "
                          f"(a tasks.ConstraintTask; the name a string), got {type(task).__name__}")
    check = getattr(task, "check_robot", None)
    if callable(check):
        check(robot)


def _checked_prior(prior: Any, robot: RobotModel) -> Any:
    if not callable(getattr(prior, "prior", None)):
        raise ConfigError(f"prior must have a prior(robot, q, qd, t) method (a tasks.PriorTask), got {type(prior).__name__}")
    check = getattr(prior, "check_robot", None)
    if callable(check):
        check(robot)
    return prior


@dataclass(eq=False)
class ControlStep:
    """What one control step produced.

    ``t`` (s); ``qdd``, the commanded q̈ (the mean, or a sample), rad/s²; ``u``,
    the torque of Eq. 14, N·m (with contacts ``M q̈ + h − J_cᵀ f``: its unactuated
    rows hold the balance residual, ~0); ``forces``, the stacked contact forces
    ``f`` of the active contacts (``contact_forces`` by name; None without contacts); ``result``, the combined Gaussian and per-task
    diagnostics; ``prior`` and ``constraints``, what the tasks gave; ``q``, a
    copy of the state's configuration.  ``M`` (kg·m²) and ``u_cov`` are
    computed when first read if the step did not need the mass matrix.
    """

    t: float
    qdd: np.ndarray
    u: np.ndarray
    result: SolveResult
    prior: Gaussian
    constraints: list[SoftConstraint]
    mass_matrix: np.ndarray | None = field(default=None, repr=False)
    robot: RobotModel | None = field(default=None, repr=False)
    q: np.ndarray | None = field(default=None, repr=False)
    forces: np.ndarray | None = field(default=None, repr=False)
    contact_stack: ContactStack | None = field(default=None, repr=False)

    @property
    def contact_forces(self) -> dict[str, np.ndarray]:
        """``{contact name: force (3,) N or wrench (6,) N, N·m}``, world-aligned at the contact frame (empty
        without contacts)."""
        if self.contact_stack is None or self.forces is None:
            return {}
        return self.contact_stack.by_contact(self.forces)

    @property
    def normal_forces(self) -> dict[str, float]:
        """``{contact name: normal force, N}`` (empty without contacts)."""
        if self.contact_stack is None or self.forces is None:
            return {}
        return self.contact_stack.normal_forces(self.forces)

    def __post_init__(self) -> None:
        if self.mass_matrix is None and (self.robot is None or self.q is None):
            raise InputError("ControlStep needs mass_matrix, or the robot and q to compute it from")

    @property
    def M(self) -> np.ndarray:
        """The mass matrix at this step's ``q``, kg·m² (``mass_matrix``, or computed once from ``robot``, ``q``)."""
        if self.mass_matrix is not None:
            return self.mass_matrix
        M = self.__dict__.get("_lazy_M")  # not a field: dataclasses.replace(step, q=...) recomputes it
        if M is None:
            M = self.__dict__["_lazy_M"] = self.robot.mass_matrix(self.q)
        return M

    @property
    def u_cov(self) -> np.ndarray:
        """The torque covariance ``M Σ_q̈ Mᵀ``, (N·m)² (computed when read)."""
        M = self.M
        return M @ self.result.cov @ M.T


class WholeBodyController:
    """Combine a prior task and constraint tasks with a solver backend.

    Parameters
    ----------
    robot : RobotModel
    prior : PriorSource
        Gives the joint-space prior ``N(μ_q̈, Σ_q̈)``.
    tasks : sequence of ConstraintSource
        Highest priority first (the order matters for ``strict``/``hqp`` and
        for the diagnostics of ``bayes``).
    solver : Solver or backend name
    limits : LimitSource, "robot" (default), a list of them, or None
        Bounds on q̈, for a backend whose ``accepts_limits`` is true (every
        built-in one).  "robot": the robot's own position, velocity and effort
        limits, read from its model (:class:`wbc.joint_limits.JointLimits`
        with its defaults: horizon ``10 dt``, torque rows
        ``−τ ≤ M q̈ + h ≤ τ``); ``None`` turns limits off.
        When the bounds (velocity, position dampers) and the inequalities
        (torque rows) cannot hold together — a joint too fast to brake within
        one period under its effort limit — the inequalities win: the bounds
        give way by the least total amount (:func:`wbc.solvers.infeasibility.widen_bounds`)
        and ``result.info["bounds_widened"]`` says by how much (rad/s²).
        A list (``["robot", wbc.support.SupportPolygonLimits(contacts)]``) is
        the intersection of its sources (:class:`wbc.limit_set.LimitSet`).
    dt : float, optional
        The control period, s, which the limits need (velocity over one
        period, the position damper's horizon).  ``wbc.loop.run`` sets it from
        the plant when not given (:meth:`bind_period`).
    prior_covariance : "task" (default) or "mass"
        "mass": use ``mass_scale · M⁻¹`` as the prior covariance (appendix).
    sample : bool
        Command a sample of the combined Gaussian instead of its mean.  Under
        limits, a sample that breaks one is replaced by the feasible ``q̈``
        most probable under the same Gaussian centred on the sample
        (``argmin (q̈ − s)ᵀ Σ⁺ (q̈ − s)`` s.t. the limits, as the limited
        mode of docs/solvers.md, with Σ's eigenvalues floored at
        ``1e-12 λ_max`` so that a sample's rounding off the mean's range does
        not make it infeasible): the samples are those of the Gaussian inside
        the limits and projected onto them outside.  With contacts, only
        ``contact_formulation="two_stage"`` samples (the force stage then runs
        at the sample); ``"joint"`` with ``sample=True`` is refused.
    contacts : sequence of wbc.contacts.Contact, optional
        Where the robot touches the world (docs/contacts.md): each active
        contact's kinematic constraint goes to the backend ahead of the tasks
        (so ``result.diagnostics`` and ``step.constraints`` list the active
        contacts first), and the torque becomes ``M q̈ + h − J_cᵀ f`` with
        forces in their cones.  A free-flyer base runs the force stage with or
        without contacts.  The torque rows of a ``JointLimits`` among the
        limits move to the force stage (they involve ``f``).
    contact_formulation : "two_stage" (default) or "joint"
        :mod:`wbc.contact_forces`: the backend's q̈ then the least forces (any
        backend), or one QP over ``(q̈, f)`` (``qp``, ``hqp``).
    force_std, torque_std : float, optional
        The joint formulation's force prior σ_f (N, default 1000) and torque
        cost σ_τ (N·m, default none).
    force_objective : "forces" (default) or "torques"
        Which of the forces that realise the two-stage formulation's ``q̈`` are
        taken: the least ``|f|²``, or those that leave the joint torques
        smallest relative to their effort limits, ``Σ (τ_j/τ_max,j)²`` (the
        most headroom; a palm leaning on a table then loads the weak wrist
        only as much as it must).

    The configuration is checked at construction and read-only afterwards
    (``robot``, ``tasks``, ``solver``, … are properties), except the tasks
    and the prior: :meth:`add_task`, :meth:`remove_task`,
    :meth:`replace_task`, :meth:`move_task` and :meth:`set_prior` change them
    between steps, with the construction's checks (docs/loop.md, "Live
    changes").  A task's own target changes through the task
    (``set_target``); a contact is switched by its ``active`` flag.
    """

    def __init__(self, robot: RobotModel, prior: PriorSource, tasks: Sequence[ConstraintSource],
                 solver: Solver | str = "bayes", limits: LimitSource | str | None = "robot",
                 prior_covariance: str = "task", mass_scale: float = 1.0, sample: bool = False,
                 rng: np.random.Generator | int | None = None, dt: float | None = None,
                 contacts: Sequence[Contact] = (), contact_formulation: str = "two_stage",
                 force_std: float = DEFAULT_FORCE_STD, torque_std: float | None = None,
                 force_objective: str = "forces"):
        self._robot = robot
        self._solver = make_solver(solver) if isinstance(solver, str) else solver
        if not isinstance(self._solver, Solver):
            raise ConfigError(f"solver must be a backend name or a wbc Solver, got {type(solver).__name__}")
        self._prior_task = _checked_prior(prior, robot)
        tasks = tuple(tasks)
        for i, task in enumerate(tasks):
            _check_task(task, robot, f"task {i}")
        if isinstance(limits, str):
            if limits != "robot":
                raise ConfigError(f"limits must be 'robot' (the robot's own, the default), None (off) or a limit "
                                  f"source such as wbc.joint_limits.JointLimits, got {limits!r}")
            limits = JointLimits()
        if isinstance(limits, (list, tuple)):
            limits = LimitSet([JointLimits() if s == "robot" else s for s in limits])
        if limits is not None and not callable(getattr(limits, "limits", None)):
            raise ConfigError(f"limits must have a limits(robot, q, qd) method (e.g. wbc.joint_limits.JointLimits), "
                              f"got {type(limits).__name__}")
        if limits is not None and not self._solver.accepts_limits:
            raise ConfigError(
                f"limits need a backend that accepts them (accepts_limits: {', '.join(limit_backends())}); "
                f"solver {self._solver.name!r} does not"
            )
        if prior_covariance not in ("task", "mass"):
            raise ConfigError(f"prior_covariance must be 'task' or 'mass', got {prior_covariance!r}")
        if not (isinstance(mass_scale, (int, float, np.integer, np.floating)) and np.isfinite(mass_scale)
                and mass_scale > 0):
            raise ConfigError(f"mass_scale must be a positive number, got {mass_scale!r}")
        self._contacts = tuple(contacts)
        for c in self._contacts:
            if not isinstance(c, Contact):
                raise ConfigError(f"contacts must be wbc.contacts.Contact objects (PointContact, SurfaceContact), "
                                  f"got {type(c).__name__}")
            if c.frame not in robot.frames:  # named here, not at the first step
                raise UnknownNameError(f"frame of contact {c.name!r}", c.frame, robot.frames)
        cnames = [c.name for c in self._contacts]
        clash = sorted({n for n in cnames if cnames.count(n) > 1})
        if clash:
            raise ConfigError(f"contact names must be unique; repeated: {', '.join(clash)}")
        self._set_tasks(tasks)
        if contact_formulation not in CONTACT_FORMULATIONS:
            raise ConfigError(f"contact_formulation must be one of {', '.join(CONTACT_FORMULATIONS)}, "
                              f"got {contact_formulation!r}")
        if contact_formulation == "joint" and self._solver.name not in JOINT_BACKENDS:
            raise ConfigError(f"contact_formulation='joint' is one QP over (q̈, f): solver must be one of "
                              f"{', '.join(JOINT_BACKENDS)}, got {self._solver.name!r} (use 'two_stage')")
        if contact_formulation == "joint" and sample and (self._contacts or unactuated_rows(robot)):
            raise ConfigError("contact_formulation='joint' returns the (q̈, f) QP's optimum and draws no sample: "
                              "sample=True needs contact_formulation='two_stage'")
        if contact_formulation == "joint" and self._solver.needs_mass_matrix:
            raise ConfigError("contact_formulation='joint' takes no mass-matrix weighting (the variables hold forces)")
        if not (isinstance(force_std, (int, float, np.integer, np.floating)) and math.isfinite(force_std)
                and force_std > 0):
            raise ConfigError(f"force_std must be a positive number of newtons, got {force_std!r}")
        if torque_std is not None and (contact_formulation != "joint" or not (
                isinstance(torque_std, (int, float, np.integer, np.floating)) and math.isfinite(torque_std)
                and torque_std > 0)):
            raise ConfigError(f"torque_std is the joint formulation's torque cost: a positive number of N·m with "
                              f"contact_formulation='joint', got {torque_std!r} with {contact_formulation!r}")
        if force_objective not in FORCE_OBJECTIVES:
            raise ConfigError(f"force_objective must be one of {', '.join(FORCE_OBJECTIVES)}, got {force_objective!r}")
        if force_objective != "forces" and contact_formulation != "two_stage":
            raise ConfigError("force_objective chooses the forces of the two-stage formulation; the joint one has "
                              "force_std and torque_std")
        self._force_objective = force_objective
        self._torque_weights: np.ndarray | None = None
        if force_objective == "torques":
            self._torque_weights = headroom_weights(robot.torque_limits, unactuated_rows(robot))
        self._formulation = contact_formulation
        self._force_std = float(force_std)
        self._torque_std = None if torque_std is None else float(torque_std)
        self._nb = unactuated_rows(robot)
        self._contact_stage = bool(self._contacts) or self._nb > 0
        # the torque rows of the limits involve the contact forces: the contact stage takes them over
        self._contact_torque = False
        if self._contact_stage:
            self._contact_torque = has_torque_rows(limits)
            limits = without_torque_rows(limits)
        self._limits = limits
        self._dt: float | None = None
        if dt is not None:
            self.bind_period(dt)
        self._prior_covariance = prior_covariance
        self._mass_scale = float(mass_scale)
        self._sample = bool(sample)
        self.rng = np.random.default_rng(rng)
        self._needs_mass = bool(self._solver.needs_mass_matrix)
        # M in the step when the backend or the prior needs it, or when the limits compute it anyway
        # (torque rows; the robot caches M(q) and h(q, q̇), so Eq. 14 is then one product)
        self._mass_in_step = (self._needs_mass or prior_covariance == "mass" or self._contact_stage
                              or bool(getattr(limits, "uses_dynamics", False)))
        # optional in the protocol: a fused kinematic pass, and u = M q̈ + h in one pass (rnea)
        self._update = getattr(robot, "update", None)
        self._inverse_dynamics = getattr(robot, "inverse_dynamics", None)
        self._qshape, self._vshape = (robot.nq,), (robot.nv,)
        # the fused route of a planned step (docs/solvers.md, "The plan"): bayes on the compiled kernel, no
        # contact stage, no sample, the task's own prior covariance: the cascade and Eq. 14 called directly
        sv = self._solver
        self._fused = (type(sv) is BayesSolver and sv._compiled is not None and not self._contact_stage
                       and not self._sample and prior_covariance == "task" and not self._needs_mass)
        self._replan()

    # The configuration is fixed at construction, where it is checked and the step's
    # choices are made from it; only the task list (and the prior) change afterwards, through the
    # methods of "Live changes" below, which check a change with the construction's rules.
    @property
    def robot(self) -> RobotModel:
        return self._robot

    @property
    def prior_task(self) -> PriorSource:
        return self._prior_task

    @property
    def tasks(self) -> tuple[ConstraintSource, ...]:
        """The constraint tasks, highest priority first."""
        return self._tasks

    @property
    def solver(self) -> Solver:
        return self._solver

    # ------------------------------------------------------------------ live changes
    # Between two steps the controller can gain, lose and swap tasks, and change its prior
    # (docs/loop.md, "Live changes").  Each change is checked as at construction — the task's
    # protocol, its fit to the robot (check_robot), the names unique among tasks and contacts —
    # and builds the new task tuple whole, so a refused change leaves the controller as it was.
    # The step itself reads only that tuple: a step without changes costs what it did.

    def task(self, name: str) -> ConstraintSource:
        """The constraint task called ``name`` (:class:`UnknownNameError` listing the names if none is)."""
        return self._tasks[self._index_of(name)]

    def add_task(self, task: ConstraintSource, index: int | None = None) -> None:
        """Add ``task`` at priority position ``index`` (0: the highest; default None: the lowest, last).

        ``index`` counts like ``list.insert`` over :attr:`tasks`, ``0 … len(tasks)`` (negative from
        the end).  Refused (:class:`ConfigError`) if its name is taken by a task or a contact, if it
        lacks the task protocol or, through its ``check_robot``, if it does not fit the robot
        (:class:`UnknownNameError` for a frame the robot does not have)."""
        _check_task(task, self._robot, "the new task")
        tasks = list(self._tasks)
        n = len(tasks)
        if index is None:
            index = n
        elif not (isinstance(index, (int, np.integer)) and not isinstance(index, bool) and -n <= index <= n):
            raise ConfigError(f"add_task: index must be an integer priority position in {-n}..{n} "
                              f"(0 the highest, {n} after the last), got {index!r}")
        tasks.insert(int(index), task)
        self._set_tasks(tasks)

    def remove_task(self, task: str | ConstraintSource) -> ConstraintSource:
        """Remove a task, given by name or as the object itself; returns it.

        :class:`UnknownNameError` (listing the names) if the controller has no such task."""
        i = self._index_of(task)
        tasks = list(self._tasks)
        removed = tasks.pop(i)
        self._set_tasks(tasks)
        return removed

    def replace_task(self, old: str | ConstraintSource, new: ConstraintSource) -> ConstraintSource:
        """Put ``new`` in the place (priority) of ``old`` (a name or the object); returns ``old``.

        Checked as :meth:`add_task` (``new`` may take ``old``'s name)."""
        i = self._index_of(old)
        _check_task(new, self._robot, "the new task")
        tasks = list(self._tasks)
        replaced, tasks[i] = tasks[i], new
        self._set_tasks(tasks)
        return replaced

    def move_task(self, task: str | ConstraintSource, index: int) -> None:
        """Move a task to priority position ``index`` (0: the highest; negative from the end)."""
        i = self._index_of(task)
        tasks = list(self._tasks)
        n = len(tasks)
        if not (isinstance(index, (int, np.integer)) and not isinstance(index, bool) and -n <= index < n):
            raise ConfigError(f"move_task: index must be an integer priority position in {-n}..{n - 1}, got {index!r}")
        tasks.insert(int(index) % n, tasks.pop(i))
        self._set_tasks(tasks)

    def set_prior(self, prior: PriorSource) -> PriorSource:
        """Replace the prior task (checked as at construction); returns the previous one."""
        old, self._prior_task = self._prior_task, _checked_prior(prior, self._robot)
        self._replan()
        return old

    def _index_of(self, task: str | ConstraintSource) -> int:
        names = [t.name for t in self._tasks]
        if isinstance(task, str):
            if task in names:
                return names.index(task)
            raise UnknownNameError("task", task, names)
        for i, t in enumerate(self._tasks):
            if t is task:
                return i
        raise UnknownNameError("task", getattr(task, "name", repr(task)), names)

    def _set_tasks(self, tasks: Sequence[ConstraintSource]) -> None:
        """Check the names of a whole task list (unique, none a contact's) and make it the controller's."""
        names = [t.name for t in tasks]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ConfigError(f"task names must be unique; repeated: {', '.join(dup)}")
        clash = sorted({c.name for c in self._contacts} & set(names))
        if clash:
            raise ConfigError(f"contact names must differ from the task names; repeated: {', '.join(clash)}")
        self._tasks = tuple(tasks)
        if hasattr(self, "_fused"):  # after construction: a live change
            self._replan()

    def _replan(self) -> Plan:
        """Compile the prior and the tasks into the step's plan (:mod:`wbc.plan`); at construction, at every
        live change, and at the first step after a task's own change (its ``revision``)."""
        plan = self._plan = build_plan(self._robot, self._prior_task, self._tasks)
        return plan

    @property
    def plan(self) -> Plan:
        """The compiled plan of the step (:mod:`wbc.plan`; rebuilt at every live change)."""
        return self._plan

    @property
    def limits(self) -> LimitSource | None:
        return self._limits

    @property
    def contacts(self) -> tuple[Contact, ...]:
        """The contacts (each switched by its ``active`` flag)."""
        return self._contacts

    @property
    def contact_formulation(self) -> str:
        return self._formulation

    @property
    def dt(self) -> float | None:
        """The control period, s (None until given or bound by :meth:`bind_period`)."""
        return self._dt

    def bind_period(self, dt: float) -> None:
        """Give the controller its control period ``dt`` (s), and the limits that have none.

        A second call with another period is refused: the limits were made for the first.
        """
        if not (isinstance(dt, (int, float, np.integer, np.floating)) and math.isfinite(dt) and dt > 0):
            raise ConfigError(f"the control period dt must be a positive number of seconds, got {dt!r}")
        if self._dt is not None:
            if not math.isclose(self._dt, dt, rel_tol=1e-12):
                raise ConfigError(f"the controller runs at dt = {self._dt} s, the plant at {dt} s: build the "
                                  "controller with the plant's period")
            return
        self._dt = float(dt)
        with_period = getattr(self._limits, "with_period", None)
        if with_period is not None:
            self._limits = with_period(self._dt)

    @property
    def prior_covariance(self) -> str:
        return self._prior_covariance

    @property
    def mass_scale(self) -> float:
        return self._mass_scale

    @property
    def sample(self) -> bool:
        return self._sample

    def _check_state(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # fast path for float64 arrays of the right shape whose x·x is finite (then every entry is:
        # NaN and inf propagate); x·x also overflows for entries beyond ~1e154, which the full check accepts
        if not (q.__class__ is np.ndarray and (q.dtype is _F64 or q.dtype == _F64) and q.shape == self._qshape
                and math.isfinite(q.dot(q))):
            q = as_vector(q, "q", self._robot.nq)
        if not (qd.__class__ is np.ndarray and (qd.dtype is _F64 or qd.dtype == _F64) and qd.shape == self._vshape
                and math.isfinite(qd.dot(qd))):
            qd = as_vector(qd, "qd", self._robot.nv)
        return q, qd

    def step(self, q: np.ndarray, qd: np.ndarray, t: float) -> ControlStep:
        """One control step at time ``t`` (s) from the measured state.

        A float64 state of the robot's shapes, finite, at a float time takes the plan (:mod:`wbc.plan`):
        the compiled tasks' terms in one pass, and on the fused route the cascade and Eq. 14 called
        directly; anything else — and any non-finite value on the way — takes the general path, which
        checks everything and names what is wrong.  Both give the same numbers, bit for bit
        (``tests/test_plan.py``)."""
        if (q.__class__ is _ND and qd.__class__ is _ND and (q.dtype is _F64 or q.dtype == _F64)
                and (qd.dtype is _F64 or qd.dtype == _F64)
                and q.shape == self._qshape and qd.shape == self._vshape
                and (t.__class__ is _FLOAT or t.__class__ is _NPFLOAT)):
            s = q @ q + qd @ qd + t * t
            if s < _INF:  # every entry finite (a NaN or inf makes the sum of squares NaN or inf)
                plan = self._plan
                for obj, rev in plan.revisions:
                    if obj.revision != rev:  # a task's own set_target since the plan was built
                        plan = self._replan()
                        break
                if plan.any_compiled:
                    if plan.general and not plan.kinematics and self._update is not None:
                        self._update(q, qd)  # the general tasks' fused kinematic pass, as in the general path
                    terms = plan.terms(q, qd, t)
                    if terms is not None:
                        if self._fused:
                            out = self._fused_step(q, qd, t, terms[0], terms[1], plan)
                            if out is not None:
                                return out
                        else:
                            return self._solve_step(q, qd, t, terms[0], terms[1])
        return self._general_step(q, qd, t)

    def _fused_step(self, q: np.ndarray, qd: np.ndarray, t: float, prior: Gaussian,
                    constraints: list[SoftConstraint], plan: Plan) -> ControlStep | None:
        """The planned step of ``bayes`` on the compiled kernel: :func:`wbc.solvers.cascade.cascade` and the
        limited mode of ``cascade_under_limits``, called directly (the checks of ``solve`` were made when the
        plan was built), and Eq. 14.  None when the general path must decide (infeasible limits, a non-finite
        torque)."""
        sv, robot = self._solver, self._robot
        cfg = sv.config
        mean, cov = prior.mean, prior.cov
        n = mean.shape[0]
        M = robot.mass_matrix(q) if self._mass_in_step else None
        X = _empty((n, n + 1))
        marginal = cfg["covariance"] == "marginal"
        done, _, packed = sv._compiled.run(X, mean, cov, constraints, marginal, cfg["rcond"])
        if done == len(constraints):
            result = compiled_result(X, packed, constraints, cfg["cond_threshold"], sv.name)
        else:
            result = cascade(mean, cov, constraints, cfg["covariance"], cfg["cond_threshold"], cfg["rcond"],
                             sv.name, sv._compiled)
        if self._limits is not None:
            limits = limits_of(n, limits=self._limits.limits(robot, q, qd))

            def rerun(cons: Sequence[SoftConstraint]) -> SolveResult:
                return cascade(mean, cov, cons, cfg["covariance"], cfg["cond_threshold"], cfg["rcond"], sv.name,
                               sv._compiled)

            try:
                result = limited_mode(result, mean, constraints, limits, sv._backend, cfg["demand_threshold"],
                                      cfg["residual_rtol"], rerun)
            except InfeasibleError:
                return None  # the general path widens the bounds (step's rule) or raises
        qdd = result.mean
        if M is None:
            u = plan.rnea(q, qd, qdd)
            if u is None:
                u = self._torque(q, qd, qdd, M)
            else:
                s = u @ u
                if not s < _INF:
                    return None  # the general path names the overflow
        else:
            u = self._torque(q, qd, qdd, M)  # Eq. 14
        return ControlStep(t, qdd, u, result, prior, constraints, M, robot, q.copy())

    def _general_step(self, q: np.ndarray, qd: np.ndarray, t: float) -> ControlStep:
        """The step through every task's own method, with every check (the reference of the plan)."""
        q, qd = self._check_state(q, qd)
        if not (isinstance(t, (int, float, np.integer, np.floating)) and math.isfinite(t)):
            raise InputError(f"t must be a finite time in seconds, got {t!r}")
        robot = self._robot
        if self._update is not None:
            self._update(q, qd)  # all kinematic passes of this state at once (optional in the protocol)
        prior = self._prior_task.prior(robot, q, qd, t)
        if prior.dim != robot.nv:
            raise InputError(f"prior {self._prior_task.name!r} is over {prior.dim} joints, the robot has {robot.nv}")
        # a task that is not active at t (a ProMP task before its start) returns None: it takes no part
        constraints = [c for c in (task.constraint(robot, q, qd, t) for task in self._tasks) if c is not None]
        return self._solve_step(q, qd, t, prior, constraints)

    def _solve_step(self, q: np.ndarray, qd: np.ndarray, t: float, prior: Gaussian,
                    constraints: list[SoftConstraint]) -> ControlStep:
        """The step from the prior and the tasks' constraints on: contacts, limits, the backend, Eq. 14."""
        robot = self._robot
        M = robot.mass_matrix(q) if self._mass_in_step else None
        if self._prior_covariance == "mass":
            prior = Gaussian.from_validated(prior.mean, self._mass_scale * spd_inverse(M, "the mass matrix M(q)"))
        stack = None
        if self._contact_stage:
            stack = stack_contacts(self._contacts, robot, q, qd,
                                   robot.torque_limits if self._contact_torque else None)
            constraints = stack.constraints() + constraints
        kw: dict[str, Any] = {}
        if self._needs_mass:
            kw["mass_matrix"] = M
        if self._limits is not None:
            kw["limits"] = self._limits.limits(robot, q, qd)
        if stack is not None and self._formulation == "joint":
            return self._joint_step(q, qd, t, prior, constraints, kw.get("limits"), M, stack)
        try:
            result = self._solver.solve(prior, constraints, **kw)
        except InfeasibleError as e:
            # the state's bounds (velocity, position dampers) against the inequalities (the torque limits):
            # the inequalities win, the bounds give way as little as they must (widen_bounds), once
            widened = None if e.constraint_set != "bounds + inequalities" else widen_bounds(kw["limits"])
            if widened is None:
                raise
            kw["limits"] = widened[0]
            result = self._solver.solve(prior, constraints, **kw)
            result.info["bounds_widened"] = widened[1]
        qdd = result.mean
        if self._sample:
            qdd = result.gaussian.sample(self.rng)
            if self._limits is not None and not kw["limits"].satisfied_by(qdd):
                # a sample can break a limit the mean meets: the feasible q̈ most probable under the same
                # Gaussian centred on the sample (the limited mode of wbc.solvers.limited); the mean if none
                x = mode_under_limits(qdd, result.cov, kw["limits"], DAQP, SAMPLE_FLOOR)[0]
                qdd = result.mean if x is None else x
        if stack is None:
            return ControlStep(t, qdd, self._torque(q, qd, qdd, M), result, prior, constraints, M, robot, q.copy())
        h = robot.nonlinear_effects(q, qd)
        f = supporting_forces(qdd, M, h, stack, torque_weights=self._torque_weights)
        if f is None:  # stage (a), second QP: the supported q̈ most probable under the backend's Gaussian
            sol = closest_supported(qdd, result.cov, M, h, stack, kw.get("limits"))
            if sol is None:
                raise UnsupportedMotionError(describe_unsupported(stack, robot, q))
            qdd, f, dist = sol
            result.info["support_moved"] = dist
        u = stack.generalized_torque(qdd, f, M, h)
        return ControlStep(t, qdd, u, result, prior, constraints, M, robot, q.copy(), f, stack)

    def _joint_step(self, q: np.ndarray, qd: np.ndarray, t: float, prior: Gaussian,
                    constraints: list[SoftConstraint], limits: Limits | None, M: np.ndarray,
                    stack: ContactStack) -> ControlStep:
        """Formulation (b): one QP over ``(q̈, f)`` (:func:`wbc.contact_forces.joint_problem`)."""
        robot, nv = self._robot, self._robot.nv
        h = robot.nonlinear_effects(q, qd)
        p, cons, lim = joint_problem(prior, constraints, limits, M, h, stack, self._force_std, self._torque_std)
        try:
            res = self._solver.solve(p, cons, limits=lim)
        except InfeasibleError as e:
            # as step's: the inequalities (cones, torque rows) win, the bounds on q̈ give way as little as they
            # must, once (the widening LP sees the limits alone, not the dynamics row: exact on a fixed base)
            widened = None if e.constraint_set != "bounds + inequalities" else widen_bounds(lim)
            if widened is None:
                raise
            res = self._solver.solve(p, cons, limits=widened[0])
            res.info["bounds_widened"] = widened[1]
        x = res.mean
        # Newton's rows and the contacts are physics, not preferences: a residual on them is a motion
        # no admissible force supports (qp's "limits win" would otherwise move them).  Judged on the residual, not
        # the incompatible flag: consistent but redundant hard rows (a sole as four corner points) are flagged
        # ill-conditioned although met
        nhard = (1 if stack.nb else 0) + len(stack.contacts)
        for c, d in zip(cons[:nhard], res.diagnostics[:nhard]):
            if d.hard and d.residual > hard_residual_tol(c, x):
                raise UnsupportedMotionError(describe_unsupported(stack, robot, q)
                                             + f" ({d.name!r} left with residual {d.residual:.3g})")
        qdd, f = x[:nv], x[nv:]
        full_cov = res.cov
        diags = res.diagnostics[1:] if stack.nb else res.diagnostics
        if self._torque_std is not None:
            diags = diags[:-1]
        result = SolveResult(qdd, full_cov[:nv, :nv], tuple(diags), res.solver, res.info)
        u = stack.generalized_torque(qdd, f, M, h)
        return ControlStep(t, qdd, u, result, prior, constraints, M, robot, q.copy(), f, stack)

    def _torque(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, M: np.ndarray | None) -> np.ndarray:
        """Eq. 14, ``u = M q̈ + C q̇ + G``: one recursive Newton-Euler pass when the robot has
        ``inverse_dynamics`` and the step did not need ``M`` anyway."""
        if M is None and self._inverse_dynamics is not None:
            return self._inverse_dynamics(q, qd, qdd)
        if M is None:
            M = self._robot.mass_matrix(q)
        return M @ qdd + self._robot.nonlinear_effects(q, qd)
