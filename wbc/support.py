"""The support polygon of the active contacts, and the centre of mass kept inside it.

The support polygon is the convex hull of the contacts' ground projections
(x, y in the world): a :class:`~wbc.contacts.SurfaceContact` contributes the
four corners of its rectangle, a :class:`~wbc.contacts.PointContact` its
point.  For a robot standing still on flat ground with friction enough, the
centre of mass above that polygon is the static balance criterion; the force
stage of :mod:`wbc.contact_forces` is the exact, dynamic one (a motion with
no admissible forces is refused or moved whatever the polygon says).

:class:`SupportPolygonLimits` is a limit source (the controller's ``limits=``,
beside :class:`wbc.joint_limits.JointLimits`) that keeps the CoM's ground
projection ``c`` at least ``margin`` inside every edge ``i`` of the polygon
(inward unit normal ``n_i``, distance ``d_i = n_iᵀ(c − a_i)``), as a velocity
damper over the horizon ``h`` — the joint limits' form (docs/solvers.md):

    n_iᵀ (ċ + dt c̈) ≥ −(d_i − margin) / h,    c̈ = J_c q̈ + J̇_c q̇

so that the distance to an edge shrinks at most by the factor ``1 − dt/h``
per step and the edge is approached, not crossed.  The default horizon is
the linear inverted pendulum's time constant ``h = 1/ω = √(z/g)`` (``z`` the
CoM's height above the lowest active contact, ``g`` the gravity's norm), computed every
step: the constraint on the next step's velocity then reads
``n_iᵀ(c + ċ'/ω − a_i) ≥ margin``, the capture point ``ξ = c + ċ/ω`` kept
``margin`` inside — a CoM that can still stop above the polygon.  (A horizon
of ``10 dt``, the joints' damper, measured: the iCub asked to shift its weight
15 cm sideways brakes so hard at the edge that no contact force can supply
the deceleration, and the force stage refuses the step.)  One row ``G q̈ ≤ h`` per
edge: ``−dt n_iᵀ J_c q̈ ≤ (d_i − margin)/h + n_iᵀ ċ + dt n_iᵀ J̇_c q̇``.  A CoM
already outside (``d_i < margin``) is pulled back at the damper's rate.
Units: m, s.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from .contacts import Contact, PointContact, SurfaceContact
from .errors import ConfigError, InputError
from .problem import Limits
from .robot import RobotModel

__all__ = ["SupportPolygonLimits", "convex_hull", "polygon_margin", "support_points"]


def support_points(contacts: Sequence[Contact], robot: RobotModel, q: np.ndarray) -> np.ndarray:
    """(k, 2) ground projections (world x, y) of the active contacts: rectangle corners and points, m.

    A rectangle's corner ``p + R [±L/2, ±W/2, 0]ᵀ`` keeps its x, y: ``p_x + R₀₀ x + R₀₁ y``, ``p_y + R₁₀ x + R₁₁ y``
    (scalar arithmetic: four corners cost less than one small numpy product)."""
    return np.array(_ground(contacts, robot, q)[0], dtype=float).reshape(-1, 2)


def _ground(contacts: Sequence[Contact], robot: RobotModel, q: np.ndarray) -> tuple[list[tuple[float, float]], float]:
    """The active contacts' ground points (:func:`support_points`, as a list) and the lowest of their
    frames' world heights (m; inf when none is active), from one position query per contact."""
    pts: list[tuple[float, float]] = []
    zs: list[float] = []
    for c in contacts:
        if not c.active:
            continue
        px, py, pz = robot.frame_position(q, c.frame).tolist()
        zs.append(pz)
        if isinstance(c, SurfaceContact):
            (r00, r01, _), (r10, r11, _) = robot.frame_rotation(q, c.frame)[:2].tolist()
            X, Y = c.length / 2.0, c.width / 2.0
            for sx, sy in ((X, Y), (-X, Y), (-X, -Y), (X, -Y)):
                pts.append((px + r00 * sx + r01 * sy, py + r10 * sx + r11 * sy))
        elif isinstance(c, PointContact):
            pts.append((px, py))
        else:
            raise InputError(f"support polygon: contact {c.name!r} is neither a point nor a surface contact")
    return pts, (min(zs) if zs else math.inf)  # Python's min, as the vectorised form took it (NaN included)


