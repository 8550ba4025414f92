"""robots.collision: the scene's distances against pybullet's, its distance Jacobian by finite differences,
its pairs, and its errors."""

from __future__ import annotations

import numpy as np
import pybullet as pb
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import robots
from robots.collision import Box, Capsule, CollisionScene, Sphere
from robots.geometry import BulletWorld
from wbc.errors import InputError, NonFiniteError, UnknownNameError

#: pybullet keeps a collision margin around convex hulls: its distances came out 0.26–1.00 mm below coal's on the
#: iiwa (measured, 420 pairs), so 2 mm; witness points measured within 1.4 mm, normals within 0.12°.
TOL = 2e-3
BALL = Sphere((0.45, 0.1, 0.65), 0.1)
BOX = Box((0.3, -0.35, 0.5), (0.08, 0.05, 0.2))


@pytest.fixture(scope="module")
def iiwa():
    return robots.load("kuka_iiwa")


@pytest.fixture(scope="module")
def scene(iiwa):
    return CollisionScene(iiwa, {"ball": BALL, "box": BOX})


def bullet_closest(world: BulletWorld, link: str, obstacle: int) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """pybullet's closest points between one link and an obstacle: (d, p_link, p_obstacle, normal link → obstacle)."""
    index = {name: j for j, name in world.link_names.items()}[link]
    pts = pb.getClosestPoints(world.body, obstacle, 5.0, linkIndexA=index, physicsClientId=world.client)
    p = min(pts, key=lambda p: p[8])
    return float(p[8]), np.array(p[5]), np.array(p[6]), -np.array(p[7])  # p[7] is the normal on B, B → A


def test_distances_points_and_normals_match_pybullet_on_random_configurations(iiwa, scene):
    """Sphere and box against every link on random configurations, within pybullet's margin; witness points
    and normals where the pair is separated by more than 1 cm (a face against a face has no unique witness
    points, so the box's are compared through the distance only)."""
    rng = np.random.default_rng(3)
    with BulletWorld(iiwa) as world:
        ids = {"ball": world.add_sphere(BALL.center, BALL.radius),
               "box": world.add_box(BOX.center, BOX.half_extents)}
        compared = separated = 0
        for _ in range(6):
            q = iiwa.random_configuration(rng)
            world.set_state(q, np.zeros(7))
            d = scene.distances(q)
            for k, (link, obs) in enumerate(d.pairs):
                db, pa, pb_, n = bullet_closest(world, link, ids[obs])
                assert d.distance[k] == pytest.approx(db, abs=TOL), (link, obs, q)
                compared += 1
                if obs == "ball" and d.distance[k] > 0.01:
                    separated += 1
                    assert np.linalg.norm(d.point_a[k] - pa) < 3 * TOL, (link, q)
                    assert np.linalg.norm(d.point_b[k] - pb_) < 3 * TOL, (link, q)
                    assert d.normal[k] @ n > 0.999, (link, q)
                # the witness points and the normal agree with the distance in the scene's own convention
                np.testing.assert_allclose(d.point_b[k] - d.point_a[k], d.distance[k] * d.normal[k], atol=1e-7)
    assert compared == 6 * 14 and separated > 20


def test_a_penetrating_pair_has_a_negative_distance_like_pybullets(iiwa):
    q = np.array([0.0, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0])
    ee = iiwa.frame_position(q, "ee")
    ball = Sphere(ee + [0.0, 0.0, 0.05], 0.06)  # swallows the flange
    scene = CollisionScene(iiwa, [ball], links=["lbr_iiwa_link_7"])
    d = scene.distances(q).distance[0]
    with BulletWorld(iiwa) as world:
        world.set_state(q, np.zeros(7))
        s = world.add_sphere(ball.center, ball.radius)
        db = bullet_closest(world, "lbr_iiwa_link_7", s)[0]
    assert d < -0.01 and d == pytest.approx(db, abs=TOL)


def _fd_check(iiwa, scene, eps: float, atol: float, seed: int) -> int:
    rng = np.random.default_rng(seed)
    checked = 0
    for _ in range(4):
        q = iiwa.random_configuration(rng)
        d = scene.distances(q)
        fd = np.empty_like(d.jacobian)
        for i in range(iiwa.nv):
            e = np.zeros(iiwa.nv)
            e[i] = eps
            fd[:, i] = (scene.distances(q + e, jacobians=False).distance
                        - scene.distances(q - e, jacobians=False).distance) / (2 * eps)
        ok = d.distance > 1e-3  # the gradient of a separated pair (EPA's penetration depth is not this smooth)
        np.testing.assert_allclose(d.jacobian[ok], fd[ok], atol=atol, err_msg=str(q))
        checked += int(ok.sum())
    return checked


