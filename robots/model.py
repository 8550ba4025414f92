"""The robot model: :class:`wbc.robot.RobotModel` implemented with pinocchio.

Caching.  The control loop asks several questions per step at the same state
(a frame position, its Jacobian, its drift, M, h).  Every query takes the
state explicitly, but the expensive pinocchio passes run once per state: the
model keeps the bytes of the last ``q`` (and ``(q, qd)``) and recomputes only
when they change.  The passes that could overwrite each other's results have
their own ``pinocchio.Data``:

* kinematics (``computeJointJacobians``; a frame's placement is updated for
  that frame only, ``updateFramePlacement``, whenever it is asked for, since a
  model like the iCub has hundreds of frames of which a controller reads a
  few): key ``q``; the velocity pass (``forwardKinematics(q, qd, 0)``, for ``J̇ q̇``)
  writes into the same data at the same ``q`` (it leaves the placements and
  Jacobians as they are): key ``(q, qd)``;
* the centre of mass (``jacobianCenterOfMass``, ``centerOfMass(q, qd, 0)``);
* ``crba`` (key ``q``) and ``nonLinearEffects`` (key ``(q, qd)``).

:meth:`PinocchioRobot.update` runs the kinematic passes for a new ``(q, qd)``
ahead of time as one fused pass (``forwardKinematics(q, qd, 0)``, then the
joint Jacobians from its placements), which the controller calls once per
step; it is optional.  :meth:`PinocchioRobot.frame_state` returns a frame's
position, Jacobian and drift in one call.  Returned arrays are fresh,
writeable copies: modifying them never corrupts a cache.

Free base (``fixed_base=False``): pinocchio's free-flyer convention, ``q =
[p (3), quaternion (x, y, z, w), joints]`` (``nq = nv + 1``), ``qd = [v, ω,
joint rates]`` with the base's linear and angular velocity expressed in the
base frame (pinocchio's LOCAL convention).  Frame Jacobians are ``(6, nv)``.
"""

from __future__ import annotations

import contextlib
import copy
import math
import os
import sys
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Union

import numpy as np
import pinocchio as pin

from wbc.errors import FileFormatError, InputError, NonFiniteError, ShapeError, UnknownNameError
from wbc.validation import FLOAT64 as _F64, as_vector

#: Extra frame spec: an alias of an existing frame, or (parent frame, xyz[, 3x3 rotation]).
FrameSpec = Union[str, tuple]

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
#: Limits that a URDF leaves out come back from pinocchio as ~1.8e308 or 0; read them as unlimited.
_HUGE = 1e30


def _unlimited(x: np.ndarray, zero_is_unlimited: bool) -> np.ndarray:
    x = np.array(x, dtype=float)
    bad = ~np.isfinite(x) | (np.abs(x) >= _HUGE)
    if zero_is_unlimited:
        bad |= x <= 0
    x[bad] = np.inf
    return x


