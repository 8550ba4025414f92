"""The collision part of a ``wbc bench control`` row: the distance constraint with 10 pairs on the iiwa.

:func:`pose_collision_rows` is that row (``"robot": "iiwa_pose_collision"``): a full-pose task and the 10
pairs, ours beside placo's ``DynamicsSolver`` with the same task, prior and pairs
(:func:`placo_pose_collision`).  :func:`collision_figures` measures what the collision constraint adds to one
control step:

* ``distances_us``: :meth:`robots.collision.CollisionScene.distances` (distances, witness points, normals, the
  distance Jacobian and the rate) for the 10 pairs;
* ``limits_us``: :meth:`tasks.collision.CollisionLimits.limits` with every pair active (the rows above, plus
  the damper's right-hand side);
* ``step_us`` / ``step_without_us``: a full ``qp`` control step (end-effector position task over a posture
  prior, the robot's limits on) with and without the collision rows.

The 10 pairs: the seven moving links against a sphere near the wrist, and three non-adjacent self pairs
(``link_1``–``link_4``, ``link_2``–``link_5``, ``link_3``–``link_6``).  States: random perturbations of a
bent posture with random velocities, every pair inside the zone (activation 2 m), so every row is built.
Medians (:func:`~comparisons.bench.timer.median_us`) over the states.
"""

from __future__ import annotations

from typing import Any

import numpy as np

import robots
from robots.collision import CollisionScene, Sphere
from tasks import ExpertPDTask, PosturePrior
from tasks.collision import CollisionLimits
from wbc.controller import WholeBodyController
from wbc.solvers import make_solver

from .timer import median_us

Q_NOMINAL = np.array([0.0, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0])
SELF_PAIRS = (("lbr_iiwa_link_1", "lbr_iiwa_link_4"), ("lbr_iiwa_link_2", "lbr_iiwa_link_5"),
              ("lbr_iiwa_link_3", "lbr_iiwa_link_6"))


def ten_pair_scene(robot: robots.PinocchioRobot) -> CollisionScene:
    """The iiwa's seven moving links against a sphere 12 cm beyond the wrist, and three self pairs."""
    ball = robot.frame_position(Q_NOMINAL, "ee") + np.array([0.0, 0.2, 0.0])
    links = [f"lbr_iiwa_link_{i}" for i in range(1, 8)]
    return CollisionScene(robot, {"ball": Sphere(ball, 0.08)}, pairs=[*((a, "ball") for a in links), *SELF_PAIRS])


def collision_figures(n_states: int = 50, seed: int = 0, min_calls: int = 30) -> dict[str, Any]:
    """The figures of the module docstring (µs), for ``n_states`` random states (each timer makes at least
    ``min_calls`` calls, :func:`~comparisons.bench.timer.median_us`)."""
    robot = robots.load("kuka_iiwa")
    scene = ten_pair_scene(robot)
    states = pose_collision_states(n_states, seed)
    limits = CollisionLimits(scene, d_safe=0.0, activation=2.0, dt=1e-3)
    target = robot.frame_position(Q_NOMINAL, "ee") + np.array([0.0, 0.3, 0.0])

    def controller(with_collision: bool) -> WholeBodyController:
        ee = ExpertPDTask(robot, "ee", target, kp=50.0, cov=1e-4)
        lim = ["robot", limits] if with_collision else "robot"
        return WholeBodyController(robot, PosturePrior(Q_NOMINAL, kp=5.0, cov=1.0), [ee], "qp", limits=lim, dt=1e-3)

    with_c, without = controller(True), controller(False)
    min_time = 0.05 if min_calls >= 30 else 0.0

    def us(fn) -> float:
        return median_us(fn, states, min_calls=min_calls, min_time=min_time)

    rows = [limits.limits(robot, q, qd).G.shape[0] for q, qd in states]
    return {
        "robot": "kuka_iiwa",
        "pairs": len(scene),
        "rows_min": int(min(rows)),
        "distances_us": us(lambda q, qd: scene.distances(q, qd)),
        "limits_us": us(lambda q, qd: limits.limits(robot, q, qd)),
        "step_us": us(lambda q, qd: with_c.step(q, qd, 0.0)),
        "step_without_us": us(lambda q, qd: without.step(q, qd, 0.0)),
    }


