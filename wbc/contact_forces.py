"""Contact-consistent torques: the forces and torques that realise a ``q̈`` on a robot in contact.

The equation of motion of a robot with contacts (:mod:`wbc.contacts`) is

    M q̈ + h = Sᵀ τ + J_cᵀ f                                            (Eq. 14 with contacts)

with ``S`` the actuated rows (a floating base has 6 unactuated ones, the
first), ``τ`` the joint torques, ``J_c`` the active contacts' stacked rows and
``f`` their stacked forces (world-aligned, at each contact frame's origin).  Its
unactuated rows, ``M_b q̈ + h_b = J_bᵀ f``, say which forces a motion needs; the
actuated ones give the torque ``τ = M_j q̈ + h_j − J_jᵀ f``.  The forces must
lie in their cones ``C f ≤ d`` and the torques within ``|τ| ≤ τ_max``.

Two formulations (docs/solvers.md, "Contacts"):

(a) two stages (:func:`supporting_forces`, :func:`closest_supported`) —
    any backend gives ``N(μ, Σ)`` over ``q̈`` with the contacts' kinematic
    constraints among its tasks; then the least forces that realise ``μ``::

        min ½ |f|²   s.t.  J_bᵀ f = M_b μ + h_b,  C f ≤ d,  |M_j μ + h_j − J_jᵀ f| ≤ τ_max

    and when none exist, the ``q̈`` most probable under the backend's Gaussian
    for which they do (as the limited mode of :mod:`wbc.solvers.limited`):
    ``q̈ = μ + L u`` with ``Σ = L Lᵀ`` on its range, ::

        min ½ |u|² + ½ ε |f|²   s.t.  the same rows at q̈ = μ + L u,  the limits on q̈

    (``ε`` = :data:`FORCE_REGULARIZATION`, N⁻², only picks among the forces of
    one ``u``).  When no such ``q̈`` exists either — the centre of mass too far
    out for the support, a hand pushing harder than friction allows — the step
    raises :class:`UnsupportedMotionError` naming the contacts, never NaN.

(b) one QP over ``(q̈, f)`` (:func:`joint_problem`), in the manner of TSID and
    placo's ``DynamicsSolver``: the prior is extended by ``f ~ N(0, σ_f² I)``,
    every task by zero columns, the unactuated rows become a hard task at the
    top (``"dynamics"``), and the cones and torque rows join the limits; the
    ``qp`` or ``hqp`` backend solves the whole.

Units: N, N·m, rad/s², kg·m².
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .constraints import SoftConstraint
from .contacts import Contact
from .errors import InfeasibleError
from .gaussian import Gaussian
from .linalg import range_root
from .problem import Limits
from .robot import RobotModel
from .solvers.limited import DAQP, RANGE_RCOND  # the limited cascade's: the same factor, the same solver
from .solvers.qp_backends import QPBackend, QPData

__all__ = [
    "FORCE_REGULARIZATION",
    "ContactStack",
    "headroom_weights",
    "UnsupportedMotionError",
    "closest_supported",
    "joint_problem",
    "stack_contacts",
    "supporting_forces",
]

#: ε of stage (a)'s second QP, N⁻²: the force term only chooses among the forces of one q̈.
FORCE_REGULARIZATION = 1e-8
#: Relative residual of the unactuated rows under which forces count as realising a q̈.
BALANCE_RTOL = 1e-7


class UnsupportedMotionError(InfeasibleError):
    """No contact forces inside their cones (and no torques within their limits) realise the motion."""

    def __init__(self, message: str):
        super().__init__(message, "contact forces")


def unactuated_rows(robot: RobotModel) -> int:
    """How many leading rows of ``q̈`` no actuator drives: 6 for a free-flyer base (``nq = nv + 1``), else 0."""
    return 6 if robot.nq == robot.nv + 1 else 0


@dataclass(eq=False)
class ContactStack:
    """The active contacts of one step, stacked: ``J (nf, nv)``, ``drift (nf,)``, ``C (k, nf)``, ``d (k,)``.

    ``slices[i]`` selects contact ``i``'s entries of ``f``; ``rotations[i]``
    its frame's orientation; ``nb`` the unactuated rows; ``tau_max`` the
    actuated joints' torque bounds (``nv − nb``; inf where none, or None: no torque rows).
    """

    contacts: tuple[Contact, ...]
    J: np.ndarray
    drift: np.ndarray
    C: np.ndarray
    d: np.ndarray
    slices: tuple[slice, ...]
    rotations: tuple[np.ndarray, ...]
    nb: int
    tau_max: np.ndarray | None

    @property
    def nf(self) -> int:
        return self.J.shape[0]

    def by_contact(self, f: np.ndarray) -> dict[str, np.ndarray]:
        """``{contact name: its force (3,) or wrench (6,)}``, copies."""
        return {c.name: f[s].copy() for c, s in zip(self.contacts, self.slices)}

    def normal_forces(self, f: np.ndarray) -> dict[str, float]:
        """``{contact name: normal force, N}``."""
        return {c.name: c.normal_force(f[s], R) for c, s, R in zip(self.contacts, self.slices, self.rotations)}

    def constraints(self) -> list[SoftConstraint]:
        """Each active contact's kinematic constraint ``J_c q̈ ≈ −J̇_c q̇`` (:meth:`wbc.contacts.Contact.constraint`),
        from the stacked rows (no second kinematics pass)."""
        return [c.constraint_from(self.J[sl], self.drift[sl]) for c, sl in zip(self.contacts, self.slices)]

    def generalized_torque(self, qdd: np.ndarray, f: np.ndarray, M: np.ndarray, h: np.ndarray) -> np.ndarray:
        """``M q̈ + h − J_cᵀ f`` (nv,): the joint torques in the actuated rows, the balance residual in the others."""
        return M @ qdd + h - self.J.T @ f


def stack_contacts(contacts: Sequence[Contact], robot: RobotModel, q: np.ndarray, qd: np.ndarray,
                   tau_max: np.ndarray | None) -> ContactStack:
    """Stack the active ``contacts`` at the state (``tau_max``: (nv,) torque bounds or None for no torque rows)."""
    Js, drifts, Cs, ds, slices, Rs, act = [], [], [], [], [], [], []
    k = 0
    for c in contacts:
        if not c.active:
            continue
        J, a, R = c.kinematics(robot, q, qd)
        C, d = c.force_rows(R)
        Js.append(J)
        drifts.append(a)
        Cs.append(C)
        ds.append(d)
        slices.append(slice(k, k + c.dim))
        Rs.append(R)
        act.append(c)
        k += c.dim
    nv = robot.nv
    nb = unactuated_rows(robot)
    if act:
        J = np.concatenate(Js)
        C = np.zeros((sum(x.shape[0] for x in Cs), k))
        r = 0
        for Ci, s in zip(Cs, slices):
            C[r:r + Ci.shape[0], s] = Ci
            r += Ci.shape[0]
        drift, d = np.concatenate(drifts), np.concatenate(ds)
    else:
        J, drift, C, d = np.zeros((0, nv)), np.zeros(0), np.zeros((0, 0)), np.zeros(0)
    tm = None if tau_max is None else np.asarray(tau_max, dtype=float)[nb:]
    return ContactStack(tuple(act), J, drift, C, d, tuple(slices), tuple(Rs), nb, tm)


def _torque_rows(s: ContactStack, tau0: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """``lo ≤ −J_jᵀ f ≤ hi`` for the bounded joints, with ``τ₀ = M_j q̈ + h_j`` (the torque before the forces)."""
    if s.tau_max is None:
        return None
    fin = np.isfinite(s.tau_max)
    if not fin.any():
        return None
    Jj = s.J[:, s.nb:][:, fin]
    return -Jj.T, -s.tau_max[fin] - tau0[fin], s.tau_max[fin] - tau0[fin]


def supporting_forces(qdd: np.ndarray, M: np.ndarray, h: np.ndarray, s: ContactStack,
                      backend: QPBackend = DAQP, torque_weights: np.ndarray | None = None) -> np.ndarray | None:
    """The least forces ``f`` (nf,) realising ``qdd`` (module docstring, stage (a)); None if there are none.

    ``torque_weights`` ``w`` (nv − nb,), 1/(N·m): instead of ``½|f|²``, the forces that leave the least
    weighted joint torques, ``min ½ Σ_j (w_j τ_j)² + ½ ε |f|²`` with ``τ = M_j q̈ + h_j − J_jᵀ f``
    (``ε`` = :data:`FORCE_REGULARIZATION`); with ``w = 1/τ_max`` the joints keep the most headroom to their
    effort limits in the least-squares sense (:func:`headroom_weights`)."""
    nf, nb = s.nf, s.nb
    g = M @ qdd + h
    if nf == 0:  # no forces to find: the motion is realised if the base rows balance and the torques are within
        tr = _torque_rows(s, g[nb:])
        torques_ok = tr is None or bool(((tr[1] <= 0.0) & (0.0 <= tr[2])).all())
        return np.zeros(0) if torques_ok and _balanced(qdd, M, h, s, np.zeros(0)) else None
    E = e = None
    if nb:
        E, e = s.J[:, :nb].T, g[:nb]
    rows, los, his = [s.C], [np.full(s.C.shape[0], -np.inf)], [s.d]
    tr = _torque_rows(s, g[nb:])
    if tr is not None:
        rows.append(tr[0])
        los.append(tr[1])
        his.append(tr[2])
    if torque_weights is None:
        H, c = np.eye(nf), np.zeros(nf)
    else:  # ½|W (τ₀ − J_jᵀ f)|² + ½ ε|f|²
        JW = s.J[:, nb:] * torque_weights
        H = JW @ JW.T + FORCE_REGULARIZATION * np.eye(nf)
        c = -JW @ (torque_weights * g[nb:])
    data = QPData(H, c, E, e, np.concatenate(rows), np.concatenate(los), np.concatenate(his))
    f, _ = backend.solve(data)
    if f is None or not _balanced(qdd, M, h, s, f):
        return None
    return f


def headroom_weights(tau_max: np.ndarray, nb: int) -> np.ndarray:
    """``w_j = 1/τ_max,j`` (1/(N·m)) for the actuated joints with a finite effort limit, 0 for the others
    (an unlimited joint has no headroom to keep): the weights of :func:`supporting_forces`'s torque objective."""
    t = np.asarray(tau_max, dtype=float)[nb:]
    w = np.zeros_like(t)
    fin = np.isfinite(t) & (t > 0)
    w[fin] = 1.0 / t[fin]
    return w


