"""The robot interface that tasks and the controller see.

``wbc`` knows no robot: it only defines this protocol.  ``robots`` implements
it with pinocchio (``robots.load(name)``, ``robots.from_urdf(path, ...)``).

Conventions (SI units throughout):

* ``q`` has ``nq`` entries, ``qd``/``qdd`` have ``nv`` entries (``nq == nv``
  for a fixed base; a free base adds a quaternion).
* Frame Jacobians are ``(6, nv)``, linear rows first, expressed in a frame
  aligned with the world and centred at the frame's origin
  (pinocchio's ``LOCAL_WORLD_ALIGNED``), so that ``d/dt p = J[:3] qd``.
* ``frame_jdot_qd(q, qd, frame)`` is the drift ``J̇ q̇`` of the *classical*
  acceleration, so that ``p̈ = J[:3] q̈ + (J̇ q̇)[:3]`` with ``p`` the world
  position of the frame's origin (the constraint of Eq. 5, ẍ = J q̈ + J̇ q̇).
* ``nonlinear_effects(q, qd)`` is ``C(q, qd) qd + G(q)`` in N·m, so that
  the inverse dynamics is ``u = M(q) q̈ + nonlinear_effects(q, qd)``.

Optional methods, used when a robot has them (``robots.PinocchioRobot`` does):
``update(q, qd)`` runs the kinematic passes of a new state at once (the
controller calls it first in every step); ``frame_state(q, qd, frame)``
returns ``(frame_position, frame_jacobian, frame_jdot_qd)`` in one call;
``inverse_dynamics(q, qd, qdd)`` returns ``M q̈ + C q̇ + G`` in one pass.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class RobotModel(Protocol):
    """What tasks and the controller need from a robot."""

    name: str
    nq: int
    nv: int

    @property
    def frames(self) -> tuple[str, ...]:
        """Valid frame names."""

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Names of the ``nv`` actuated degrees of freedom, in order."""

    def frame_position(self, q: np.ndarray, frame: str) -> np.ndarray:
        """World position of ``frame``'s origin, (3,) in m."""

    def frame_rotation(self, q: np.ndarray, frame: str) -> np.ndarray:
        """World orientation of ``frame``, (3, 3)."""

    def frame_jacobian(self, q: np.ndarray, frame: str) -> np.ndarray:
        """(6, nv), linear rows first, world-aligned."""

    def frame_jdot_qd(self, q: np.ndarray, qd: np.ndarray, frame: str) -> np.ndarray:
        """(6,) classical acceleration drift ``J̇ q̇``, world-aligned."""

    def com_position(self, q: np.ndarray) -> np.ndarray:
        """Centre of mass, (3,) in m."""

    def com_jacobian(self, q: np.ndarray) -> np.ndarray:
        """(3, nv)."""

    def com_jdot_qd(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """(3,) drift of the centre-of-mass acceleration."""

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """M(q), (nv, nv) in kg·m²."""

    def nonlinear_effects(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """C(q, qd) qd + G(q), (nv,) in N·m."""

    @property
    def position_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper), each (nv,), rad or m; ±inf where unlimited."""

    @property
    def velocity_limits(self) -> np.ndarray:
        """(nv,) symmetric bound on |qd|, rad/s; inf where unlimited."""

    @property
    def torque_limits(self) -> np.ndarray:
        """(nv,) symmetric bound on |u|, N·m; inf where unlimited."""
