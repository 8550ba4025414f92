"""Several limit sources as one: the joints' limits and, beside them, a support polygon (or any other source).

``WholeBodyController(..., limits=[JointLimits(), SupportPolygonLimits(contacts)])`` wraps the list in a
:class:`LimitSet`: every step each source gives its :class:`wbc.problem.Limits` on ``q̈``, and the set is their
intersection — bounds ``max lb``, ``min ub``; inequality rows stacked.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from .errors import ConfigError
from .problem import Limits
from .robot import RobotModel

__all__ = ["LimitSet", "intersect"]


def intersect(n: int, parts: Sequence[Limits]) -> Limits:
    """The intersection of limits on the same ``n`` joints (bounds tightened, rows stacked)."""
    lb = ub = None
    Gs, hs = [], []
    for p in parts:
        if p.lb is not None:
            lb = p.lb if lb is None else np.maximum(lb, p.lb)
        if p.ub is not None:
            ub = p.ub if ub is None else np.minimum(ub, p.ub)
        if p.G is not None and p.G.shape[0]:
            Gs.append(p.G)
            hs.append(p.h)
    G = np.concatenate(Gs) if Gs else None
    h = np.concatenate(hs) if hs else None
    return Limits.from_validated(n, lb, ub, G, h)


class LimitSet:
    """A list of limit sources (each with ``limits(robot, q, qd)``) as one source."""

    def __init__(self, sources: Sequence[Any]):
        self.sources = tuple(sources)
        for i, s in enumerate(self.sources):
            if not callable(getattr(s, "limits", None)):
                raise ConfigError(f"limits[{i}] must have a limits(robot, q, qd) method, got {type(s).__name__}")

    @property
    def uses_dynamics(self) -> bool:
        return any(bool(getattr(s, "uses_dynamics", False)) for s in self.sources)

    def with_period(self, dt: float) -> "LimitSet":
        return LimitSet([s.with_period(dt) if hasattr(s, "with_period") else s for s in self.sources])

    def map(self, fn) -> "LimitSet":
        """A set with ``fn(source)`` in place of every source."""
        return LimitSet([fn(s) for s in self.sources])

    def limits(self, robot: RobotModel, q: np.ndarray, qd: np.ndarray) -> Limits:
        return intersect(robot.nv, [s.limits(robot, q, qd) for s in self.sources])

    def __repr__(self) -> str:
        return f"LimitSet({list(self.sources)!r})"


def without_torque_rows(source: Any) -> Any:
    """``source`` with its torque rows off, when it is a :class:`wbc.joint_limits.JointLimits` with them (or a
    :class:`LimitSet` holding one, at any depth)."""
    from .joint_limits import JointLimits

    if isinstance(source, LimitSet):
        return source.map(without_torque_rows)
    if isinstance(source, JointLimits) and source.torque:
        return replace(source, torque=False)
    return source


def has_torque_rows(source: Any) -> bool:
    """Whether ``source`` is a :class:`wbc.joint_limits.JointLimits` with torque rows, or a :class:`LimitSet` holding
    one at any depth."""
    from .joint_limits import JointLimits

    if isinstance(source, LimitSet):
        return any(has_torque_rows(s) for s in source.sources)
    return isinstance(source, JointLimits) and bool(source.torque)