def _balanced(qdd: np.ndarray, M: np.ndarray, h: np.ndarray, s: ContactStack, f: np.ndarray) -> bool:
    if s.nb == 0:
        return True
    g = M[:s.nb] @ qdd + h[:s.nb]
    r = g - (s.J[:, :s.nb].T @ f if s.nf else 0.0)
    return float(np.abs(r).max()) <= BALANCE_RTOL * (1.0 + float(np.abs(g).max()))


def closest_supported(mean: np.ndarray, cov: np.ndarray, M: np.ndarray, h: np.ndarray, s: ContactStack,
                      limits: Limits | None = None, backend: QPBackend = DAQP
                      ) -> tuple[np.ndarray, np.ndarray, float] | None:
    """``(q̈, f, |u|)``: the supported ``q̈`` most probable under ``N(mean, cov)`` (module docstring, stage (a));
    None when no ``q̈`` in ``mean + range(cov)`` meeting ``limits`` can be supported."""
    nv, nf, nb = mean.shape[0], s.nf, s.nb
    L = range_root(cov, RANGE_RCOND)[0]
    r = L.shape[1]
    n = r + nf
    g = M @ mean + h
    H = np.zeros((n, n))
    H[:r, :r] = np.eye(r)
    H[r:, r:] = FORCE_REGULARIZATION * np.eye(nf)
    E = e = None
    if nb:
        E = np.hstack([M[:nb] @ L, -s.J[:, :nb].T])
        e = -g[:nb]
    rows, los, his = [], [], []
    if nf:
        rows.append(np.hstack([np.zeros((s.C.shape[0], r)), s.C]))
        los.append(np.full(s.C.shape[0], -np.inf))
        his.append(s.d)
    tr = _torque_rows(s, g[nb:])
    if tr is not None:
        fin = np.isfinite(s.tau_max)
        rows.append(np.hstack([M[nb:][fin] @ L, tr[0]]))
        los.append(tr[1])
        his.append(tr[2])
    if limits is not None and not limits.empty:
        if limits.lb is not None or limits.ub is not None:
            lo = np.full(nv, -np.inf) if limits.lb is None else limits.lb - mean
            hi = np.full(nv, np.inf) if limits.ub is None else limits.ub - mean
            b = np.isfinite(lo) | np.isfinite(hi)
            rows.append(np.hstack([L[b], np.zeros((int(b.sum()), nf))]))
            los.append(lo[b])
            his.append(hi[b])
        if limits.G is not None:
            rows.append(np.hstack([limits.G @ L, np.zeros((limits.G.shape[0], nf))]))
            los.append(np.full(limits.G.shape[0], -np.inf))
            his.append(limits.h - limits.G @ mean)
    C = np.concatenate(rows) if rows else None
    data = QPData(H, np.zeros(n), E, e, C, np.concatenate(los) if rows else None,
                  np.concatenate(his) if rows else None)
    y, _ = backend.solve(data)
    if y is None:
        return None
    qdd = mean + L @ y[:r]
    f = y[r:]
    if not _balanced(qdd, M, h, s, f):
        return None
    return qdd, f, float(np.linalg.norm(y[:r]))