# ----------------------------------------------------------------------------- the row of ``wbc bench control``
#: The row's backends: (label, solver, options).
POSE_COLLISION_SOLVERS: tuple[tuple[str, str, dict[str, Any]], ...] = (
    ("qp-daqp", "qp", {"backend": "daqp"}),
    ("bayes", "bayes", {}),
)
#: The row's problem: the pose task's gain (1/s²) and σ² ((m/s²)², (rad/s²)²), the posture prior's gain and σ²,
#: the damper's activation (m: every pair active), safety distance (m) and horizon (s).
POSE_COLLISION = {"kp": 100.0, "cov": 1e-3, "posture_kp": 10.0, "posture_cov": 1.0,
                  "activation": 2.0, "d_safe": 0.0, "horizon": 0.1}


def pose_target(robot: robots.PinocchioRobot) -> np.ndarray:
    """The row's 4×4 target of ``ee``: the nominal pose moved 0.2 m towards the ball (+y), rotated 0.2 rad
    about z."""
    T = np.eye(4)
    T[:3, :3] = robot.frame_rotation(Q_NOMINAL, "ee") @ _rot_z(0.2)
    T[:3, 3] = robot.frame_position(Q_NOMINAL, "ee") + np.array([0.0, 0.2, 0.0])
    return T


def _rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def pose_collision_controller(robot: robots.PinocchioRobot, solver: Any, scene: CollisionScene) -> WholeBodyController:
    """Ours: a pose task on ``ee`` (6 rows) over a posture prior, the 10 pairs' :class:`CollisionLimits`
    as the only limits, 1 kHz."""
    p = POSE_COLLISION
    limits = CollisionLimits(scene, d_safe=p["d_safe"], activation=p["activation"], horizon=p["horizon"], dt=1e-3)
    ee = ExpertPDTask(robot, "ee", target=pose_target(robot), kp=p["kp"], cov=p["cov"], coords="pose", name="ee")
    return WholeBodyController(robot, PosturePrior(Q_NOMINAL, kp=p["posture_kp"], cov=p["posture_cov"]), [ee],
                               solver, limits=[limits], dt=1e-3)