def convex_hull(points: np.ndarray) -> np.ndarray:
    """Vertices of the convex hull of 2-D ``points`` (k, 2), counter-clockwise (Andrew's monotone chain);
    collinear points dropped.  Fewer than three distinct points give the points themselves (a segment or a point)."""
    pts = _hull(map(tuple, np.asarray(points, dtype=float).reshape(-1, 2).tolist()))
    return np.array(pts, dtype=float).reshape(-1, 2)


def _hull(points: Iterable[tuple[float, float]]) -> list[tuple[float, float]]:
    """:func:`convex_hull` of ``(x, y)`` tuples, as a list of tuples."""
    pts = sorted(set(points))
    if len(pts) < 3:
        return pts

    def cross(o, a, b) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[tuple] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list[tuple] = []
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return lower[:-1] + upper[:-1]


def _edges_of(hull: Sequence[Sequence[float]], c: tuple[float, float]
              ) -> tuple[list[tuple[float, float]], list[float], list[tuple[float, float, float, float]]]:
    """The edges of a ccw convex polygon (vertices ``a_i``) seen from the point ``c``: per edge ``i``, from
    ``a_i`` to ``a_{i+1}`` (cyclically), ``e = a_{i+1} − a_i``, its inward unit normal ``n_i = [−e_y, e_x] / |e|``,
    the distance ``d_i = n_iᵀ(c − a_i)`` and the segment ``(a_x, a_y, e_x, e_y)``: ``(normals, d, segments)``,
    lists.  :class:`InputError` for two coincident (or non-finite) vertices.  Scalar arithmetic, in the order
    of the vectorised form (``tests/test_support.py`` holds the two together, bit for bit, with numpy's SIMD
    ``einsum``: a numpy built without it sums ``accum += a·b``, which a compiler may fuse, 1 ulp apart)."""
    k = len(hull)
    cx, cy = c
    normals, d, segments = [], [], []
    for i in range(k):
        ax, ay = hull[i]
        bx, by = hull[i + 1 if i + 1 < k else 0]
        ex, ey = bx - ax, by - ay
        L = math.sqrt(ex * ex + ey * ey)
        if not L > 0:
            raise InputError(f"support polygon: vertices {i} and {(i + 1) % k} coincide (or are not finite); give "
                             "the hull of convex_hull")
        nx, ny = -ey / L, ex / L
        normals.append((nx, ny))
        d.append((cx - ax) * nx + (cy - ay) * ny)
        segments.append((ax, ay, ex, ey))
    return normals, d, segments


def polygon_margin(hull: np.ndarray, p: np.ndarray) -> float:
    """Signed distance (m) of ``p`` (x, y) to the boundary of the ccw convex polygon ``hull``: > 0 inside.

    Inside, the smallest ``n_iᵀ(p − a_i)`` over the edges (inward unit normals ``n_i``, start points ``a_i``);
    outside, minus the distance to the nearest edge segment.  Scalar arithmetic in the order of the
    vectorised form (:func:`_edges_of`), a few µs for a support polygon's handful of edges."""
    px, py = np.asarray(p, dtype=float)[:2].tolist()
    if not (math.isfinite(px) and math.isfinite(py)):
        raise InputError(f"support polygon: the point ({px}, {py}) is not finite")
    pts = np.asarray(hull, dtype=float).tolist()
    k = len(pts)
    if k < 3:
        raise InputError(f"support polygon: {k} distinct ground points span no area")
    _, sides, edges = _edges_of(pts, (px, py))
    if min(sides) >= 0:
        return float(min(sides))
    best = math.inf
    for ax, ay, ex, ey in edges:
        t = min(max(((px - ax) * ex + (py - ay) * ey) / (ex * ex + ey * ey), 0.0), 1.0)
        dx, dy = ax + t * ex - px, ay + t * ey - py
        best = min(best, math.sqrt(dx * dx + dy * dy))
    return -float(best)


