"""Demonstrations for the library-adaptation experiment (Sec. V-E, Table III) on the KUKA iiwa.

The scenario, fixed before any full-size figure was seen (issue 13: nothing
in it says how loose a primitive is at which time; that emerges from the
draws; docs/protocol.md lists what was measured while it was designed):

* The arm starts near ``HOME_Q``, raised (end effector at
  (0.30, 0, 0.75) m, ``HOME_EE``), at rest but for the teacher's hand drift
  (whose speed has σ ≈ 0.03 rad/s per joint).
* The teacher guides the arm kinesthetically.  A demonstration is a
  minimum-jerk movement in joint space, from a start posture to a goal
  posture, bent through a via posture at mid-phase
  (:func:`comparisons.demos.ik.via_path` applied to the 7 joints), with the
  phase warped (:func:`comparisons.demos.ik.warp`).  Postures that reach a
  point come from inverse kinematics (:func:`ik`), whose redundancy (7 joints
  for 3 coordinates) is resolved towards the teacher's posture of that
  demonstration.
* Three library primitives, each from 10 demonstrations: approach a bottle
  for grasping, drop a peg into a bowl, push a button.  Each goal is drawn
  uniformly from a 25 cm × 25 cm square (x–y) around its object, at the
  object's height (:func:`sample_goal`).  Like a teacher who cares only about
  the goal, the path in between is loose: the via posture is the joint-space
  midpoint of start and goal moved by σ = 0.06 rad per joint (``VIA_STD``).
* The obstacle ("the size of a cat's head", a sphere of radius 7 cm) is
  placed from the task, not from the demonstrations: on the direct path from
  the start to the goal region's centre, at half-way.  The goal region's
  centre is the mean of the three objects' square centres
  (``GOAL_REGION_CENTER``); the direct path is the straight line in joint
  space from ``HOME_Q`` to the posture that reaches that centre (:func:`ik`
  from ``HOME_Q`` in the home posture), and the obstacle's centre is the end
  effector at its half-way point (``OBSTACLE_FRACTION`` = 0.5;
  :func:`obstacle_center` computes it, ``OBSTACLE_CENTER`` holds the result).
  Why joint space and not the Cartesian segment: on this arm the Cartesian
  segment from ``HOME_EE`` to the centre runs along the forearm of the arm's
  own final posture: a sphere centred at any eighth of it (0, ⅛, …, 1)
  touches the arm at 8 to 25 of 27 goals of the squares (corners, edge
  midpoints, centres) when the goal is reached in the home posture
  (:func:`ik`), a scenario no reproduction could finish cleanly; at the
  joint-space half-way point it touches 6 of those 27 final postures, by up
  to 3.8 cm (computed while designing, before any experiment ran; a test
  recomputes both).  The obstacle was not there when the library was taught.
* The avoidance primitive is demonstrated without any of the objects: from
  home, under and in front of the obstacle (via ``AVOID_VIA`` at
  (0.40, 0, 0.34) m, drawn with σ = 1 cm per axis, ``AVOID_VIA_STD``), then to
  end points drawn uniformly from a wide box beyond the obstacle
  (``AVOID_END_LO`` … ``AVOID_END_HI``).  A demonstration that comes closer
  than 2 cm (``AVOID_MARGIN``, the collision baselines' safety distance) to
  the obstacle, or whose via or end point the arm cannot reach, is discarded
  and drawn again (the teacher kept clear of the cat).  The margin was 6 cm
  before issue 13, with the obstacle higher (0.55, 0, 0.66) m; at the
  obstacle's place here the arm passing under it clears it by about 2–4 cm, so 6 cm
  would reject every draw (measured while designing, before any experiment
  ran).
* ``obstacle = "goals-clear"`` in the experiment's ``[experiment]`` (:data:`GOALS_CLEAR`; rules O1, O1′
  and O2 of docs/protocol.md, written before they were evaluated) moves the same sphere to where the arm at
  its goals is clear of it.  No sphere centred on the direct path keeps the 27 goal postures of the grid
  (:func:`goal_grid`, :func:`goal_postures`) clear: at every fraction tried some posture's forearm is inside
  it.  So it goes off the path by the smallest offset that works: its centre is :func:`path_point` at a
  fraction f plus δ times :func:`path_normal` (perpendicular to the path in its x–z plane, up and away from
  the base), δ over 0, 1, …, 5 cm (``PLACEMENT_OFFSETS``), for each δ the fractions nearest the middle first
  (``PLACEMENT_FRACTIONS``).  The first (δ, f) is taken at which the arm at home and at every goal posture
  clears the sphere by 2 cm (``PLACEMENT_CLEARANCE``, the collision baselines' safety distance) and a check
  set of ``PLACEMENT_DEMOS`` = 10 avoidance demonstrations (seed ``PLACEMENT_SEED`` = 0) passes rule O2.  That
  is δ = 4 cm (``GOALS_CLEAR_OFFSET``), f = 0.35 (``GOALS_CLEAR_FRACTION``), the centre at
  (0.5173, 0, 0.6594) m, ``GOALS_CLEAR_CENTER`` (:func:`goals_clear_placement` computes it; the direct path
  still runs 3 cm deep through the sphere).  Rule O2 (:func:`avoidance_by_margin`) draws each avoidance set at
  the first margin of 2, 3, 4, 5, 6 cm (``AVOID_MARGINS``) at which the set can be drawn and its mean joint
  path (:func:`mean_path`, over ``MEAN_PHASES`` = 101 phases) clears the sphere by 1 cm (``MEAN_CLEARANCE``)
  at every phase.

Independent sources of variation per demonstration (docs/promp.md: one source
leaves Σ_u ≈ 0), each a draw of a task parameter or a noise process, none a
function of time written by hand:

* start posture: ``HOME_Q`` + N(0, σ²) per joint, σ = 0.01 rad (``START_STD``);
* goal (2 coordinates of the square, or 3 of the avoidance box) and via
  (7 joints, or 3 coordinates for the avoidance);
* the teacher's posture, towards which IK resolves the redundancy at the via
  and the goal: ``HOME_Q`` + N(0, σ²) per joint, σ = 0.1 rad for the library
  (``POSTURE_STD``), 0.05 rad for the avoidance (``AVOID_POSTURE_STD``);
* duration: ``DURATION`` × (1 + U(−5 %, 5 %)) (``DURATION_SPREAD``), stretched where the
  planned path would pass 85 % of a rated joint speed (``SPEED_USE``) to keep it there;
  time warp ``a`` ~ U(−0.1, 0.1) (``WARP_MAX``; the same for the avoidance,
  ``AVOID_WARP_MAX``);
* the teacher's hand drift: a stationary smooth Gaussian process added to
  every joint, σ = 0.005 rad (``DRIFT_STD``), a sum of ``DRIFT_TERMS`` = 8
  sinusoids per joint with frequencies drawn from U(0.25, 1.5) Hz
  (``DRIFT_BAND``), random phases and Gaussian amplitudes: the same
  statistics at every time, so it adds the same variance everywhere and
  shapes nothing;
* white measurement noise, 1 mrad on the joints (``NOISE_Q``) and 0.5 mm on
  the end effector (``NOISE_EE``).

The variance over time of the end effector then follows from these draws:
small at the shared start (the start σ and the drift), largest at the end in
x and y (the 25 cm squares: σ² = (25 cm)²/12 per axis from the goals alone),
at the end in z only the drift's and the noise's (the goals share their
object's height), and in the middle the via σ's plus a quarter of the goals'
(the via posture sits half-way between start and goal).  Demonstrations stay inside the joint limits and below the
iiwa 7 R800's rated joint speeds (``IIWA_SPEED_LIMITS``; the tests check
both).  The joint channel is the generated path; the end-effector channel is
its forward kinematics.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from wbc.errors import ConfigError, InputError
from wbc.robot import RobotModel

from .format import DemoSet
from .ik import via_path

HOME_Q = np.array([0.0, -0.478, 0.0, -1.824, 0.0, 0.834, 0.0])
#: m: the end effector at ``HOME_Q`` (its forward kinematics; a test holds the two together)
HOME_EE = np.array([0.30, 0.0, 0.75])
DURATION = 2.0  # s, nominal
DURATION_SPREAD = 0.05  # relative half-width of the uniform duration draw
WARP_MAX = 0.1  # library primitives: time warp a ~ U(−WARP_MAX, WARP_MAX)
AVOID_WARP_MAX = 0.1
START_STD = 0.01  # rad per joint: the start posture's spread
POSTURE_STD = 0.1  # rad per joint: the teacher's posture (library)
AVOID_POSTURE_STD = 0.05  # rad per joint: the teacher's posture (avoidance)
VIA_STD = 0.06  # rad per joint: the library's via posture around the joint-space midpoint
DRIFT_STD = 0.005  # rad: the stationary hand drift's standard deviation per joint
DRIFT_TERMS = 8
DRIFT_BAND = (0.25, 1.5)  # Hz
NOISE_Q = 1e-3  # rad, white measurement noise
NOISE_EE = 5e-4  # m, white measurement noise
AREA = 0.25  # m, side of the square each primitive generalizes over
#: object → centre of its goal square (m)
OBJECTS: dict[str, np.ndarray] = {
    "bottle": np.array([0.64, -0.25, 0.28]),
    "peg": np.array([0.68, 0.00, 0.18]),
    "button": np.array([0.64, 0.25, 0.12]),
}
#: m: the centre of the goal region, the mean of the three squares' centres
GOAL_REGION_CENTER = np.mean(list(OBJECTS.values()), axis=0)
OBSTACLE_FRACTION = 0.5  # where on the direct path from the start to the goal region's centre
OBSTACLE_RADIUS = 0.07  # m
#: m: :func:`obstacle_center` of the iiwa (a test recomputes it by the rule)
OBSTACLE_CENTER = np.array([0.5550, 0.0, 0.5510])
AVOID_VIA = np.array([0.40, 0.0, 0.34])
AVOID_VIA_STD = 0.01
AVOID_END_LO = np.array([0.55, -0.40, 0.12])
AVOID_END_HI = np.array([0.80, 0.40, 0.32])
AVOID_MARGIN = 0.02  # m: avoidance demonstrations keep this clearance (the collision baselines' safety distance)
#: rad/s: rated joint speeds A1–A7 of the KUKA LBR iiwa 7 R800 (98, 98, 100, 130, 140, 180, 180 °/s), tighter
#: than the pybullet URDF's 10 rad/s
IIWA_SPEED_LIMITS = np.deg2rad([98.0, 98.0, 100.0, 130.0, 140.0, 180.0, 180.0])
SPEED_USE = 0.85  # the share of the rated speeds a demonstration's planned path may use (the drift adds to it)
#: ``obstacle = "goals-clear"`` (rule O1 of docs/protocol.md): the fractions of the direct path tried, in order
#: (nearest the middle first; at equal distance the one nearer home first)
PLACEMENT_FRACTIONS = (0.5, 0.45, 0.55, 0.4, 0.6, 0.35, 0.65, 0.3, 0.7, 0.25, 0.75, 0.2, 0.8, 0.15, 0.85, 0.1, 0.9)
#: m: rule O1′: the offsets of the sphere off the path, away from the arm, smallest first (each over the fractions)
PLACEMENT_OFFSETS = (0.0, 0.01, 0.02, 0.03, 0.04, 0.05)
PLACEMENT_CLEARANCE = 0.02  # m: the arm at home and at every goal posture of the grid clears the sphere by this
PLACEMENT_SEED = 0  # the seed of rule O1's check set of avoidance demonstrations (the scenario's own)
PLACEMENT_DEMOS = 10  # the size of that check set
#: m: rule O2's avoidance margins, in order (the first whose set can be drawn and whose mean clears is used)
AVOID_MARGINS = (0.02, 0.03, 0.04, 0.05, 0.06)
MEAN_CLEARANCE = 0.01  # m: rule O2: the avoidance set's mean joint path clears the sphere by this at every phase
MEAN_PHASES = 101  # phases z = t / t_end at which that mean is taken


def sample_goal(obj: str, rng: np.random.Generator) -> np.ndarray:
    """A goal drawn uniformly from the object's 25 cm square."""
    g = OBJECTS[obj].copy()
    g[:2] += rng.uniform(-AREA / 2, AREA / 2, 2)
    return g