class PinocchioRobot:
    """A robot model (pinocchio) with the description pybullet loads.

    Build with :func:`robots.load` or :func:`robots.from_urdf`.

    Attributes: ``name``, ``nq``, ``nv``, ``model`` (``pinocchio.Model``),
    ``urdf_path`` (the file pinocchio read), ``fixed_base``, ``gravity`` (3,)
    m/s² in the world frame (pinocchio's and, through the plants, pybullet's),
    ``inertia_scale`` (``{link: factor}`` applied to the URDF's masses and
    inertias, in both simulators; empty for the URDF as written).
    """

    def __init__(
        self,
        model: pin.Model,
        name: str,
        *,
        urdf_path: str | os.PathLike,
        fixed_base: bool = True,
        frames: Mapping[str, FrameSpec] | None = None,
        package_dirs: Sequence[str | os.PathLike] = (),
        gravity: Sequence[float] = (0.0, 0.0, -9.81),
        info: str = "",
        inertia_scale: Mapping[str, float] | None = None,
    ):
        self.model = model
        self.name = name
        self.urdf_path = Path(urdf_path)
        #: ``{link: factor}`` applied to the URDF's masses and inertias (pinocchio's model and the pybullet copy)
        self.inertia_scale = dict(inertia_scale or {})
        self.fixed_base = bool(fixed_base)
        self.package_dirs = tuple(str(d) for d in package_dirs)
        self.info = info
        g = as_vector(gravity, "gravity", 3)
        model.gravity = pin.Motion(g, np.zeros(3))
        self.gravity = g.copy()
        for alias, spec in (frames or {}).items():
            self._add_frame(alias, spec)
        self.nq = int(model.nq)
        self.nv = int(model.nv)
        keep = (pin.FrameType.BODY, pin.FrameType.OP_FRAME)
        self._frame_ids: dict[str, int] = {}
        for i, f in enumerate(model.frames):
            if f.type in keep and f.name not in self._frame_ids:
                self._frame_ids[f.name] = i
        self._frames = tuple(self._frame_ids)
        first = 2 if not fixed_base else 1  # skip the universe (and the free flyer)
        names = []
        if not fixed_base:
            names += ["base_x", "base_y", "base_z", "base_wx", "base_wy", "base_wz"]
        for j in range(first, model.njoints):
            if model.joints[j].nv != 1 or model.joints[j].nq != 1:
                raise InputError(
                    f"joint {model.names[j]!r} of {self.urdf_path} has {model.joints[j].nv} DoF; only 1-DoF joints "
                    "(revolute, prismatic; a free base with fixed_base=False) are supported"
                )
            names.append(model.names[j])
        self._joint_names = tuple(names)
        self._actuated = tuple(model.names[j] for j in range(first, model.njoints))
        lo = _unlimited(model.lowerPositionLimit, False)
        hi = _unlimited(model.upperPositionLimit, False)
        lo[np.isinf(lo)] = -np.inf
        # per velocity index (nv); for the free base the first 6 entries are unlimited
        if fixed_base:
            self._lower, self._upper = lo, hi
        else:
            self._lower = np.concatenate([np.full(6, -np.inf), lo[7:]])
            self._upper = np.concatenate([np.full(6, np.inf), hi[7:]])
        self._qlower = lo.copy()
        self._qupper = hi.copy()
        if not fixed_base:
            self._qlower[:7] = -np.inf
            self._qupper[:7] = np.inf
        self._vel = _unlimited(model.velocityLimit, True)
        self._eff = _unlimited(model.effortLimit, True)
        if not fixed_base:
            self._vel[:6] = np.inf
            self._eff[:6] = np.inf
        # the root link of a fixed base sits on pinocchio's universe: its mass counts in the centre of mass
        moving = float(pin.computeTotalMass(model))
        self._m0 = float(model.inertias[0].mass) if fixed_base else 0.0
        self._m_all = moving + self._m0
        self._wj = moving / self._m_all if self._m_all > 0 else 1.0
        self._w0c0 = (self._m0 / self._m_all) * np.array(model.inertias[0].lever) if self._m0 else np.zeros(3)
        self._data_kin = model.createData()  # kinematics and, at the same q, the velocity pass
        self._data_com = model.createData()
        self._data_dyn = model.createData()
        self._data_nle = model.createData()
        self._data_misc = model.createData()  # uncached: gravity, rnea, aba
        self._k_kin: bytes | None = None
        self._k_vel: bytes | None = None  # q bytes + qd bytes of the velocity pass in _data_kin
        self._k_com: bytes | None = None
        self._k_comvel: bytes | None = None
        self._k_M: bytes | None = None
        self._k_h: bytes | None = None
        self._M = np.zeros((self.nv, self.nv))
        self._h = np.zeros(self.nv)
        self._zero_v = np.zeros(self.nv)
        self._qshape = (self.nq,)
        self._vshape = (self.nv,)
        self._tril_mask = np.tril(np.ones((self.nv, self.nv), dtype=bool), -1)

    # ------------------------------------------------------------------ frames
    def _add_frame(self, alias: str, spec: FrameSpec) -> None:
        model = self.model
        if isinstance(spec, str):
            parent, xyz, rot = spec, np.zeros(3), np.eye(3)
        else:
            parent = spec[0]
            xyz = as_vector(spec[1], f"frame {alias!r} translation", 3)
            rot = np.eye(3) if len(spec) < 3 else np.asarray(spec[2], dtype=float)
            if rot.shape != (3, 3):
                raise ShapeError(f"frame {alias!r} rotation must be (3, 3), got {rot.shape}")
            if not (np.allclose(rot.T @ rot, np.eye(3), atol=1e-9) and np.linalg.det(rot) > 0):
                raise InputError(f"frame {alias!r} rotation is not a rotation matrix (orthonormal, det +1)")
        if model.existFrame(alias):
            raise InputError(f"frame {alias!r} already exists in {self.urdf_path}; choose another name")
        if not model.existFrame(parent):
            valid = [f.name for f in model.frames if f.type in (pin.FrameType.BODY, pin.FrameType.OP_FRAME)]
            raise UnknownNameError("parent frame", parent, valid)
        pf = model.frames[model.getFrameId(parent)]
        placement = pf.placement * pin.SE3(rot, xyz)
        model.addFrame(pin.Frame(alias, pf.parentJoint, model.getFrameId(parent), placement, pin.FrameType.OP_FRAME))

    @property
    def frames(self) -> tuple[str, ...]:
        """Valid frame names: every link of the URDF and every extra frame."""
        return self._frames

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Names of the ``nv`` degrees of freedom, in order (free base: ``base_*`` first)."""
        return self._joint_names

    @property
    def actuated_joint_names(self) -> tuple[str, ...]:
        """URDF names of the 1-DoF joints, in pinocchio's (and the plant's) order."""
        return self._actuated

    def frame_id(self, frame: str) -> int:
        """Pinocchio frame index; :class:`UnknownNameError` lists the valid names."""
        try:
            return self._frame_ids[frame]
        except (KeyError, TypeError):
            raise UnknownNameError(f"frame of robot {self.name!r}", frame, self._frames) from None

    # ------------------------------------------------------------------ inputs
    def _q(self, q: np.ndarray) -> np.ndarray:
        # fast path for the control loop: a float64 (nq,) array is taken as is and
        # checked for NaN/inf only when it misses the cache (see _miss)
        if q.__class__ is np.ndarray and (q.dtype is _F64 or q.dtype == _F64) and q.shape == self._qshape:
            return q
        return as_vector(q, "q", self.nq)

    def _qd(self, qd: np.ndarray, name: str = "qd") -> np.ndarray:
        if qd.__class__ is np.ndarray and (qd.dtype is _F64 or qd.dtype == _F64) and qd.shape == self._vshape:
            return qd
        return as_vector(qd, name, self.nv)

    @staticmethod
    def _finite(x: np.ndarray, name: str) -> None:
        # x·x is NaN or inf whenever an entry is (0.3 µs, 3x cheaper than isfinite().all())
        if not math.isfinite(x.dot(x)):
            as_vector(x, name)  # raises NonFiniteError naming the first bad index

    def check_limits(self, q: np.ndarray, tol: float = 1e-9) -> None:
        """Raise :class:`InputError` naming every joint of ``q`` outside its position limits."""
        q = as_vector(q, "q", self.nq)
        bad = np.flatnonzero((q < self._qlower - tol) | (q > self._qupper + tol))
        if bad.size:
            off = self.nq - self.nv
            parts = []
            for i in bad:
                name = self._joint_names[i - off] if i >= off + 6 or self.fixed_base else f"q[{i}]"
                parts.append(f"{name} = {q[i]:.6g} not in [{self._qlower[i]:.6g}, {self._qupper[i]:.6g}]")
            raise InputError(f"configuration outside the joint limits of {self.name!r}: " + "; ".join(parts))

    def check_velocity_limits(self, qd: np.ndarray, tol: float = 1e-9) -> None:
        """Raise :class:`InputError` naming every joint of ``qd`` beyond its velocity limit."""
        qd = as_vector(qd, "qd", self.nv)
        bad = np.flatnonzero(np.abs(qd) > self._vel + tol)
        if bad.size:
            parts = [f"{self._joint_names[i]}: |{qd[i]:.6g}| > {self._vel[i]:.6g} rad/s" for i in bad]
            raise InputError(f"velocity outside the limits of {self.name!r}: " + "; ".join(parts))

    # ------------------------------------------------------------------ passes
    def update(self, q: np.ndarray, qd: np.ndarray | None = None) -> None:
        """Run the kinematic passes for ``q`` (and the velocity pass for ``qd``) now (optional)."""
        q = self._q(q)
        if qd is None:
            self._kin(q)
        else:
            self._vel_pass(q, self._qd(qd))

    def _kin(self, q: np.ndarray) -> pin.Data:
        key = q.tobytes()
        if key != self._k_kin:
            self._finite(q, "q")
            pin.computeJointJacobians(self.model, self._data_kin, q)
            self._k_kin = key
            self._k_vel = None  # the velocity pass belonged to the previous q
        return self._data_kin

    def _vel_pass(self, q: np.ndarray, qd: np.ndarray) -> pin.Data:
        """The velocity pass at ``(q, qd)``, with the kinematics at ``q``: for a new ``q`` one fused pass,
        ``forwardKinematics(q, qd, 0)`` and then the joint Jacobians from its placements."""
        kq = q.tobytes()
        key = kq + qd.tobytes()
        if key != self._k_vel:
            self._finite(qd, "qd")
            model, data = self.model, self._data_kin
            same_q = kq == self._k_kin
            if not same_q:
                self._finite(q, "q")
            # at the same q this rewrites the same joint placements: the Jacobians stay valid
            pin.forwardKinematics(model, data, q, qd, self._zero_v)
            if not same_q:
                pin.computeJointJacobians(model, data)  # from the placements just computed
                self._k_kin = kq
            self._k_vel = key
        return self._data_kin

    # Per-frame quantities are read from the pass's Data at every call (pinocchio's getters
    # cost 0.1–0.5 µs and return fresh arrays): at a new state, the control loop's case, this is
    # faster than a per-frame cache; a query repeated at the same state is ~1 µs slower.

    def frame_state(self, q: np.ndarray, qd: np.ndarray, frame: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(frame_position, frame_jacobian, frame_jdot_qd)`` of ``frame`` in one call (fresh copies)."""
        fid = self.frame_id(frame)
        model, data = self.model, self._vel_pass(self._q(q), self._qd(qd))
        return (pin.updateFramePlacement(model, data, fid).translation.copy(),
                pin.getFrameJacobian(model, data, fid, _LWA),
                np.array(pin.getFrameClassicalAcceleration(model, data, fid, _LWA).vector))

    def frame_position(self, q: np.ndarray, frame: str) -> np.ndarray:
        """World position of ``frame``'s origin, (3,) in m."""
        fid = self.frame_id(frame)
        return pin.updateFramePlacement(self.model, self._kin(self._q(q)), fid).translation.copy()

    def frame_rotation(self, q: np.ndarray, frame: str) -> np.ndarray:
        """World orientation of ``frame``, (3, 3) rotation matrix."""
        fid = self.frame_id(frame)
        return pin.updateFramePlacement(self.model, self._kin(self._q(q)), fid).rotation.copy()

    def frame_jacobian(self, q: np.ndarray, frame: str) -> np.ndarray:
        """(6, nv): rows [linear (m/s per unit qd); angular (rad/s)], world-aligned at the frame origin."""
        fid = self.frame_id(frame)
        return pin.getFrameJacobian(self.model, self._kin(self._q(q)), fid, _LWA)

    def frame_jdot_qd(self, q: np.ndarray, qd: np.ndarray, frame: str) -> np.ndarray:
        """(6,) classical acceleration of ``frame`` at q̈ = 0 (m/s², rad/s²), world-aligned.

        ``p̈ = J[:3] q̈ + jdot_qd[:3]`` and ``ω̇ = J[3:] q̈ + jdot_qd[3:]``.
        """
        fid = self.frame_id(frame)
        data = self._vel_pass(self._q(q), self._qd(qd))
        # .vector is a view into a temporary Motion: copy it before the temporary goes
        return np.array(pin.getFrameClassicalAcceleration(self.model, data, fid, _LWA).vector)

    def frame_pass(self, frames: Sequence[str]) -> Any:
        """A compiled kinematic pass over ``frames`` (optional in the protocol; the controller's plan uses it,
        :mod:`wbc.plan`): returns ``(run, rnea)``.  ``run(q, qd)`` gives, per frame in the order given,
        ``(placement, J, acceleration)``: ``placement.translation`` is the frame's position,
        ``acceleration.vector`` its drift ``J̇ q̇`` (pinocchio objects, read before the next pass: the
        placement is the pass's own), ``J`` a fresh (6, nv) array — the numbers of :meth:`frame_state`,
        from the same pinocchio calls, bit for bit.  ``rnea(q, qd, qdd)`` is :meth:`inverse_dynamics`.

        The pass runs on the robot's own kinematic ``Data`` and leaves it as :meth:`update` would (its cache
        keys set: a later ``frame_position``, ``frame_jacobian``, … at the same state is a cache hit, and the
        same numbers).  It trusts its input: ``q`` (nq,), ``qd`` (nv,) float64 arrays, finite, checked by the
        caller; the controller's plan checks them first."""
        model = self.model
        data = self._data_kin
        dyn = self._data_misc
        fids = tuple(self.frame_id(f) for f in frames)
        zero = self._zero_v
        fk, jac, place = pin.forwardKinematics, pin.computeJointJacobians, pin.updateFramePlacement
        getJ, getA = pin.getFrameJacobian, pin.getFrameClassicalAcceleration

        def run(q: np.ndarray, qd: np.ndarray) -> list[tuple[Any, np.ndarray, Any]]:
            # _vel_pass for a new q: forwardKinematics(q, q̇, 0), then the joint Jacobians from its placements
            fk(model, data, q, qd, zero)
            jac(model, data)
            kq = self._k_kin = q.tobytes()
            self._k_vel = kq + qd.tobytes()
            return [(place(model, data, f), getJ(model, data, f, _LWA), getA(model, data, f, _LWA)) for f in fids]

        def rnea(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
            return pin.rnea(model, dyn, q, qd, qdd).copy()

        return run, rnea

    def frame_velocity(self, q: np.ndarray, qd: np.ndarray, frame: str) -> np.ndarray:
        """(6,) [linear m/s; angular rad/s] velocity of ``frame``, world-aligned (= J qd)."""
        fid = self.frame_id(frame)
        data = self._vel_pass(self._q(q), self._qd(qd))
        return np.array(pin.getFrameVelocity(self.model, data, fid, _LWA).vector)  # a copy: see frame_jdot_qd

    # ------------------------------------------------------------------ centre of mass
    def _com(self, q: np.ndarray) -> pin.Data:
        key = q.tobytes()
        if key != self._k_com:
            self._finite(q, "q")
            pin.jacobianCenterOfMass(self.model, self._data_com, q, True)
            self._k_com = key
            self._k_comvel = None
        return self._data_com

    def com_position(self, q: np.ndarray) -> np.ndarray:
        """Centre of mass of the whole robot in the world frame, (3,) in m.

        On a fixed base the root link (pinocchio keeps its inertia on the universe, which its centre-of-mass
        algorithms leave out) counts too: ``c = (m_j c_j + m_0 c_0) / (m_j + m_0)``, ``c_0`` fixed."""
        c = self._com(self._q(q)).com[0]
        if self._m0:
            return self._wj * c + self._w0c0
        return c.copy()

    def com_jacobian(self, q: np.ndarray) -> np.ndarray:
        """(3, nv) Jacobian of the centre of mass (a fixed root link weighs in, not moving: ``m_j / m`` of
        the moving bodies' Jacobian)."""
        J = self._com(self._q(q)).Jcom
        return self._wj * J if self._m0 else J.copy()

    def com_jdot_qd(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """(3,) centre-of-mass acceleration at q̈ = 0, m/s²."""
        q, qd = self._q(q), self._qd(qd)
        data = self._com(q)
        key = q.tobytes() + qd.tobytes()
        if key != self._k_comvel:
            self._finite(qd, "qd")
            # overwrites data.com / acom at the same q: com and Jcom stay valid
            pin.centerOfMass(self.model, data, q, qd, self._zero_v, False)
            self._k_comvel = key
        return self._wj * data.acom[0] if self._m0 else data.acom[0].copy()

    @property
    def total_mass(self) -> float:
        """Total mass, kg (on a fixed base the root link's included)."""
        return self._m_all

    # ------------------------------------------------------------------ dynamics
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """M(q), (nv, nv) in kg·m² (joint units), exactly symmetric."""
        q = self._q(q)
        key = q.tobytes()
        if key != self._k_M:
            self._finite(q, "q")
            M = np.array(pin.crba(self.model, self._data_dyn, q))  # upper triangle filled
            np.copyto(M, M.T, where=self._tril_mask)  # mirror it (a mask: cheaper than fancy indexing)
            self._M = M
            self._k_M = key
        return self._M.copy()

    def nonlinear_effects(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """C(q, qd) qd + G(q), (nv,) in N·m (N for prismatic joints)."""
        q, qd = self._q(q), self._qd(qd)
        key = q.tobytes() + qd.tobytes()
        if key != self._k_h:
            self._finite(q, "q")
            self._finite(qd, "qd")
            self._h = np.array(pin.nonLinearEffects(self.model, self._data_nle, q, qd))
            self._k_h = key
        return self._h.copy()

    def gravity_torques(self, q: np.ndarray) -> np.ndarray:
        """G(q), (nv,) in N·m."""
        q = as_vector(q, "q", self.nq)
        return np.array(pin.computeGeneralizedGravity(self.model, self._data_misc, q))

    def inverse_dynamics(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """u = M(q) q̈ + C(q, qd) qd + G(q), (nv,) in N·m (pinocchio's rnea)."""
        q, qd, qdd = self._q(q), self._qd(qd), self._qd(qdd, "qdd")
        u = pin.rnea(self.model, self._data_misc, q, qd, qdd).copy()
        # a NaN or inf in q, qd or qdd reaches u: one test for the three (u·u, 0.3 µs)
        if not math.isfinite(u.dot(u)) and not np.isfinite(u).all():
            self._finite(q, "q")
            self._finite(qd, "qd")
            self._finite(qdd, "qdd")
            raise NonFiniteError(f"inverse dynamics of {self.name!r}: the torques overflow at finite q, qd, qdd")
        return u

    def forward_dynamics(self, q: np.ndarray, qd: np.ndarray, u: np.ndarray) -> np.ndarray:
        """q̈ = M(q)⁻¹ (u − C qd − G), (nv,) in rad/s² (pinocchio's aba)."""
        q, qd = as_vector(q, "q", self.nq), as_vector(qd, "qd", self.nv)
        u = as_vector(u, "u", self.nv)
        return np.array(pin.aba(self.model, self._data_misc, q, qd, u))

    # ------------------------------------------------------------------ configuration space
    def neutral(self) -> np.ndarray:
        """The zero configuration (identity base orientation for a free base), (nq,)."""
        return np.array(pin.neutral(self.model))

    def integrate(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """``q ⊕ dq`` (plain addition for a fixed base; the free-flyer group otherwise)."""
        q = self._q(q)
        dq = as_vector(dq, "dq", self.nv)
        if self.fixed_base:
            return q + dq
        return np.array(pin.integrate(self.model, q, dq))

    def difference(self, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
        """``q1 ⊖ q0`` (nv,): the velocity that carries ``q0`` to ``q1`` in unit time (``integrate``'s inverse)."""
        q0, q1 = self._q(q0), self._q(q1)
        if self.fixed_base:
            return q1 - q0
        return np.array(pin.difference(self.model, q0, q1))

    def random_configuration(self, rng: np.random.Generator, margin: float = 0.1) -> np.ndarray:
        """A uniformly random configuration inside the joint limits shrunk by ``margin`` rad
        at each end (at most a quarter of a joint's range).

        Unlimited joints are drawn in [−π, π]; a free base at the origin with a random orientation.
        """
        finite = np.isfinite(self._qlower) & np.isfinite(self._qupper)
        span = np.where(finite, self._qupper - self._qlower, 2 * np.pi)
        m = np.minimum(margin, 0.25 * span)
        lo = np.where(finite, self._qlower, -np.pi) + m
        hi = np.where(finite, self._qupper, np.pi) - m
        q = rng.uniform(lo, hi)
        if not self.fixed_base:
            quat = rng.normal(size=4)
            q[:3] = 0.0
            q[3:7] = quat / np.linalg.norm(quat)
        return q

    # ------------------------------------------------------------------ limits
    @property
    def position_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper), each (nv,), rad or m; ±inf where unlimited (the free base)."""
        return self._lower.copy(), self._upper.copy()

    @property
    def velocity_limits(self) -> np.ndarray:
        """(nv,) symmetric bound on |qd|, rad/s; inf where unlimited."""
        return self._vel.copy()

    @property
    def torque_limits(self) -> np.ndarray:
        """(nv,) symmetric bound on |u|, N·m; inf where unlimited (and for the free base)."""
        return self._eff.copy()

    def __repr__(self) -> str:
        return f"PinocchioRobot({self.name!r}, nq={self.nq}, nv={self.nv}, {len(self._frames)} frames)"


@contextlib.contextmanager
def _captured_stderr():
    """Capture what C++ code writes to file descriptor 2 (urdfdom's parser messages)."""
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        os.dup2(tmp.fileno(), 2)
        box = {"text": ""}
        try:
            yield box
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            box["text"] = tmp.read().decode(errors="replace")


#: Position limit written for a URDF ``continuous`` joint (read back as unlimited).
_CONTINUOUS_LIMIT = 1e300


def inertia_scale_map(path: str | os.PathLike, scale: float | Mapping[str, float]) -> dict[str, float]:
    """``{link: factor}`` from one factor for every link, or from a ``{link: factor}`` mapping.

    Factors are finite and positive; a link name not in the URDF raises
    :class:`UnknownNameError` listing the links.  Factors equal to 1 are left out.
    """
    from . import urdf as _urdf

    links = [l.get("name") for l in _urdf.parse(path).findall("link")]
    items = {name: scale for name in links} if not isinstance(scale, Mapping) else dict(scale)
    out = {}
    for name, s in items.items():
        if name not in links:
            raise UnknownNameError(f"link of {path} (inertia_scale)", name, links)
        try:
            ok = math.isfinite(float(s)) and float(s) > 0
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise InputError(f"inertia_scale of link {name!r} must be a finite number > 0, got {s!r}")
        if float(s) != 1.0:
            out[name] = float(s)
    return out


def apply_limit_overrides(model: pin.Model, overrides: Mapping[str, Mapping[str, float]], path: object) -> None:
    """Replace the effort (N·m) and velocity (rad/s) limits of named joints in ``model``, in place.

    ``overrides = {"torso_pitch": {"effort": 36.0, "velocity": 2.09}}``; a
    joint may give one of the two.  Unknown joints or keys raise
    :class:`UnknownNameError`; a value must be finite and > 0.
    """
    names = [model.names[j] for j in range(1, model.njoints) if model.joints[j].nv == 1]
    for joint, limits in overrides.items():
        if joint not in names:
            raise UnknownNameError(f"joint of {path} (limit override)", joint, names)
        idx = model.joints[model.getJointId(joint)].idx_v
        for key, value in limits.items():
            if key not in ("effort", "velocity"):
                raise UnknownNameError(f"limit of joint {joint!r}", key, ("effort", "velocity"))
            if not (math.isfinite(float(value)) and float(value) > 0):
                raise InputError(f"{key} limit of joint {joint!r} must be a finite number > 0, got {value!r}")
            target = model.effortLimit if key == "effort" else model.velocityLimit
            target[idx] = float(value)


def build_model(path: str | os.PathLike, fixed_base: bool, inertia_scale: Mapping[str, float] | None = None) -> pin.Model:
    """``pinocchio.buildModelFromUrdf``; a failure names the path and the parser's message.

    The inertial data is checked first (:func:`robots.urdf.check_inertials`:
    a negative mass, an indefinite inertia tensor, a mass of 0 with a tensor,
    a joint that moves no inertia are refused with :class:`FileFormatError`
    naming the link and the value).  ``inertia_scale`` (``{link: factor}``,
    see :func:`inertia_scale_map`) multiplies those links' masses and
    rotational inertias (:func:`robots.urdf.scale_inertials`).  ``continuous``
    joints are read as unlimited revolute joints (one coordinate, as pybullet
    has them) rather than pinocchio's (cos, sin) pair.
    """
    from . import urdf as _urdf

    p = Path(path)
    root = _urdf.parse(p)  # missing file / XML errors with a clear message
    as_written = copy.deepcopy(root) if inertia_scale else root
    if inertia_scale:
        _urdf.scale_inertials(root, inertia_scale)
    continuous = [j for j in root.findall("joint") if j.get("type") == "continuous"]
    args = () if fixed_base else (pin.JointModelFreeFlyer(),)
    with _captured_stderr() as err:
        try:
            if continuous or inertia_scale:
                for j in continuous:
                    j.set("type", "revolute")
                    lim = j.find("limit")
                    if lim is None:
                        lim = ET.SubElement(j, "limit", effort="0", velocity="0")
                    lim.set("lower", repr(-_CONTINUOUS_LIMIT))
                    lim.set("upper", repr(_CONTINUOUS_LIMIT))
                model = pin.buildModelFromXML(ET.tostring(root, encoding="unicode"), *args)
            else:
                model = pin.buildModelFromUrdf(str(p), *args)
        except (ValueError, RuntimeError, OSError) as e:
            failure = e
        else:
            failure = None
    if failure is not None:
        detail = " ".join(line.strip() for line in err["text"].splitlines() if line.strip())
        raise FileFormatError(p, f"pinocchio cannot load it: {failure}" + (f" [parser: {detail}]" if detail else "")) from None
    _urdf.check_inertials(as_written, p, fixed_base)  # after the parser: its messages about the syntax come first
    return model
