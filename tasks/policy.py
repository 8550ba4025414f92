"""What a task needs from a policy: the distribution of ``ẍ`` at time ``t`` and state ``y``.

A policy over ``d`` coordinates with state ``y = [x, ẋ]`` (2d,) gives

    ẍ ~ N(K y + k, Σ_u)                                               (Eq. 3)

through ``gains``, like :class:`wbc.promp.ProMPController` (``gains(t)``) and
:class:`wbc.promp.RobustController` (``gains(t, y)``: with robust tracking,
Eq. 10–12, the gains depend on the state), or, for a law that is not linear in
``y``, ``distribution(t, y) -> (μ_ẍ, Σ_ẍ)``.  The :class:`Policy` protocol
lists what a task reads; only ``gains`` or ``distribution`` is required, the
attributes have defaults (docs/promp.md, "Controllers as policies").
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol

import numpy as np

from wbc.errors import InputError, ShapeError
from wbc.validation import as_matrix, as_vector

__all__ = ["Law", "Policy", "check_policy_dims", "policy_dims", "policy_law"]

#: ``(t, y) -> (μ_ẍ, Σ_ẍ)``: what a task calls at every step.
Law = Callable[[float, np.ndarray], tuple[np.ndarray, np.ndarray]]


class Policy(Protocol):
    """A stochastic controller ``ẍ ~ N(K y + k, Σ_u)`` over ``d`` coordinates (Eq. 3).

    Attributes (read with these defaults when missing):

    * ``n_dims`` (None): ``d``; a task checks it against its coordinates.
    * ``state_dependent`` (False): ``gains`` takes the state, ``gains(t, y)``.
    * ``covariance_validated`` (False): every ``Σ_u`` it returns is symmetric
      PSD by construction; the task then builds its constraint without
      checking it again at every step.
    """

    n_dims: int
    state_dependent: bool
    covariance_validated: bool

    def gains(self, t: float, *y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(K, k, Σ_u)`` at time ``t`` (s), called ``gains(t)``, or ``gains(t, y)`` when
        ``state_dependent``: ``K`` (d, 2d) in 1/s² (positions) and 1/s (velocities), ``k`` (d,) and
        ``Σ_u`` (d, d) in acceleration units."""
        ...


def policy_dims(policy: Any) -> int | None:
    """``d`` of a policy if it says (``n_dims``)."""
    d = getattr(policy, "n_dims", None)
    return None if d is None else int(d)


def _checked_gains(gains: tuple[Any, Any, Any], y: np.ndarray, what: str) -> tuple[np.ndarray, np.ndarray, Any]:
    if not (isinstance(gains, tuple | list) and len(gains) == 3):
        raise InputError(f"{what}: gains must return (K, k, Sigma_u), got {type(gains).__name__}")
    d = y.shape[0] // 2
    K, k, S = gains
    return as_matrix(K, f"{what}: gain K", d, 2 * d), as_vector(k, f"{what}: gain k", d), S


def policy_law(policy: Any, what: str) -> Law:
    """The ``(t, y) -> (μ_ẍ, Σ_ẍ)`` of ``policy``, resolved once when a task is built.

    ``distribution(t, y)`` if the policy has it; else ``μ_ẍ = K y + k``,
    ``Σ_ẍ = Σ_u`` from ``gains(t, y)`` (``state_dependent``) or ``gains(t)``.
    The gains of a policy that does not vouch for them
    (``covariance_validated`` false) are checked at every call, so a wrong
    shape is named; the covariance is checked by the constraint it goes into.
    """
    dist = getattr(policy, "distribution", None)
    if dist is not None:
        def law(t: float, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            mean, cov = dist(t, y)
            return np.asarray(mean, dtype=float), np.asarray(cov, dtype=float)
        return law
    gains = getattr(policy, "gains", None)
    if gains is None:
        raise InputError(f"{what}: a policy needs gains(t) -> (K, k, Sigma_u) (gains(t, y) with state_dependent = "
                         f"True) or distribution(t, y) -> (mean, cov); {type(policy).__name__} has neither")
    state_dependent = bool(getattr(policy, "state_dependent", False))
    if getattr(policy, "covariance_validated", False):
        if state_dependent:
            def law(t: float, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
                K, k, Sigma_u = gains(t, y)
                return K @ y + k, Sigma_u
        else:
            def law(t: float, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
                K, k, Sigma_u = gains(t)
                return K @ y + k, Sigma_u
        return law

    def checked_law(t: float, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        K, k, Sigma_u = _checked_gains(gains(t, y) if state_dependent else gains(t), y, what)
        return K @ y + k, Sigma_u
    return checked_law


def check_policy_dims(policy: Any, dim: int, what: str) -> None:
    """:class:`ShapeError` if the policy says it has a number of dimensions other than ``dim``."""
    d = policy_dims(policy)
    if d is not None and d != dim:
        raise ShapeError(f"{what}: the policy has {d} dimensions but the task has {dim} coordinates")