def ik(robot: RobotModel, x: np.ndarray, q_posture: np.ndarray, q_init: np.ndarray | None = None,
       tol: float = 1e-5, max_iter: int = 200) -> np.ndarray:
    """The posture (rad) that puts the end effector at ``x`` (m), its redundancy resolved towards ``q_posture``.

    Newton steps ``q ← q + J⁺ (x − fk(q)) + (I − J⁺ J) k (q_posture − q)`` with the damped pseudo-inverse
    ``J⁺ = Jᵀ (J Jᵀ + 1e-6 I)⁻¹``, inside the joint limits, from ``q_init`` (default ``q_posture``): k = ½
    until the null-space step is below 1e-6 rad (or for at most ``max_iter / 2`` steps), then k = 0 (the
    null-space step's second-order error would otherwise keep ``|x − fk(q)|`` near 1e-6 m) until
    ``|x − fk(q)| < tol`` m.  The result is the reaching posture nearest ``q_posture`` along the arm's
    self-motion from where the steps arrive (a local, not a global, nearest).  :class:`InputError` if ``x``
    is not reached in ``max_iter`` steps.
    """
    x = np.asarray(x, dtype=float)
    q_post = np.asarray(q_posture, dtype=float)
    q = (q_post if q_init is None else np.asarray(q_init, dtype=float)).copy()
    lo, hi = robot.position_limits
    pulling = True
    for it in range(max_iter):
        e = x - robot.frame_position(q, "ee")
        J = robot.frame_jacobian(q, "ee")[:3]
        Jp = J.T @ np.linalg.inv(J @ J.T + 1e-6 * np.eye(3))
        null = (np.eye(robot.nv) - Jp @ J) @ (0.5 * (q_post - q)) if pulling else np.zeros(robot.nv)
        pulling = pulling and 2 * it < max_iter and np.linalg.norm(null) > 1e-6
        if np.linalg.norm(e) < tol and not pulling:
            return q
        q = np.clip(q + Jp @ e + null, lo + 1e-3, hi - 1e-3)
    raise InputError(f"ik: the end effector does not reach {x.tolist()} m (left {np.linalg.norm(e):.3g} m)")


