"""tasks.collision: the velocity damper on distances (every backend that takes limits, a closed loop that
stops at d_safe) and the soft repulsive task (bayes keeps away)."""

from __future__ import annotations

import numpy as np
import pytest

import robots
from robots.collision import CollisionScene, Sphere
from tasks import ExpertPDTask, PosturePrior
from tasks.collision import CollisionAvoidanceTask, CollisionLimits
from wbc.controller import WholeBodyController
from wbc.errors import ConfigError, InputError
from wbc.loop import Observer, run

Q0 = np.array([0.0, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0])


@pytest.fixture(scope="module")
def iiwa():
    return robots.load("kuka_iiwa")


@pytest.fixture(scope="module")
def crossing(iiwa):
    """The end effector asked to move 0.5 m along +y, through a sphere of radius 8 cm centred half-way: the
    scene (every link against the sphere), the start and the target."""
    p0 = iiwa.frame_position(Q0, "ee")
    scene = CollisionScene(iiwa, [Sphere(p0 + [0.0, 0.25, 0.0], 0.08)])
    return scene, p0 + [0.0, 0.5, 0.0]


@pytest.fixture(scope="module")
def near(iiwa):
    """A sphere 7 cm from the wrist and the flange at ``Q0`` (inside the default 10 cm zone of d_safe = 0)."""
    p0 = iiwa.frame_position(Q0, "ee")
    return CollisionScene(iiwa, [Sphere(p0 + [0.0, 0.2, 0.0], 0.08)])


class MinDistance(Observer):
    def __init__(self, scene):
        self.scene, self.min = scene, np.inf

    def state(self, k, t, q, qd):
        self.min = min(self.min, float(self.scene.distances(q, jacobians=False).distance.min()))


def closed_loop(iiwa, scene, target, solver, tasks_before=(), limits="robot", duration=1.5, dt=0.01):
    ee = ExpertPDTask(iiwa, "ee", target, kp=50.0, cov=1e-4 if solver != "bayes" else 1e-2)
    ctl = WholeBodyController(iiwa, PosturePrior(Q0, kp=5.0, cov=1.0), [*tasks_before, ee], solver, limits=limits)
    watch = MinDistance(scene)
    plant = robots.KinematicPlant(iiwa, dt=dt)
    rollout = run(ctl, plant, Q0, None, duration, mode="acceleration", observers=[watch])
    return rollout, watch.min, iiwa.frame_position(plant.q, "ee")


def test_one_step_on_the_active_row_shrinks_the_gap_by_the_damper_factor(iiwa, near):
    """With a row met as an equality and the position advanced with the new rate (semi-implicit Euler),
    ``d' − d_safe = (1 − dt/h)(d − d_safe)`` to first order in the step (module docstring).  At dt = 1e-4 s
    the gap changes by ~1e-4 m and the second-order remainder measured below 1e-6 m; tolerance 2e-6 m."""
    dt, h_ = 1e-4, 0.05
    lim = CollisionLimits(near, d_safe=0.0, activation=0.1, horizon=h_, dt=dt)
    rng = np.random.default_rng(2)
    q = Q0.copy()
    qd = 0.1 * rng.normal(size=7)
    G, h, active = lim.rows(iiwa, q, qd)
    d = near.distances(q).distance[active]
    assert len(active) == 2
    for k in range(len(active)):  # one row at a time: the least-norm q̈ that meets row k as an equality
        g = G[k]
        qdd = g * h[k] / (g @ g)
        qd1 = qd + dt * qdd
        d1 = near.distances(q + dt * qd1, jacobians=False).distance[active[k]]
        assert abs(d1 - d[k]) > 5e-5
        assert d1 == pytest.approx((1 - dt / h_) * d[k], abs=2e-6)


@pytest.mark.parametrize("solver", ["qp", "hqp", "bayes", "damped", "strict"])
def test_every_backend_that_takes_limits_meets_the_rows(iiwa, near, crossing, solver):
    """One step moving fast towards the sphere, the end-effector task pulling through it: the command meets
    every collision row (and without the rows it breaks one, so the check can fail)."""
    scene, target = near, crossing[1]
    lim = CollisionLimits(scene, d_safe=0.02, dt=0.01)
    q = Q0.copy()
    J = iiwa.frame_jacobian(q, "ee")[:3]
    qd = np.linalg.pinv(J) @ np.array([0.0, 1.5, 0.0])  # the end effector at 1.5 m/s towards the sphere
    G, h, _ = lim.rows(iiwa, q, qd)
    assert G.shape[0] >= 1

    def step(limits):
        ee = ExpertPDTask(iiwa, "ee", target, kp=50.0, cov=1e-4 if solver in ("qp", "bayes") else 0.0)
        ctl = WholeBodyController(iiwa, PosturePrior(Q0, kp=5.0, cov=1.0), [ee], solver, limits=limits, dt=0.01)
        return ctl.step(q, qd, 0.0).qdd

    free = step(None)
    assert (G @ free - h).max() > 1.0
    limited = step(["robot", lim])
    assert (G @ limited - h).max() <= 1e-6 * (1 + np.abs(h).max())