def test_the_distance_jacobian_against_obstacles_is_the_gradient_by_finite_differences(iiwa):
    """Central differences, step 1e-6 rad: mismatch measured ≤ 2e-8 with GJK's tolerance at 1e-9 m, tolerance
    1e-6 (at coal's default GJK tolerance, 1e-6 m, one pair in 30 was off by 0.08: the scene's setting fixed it)."""
    scene = CollisionScene(iiwa, {"ball": BALL, "box": BOX, "rod": Capsule((0.0, 0.5, 0.2), (0.4, 0.5, 0.9), 0.04)})
    assert _fd_check(iiwa, scene, 1e-6, 1e-6, seed=7) > 40


def test_the_self_collision_jacobian_is_the_gradient_by_finite_differences(iiwa):
    """Hull against hull: GJK's answers scatter by ~1e-9 m between nearby configurations (flat faces), so the
    step is 1e-4 rad; mismatch measured ≤ 2.3e-5, tolerance 1e-4."""
    scene = CollisionScene(iiwa, self_collision=True)
    assert _fd_check(iiwa, scene, 1e-4, 1e-4, seed=8) > 40


def test_the_rate_is_the_jacobian_times_the_velocity_and_the_time_derivative_of_the_distance(iiwa, scene):
    rng = np.random.default_rng(11)
    q = iiwa.random_configuration(rng)
    qd = rng.normal(size=iiwa.nv)
    d = scene.distances(q, qd)
    h = 1e-6
    ddot = (scene.distances(q + h * qd, jacobians=False).distance
            - scene.distances(q - h * qd, jacobians=False).distance) / (2 * h)
    ok = d.distance > 1e-3
    np.testing.assert_allclose(d.rate[ok], ddot[ok], atol=1e-6)
    np.testing.assert_allclose(d.rate, d.jacobian @ qd)


def test_default_pairs_are_every_link_against_every_obstacle(iiwa, scene):
    # link_0 is fixed to the world like the obstacles: no pair
    links = [f"lbr_iiwa_link_{i}" for i in range(1, 8)]
    assert set(scene.pairs) == {(a, o) for a in links for o in ("ball", "box")}
    assert scene.links == ("lbr_iiwa_link_0", *links)


def test_self_collision_leaves_out_adjacent_links_and_exclude_removes_pairs(iiwa):
    s = CollisionScene(iiwa, self_collision=True)
    for i in range(7):
        assert (f"lbr_iiwa_link_{i}", f"lbr_iiwa_link_{i + 1}") not in s.pairs
    assert ("lbr_iiwa_link_1", "lbr_iiwa_link_3") in s.pairs
    assert len(s) == 8 * 7 // 2 - 7
    fewer = CollisionScene(iiwa, self_collision=True, exclude=[("lbr_iiwa_link_3", "lbr_iiwa_link_1")])
    assert ("lbr_iiwa_link_1", "lbr_iiwa_link_3") not in fewer.pairs and len(fewer) == len(s) - 1
    with_adjacent = CollisionScene(iiwa, self_collision=True, exclude_adjacent=False)
    assert len(with_adjacent) == 8 * 7 // 2


def test_pairs_in_contact_at_a_posture_are_reported_and_can_be_removed(iiwa):
    s = CollisionScene(iiwa, self_collision=True)
    q = np.zeros(7)
    q[5] = 2.0  # the wrist folded: the flange's hull against link 5's
    d = s.distances(q, jacobians=False)
    touching = s.in_contact(q, margin=0.01)
    assert touching == [p for p, dk in zip(d.pairs, d.distance) if dk < 0.01] and touching
    assert touching == [("lbr_iiwa_link_5", "lbr_iiwa_link_7")]
    # at the home posture (the default) the two hulls are 3 cm apart
    assert s.in_contact() == [] and s.in_contact(margin=0.05) == touching
    cleaned = s.without(touching)
    assert not cleaned.in_contact(q, margin=0.01)
    assert len(cleaned) == len(s) - len(touching)


def test_explicit_pairs_and_several_obstacles_by_name(iiwa):
    s = CollisionScene(iiwa, {"ball": BALL, "box": BOX}, pairs=[("lbr_iiwa_link_7", "ball"),
                                                                  ("lbr_iiwa_link_2", "lbr_iiwa_link_6")])
    assert s.pairs == (("lbr_iiwa_link_7", "ball"), ("lbr_iiwa_link_2", "lbr_iiwa_link_6"))
    (pair, d) = s.distances(np.zeros(7), jacobians=False).closest()
    assert pair in s.pairs and np.isfinite(d)


def test_a_rotated_box_and_a_capsule_are_placed_as_stated(iiwa):
    """One link (the flange) against shapes whose distance to a point is known in closed form."""
    q = np.zeros(7)  # the arm straight up
    with BulletWorld(iiwa) as world:
        world.set_state(q, np.zeros(7))
        R = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # 90° about z: x extent along y
        box = Box((0.0, 0.6, 1.2), (0.3, 0.05, 0.05), rotation=R)
        cap = Capsule((0.5, -0.2, 1.2), (0.5, 0.2, 1.2), 0.05)
        s = CollisionScene(iiwa, {"box": box, "cap": cap}, links=["lbr_iiwa_link_7"])
        d = dict(zip((p[1] for p in s.pairs), s.distances(q, jacobians=False).distance))
        quat = (0.0, 0.0, np.sin(np.pi / 4), np.cos(np.pi / 4))
        b = world.add_box(box.center, box.half_extents, orientation=quat)
        assert d["box"] == pytest.approx(bullet_closest(world, "lbr_iiwa_link_7", b)[0], abs=TOL)
    # the capsule's axis is 0.5 m from the arm's vertical axis: the flange (radius < 0.1 m) is 0.35–0.45 m away
    assert 0.35 < d["cap"] < 0.45