def path_point(robot: RobotModel, fraction: float) -> np.ndarray:
    """The end effector (m) at ``fraction`` of the direct path: the joint-space line from ``HOME_Q`` to the
    posture that reaches ``GOAL_REGION_CENTER`` in the home posture (:func:`ik`)."""
    q_goal = ik(robot, GOAL_REGION_CENTER, HOME_Q)
    return robot.frame_position(HOME_Q + fraction * (q_goal - HOME_Q), "ee")


def path_normal(robot: RobotModel, fraction: float, h: float = 0.01) -> np.ndarray:
    """The unit vector in the direct path's vertical plane (x–z; the path has y = 0) perpendicular to its
    tangent at ``fraction`` (a central difference over ``fraction ± h``), on the side of positive x: up and away
    from the base, off the arm's final forearm.  For a tangent ``(t_x, 0, t_z)`` it is ``(−t_z, 0, t_x) / |t|``
    with the sign that makes x positive."""
    t = path_point(robot, fraction + h) - path_point(robot, fraction - h)
    n = np.array([-t[2], 0.0, t[0]])
    n /= np.linalg.norm(n)
    return n if n[0] > 0 else -n


def obstacle_center(robot: RobotModel) -> np.ndarray:
    """The obstacle's centre by the scenario's rule (m): :func:`path_point` at ``OBSTACLE_FRACTION``."""
    return path_point(robot, OBSTACLE_FRACTION)


