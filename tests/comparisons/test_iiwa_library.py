"""The library-adaptation demonstrations (issue 13): variance that emerges from drawn task parameters, an
obstacle placed from the task, demonstrations the iiwa can perform."""

import numpy as np
import pytest

import robots
from comparisons.demos import iiwa_library as scen
from wbc.errors import InputError

OBJS = ("bottle", "peg", "button")


@pytest.fixture(scope="module")
def robot():
    return robots.load("kuka_iiwa")


@pytest.fixture(scope="module")
def library(robot):
    """The experiment's library demonstrations: demonstration seed 7, 10 per primitive, drawn in its order."""
    rng = np.random.default_rng(7)
    return {obj: scen.library_demos(robot, obj, 10, rng) for obj in OBJS}


@pytest.fixture(scope="module")
def avoidance(robot):
    return scen.avoidance_demos(robot, 4, np.random.default_rng(11))


def _at(demos, where: str) -> np.ndarray:
    """The end effector of every demonstration at its first sample, its mid-phase sample or its last."""
    idx = {"start": lambda n: 0, "mid": lambda n: (n - 1) // 2, "end": lambda n: n - 1}[where]
    return np.array([x[idx(len(x))] for x in demos.channels["ee"]])


def _jac(robot, q) -> np.ndarray:
    return robot.frame_jacobian(q, "ee")[:3]


# ------------------------------------------------------------------ variance that emerges
def test_the_end_effector_variance_follows_from_the_draws_as_predicted(robot, library):
    """Predicted from the parameter draws before computing (10 demonstrations: the bands are the 99.8 %
    range of a 10-sample variance ratio, χ²₉/9 ∈ [0.16, 2.9]):

    * start: only the start posture and the drift, ``J (START_STD² + DRIFT_STD²) Jᵀ + NOISE_EE² I`` at
      ``HOME_Q`` (small: well under 1 cm² per axis);
    * end, x and y: the goal square, ``AREA² / 12`` (52 cm²) each, the drift adding under 1 %;
    * end, z: the goals share their object's height, so only the drift and the noise,
      ``mean_i |J_z(q_i)|² DRIFT_STD² + NOISE_EE²`` at the final postures;
    * mid-phase z: the via posture's σ per joint moves it, far above both ends' z variance.
    """
    J0 = _jac(robot, scen.HOME_Q)
    start_pred = (scen.START_STD ** 2 + scen.DRIFT_STD ** 2) * J0 @ J0.T + scen.NOISE_EE ** 2 * np.eye(3)
    for obj in OBJS:
        d = library[obj]
        start, mid, end = (_at(d, w) for w in ("start", "mid", "end"))
        r = np.trace(np.cov(start.T)) / np.trace(start_pred)
        assert 0.16 < r < 2.9, (obj, r)
        assert np.max(np.diag(start_pred)) < 1e-4  # under 1 cm² per axis
        for axis in (0, 1):
            r = end[:, axis].var(ddof=1) / (scen.AREA ** 2 / 12)
            assert 0.16 < r < 2.9, (obj, axis, r)
        jz = np.mean([_jac(robot, q[-1])[2] @ _jac(robot, q[-1])[2] for q in d.channels["q"]])
        z_pred = jz * scen.DRIFT_STD ** 2 + scen.NOISE_EE ** 2
        r = end[:, 2].var(ddof=1) / z_pred
        assert 0.16 < r < 2.9, (obj, r)
        assert mid[:, 2].var(ddof=1) > 10 * max(end[:, 2].var(ddof=1), start[:, 2].var(ddof=1)), obj


def test_the_variance_over_time_is_no_schedule_it_moves_with_the_draws(robot, library, monkeypatch):
    """Over the phase the per-time variance spans orders of magnitude (it is not constant), and the middle's
    comes from the via draw: with ``VIA_STD = 0`` (same seed) the mid-phase z variance collapses."""
    d = library["peg"]
    grid = np.linspace(0, 1, 51)
    X = np.array([[np.interp(grid, t / t[-1], x[:, k]) for k in range(3)] for t, x in zip(d.times, d.channels["ee"])])
    tr = X.var(axis=0, ddof=1).sum(axis=0)
    assert tr.max() > 100 * tr.min()
    assert tr.argmin() <= 2  # smallest at the shared start
    monkeypatch.setattr(scen, "VIA_STD", 0.0)
    rng = np.random.default_rng(7)
    for obj in ("bottle",):  # the first primitive of the experiment's order: the same draws up to the via's
        flat = scen.library_demos(robot, obj, 10, rng)
    assert _at(flat, "mid")[:, 2].var(ddof=1) < 0.3 * _at(library["bottle"], "mid")[:, 2].var(ddof=1)


def test_the_drift_is_stationary():
    """Monte Carlo over 4000 draws: the same variance DRIFT_STD² at any time (within 7 %, 4.5 σ of the
    estimate's ±1.6 % over independent draws), and zero mean."""
    rng = np.random.default_rng(0)
    ds = [scen.drift(rng, 1) for _ in range(4000)]
    for t in (0.0, 0.7, 2.0, 5.0):
        v = np.array([d(t)[0] for d in ds])
        assert abs(v.var() / scen.DRIFT_STD ** 2 - 1) < 0.07, t
        assert abs(v.mean()) < 4 * scen.DRIFT_STD / np.sqrt(len(v)), t
    # its speed: σ² = DRIFT_STD² E[(2π f)²], f ~ U(band); the docstring's "σ ≈ 0.03 rad/s"
    lo, hi = scen.DRIFT_BAND
    v_sd = scen.DRIFT_STD * 2 * np.pi * np.sqrt((hi ** 3 - lo ** 3) / (3 * (hi - lo)))
    assert round(v_sd, 2) == 0.03 and "σ ≈ 0.03 rad/s per joint" in " ".join(scen.__doc__.split())
    h = 1e-4
    vel = np.array([(d(1.0 + h)[0] - d(1.0 - h)[0]) / (2 * h) for d in ds])
    assert abs(vel.std() / v_sd - 1) < 0.07


# ------------------------------------------------------------------ the obstacle, from the task
def test_the_obstacle_is_half_way_on_the_direct_path_from_home_to_the_goal_region(robot):
    """The rule of the docstring, recomputed: the posture reaching the goal region's centre (from home, in
    the home posture), the end effector at the joint-space half-way point; ``HOME_EE`` is home's FK."""
    assert np.linalg.norm(robot.frame_position(scen.HOME_Q, "ee") - scen.HOME_EE) < 1e-3
    q_c = scen.ik(robot, scen.GOAL_REGION_CENTER, scen.HOME_Q)
    assert np.linalg.norm(robot.frame_position(q_c, "ee") - scen.GOAL_REGION_CENTER) < 1e-4
    on_path = robot.frame_position(scen.HOME_Q + scen.OBSTACLE_FRACTION * (q_c - scen.HOME_Q), "ee")
    assert np.linalg.norm(on_path - scen.OBSTACLE_CENTER) < 2e-4
    assert np.linalg.norm(scen.obstacle_center(robot) - scen.OBSTACLE_CENTER) < 2e-4
    assert scen.clearance(robot, scen.HOME_Q[None]) > scen.AVOID_MARGIN  # the arm at home is clear of it


def test_clearance_is_the_signed_distance_to_the_sphere(robot):
    """Against the geometry by hand: with the arm at home, the obstacle's surface is farther from the end
    effector than the clearance (the arm's surface is nearer than the frame), and a posture with the end
    effector at the obstacle's centre is inside it."""
    home = scen.clearance(robot, scen.HOME_Q[None])
    assert 0 < home < np.linalg.norm(scen.HOME_EE - scen.OBSTACLE_CENTER) - scen.OBSTACLE_RADIUS
    inside = scen.ik(robot, scen.OBSTACLE_CENTER, scen.HOME_Q)
    assert scen.clearance(robot, inside[None]) < -scen.OBSTACLE_RADIUS / 2
    assert scen.clearances(robot, [scen.HOME_Q[None], inside[None]]) == [home, scen.clearance(robot, inside[None])]


def test_before_adaptation_is_a_real_test(robot, library):
    """The library's mean movement (mean joint path) comes closer to the obstacle than the avoidance margin,
    the peg's mean end-effector path passes inside the sphere, and yet the single demonstrations neither all
    meet the obstacle nor all miss it: whether a reproduction collides depends on its goal and draws."""
    means, singles = [], []
    for obj in OBJS:
        qs = library[obj].channels["q"]
        n = min(len(q) for q in qs)
        means.append(np.mean([q[:n] for q in qs], axis=0)[::4])
        singles += [q[::4] for q in qs]
    d = scen.clearances(robot, means + singles)
    assert all(c < scen.AVOID_MARGIN for c in d[:3]), d[:3]
    met = [c < 0 for c in d[3:]]
    ee = library["peg"].channels["ee"]
    n = min(len(x) for x in ee)
    mean_ee = np.mean([x[:n] for x in ee], axis=0)
    assert np.min(np.linalg.norm(mean_ee - scen.OBSTACLE_CENTER, axis=1)) < scen.OBSTACLE_RADIUS
    assert 0 < sum(met) < len(met), sum(met)


def test_the_avoidance_demonstrations_clear_the_obstacle_by_the_margin(robot, avoidance):
    for c in scen.clearances(robot, avoidance.channels["q"]):
        assert c >= scen.AVOID_MARGIN - 1e-3  # at every sample (the generator checks every second one)
    assert avoidance.meta["draws"] >= 4


# ------------------------------------------------------------------ the iiwa can do it
def test_every_demonstration_is_inside_the_joint_limits_and_below_the_rated_speeds(robot, library, avoidance):
    """Joint limits (the URDF's, the iiwa's) on every sample; speeds over 5 samples (50 ms, so the 1 mrad
    measurement noise adds at most ~0.06 rad/s) below the iiwa 7 R800's rated joint speeds."""
    lo, hi = robot.position_limits
    for d in (*library.values(), avoidance):
        for t, q in zip(d.times, d.channels["q"]):
            assert np.all(q >= lo) and np.all(q <= hi)
            v = np.abs(q[5:] - q[:-5]) / (t[5:] - t[:-5])[:, None]
            assert np.all(v < scen.IIWA_SPEED_LIMITS), (d.name, np.max(v / scen.IIWA_SPEED_LIMITS))
            assert 0.95 * scen.DURATION * (1 - scen.DURATION_SPREAD) <= t[-1]


def test_ik_reaches_with_the_posture_it_is_given_and_names_an_unreachable_point(robot):
    q_ref = scen.HOME_Q + np.array([0.1, 0.3, -0.1, 0.2, 0.05, -0.1, 0.0])
    x = robot.frame_position(q_ref, "ee")
    q = scen.ik(robot, x, q_ref, q_init=scen.HOME_Q)
    assert np.linalg.norm(robot.frame_position(q, "ee") - x) < 1e-5
    assert np.linalg.norm(q - q_ref) < 1e-3  # the posture is a solution: the null-space pull finds it
    with pytest.raises(InputError, match="does not reach"):
        scen.ik(robot, [2.0, 0.0, 0.0], scen.HOME_Q)


def test_bad_arguments_are_named(robot):
    with pytest.raises(InputError, match="posture_ramp"):
        scen.library_demos(robot, "peg", 1, np.random.default_rng(0), posture_ramp="yes")
    with pytest.raises(InputError, match="unknown object"):
        scen.library_demos(robot, "cup", 1, np.random.default_rng(0))
    a = scen.library_demos(robot, "peg", 1, np.random.default_rng(0), posture_ramp=False)
    b = scen.library_demos(robot, "peg", 1, np.random.default_rng(0), posture_ramp=True)
    assert np.array_equal(a.channels["q"][0], b.channels["q"][0])  # kept for the settings, no effect


def test_why_the_joint_space_path_the_docstring_s_figures(robot, monkeypatch):
    """The docstring's reason, recomputed: the 27 goals (corners, edge midpoints, centres of the squares)
    reached in the home posture; a sphere at every eighth of the Cartesian segment from HOME_EE to the goal
    region's centre touches 8 to 25 of their final postures, one at the joint-space half-way point 6, by up
    to 3.8 cm."""
    goals = [c + np.array([dx, dy, 0.0]) for c in scen.OBJECTS.values() for dx in (-0.125, 0, 0.125)
             for dy in (-0.125, 0, 0.125)]
    finals = [scen.ik(robot, g, scen.HOME_Q, q_init=scen.HOME_Q)[None] for g in goals]
    d = scen.clearances(robot, finals)
    assert sum(c < 0 for c in d) == 6 and round(-min(d), 3) == 0.038
    touched = []
    for f in np.arange(9) / 8:
        monkeypatch.setattr(scen, "OBSTACLE_CENTER", scen.HOME_EE + f * (scen.GOAL_REGION_CENTER - scen.HOME_EE))
        touched.append(sum(c < 0 for c in scen.clearances(robot, finals)))
    assert (min(touched), max(touched)) == (8, 25), touched