def describe_unsupported(s: ContactStack, robot: RobotModel, q: np.ndarray) -> str:
    """A message for :class:`UnsupportedMotionError`: which contacts, and where the centre of mass is."""
    names = ", ".join(c.name for c in s.contacts) or "none"
    msg = f"no contact forces inside their cones and torque limits realise the motion (active contacts: {names})"
    com = getattr(robot, "com_position", None)
    if com is not None and s.contacts:
        c = com(q)
        pts = np.array([robot.frame_position(q, k.frame) for k in s.contacts])
        msg += (f"; centre of mass at ({c[0]:.3f}, {c[1]:.3f}) m, contacts spanning x [{pts[:, 0].min():.3f}, "
                f"{pts[:, 0].max():.3f}], y [{pts[:, 1].min():.3f}, {pts[:, 1].max():.3f}] m")
    return msg


# ---------------------------------------------------------------------- formulation (b)
def joint_problem(prior: Gaussian, constraints: Sequence[SoftConstraint], limits: Limits | None, M: np.ndarray,
                  h: np.ndarray, s: ContactStack, force_std: float, torque_std: float | None = None
                  ) -> tuple[Gaussian, list[SoftConstraint], Limits]:
    """The problem over ``x = (q̈, f)`` of formulation (b) (module docstring).

    Returns the extended prior ``N((μ_q, 0), blockdiag(Σ_q, σ_f² I))``, the
    constraints ``[dynamics (hard, unactuated rows), *constraints with zero
    columns for f]`` (and last, with ``torque_std`` σ_τ in N·m, the soft task
    ``"torque"``: ``τ_j = M_j q̈ + h_j − J_jᵀ f ≈ 0`` with covariance ``σ_τ² I``,
    a torque cost ``|τ_j|²/(2σ_τ²)`` — placo's ``torque_cost`` is ``1/σ_τ²``) and the limits: ``limits`` on
    ``q̈`` (bounds, rows), the cones ``C f ≤ d`` and the torque rows ``|M_j q̈ + h_j − J_jᵀ f| ≤ τ_max``.
    """
    nv, nf, nb = prior.dim, s.nf, s.nb
    n = nv + nf
    mean = np.concatenate([prior.mean, np.zeros(nf)])
    cov = np.zeros((n, n))
    cov[:nv, :nv] = prior.cov
    cov[nv:, nv:] = force_std**2 * np.eye(nf)
    out: list[SoftConstraint] = []
    if nb:
        A = np.hstack([M[:nb], -s.J[:, :nb].T])
        out.append(SoftConstraint.from_validated(A, -h[:nb], np.zeros((nb, nb)), "dynamics"))
    zeros = np.zeros((0, nf))
    for c in constraints:
        if zeros.shape[0] != c.rows:
            zeros = np.zeros((c.rows, nf))
        out.append(SoftConstraint.from_validated(np.hstack([c.A, zeros]), c.b, c.cov, c.name))
    if torque_std is not None:
        nj = nv - nb
        A = np.hstack([M[nb:], -s.J[:, nb:].T])
        out.append(SoftConstraint.from_validated(A, -h[nb:], torque_std**2 * np.eye(nj), "torque"))
    lb = np.full(n, -np.inf)
    ub = np.full(n, np.inf)
    Gs, hs = [], []
    if limits is not None and not limits.empty:
        if limits.lb is not None:
            lb[:nv] = limits.lb
        if limits.ub is not None:
            ub[:nv] = limits.ub
        if limits.G is not None:
            Gs.append(np.hstack([limits.G, np.zeros((limits.G.shape[0], nf))]))
            hs.append(limits.h)
    if nf:
        Gs.append(np.hstack([np.zeros((s.C.shape[0], nv)), s.C]))
        hs.append(s.d)
    if s.tau_max is not None:
        fin = np.isfinite(s.tau_max)
        if fin.any():
            T = np.hstack([M[nb:][fin], -s.J[:, nb:][:, fin].T])
            g = h[nb:][fin]
            Gs += [T, -T]
            hs += [s.tau_max[fin] - g, s.tau_max[fin] + g]
    G = np.concatenate(Gs) if Gs else None
    hv = np.concatenate(hs) if hs else None
    return Gaussian.from_validated(mean, cov), out, Limits.from_validated(n, lb, ub, G, hv)