def goal_grid() -> list[np.ndarray]:
    """The 27 goals (m) of the goal grid: the corners, edge midpoints and centre of each object's square."""
    h = AREA / 2
    return [c + np.array([dx, dy, 0.0]) for c in OBJECTS.values() for dx in (-h, 0.0, h) for dy in (-h, 0.0, h)]


def goal_postures(robot: RobotModel) -> list[np.ndarray]:
    """The postures (rad) that reach the :func:`goal_grid` from ``HOME_Q`` in the home posture (:func:`ik`)."""
    return [ik(robot, g, HOME_Q, q_init=HOME_Q) for g in goal_grid()]


def drift(rng: np.random.Generator, dim: int) -> Callable[[float], np.ndarray]:
    """The teacher's hand drift: ``d(t) = Σ_k a_k cos(2π f_k t) + b_k sin(2π f_k t)`` per joint (rad, t in s),
    ``DRIFT_TERMS`` terms, ``f_k ~ U(DRIFT_BAND)``, ``a_k, b_k ~ N(0, DRIFT_STD² / DRIFT_TERMS)``.

    Given the frequencies, ``d`` is a Gaussian process whose covariance ``Σ_k σ²/K cos(2π f_k (t − t'))``
    depends on ``t − t'`` only: stationary, ``Var d(t) = DRIFT_STD²`` at every t.
    """
    f = rng.uniform(*DRIFT_BAND, size=(DRIFT_TERMS, dim))
    a, b = (DRIFT_STD / np.sqrt(DRIFT_TERMS) * rng.standard_normal((DRIFT_TERMS, dim)) for _ in range(2))

    def d(t: float) -> np.ndarray:
        w = 2 * np.pi * f * t
        return (a * np.cos(w) + b * np.sin(w)).sum(axis=0)

    return d


