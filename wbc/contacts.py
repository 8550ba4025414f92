"""Contacts: where the robot touches the world, as a kinematic constraint and a set of admissible forces.

A contact at a frame ``c`` of the robot contributes two things to a control step:

* its **kinematic constraint**: the contact frame does not accelerate,
  ``J_c q̈ = −J̇_c q̇`` (``J_c`` the frame's world-aligned Jacobian rows, the
  drift of the classical acceleration; :mod:`wbc.robot`), a
  :class:`wbc.SoftConstraint` that is hard by default (``cov=None``) or soft
  with a covariance like any task (a contact that may slip or lift a little);
* its **force variables** ``f``, the force (and, for a surface, the moment)
  the world exerts on the robot at the frame's origin, in world-aligned
  coordinates, so that the generalized force is ``J_cᵀ f`` (the Jacobian's
  convention: ``LOCAL_WORLD_ALIGNED``), and the linear inequalities
  ``C f ≤ d`` that make ``f`` physically possible (unilateral, inside a
  linearised friction cone, centre of pressure inside the sole).

Two kinds:

:class:`PointContact` (``dim = 3``: a hand on a table, a quadruped's foot)
    ``f`` a force; the world's surface normal ``n`` (world frame, default
    ``+z``) and friction coefficient ``μ``.  Constraints: ``n·f ≥ f_min``;
    the Coulomb cone ``|f − (n·f) n| ≤ μ n·f`` replaced by the inscribed
    pyramid of ``facets`` faces, ``a_jᵀ f_t ≤ μ cos(π/k) n·f`` with
    ``a_j = cos θ_j t₁ + sin θ_j t₂``, ``θ_j = 2πj/k`` (a regular k-gon
    inscribed in the cone's circle: never a force the cone excludes; at
    ``k = 4`` the square ``|f_t1|, |f_t2| ≤ μ/√2 · f_n``).

:class:`SurfaceContact` (``dim = 6``: a foot sole, a rectangle)
    ``f = (F, τ)`` the wrench about the frame's origin, which is the
    rectangle's centre; the frame's ``z`` axis is the outward normal of the
    sole (pointing into the robot), its ``x`` axis along ``length``, its ``y``
    axis along ``width``.  In the frame's coordinates (``F_l = Rᵀ F``,
    ``τ_l = Rᵀ τ``), with half-sizes ``X = length/2``, ``Y = width/2`` and
    ``μ' = μ cos(π/4) = μ/√2`` (the 4-facet inscribed pyramid at each corner),
    the constraints are the contact wrench cone of a rectangle whose corners
    carry forces in those pyramids (Caron, Pham, Nakamura, "Stability of
    surface contacts for humanoid robots: closed-form formulae of the contact
    wrench cone for rectangular support areas", ICRA 2015):

    - ``F_lz ≥ f_min`` (unilateral; ``f_min ≥ 0``, N),
    - ``|F_lx| ≤ μ' F_lz``, ``|F_ly| ≤ μ' F_lz`` (friction),
    - ``|τ_lx| ≤ Y F_lz``, ``|τ_ly| ≤ X F_lz`` (the centre of pressure
      ``(−τ_ly, τ_lx)/F_lz`` inside the rectangle),
    - ``τ_min ≤ τ_lz ≤ τ_max`` (yaw friction) with
      ``τ_min = −μ'(X + Y) F_lz + |Y F_lx − μ' τ_lx| + |X F_ly − μ' τ_ly|``,
      ``τ_max = μ'(X + Y) F_lz − |Y F_lx + μ' τ_lx| − |X F_ly + μ' τ_ly|``
      (each absolute value expanded into its two signs: 8 rows).

    17 rows in all.  ``tests/test_contacts.py`` checks the cone against the
    corner forces it stands for: every sum of corner forces in their pyramids
    meets the rows, and every wrench meeting the rows is such a sum (an LP).

A contact can be switched on and off between steps (``contact.active``): an
inactive contact contributes neither its constraint nor forces.  Units: N,
N·m, m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from . import so3
from .constraints import SoftConstraint
from .errors import CovarianceError, InputError
from .robot import RobotModel
from .validation import as_matrix, as_vector

__all__ = ["Contact", "PointContact", "SurfaceContact", "friction_pyramid", "tangent_basis"]


def tangent_basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors ``t₁, t₂`` with ``(t₁, t₂, n)`` a right-handed orthonormal basis (``n`` unit)."""
    a = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    t1 = a - (a @ n) * n
    t1 /= np.linalg.norm(t1)
    return t1, so3.cross(n, t1)