def placo_pose_collision(robot: robots.PinocchioRobot, scene: CollisionScene):
    """placo's ``DynamicsSolver`` with the same task, prior and 10 pairs; returns ``(step(q, qd), robot wrapper)``.

    The URDF placo reads is ours with two fixed links added: ``ee`` (our offset frame, 4.5 cm on
    ``lbr_iiwa_link_7``) and ``ball`` (the sphere, fixed on the base link, so a world obstacle); every mesh
    of placo's collision model is replaced by the convex hull our scene uses, and its pairs are exactly
    our 10 (``load_collision_pairs``), so that ``RobotWrapper.distances()`` gives our distances (checked by
    the test).  Tasks: a soft frame task (position and orientation weight ``1/σ²``, ``kp``, ``kd = 2√kp``), a
    soft joints task (weight ``1/σ²`` of the prior, its ``kp``); its
    ``AvoidSelfCollisionsConstraint`` with ``self_collisions_trigger`` = our activation and
    ``self_collisions_margin`` = our ``d_safe``; joint, velocity and torque limits off (ours: none but the
    collision rows); ``torque_cost`` at placo's default 1e-3.
    """
    import json
    import re
    import tempfile
    from pathlib import Path

    import placo

    p = POSE_COLLISION
    ball = scene.obstacles["ball"]
    fr = robot.model.frames[robot.frame_id("ee")]
    parent = robot.model.frames[fr.parentFrame].name
    xyz = " ".join(f"{v:.17g}" for v in fr.placement.translation)
    if not np.allclose(fr.placement.rotation, np.eye(3)):
        raise RuntimeError("the iiwa's ee frame is rotated on its link; the placo URDF below assumes it is not")
    extra = (f'<link name="ball"><collision><origin xyz="{" ".join(f"{v:.17g}" for v in ball.center)}"/>'
             f'<geometry><sphere radius="{ball.radius:.17g}"/></geometry></collision></link>'
             f'<joint name="ball_joint" type="fixed"><parent link="{robot.model.frames[1].name}"/>'
             f'<child link="ball"/></joint>'
             f'<link name="ee"/><joint name="ee_joint" type="fixed"><parent link="{parent}"/><child link="ee"/>'
             f'<origin xyz="{xyz}"/></joint></robot>')
    text = re.sub(r"<visual.*?</visual>", "", Path(robot.urdf_path).read_text(), flags=re.S)
    text = text.replace("</robot>", extra)
    # placo loads the meshes and every pair, and prints the pairs in contact at its neutral posture (adjacent
    # links); the hulls and our pairs replace them below.
    pr = placo.RobotWrapper(str(Path(robot.urdf_path).parent), 0, text)
    hulls = CollisionScene._robot_geometry(robot)
    for g in pr.collision_model.geometryObjects:
        if hulls.existGeometryName(g.name):
            g.geometry = hulls.geometryObjects[hulls.getGeometryId(g.name)].geometry
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "pairs.json"
        path.write_text(json.dumps([list(pair) for pair in scene.pairs]))
        pr.load_collision_pairs(str(path))
    names = list(robot.joint_names)
    if list(pr.model.names)[2:] != names or pr.model.nq != robot.nq + 7:
        raise RuntimeError("placo's joint order for the iiwa differs from ours; cannot set its state by vector")
    qfull = np.array(pr.state.q)
    qfull[7:] = Q_NOMINAL
    pr.state.q = qfull
    pr.state.qd = np.zeros(robot.nv + 6)
    pr.update_kinematics()
    solver = placo.DynamicsSolver(pr)
    solver.mask_fbase(True)
    solver.dt = 1e-3
    solver.enable_joint_limits(False)
    solver.enable_velocity_limits(False)
    solver.enable_torque_limits(False)
    frame = solver.add_frame_task("ee", pose_target(robot))
    frame.configure("ee", "soft", 1.0 / p["cov"], 1.0 / p["cov"])
    for sub in (frame.position(), frame.orientation()):
        sub.kp = p["kp"]
        sub.kd = 2.0 * np.sqrt(p["kp"])
    posture = solver.add_joints_task()
    posture.set_joints({n: float(v) for n, v in zip(names, Q_NOMINAL)})
    posture.configure("posture", "soft", 1.0 / p["posture_cov"])
    posture.kp = p["posture_kp"]
    posture.kd = 2.0 * np.sqrt(p["posture_kp"])
    avoid = solver.add_avoid_self_collisions_constraint()
    avoid.self_collisions_trigger = p["activation"]
    avoid.self_collisions_margin = p["d_safe"]
    qd_full = np.zeros(robot.nv + 6)

    def step(q: np.ndarray, qd: np.ndarray) -> Any:
        qfull[7:] = q
        qd_full[6:] = qd
        pr.state.q = qfull
        pr.state.qd = qd_full
        pr.update_kinematics()
        return solver.solve(False)

    return step, pr


def pose_collision_states(n_states: int, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """Random perturbations of the bent posture (σ 0.1 rad) with random velocities (σ 0.3 rad/s)."""
    rng = np.random.default_rng(seed)
    return [(Q_NOMINAL + 0.1 * rng.normal(size=7), 0.3 * rng.normal(size=7)) for _ in range(n_states)]


def pose_collision_rows(n_states: int = 200, seed: int = 0, repeat: int = 3) -> list[dict[str, Any]]:
    """The ``iiwa_pose_collision`` rows of ``wbc bench control``: our full step (kinematics, the pose task,
    the 10 distance rows, the solve, the torques) per backend, and placo's DynamicsSolver step (state,
    ``update_kinematics``, ``solve``) on the same task, prior and pairs, in the same run (µs, medians over
    every state ``repeat`` times)."""
    robot = robots.load("kuka_iiwa")
    scene = ten_pair_scene(robot)
    states = pose_collision_states(n_states, seed)

    def us(fn) -> float:
        return median_us(fn, states, min_calls=repeat * len(states), min_time=0.0)

    try:
        placo_us, placo_err = us(placo_pose_collision(robot, scene)[0]), None
    except Exception as e:  # reported, not hidden
        placo_us, placo_err = float("nan"), f"{type(e).__name__}: {e}"
    rows = []
    for label, sname, opts in POSE_COLLISION_SOLVERS:
        ctrl = pose_collision_controller(robot, make_solver(sname, **opts), scene)
        step = us(lambda q, qd: ctrl.step(q, qd, 0.0))
        row = {"robot": "iiwa_pose_collision", "solver": label, "limits": True, "pairs": len(scene),
               "step_us": step, "placo_us": placo_us, "ratio_to_placo": step / placo_us,
               "placo_solver": "DynamicsSolver"}
        if placo_err:
            row["placo_error"] = placo_err
        rows.append(row)
    return rows