def _record(robot: RobotModel, rng: np.random.Generator, q0: np.ndarray, q_via: np.ndarray, q_goal: np.ndarray,
            warp_max: float, record_dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One demonstration: the joint path ``q0 → q_via → q_goal`` (:func:`via_path` in joint space) over a drawn
    duration and warp, plus the drift and measurement noise; ``(t, q, ee)`` at ``record_dt``."""
    duration = DURATION * (1 + rng.uniform(-DURATION_SPREAD, DURATION_SPREAD))
    a = rng.uniform(-warp_max, warp_max)
    hand = drift(rng, robot.nv)
    # a teacher guiding the arm cannot move it faster than its rated speeds: a movement whose planned peak
    # joint speed would pass SPEED_USE of them is slowed down to that (its duration stretched by the excess)
    phase = np.linspace(0.0, 1.0, 401)
    unit = via_path(q0, q_via, q_goal, 1.0, a)
    peak = np.max(np.abs(np.diff([unit(s) for s in phase], axis=0)) / np.diff(phase)[:, None] / IIWA_SPEED_LIMITS)
    duration = max(duration, peak / SPEED_USE)
    path = via_path(q0, q_via, q_goal, duration, a)
    t = np.arange(int(round(duration / record_dt)) + 1) * record_dt
    lo, hi = robot.position_limits
    q = np.clip(np.array([path(tk) + hand(tk) for tk in t]), lo + 1e-3, hi - 1e-3)
    x = np.array([robot.frame_position(qk, "ee") for qk in q])
    q = np.clip(q + NOISE_Q * rng.standard_normal(q.shape), lo, hi)
    x = x + NOISE_EE * rng.standard_normal(x.shape)
    return t, q, x


def _check_ramp(posture_ramp: bool) -> None:
    if not isinstance(posture_ramp, (bool, np.bool_)):
        raise InputError(f"posture_ramp must be True or False, not {posture_ramp!r}")


def library_demos(robot: RobotModel, obj: str, n: int, rng: np.random.Generator, record_dt: float = 0.01,
                  posture_ramp: bool = True) -> DemoSet:
    """``n`` demonstrations of the library primitive ``obj`` (channels ``q`` (rad) and ``ee`` (m)).

    ``posture_ramp`` is kept for the experiment's settings: it switched a posture ramp of the IK tracking that
    generated the demonstrations before issue 13; the joint paths here are minimum-jerk from the start
    posture, so either value gives the same demonstrations."""
    if obj not in OBJECTS:
        raise InputError(f"unknown object {obj!r}; known: {list(OBJECTS)}")
    _check_ramp(posture_ramp)
    ts, qs, xs, goals = [], [], [], []
    for _ in range(n):
        goal = sample_goal(obj, rng)
        q0 = HOME_Q + START_STD * rng.standard_normal(robot.nv)
        post = HOME_Q + POSTURE_STD * rng.standard_normal(robot.nv)
        q_goal = ik(robot, goal, post, q_init=q0)
        q_via = 0.5 * (q0 + q_goal) + VIA_STD * rng.standard_normal(robot.nv)
        t, q, x = _record(robot, rng, q0, q_via, q_goal, WARP_MAX, record_dt)
        ts.append(t), qs.append(q), xs.append(x), goals.append(goal.tolist())
    return DemoSet(obj, ts, {"q": qs, "ee": xs}, {"goals": goals, "generator": __name__})


#: an obstacle sphere: (centre (m), radius (m)); None in an argument means the default one
Obstacle = tuple[Sequence[float], float]


class _Distances:
    """A kinematic plant with the obstacle (default ``OBSTACLE_CENTER``, ``OBSTACLE_RADIUS``), for many clearance queries (making the plant costs more than a few
    hundred distance queries); call it on a joint trajectory ``(T, nv)``, close it after."""

    def __init__(self, robot: RobotModel, obstacle: Obstacle | None = None) -> None:
        import robots

        centre, radius = (OBSTACLE_CENTER, OBSTACLE_RADIUS) if obstacle is None else obstacle
        self.plant = robots.KinematicPlant(robot, dt=0.01)
        try:
            self.obstacle = self.plant.add_sphere(np.asarray(centre, dtype=float), float(radius))
        except BaseException:
            self.plant.close()
            raise

    def place(self, obstacle: Obstacle) -> None:
        """Move the sphere to ``obstacle = (centre, radius)`` (m) for the next queries."""
        self.plant.remove_obstacle(self.obstacle)
        self.obstacle = self.plant.add_sphere(np.asarray(obstacle[0], dtype=float), float(obstacle[1]))

    def __call__(self, q: np.ndarray) -> float:
        d = np.inf
        for qk in q:
            self.plant.reset(qk)
            d = min(d, self.plant.min_distance(self.obstacle, max_distance=0.5))
        return float(d)

    def close(self) -> None:
        self.plant.close()


def clearances(robot: RobotModel, trajectories: Sequence[np.ndarray], obstacle: Obstacle | None = None) -> list[float]:
    """Smallest distance (m) between the arm and the obstacle (default: the scenario's) along each joint trajectory
    ``(T, nv)``: the signed distance over every link, negative inside the sphere."""
    meter = _Distances(robot, obstacle)
    try:
        return [meter(q) for q in trajectories]
    finally:
        meter.close()


def clearance(robot: RobotModel, q: np.ndarray, obstacle: Obstacle | None = None) -> float:
    """Smallest distance (m) between the arm and the obstacle along a joint trajectory ``(T, nv)``."""
    return clearances(robot, [q], obstacle)[0]


def avoidance_demos(robot: RobotModel, n: int, rng: np.random.Generator, record_dt: float = 0.01,
                    max_tries: int = 20, posture_ramp: bool = True, obstacle: Obstacle | None = None,
                    margin: float = AVOID_MARGIN) -> DemoSet:
    """``n`` demonstrations of the obstacle-avoidance primitive (no objects present); ``posture_ramp`` as in
    :func:`library_demos`.  A draw whose arm comes closer than ``margin`` (m, default ``AVOID_MARGIN``) to the
    obstacle (default the scenario's; at every second sample), or whose via or end point the arm cannot reach
    (:func:`ik`), is discarded; ``meta["draws"]`` counts the draws.  ``RuntimeError`` after ``max_tries × n``
    draws."""
    _check_ramp(posture_ramp)
    meter = _Distances(robot, obstacle)
    try:
        return _avoidance(robot, n, rng, record_dt, max_tries, meter, margin)
    finally:
        meter.close()


def _avoidance(robot: RobotModel, n: int, rng: np.random.Generator, record_dt: float, max_tries: int,
               meter: _Distances, margin: float = AVOID_MARGIN) -> DemoSet:
    ts, qs, xs, tries = [], [], [], 0
    while len(ts) < n:
        tries += 1
        if tries > max_tries * n:
            raise RuntimeError("avoidance demonstrations keep hitting the obstacle: the scenario is inconsistent")
        end = rng.uniform(AVOID_END_LO, AVOID_END_HI)
        via = AVOID_VIA + AVOID_VIA_STD * rng.standard_normal(3)
        q0 = HOME_Q + START_STD * rng.standard_normal(robot.nv)
        post = HOME_Q + AVOID_POSTURE_STD * rng.standard_normal(robot.nv)
        try:
            q_via = ik(robot, via, post, q_init=q0)
            q_goal = ik(robot, end, post, q_init=q_via)
        except InputError:  # out of the arm's reach within its limits: the teacher could not show it
            continue
        t, q, x = _record(robot, rng, q0, q_via, q_goal, AVOID_WARP_MAX, record_dt)
        if meter(q[::2]) < margin:
            continue
        ts.append(t), qs.append(q), xs.append(x)
    return DemoSet("avoid", ts, {"q": qs, "ee": xs}, {"generator": __name__, "draws": tries})


# ---------------------------------------------------------------------------------------------------------------
# obstacle = "goals-clear": rules O1 and O2 of docs/protocol.md ("library-adaptation: the goals-clear obstacle")
def mean_path(times: Sequence[np.ndarray], q: Sequence[np.ndarray], phases: int = MEAN_PHASES) -> np.ndarray:
    """The demonstrations' mean joint path ``(phases, nv)`` (rad): each demonstration mapped to the phase
    ``z = (t − t_0) / (t_end − t_0)`` (as ``ProMP.fit`` maps it), interpolated at ``phases`` equally spaced z in
    [0, 1], averaged over the demonstrations."""
    z = np.linspace(0.0, 1.0, phases)
    out = []
    for t, qk in zip(times, q):
        t = np.asarray(t, dtype=float)
        s = (t - t[0]) / (t[-1] - t[0])
        out.append(np.column_stack([np.interp(z, s, qk[:, j]) for j in range(qk.shape[1])]))
    return np.mean(out, axis=0)


def avoidance_by_margin(robot: RobotModel, n: int, rng: np.random.Generator, obstacle: Obstacle,
                        record_dt: float = 0.01, max_tries: int = 20) -> DemoSet:
    """Rule O2: ``n`` avoidance demonstrations at the first margin of ``AVOID_MARGINS`` at which they can be drawn
    (within ``max_tries × n`` draws) and their :func:`mean_path` clears ``obstacle`` by ``MEAN_CLEARANCE`` at every
    phase (every link).  Every margin draws from the same state of ``rng``; ``rng`` is left where the chosen
    margin's draw left it.  If no margin qualifies, the drawn set whose mean clears most (the smaller margin on a
    tie) is returned.  ``meta["margin_rule"]``: the margin (m), the mean's smallest clearance (m), whether it
    qualified, and every margin tried (``mean_clearance`` None where the set could not be drawn)."""
    start = rng.bit_generator.state
    meter = _Distances(robot, obstacle)
    tried: list[dict] = []
    best: tuple[float, float, DemoSet, dict] | None = None
    try:
        for margin in AVOID_MARGINS:
            rng.bit_generator.state = start
            try:
                demos = _avoidance(robot, n, rng, record_dt, max_tries, meter, margin)
            except RuntimeError:
                tried.append({"margin": margin, "mean_clearance": None})
                continue
            mean_c = meter(mean_path(demos.times, demos.channels["q"]))
            tried.append({"margin": margin, "mean_clearance": mean_c, "draws": demos.meta["draws"]})
            if mean_c >= MEAN_CLEARANCE:
                best = (margin, mean_c, demos, rng.bit_generator.state)
                break
            if best is None or mean_c > best[1]:
                best = (margin, mean_c, demos, rng.bit_generator.state)
    finally:
        meter.close()
    if best is None:
        raise RuntimeError(f"rule O2: no margin of {AVOID_MARGINS} m lets {n} avoidance demonstrations be drawn "
                           f"around the obstacle at {np.round(obstacle[0], 4).tolist()} m")
    margin, mean_c, demos, state = best
    rng.bit_generator.state = state
    demos.meta["margin_rule"] = {"margin": margin, "mean_clearance": mean_c,
                                 "qualified": bool(mean_c >= MEAN_CLEARANCE), "tried": tried}
    return demos


def goals_clear_placement(robot: RobotModel, stop: bool = True) -> dict:
    """Rules O1 and O1′ (docs/protocol.md): the first ``(δ, f)`` — ``δ`` over ``PLACEMENT_OFFSETS`` smallest first,
    for each the fractions ``f`` of ``PLACEMENT_FRACTIONS`` in order — at which a sphere of ``OBSTACLE_RADIUS``
    centred at ``path_point(f) + δ path_normal(f)`` keeps the arm at ``HOME_Q`` and at every
    :func:`goal_postures` at least ``PLACEMENT_CLEARANCE`` off (every link), and at which rule O2
    (:func:`avoidance_by_margin`) finds a qualifying margin for ``PLACEMENT_DEMOS`` avoidance demonstrations
    drawn from ``default_rng(PLACEMENT_SEED)``.  δ = 0 is rule O1 (on the path).

    Returns ``{"offset" (m), "fraction", "center" (m), "candidates": [{"offset", "fraction", "center",
    "home_clearance", "goal_clearance" (the smallest over the grid, m), "inside" (goal postures inside the
    sphere), "margin_rule" (None where not reached)}, ...]}``; with ``stop`` the search ends at the first
    accepted candidate (the rule), else every candidate is evaluated.  :class:`ConfigError` if none qualifies.
    """
    postures = [HOME_Q, *goal_postures(robot)]
    meter = _Distances(robot)
    try:
        return _placement(robot, stop, postures, meter)
    finally:
        meter.close()


def _placement(robot: RobotModel, stop: bool, postures: list[np.ndarray], meter: _Distances) -> dict:
    found: dict | None = None
    cands = []
    for delta in PLACEMENT_OFFSETS:
        for f in PLACEMENT_FRACTIONS:
            centre = path_point(robot, f) + (delta * path_normal(robot, f) if delta else 0.0)
            obstacle = (centre, OBSTACLE_RADIUS)
            meter.place(obstacle)
            d = [meter(q[None]) for q in postures]
            c = {"offset": delta, "fraction": f, "center": centre.tolist(), "home_clearance": d[0],
                 "goal_clearance": min(d[1:]), "inside": int(sum(x < 0 for x in d[1:])), "margin_rule": None}
            if min(d) >= PLACEMENT_CLEARANCE and (found is None or not stop):
                try:
                    demos = avoidance_by_margin(robot, PLACEMENT_DEMOS, np.random.default_rng(PLACEMENT_SEED),
                                                obstacle)
                    c["margin_rule"] = demos.meta["margin_rule"]
                except RuntimeError:
                    c["margin_rule"] = {"qualified": False, "tried": []}
            cands.append(c)
            if found is None and c["margin_rule"] is not None and c["margin_rule"]["qualified"]:
                found = c
                if stop:
                    return {"offset": delta, "fraction": f, "center": c["center"], "candidates": cands}
    if found is None:
        raise ConfigError(f"obstacle = \"goals-clear\": no offset of {PLACEMENT_OFFSETS} m and fraction of "
                          f"{PLACEMENT_FRACTIONS} meets rules O1/O1′ (docs/protocol.md)")
    return {"offset": found["offset"], "fraction": found["fraction"], "center": found["center"], "candidates": cands}


#: rule O1′'s output for the iiwa (:func:`goals_clear_placement`; a test recomputes it): the offset (m) and the
#: fraction of the direct path, and the sphere's centre (m)
GOALS_CLEAR_OFFSET = 0.04
GOALS_CLEAR_FRACTION = 0.35
GOALS_CLEAR_CENTER = np.array([0.5173, 0.0, 0.6594])


class GoalsClear:
    """The drawn scenario with ``obstacle = "goals-clear"``: the same library demonstrations; the obstacle (radius
    ``OBSTACLE_RADIUS``) at ``GOALS_CLEAR_CENTER`` (rules O1/O1′); the avoidance demonstrations drawn as
    :func:`avoidance_demos` around it, at the margin rule O2 chooses on each set (:func:`avoidance_by_margin`).
    It offers what the experiment takes from a scenario module: ``OBSTACLE_CENTER``, ``OBSTACLE_RADIUS``,
    ``library_demos``, ``avoidance_demos``."""

    name = "goals-clear"
    OBSTACLE_CENTER = GOALS_CLEAR_CENTER
    OBSTACLE_RADIUS = OBSTACLE_RADIUS

    @staticmethod
    def library_demos(robot: RobotModel, obj: str, n: int, rng: np.random.Generator, record_dt: float = 0.01,
                      posture_ramp: bool = True) -> DemoSet:
        return library_demos(robot, obj, n, rng, record_dt, posture_ramp)

    @staticmethod
    def avoidance_demos(robot: RobotModel, n: int, rng: np.random.Generator, record_dt: float = 0.01,
                        max_tries: int = 20, posture_ramp: bool = True) -> DemoSet:
        _check_ramp(posture_ramp)
        return avoidance_by_margin(robot, n, rng, (GOALS_CLEAR_CENTER, OBSTACLE_RADIUS), record_dt, max_tries)


GOALS_CLEAR = GoalsClear()