def friction_pyramid(mu: float, facets: int) -> np.ndarray:
    """Rows ``P`` (facets + 1, 3) with ``P [f_t1, f_t2, f_n] ≤ 0`` the inscribed pyramid and ``f_n ≥ 0``.

    Face ``j``: ``cos θ_j f_t1 + sin θ_j f_t2 − μ cos(π/k) f_n ≤ 0``, ``θ_j = 2πj/k``; last row ``−f_n ≤ 0``.
    """
    k = int(facets)
    th = 2.0 * math.pi * np.arange(k) / k
    P = np.empty((k + 1, 3))
    P[:k, 0] = np.cos(th)
    P[:k, 1] = np.sin(th)
    P[:k, 2] = -mu * math.cos(math.pi / k)
    P[k] = (0.0, 0.0, -1.0)
    return P


def _positive(value: object, what: str, allow_zero: bool = False) -> float:
    ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool) and math.isfinite(value)
    if not ok or value < 0 or (value == 0 and not allow_zero):
        raise InputError(f"{what} must be a {'non-negative' if allow_zero else 'positive'} finite number, got {value!r}")
    return float(value)


@dataclass(eq=False)
class Contact:
    """What every contact has; build a :class:`PointContact` or a :class:`SurfaceContact`.

    ``frame``: the robot frame in contact; ``mu``: friction coefficient; ``cov``:
    None (hard, the default) or the covariance (dim, dim) of the kinematic
    constraint ``J_c q̈ ≈ −J̇_c q̇`` in (m/s², rad/s²)²; ``f_min`` (N) the least
    normal force; ``active``: whether it takes part in the next steps.
    """

    frame: str
    mu: float
    name: str = ""
    cov: ArrayLike | None = None
    f_min: float = 0.0
    active: bool = True
    dim: int = field(default=0, init=False)

    def __post_init__(self) -> None:
        if not isinstance(self.frame, str) or not self.frame:
            raise InputError(f"contact frame must be a frame name, got {self.frame!r}")
        self.name = self.name or self.frame
        self.mu = _positive(self.mu, f"contact {self.name!r}: mu")
        self.f_min = _positive(self.f_min, f"contact {self.name!r}: f_min (N)", allow_zero=True)
        if self.cov is not None:
            c = as_matrix(self.cov, f"contact {self.name!r}: cov", rows=self.dim, cols=self.dim)
            if not np.allclose(c, c.T, atol=1e-12 * (1 + abs(c).max())):
                raise CovarianceError(f"contact {self.name!r}: cov is not symmetric")
            if np.linalg.eigvalsh(0.5 * (c + c.T)).min() < -1e-12 * (1 + abs(c).max()):
                raise CovarianceError(f"contact {self.name!r}: cov is not positive semi-definite")
            self.cov = 0.5 * (c + c.T)
        self._zero_cov = np.zeros((self.dim, self.dim))
        self._checked_for: object = None

    # ------------------------------------------------------------------ kinematics
    def kinematics(self, robot: RobotModel, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(J_c (dim, nv), J̇_c q̇ (dim,), R (3, 3))`` at the state: the contact's rows, drift and orientation."""
        if self._checked_for is not robot:
            if self.frame not in robot.frames:
                from .errors import UnknownNameError

                raise UnknownNameError(f"frame of contact {self.name!r}", self.frame, robot.frames)
            self._checked_for = robot
        fs = getattr(robot, "frame_state", None)
        if fs is not None:
            _, J, a = fs(q, qd, self.frame)
        else:
            J, a = robot.frame_jacobian(q, self.frame), robot.frame_jdot_qd(q, qd, self.frame)
        R = robot.frame_rotation(q, self.frame)
        rows = slice(0, self.dim)
        return J[rows], a[rows], R

    def constraint(self, robot: RobotModel, q: np.ndarray, qd: np.ndarray, t: float = 0.0) -> SoftConstraint:
        """The kinematic constraint ``J_c q̈ ≈ −J̇_c q̇`` (hard unless ``cov`` was given)."""
        J, a, _ = self.kinematics(robot, q, qd)
        return self.constraint_from(J, a)

    def constraint_from(self, J: np.ndarray, drift: np.ndarray) -> SoftConstraint:
        """The kinematic constraint from the contact's rows ``J`` and drift ``J̇ q̇``."""
        return SoftConstraint.from_validated(J, -drift, self._zero_cov if self.cov is None else self.cov, self.name)

    # ------------------------------------------------------------------ forces
    def force_rows(self, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(C, d)``: the admissible forces ``C f ≤ d`` (world-aligned ``f``) with the frame at orientation ``R``."""
        raise NotImplementedError

    def normal_force(self, f: np.ndarray, R: np.ndarray) -> float:
        """The normal component of this contact's force ``f`` (N)."""
        raise NotImplementedError


@dataclass(eq=False)
class PointContact(Contact):
    """A point contact: a force at the frame's origin (module docstring).

    ``normal``: the world's surface normal, world frame (pointing from the
    surface into the robot; default ``+z``); ``facets``: faces of the
    friction pyramid (≥ 3, default 4).
    """

    normal: ArrayLike = (0.0, 0.0, 1.0)
    facets: int = 4

    def __post_init__(self) -> None:
        self.dim = 3
        if not (isinstance(self.facets, (int, np.integer)) and not isinstance(self.facets, bool) and self.facets >= 3):
            raise InputError(f"contact {self.name or self.frame!r}: facets must be an integer ≥ 3, got {self.facets!r}")
        n = as_vector(self.normal, f"contact {self.name or self.frame!r}: normal", 3)
        norm = float(np.linalg.norm(n))
        if not norm > 0:
            raise InputError(f"contact {self.name or self.frame!r}: normal must be a nonzero vector, got {self.normal!r}")
        self.normal = n / norm
        super().__post_init__()
        t1, t2 = tangent_basis(self.normal)
        B = np.vstack([t1, t2, self.normal])  # world -> (t1, t2, n)
        P = friction_pyramid(self.mu, self.facets)
        self._C = P @ B
        self._d = np.zeros(P.shape[0])
        self._d[-1] = -self.f_min

    def force_rows(self, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self._C, self._d

    def normal_force(self, f: np.ndarray, R: np.ndarray) -> float:
        return float(self.normal @ f)


@dataclass(eq=False)
class SurfaceContact(Contact):
    """A rectangular surface contact (a sole): a wrench about the frame's origin, the rectangle's centre.

    ``length`` (along the frame's x) and ``width`` (along y), m; the frame's z
    axis is the sole's normal into the robot (module docstring).
    """

    length: float = 0.0
    width: float = 0.0

    def __post_init__(self) -> None:
        self.dim = 6
        who = f"contact {self.name or self.frame!r}"
        X = _positive(self.length, f"{who}: length (m)") / 2.0
        Y = _positive(self.width, f"{who}: width (m)") / 2.0
        super().__post_init__()
        m = self.mu * math.cos(math.pi / 4.0)
        rows = [
            [0, 0, -1, 0, 0, 0],        # F_z ≥ f_min
            [1, 0, -m, 0, 0, 0], [-1, 0, -m, 0, 0, 0],   # |F_x| ≤ μ' F_z
            [0, 1, -m, 0, 0, 0], [0, -1, -m, 0, 0, 0],   # |F_y| ≤ μ' F_z
            [0, 0, -Y, 1, 0, 0], [0, 0, -Y, -1, 0, 0],   # |τ_x| ≤ Y F_z
            [0, 0, -X, 0, 1, 0], [0, 0, -X, 0, -1, 0],   # |τ_y| ≤ X F_z
        ]
        for s1 in (1.0, -1.0):
            for s2 in (1.0, -1.0):
                # τ_z ≥ −μ'(X+Y) F_z + s1 (Y F_x − μ' τ_x) + s2 (X F_y − μ' τ_y)
                rows.append([s1 * Y, s2 * X, -m * (X + Y), -s1 * m, -s2 * m, -1.0])
                # τ_z ≤ μ'(X+Y) F_z − s1 (Y F_x + μ' τ_x) − s2 (X F_y + μ' τ_y)
                rows.append([s1 * Y, s2 * X, -m * (X + Y), s1 * m, s2 * m, 1.0])
        self._Cl = np.array(rows, dtype=float)
        self._d = np.zeros(len(rows))
        self._d[0] = -self.f_min
        self._R_key: bytes | None = None
        self._C = self._Cl

    def force_rows(self, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        key = R.tobytes()
        if key != self._R_key:  # C_l · blockdiag(Rᵀ, Rᵀ): the local wrench of the world one
            Cl = self._Cl
            self._C = np.hstack([Cl[:, :3] @ R.T, Cl[:, 3:] @ R.T])
            self._R_key = key
        return self._C, self._d

    def normal_force(self, f: np.ndarray, R: np.ndarray) -> float:
        return float(R[:, 2] @ f[:3])