def test_bad_input_gives_named_errors(iiwa):
    with pytest.raises(UnknownNameError, match="lbr_iiwa_link_9"):
        CollisionScene(iiwa, [BALL], pairs=[("lbr_iiwa_link_9", "obstacle_0")])
    with pytest.raises(UnknownNameError, match="hand"):
        CollisionScene(iiwa, [BALL], links=["hand"])
    with pytest.raises(UnknownNameError, match="sphere"):
        CollisionScene(iiwa, {"ball": BALL}, exclude=[("lbr_iiwa_link_7", "sphere")])
    with pytest.raises(NonFiniteError, match="Sphere center"):
        Sphere((0.5, np.nan, 0.5), 0.1)
    with pytest.raises(InputError, match="Sphere radius"):
        Sphere((0.5, 0.0, 0.5), -0.1)
    with pytest.raises(InputError, match="Sphere radius"):
        Sphere((0.5, 0.0, 0.5), float("nan"))
    with pytest.raises(InputError, match="half_extents"):
        Box((0.5, 0.0, 0.5), (0.1, 0.0, 0.1))
    with pytest.raises(InputError, match="rotation"):
        Box((0.5, 0.0, 0.5), (0.1, 0.1, 0.1), rotation=2 * np.eye(3))
    with pytest.raises(InputError, match="coincide"):
        Capsule((0.5, 0.0, 0.5), (0.5, 0.0, 0.5), 0.1)
    with pytest.raises(InputError, match="Sphere, Box or Capsule"):
        CollisionScene(iiwa, [(0.5, 0.0, 0.5)])
    with pytest.raises(InputError, match="itself"):
        CollisionScene(iiwa, pairs=[("lbr_iiwa_link_3", "lbr_iiwa_link_3")])
    with pytest.raises(InputError, match="same joint"):
        CollisionScene(iiwa, [BALL], pairs=[("lbr_iiwa_link_0", "obstacle_0")])
    with pytest.raises(InputError, match="margin"):
        CollisionScene(iiwa).in_contact(margin=-1.0)
    s = CollisionScene(iiwa, [BALL])
    with pytest.raises(NonFiniteError):
        s.distances(np.full(7, np.nan))


def test_a_pair_named_the_other_way_round_swaps_the_witness_points_and_flips_the_normal(iiwa):
    """The scene answers in the order the pair was named (``a`` first, the normal from ``a`` to ``b``)."""
    forward = CollisionScene(iiwa, {"ball": BALL},
                             pairs=[("lbr_iiwa_link_7", "ball"), ("lbr_iiwa_link_2", "lbr_iiwa_link_6")])
    backward = CollisionScene(iiwa, {"ball": BALL},
                              pairs=[("ball", "lbr_iiwa_link_7"), ("lbr_iiwa_link_6", "lbr_iiwa_link_2")])
    q = iiwa.random_configuration(np.random.default_rng(5))
    f, b = forward.distances(q), backward.distances(q)
    np.testing.assert_allclose(b.distance, f.distance, atol=1e-9)
    np.testing.assert_allclose(b.point_a, f.point_b, atol=1e-9)
    np.testing.assert_allclose(b.point_b, f.point_a, atol=1e-9)
    np.testing.assert_allclose(b.normal, -f.normal, atol=1e-9)
    np.testing.assert_allclose(b.jacobian, f.jacobian, atol=1e-9)  # the distance is symmetric, so is its gradient


@settings(max_examples=25, deadline=None)
@given(center=st.tuples(*(st.floats(-0.8, 0.8),) * 2, st.floats(0.0, 1.4)),
       r1=st.floats(0.01, 0.2), r2=st.floats(0.01, 0.2))
def test_growing_a_sphere_moves_every_separated_distance_by_the_radius(iiwa, center, r1, r2):
    """``d(link, sphere(c, r)) = dist(link, c) − r`` for a separated pair: the same centre with two radii."""
    q = np.array([0.3, 0.5, -0.2, -1.0, 0.4, 0.9, 0.0])
    d1 = CollisionScene(iiwa, [Sphere(center, r1)]).distances(q, jacobians=False).distance
    d2 = CollisionScene(iiwa, [Sphere(center, r2)]).distances(q, jacobians=False).distance
    ok = (d1 > 1e-3) & (d2 > 1e-3)
    np.testing.assert_allclose(d1[ok] - d2[ok], r2 - r1, atol=1e-7)