@dataclass
class SupportPolygonLimits:
    """The CoM kept ``margin`` (m) inside the active contacts' support polygon (module docstring).

    ``contacts``: the controller's contacts (their ``active`` flags are read
    every step); ``dt`` (s) the control period (bound by the controller when
    None); ``horizon`` (s) the damper's, ``≥ dt``, default the pendulum's
    ``√(z/g)`` (the capture point; module docstring), never below ``dt``.
    Active contacts whose ground points span no area (one point, two, or
    collinear ones) give no rows: nothing keeps the CoM then.
    """

    contacts: Sequence[Contact]
    margin: float = 0.01
    dt: float | None = None
    horizon: float | None = None
    name: str = "support_polygon"
    _checked: bool = field(default=False, init=False, repr=False)

    def __post_init__(self) -> None:
        if not (isinstance(self.margin, (int, float, np.integer, np.floating)) and np.isfinite(self.margin)):
            raise InputError(f"support polygon: margin must be a finite number of metres, got {self.margin!r}")
        for key in ("dt", "horizon"):
            v = getattr(self, key)
            if v is not None and not (isinstance(v, (int, float, np.integer, np.floating)) and np.isfinite(v) and v > 0):
                raise InputError(f"support polygon: {key} must be a positive number of seconds, got {v!r}")
        self.contacts = tuple(self.contacts)
        for c in self.contacts:
            if not isinstance(c, Contact):
                raise InputError(f"support polygon: contacts must be wbc.contacts.Contact objects, got {type(c).__name__}")
        self._check_horizon(self.dt)

    def _check_horizon(self, dt: float | None) -> None:
        if dt is not None and self.horizon is not None and self.horizon < dt:
            raise InputError(f"support polygon: horizon {self.horizon} s must be ≥ the period dt {dt} s (the damper "
                             f"shrinks the distance by 1 − dt/h per step)")

    uses_dynamics = False

    def with_period(self, dt: float) -> "SupportPolygonLimits":
        return self if self.dt is not None else replace(self, dt=dt)

    def hull(self, robot: RobotModel, q: np.ndarray) -> np.ndarray:
        """The support polygon (ccw vertices, (k, 2), m) of the active contacts at ``q``."""
        return convex_hull(support_points(self.contacts, robot, q))

    def limits(self, robot: RobotModel, q: np.ndarray, qd: np.ndarray) -> Limits:
        dt = self.dt
        if dt is None:
            raise ConfigError("SupportPolygonLimits without a control period: give dt=..., or let the controller "
                              "bind its own (wbc.loop.run sets it from the plant)")
        self._check_horizon(dt)
        pts, zmin = _ground(self.contacts, robot, q)
        if type(self).hull is SupportPolygonLimits.hull:
            hull = _hull(pts)
        else:  # a subclass's own polygon
            hull = [(x, y) for x, y in np.asarray(self.hull(robot, q), dtype=float).reshape(-1, 2).tolist()]
        n = robot.nv
        if len(hull) < 3:  # no area to stay in (one foot's edge, a point, nothing): no rows
            return Limits.from_validated(n, None, None, None, None)
        com = robot.com_position(q)
        cx, cy, cz = com.tolist()
        nl, dl, _ = _edges_of(hull, (cx, cy))
        normals, d = np.array(nl), np.array(dl)
        J = robot.com_jacobian(q)[:2]
        horizon = self.horizon
        if horizon is None:  # the pendulum's time constant: the capture point
            # the pendulum's length above the ground: the lowest active contact (a palm on a table is higher)
            z = cz - zmin
            if hasattr(robot, "gravity"):
                gv = np.asarray(robot.gravity, dtype=float).ravel()
                g = math.sqrt(float(gv.dot(gv)))  # np.linalg.norm's arithmetic on a vector
            else:
                g = 9.81
            horizon = max(math.sqrt(max(z, 1e-3) / g), dt)  # never below the period (a CoM near the contacts)
        cd = J @ qd
        drift = robot.com_jdot_qd(q, qd)[:2]
        G = -dt * normals @ J
        h = (d - self.margin) / horizon + normals @ cd + dt * normals @ drift
        return Limits.from_validated(n, None, None, G, h)