def test_the_qp_stops_the_arm_at_the_safety_distance(iiwa, crossing):
    """Closed loop, kinematic plant at 100 Hz: without the rows the arm passes through the sphere; with them
    the closest link stops at ``d_safe`` and slides round.  The closest distance measured 21.2 mm for d_safe =
    20 mm (0.4 mm under it at 200 Hz: the linearisation of ``d`` over a step, module docstring); tolerance 1 mm
    under ``d_safe``."""
    scene, target = crossing
    ok, through, _ = closed_loop(iiwa, scene, target, "qp", duration=1.0)
    assert ok.ok and through < -0.02
    rollout, closest, ee = closed_loop(iiwa, scene, target, "qp", limits=["robot", CollisionLimits(scene, d_safe=0.02)])
    assert rollout.ok
    assert closest >= 0.02 - 1e-3
    assert closest < 0.03  # it did go to the boundary: the rows, not the task, decided


def test_the_soft_task_keeps_the_arm_away_with_bayes(iiwa, crossing):
    """No limits on the distance: the repulsive task placed above the reach.  The closest distance measured
    8.4 cm (the zone is 10 cm); without the task the arm crosses the sphere."""
    scene, target = crossing
    _, through, _ = closed_loop(iiwa, scene, target, "bayes", duration=1.0)
    assert through < 0.0
    avoid = CollisionAvoidanceTask(scene, activation=0.1, std=1e-3)
    rollout, closest, _ = closed_loop(iiwa, scene, target, "bayes", tasks_before=[avoid])
    assert rollout.ok and closest > 0.05


def test_the_soft_task_has_one_row_per_pair_and_zero_rows_outside_the_zone(iiwa, near):
    scene = near
    task = CollisionAvoidanceTask(scene, activation=0.1, kp=100.0, kd=20.0, std=0.1)
    qd = np.full(7, 0.1)
    c = task.constraint(iiwa, Q0, qd, 0.0)
    d = scene.distances(Q0, qd)
    assert c.A.shape == (len(scene), 7)
    inside = d.distance < 0.1
    assert inside.any() and not inside.all()
    np.testing.assert_array_equal(c.A[~inside], 0.0)
    np.testing.assert_allclose(c.A[inside], d.jacobian[inside])
    np.testing.assert_allclose(c.b[inside], 100.0 * (0.1 - d.distance[inside]) - 20.0 * d.rate[inside])
    np.testing.assert_allclose(task.error(iiwa, Q0, qd, 0.0), np.maximum(0.0, 0.1 - d.distance))


def test_bad_input_gives_named_errors(iiwa, crossing):
    scene, _ = crossing
    with pytest.raises(InputError, match="d_safe"):
        CollisionLimits(scene, d_safe=-0.01)
    with pytest.raises(InputError, match="d_safe"):
        CollisionLimits(scene, d_safe=float("nan"))
    with pytest.raises(InputError, match="activation"):
        CollisionLimits(scene, d_safe=0.05, activation=0.05)
    with pytest.raises(InputError, match="horizon"):
        CollisionLimits(scene, horizon=0.01, dt=0.01)
    with pytest.raises(InputError, match="braking"):
        CollisionLimits(scene, braking=0.0)
    with pytest.raises(ConfigError, match="distances"):
        CollisionLimits(object())
    with pytest.raises(ConfigError, match="control period"):
        CollisionLimits(scene).limits(iiwa, Q0, np.zeros(7))
    other = robots.load("kuka_iiwa")
    with pytest.raises(InputError, match="built for robot"):
        CollisionLimits(scene, dt=0.01).limits(other, Q0, np.zeros(7))
    with pytest.raises(InputError, match="std"):
        CollisionAvoidanceTask(scene, std=0.0)
    with pytest.raises(InputError, match="kp"):
        CollisionAvoidanceTask(scene, kp=-1.0)
    with pytest.raises(InputError, match="no pairs"):
        CollisionAvoidanceTask(CollisionScene(iiwa))
