"""The support polygon: its hull against scipy's, margins by hand, and the CoM held inside it in closed loop."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import ConvexHull

import robots
from robots.presets import icub_standing_configuration
from tasks import CoMPDTask, PosturePrior
from wbc.contacts import PointContact, SurfaceContact
from wbc.controller import WholeBodyController
from wbc.errors import ConfigError, InputError
from wbc.loop import Observer, run
from wbc.support import SupportPolygonLimits, convex_hull, polygon_margin, support_points


@pytest.mark.parametrize("seed", range(5))
def test_hull_is_scipys(seed):
    pts = np.random.default_rng(seed).normal(size=(30, 2))
    hull = convex_hull(pts)
    ref = pts[ConvexHull(pts).vertices]
    assert {tuple(p) for p in hull} == {tuple(p) for p in ref}
    # counter-clockwise: positive area
    x, y = hull[:, 0], hull[:, 1]
    assert 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) > 0


def test_margin_of_a_unit_square():
    sq = convex_hull(np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5]]))
    assert polygon_margin(sq, (0.5, 0.5)) == pytest.approx(0.5)
    assert polygon_margin(sq, (0.9, 0.5)) == pytest.approx(0.1)
    assert polygon_margin(sq, (1.3, 0.5)) == pytest.approx(-0.3)
    assert polygon_margin(sq, (1.3, 1.4)) == pytest.approx(-0.5)
    with pytest.raises(InputError, match="no area"):
        polygon_margin(convex_hull(np.array([[0, 0], [1, 1]])), (0, 0))
    with pytest.raises(InputError, match="not finite"):
        polygon_margin(sq, (np.nan, 0.5))
    with pytest.raises(InputError, match="coincide"):
        polygon_margin(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [0.0, 1.0]]), (0.2, 0.2))


def test_support_points_of_soles_and_a_hand():
    robot = robots.load("icub", floating_base=True)
    q = icub_standing_configuration(robot)
    sole = SurfaceContact("l_sole", mu=1.0, length=0.2, width=0.1)
    hand = PointContact("l_hand", mu=0.5)
    pts = support_points([sole, hand], robot, q)
    assert pts.shape == (5, 2)
    p = robot.frame_position(q, "l_sole")[:2]
    np.testing.assert_allclose(np.sort(pts[:4, 0]), np.sort(p[0] + np.array([-0.1, -0.1, 0.1, 0.1])), atol=1e-9)
    np.testing.assert_allclose(pts[4], robot.frame_position(q, "l_hand")[:2])
    hand.active = False
    assert support_points([sole, hand], robot, q).shape == (4, 2)


def test_support_corners_of_a_turned_and_tilted_sole_are_the_rotated_rectangle():
    """Each corner is ``(p + R [±L/2, ±W/2, 0]ᵀ)`` projected on x, y, for a base yawed, pitched and rolled."""
    robot = robots.load("icub", floating_base=True)
    q = icub_standing_configuration(robot)
    from wbc import so3
    quat = so3.rotation_to_quaternion(so3.exp(np.array([0.2, -0.3, 0.9])))
    q[3:7] = quat
    sole = SurfaceContact("r_sole", mu=1.0, length=0.2, width=0.1)
    p, R = robot.frame_position(q, "r_sole"), robot.frame_rotation(q, "r_sole")
    ref = [(p + R @ np.array([sx * 0.1, sy * 0.05, 0.0]))[:2] for sx, sy in ((1, 1), (-1, 1), (-1, -1), (1, -1))]
    np.testing.assert_allclose(support_points([sole], robot, q), np.array(ref), rtol=0, atol=1e-15)


class CoMTrack(Observer):
    def __init__(self):
        self.com = []

    def state(self, k, t, q, qd):
        self.com.append(self.robot.com_position(q))


def test_the_com_is_held_inside_the_polygon_while_a_task_pulls_it_out():
    """A CoM task asks 15 cm sideways, far past the left sole's outer edge; with the support polygon's limit
    (margin 2 cm) the CoM approaches the edge and stops ≥ 2 cm inside (measured: 2.02 cm at the end, never less);
    without it, it goes past the edge (13 cm out at 1.18 s, where the force stage finds no support and the run
    stops on UnsupportedMotionError)."""
    robot = robots.load("icub", floating_base=True)
    q0 = icub_standing_configuration(robot)
    feet = [SurfaceContact(f, mu=1.0, length=0.16, width=0.072) for f in ("l_sole", "r_sole")]
    target = robot.com_position(q0) + [0.0, 0.15, 0.0]
    support = SupportPolygonLimits(feet, margin=0.02)
    edge = None
    for limits in (["robot", support], "robot"):
        ctl = WholeBodyController(robot, PosturePrior(q0, kp=10.0), [CoMPDTask(target, kp=20.0, cov=1e-3)], "bayes",
                                  contacts=feet, limits=limits)
        obs = CoMTrack()
        obs.robot = robot
        with robots.KinematicPlant(robot, dt=2e-3) as plant:
            out = run(ctl, plant, q0, None, 1.5, mode="acceleration", observers=[obs])
        hull = support.hull(robot, q0)
        margins = np.array([polygon_margin(hull, c) for c in obs.com])
        if edge is None:
            assert out.ok, out.reason
            assert margins.min() >= 0.02 - 1e-4, margins.min()
            assert margins[-1] < 0.021  # it went to the margin, not somewhere short of it
            edge = margins
        else:
            assert margins.min() < 0.015 or not out.ok  # without the limit the task takes it past the margin


def test_support_limits_need_a_period_and_a_finite_margin():
    with pytest.raises(InputError, match="margin"):
        SupportPolygonLimits([], margin=float("nan"))
    robot = robots.load("icub", floating_base=True)
    q = icub_standing_configuration(robot)
    with pytest.raises(ConfigError, match="period"):
        SupportPolygonLimits([]).limits(robot, q, np.zeros(robot.nv))
    lim = SupportPolygonLimits([], dt=1e-3).limits(robot, q, np.zeros(robot.nv))
    assert lim.empty


def test_support_limits_refuse_what_is_not_a_contact_and_a_horizon_below_the_period():
    """A frame name instead of a contact raised AttributeError at the first step; a horizon below dt makes the
    damper overshoot (the distance would change sign in one step: factor 1 − dt/h < 0)."""
    with pytest.raises(InputError, match="Contact"):
        SupportPolygonLimits(["l_sole"])
    with pytest.raises(InputError, match="horizon"):
        SupportPolygonLimits([], dt=1e-2, horizon=5e-3)
    robot = robots.load("icub", floating_base=True)
    q = icub_standing_configuration(robot)
    feet = [SurfaceContact(f, mu=1.0, length=0.16, width=0.072) for f in ("l_sole", "r_sole")]
    with pytest.raises(InputError, match="horizon"):
        SupportPolygonLimits(feet, horizon=5e-3).with_period(1e-2).limits(robot, q, np.zeros(robot.nv))


def _reference_limits(lim: SupportPolygonLimits, robot, q: np.ndarray, qd: np.ndarray):
    """The support polygon's rows as first written, vectorised (np.roll, norm, einsum): the reference the
    scalar form of ``SupportPolygonLimits.limits`` must match to the bit."""
    hull = convex_hull(support_points(lim.contacts, robot, q))
    if hull.shape[0] < 3:
        return None, None
    e = np.roll(hull, -1, axis=0) - hull
    L = np.linalg.norm(e, axis=1)
    normals = np.stack([-e[:, 1], e[:, 0]], axis=1) / L[:, None]
    com = robot.com_position(q)
    J = robot.com_jacobian(q)[:2]
    horizon = lim.horizon
    if horizon is None:
        z = com[2] - min(robot.frame_position(q, k.frame)[2] for k in lim.contacts if k.active)
        horizon = max(float(np.sqrt(max(z, 1e-3) / float(np.linalg.norm(robot.gravity)))), lim.dt)
    d = np.einsum("ij,ij->i", com[:2] - hull, normals)
    G = -lim.dt * normals @ J
    h = (d - lim.margin) / horizon + normals @ (J @ qd) + lim.dt * normals @ robot.com_jdot_qd(q, qd)[:2]
    return G, h


@pytest.mark.parametrize("seed", range(4))
def test_support_rows_are_the_vectorised_forms_to_the_bit(seed):
    """Random postures and velocities of the floating iCub (its base turned), soles and a palm point, each
    contact on or off, the pendulum's horizon or a fixed one: ``G`` and ``h`` byte for byte the reference's.
    The reference reads its own model: a robot's caches hold the CoM of pinocchio's ``centerOfMass`` once the
    drift's pass has run, which can differ in the last bit from ``jacobianCenterOfMass``'s, read first by both."""
    from wbc import so3

    robot = robots.load("icub", floating_base=True)
    twin = robots.load("icub", floating_base=True)
    rng = np.random.default_rng(seed)
    q0 = icub_standing_configuration(robot)
    lo, hi = robot.position_limits
    contacts = [SurfaceContact(f, mu=1.0, length=0.16, width=0.072) for f in ("l_sole", "r_sole")]
    contacts.append(PointContact("l_hand", mu=0.5))
    checked = 0
    for k in range(60):
        q = q0.copy()
        q[7:] = np.clip(q0[7:] + 0.2 * rng.standard_normal(robot.nv - 6), lo[6:], hi[6:])
        q[:3] += 0.1 * rng.standard_normal(3)
        q[3:7] = so3.rotation_to_quaternion(so3.exp(0.2 * rng.standard_normal(3)))
        qd = rng.standard_normal(robot.nv)
        for c in contacts:
            c.active = bool(rng.random() < 0.8)
        lim = SupportPolygonLimits(contacts, margin=float(rng.uniform(0.0, 0.03)), dt=1e-3,
                                   horizon=None if k % 3 else 0.05)
        out = lim.limits(robot, q, qd)
        G, h = _reference_limits(lim, twin, q, qd)
        if G is None:
            assert out.G is None and out.h is None
            continue
        assert out.G.tobytes() == G.tobytes() and out.h.tobytes() == h.tobytes()
        checked += 1
    assert checked > 30


def test_a_subclass_polygon_is_the_one_the_rows_keep():
    """``hull`` overridden (a user's own polygon): the rows are that polygon's edges, not the contacts'."""
    robot = robots.load("icub", floating_base=True)
    q = icub_standing_configuration(robot)
    feet = [SurfaceContact(f, mu=1.0, length=0.16, width=0.072) for f in ("l_sole", "r_sole")]
    c = robot.com_position(q)[:2]

    class Square(SupportPolygonLimits):
        def hull(self, robot, q):
            return np.array([[c[0] - 0.01, c[1] - 0.01], [c[0] + 0.01, c[1] - 0.01],
                             [c[0] + 0.01, c[1] + 0.01], [c[0] - 0.01, c[1] + 0.01]])

    own = Square(feet, margin=0.0, dt=1e-3, horizon=0.05).limits(robot, q, np.zeros(robot.nv))
    assert own.h.shape == (4,)
    np.testing.assert_allclose(own.h, 0.01 / 0.05, rtol=1e-9)  # the CoM 1 cm inside each edge, q̇ = 0
    feet_rows = SupportPolygonLimits(feet, margin=0.0, dt=1e-3, horizon=0.05).limits(robot, q, np.zeros(robot.nv))
    assert not np.allclose(feet_rows.h[:4], own.h)  # the feet's polygon is another one
