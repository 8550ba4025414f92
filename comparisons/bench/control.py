"""``wbc bench control``: one full control step per robot and backend, next to placo.

A step is everything the controller does at 1 kHz: kinematics (frame
positions, Jacobians, J̇q̇), the tasks, the solve, and the torques of Eq. 14
(``M`` and ``C q̇ + G``).  The task set per robot:

* planar7: the end effector (x, y) over a posture prior;
* planar_two_arm: both end effectors and the hip (x, y) over a posture prior;
* kuka_iiwa: the end effector (x, y, z) over a posture prior;
* icub: both hands (x, y, z) over a posture prior.

placo's ``KinematicsSolver`` (``update_kinematics`` + ``solve``) gets the
same frames as soft position tasks (weight 1) and the same posture as a soft
joints task, with its floating base masked; it computes no dynamics, so the
ratio is conservative for us.

The floating-base iCub (``"robot": "icub_floating"``): standing on both soles
(two surface contacts) with the left palm on a table (a point contact), the
right hand reaching (a soft position task), over a posture prior; our full
torque step — the tasks, the solve, the contact forces and the torques
``M q̈ + h − J_cᵀ f`` — against placo's ``DynamicsSolver`` with the same
contacts and tasks (:mod:`comparisons.placo_dynamics`, weights ``1/σ²``; its
torque cost at its default 1e-3), in the same run: ``step_us`` and
``placo_dynamics_us``.  States: random joint perturbations of the standing
posture with velocities that keep the contacts at rest.  Its state is set the fast way, one assignment
of ``robot.state.q`` (``placo_us``); ``placo_set_joint_us`` is the same step
with the state set joint by joint (``set_joint`` in a Python loop, 30 % slower
on the iCub), reported so that both ways of driving placo are on record.
Per-step figures are :func:`~comparisons.bench.timer.median_us` over every
state three times; ``calls_per_step`` (the table's "calls") is :func:`calls_per_step`, the function
calls of one step as ``cProfile`` counts them.  A frame that placo's URDF does not have
(an offset frame of ours) is given to placo as its parent link.  Also the
simulated seconds per wall second of the 1 kHz pybullet loop with the
``bayes`` controller.  Medians over random states near a nominal posture.

The full pose with collisions (``"robot": "iiwa_pose_collision"``): the iiwa's ``ee`` pose (6 rows,
``coords="pose"``) over a posture prior, with a distance constraint on 10 pairs (the seven moving links
against a sphere, three self pairs; :func:`comparisons.bench.collision.pose_collision_rows`), ``qp`` and
``bayes``, against placo's ``DynamicsSolver`` with the same frame task, joints task and pairs (its
``AvoidSelfCollisionsConstraint``; the sphere a fixed link of its URDF) in the same run: ``step_us`` and
``placo_us``.  Not in ``--quick``.
"""

from __future__ import annotations

import json
import re
import time
from pathlib import Path
from typing import Any

import numpy as np

import robots
from tasks import ExpertPDTask, PosturePrior
from wbc.controller import WholeBodyController
from wbc.errors import WbcError
from wbc.loop import run as run_loop
from wbc.solvers import make_solver
from wbc.solvers.bayes import KERNEL

from .collision import pose_collision_rows
from .timer import describe_machine, machine_reference, median_us

ROBOT_FRAMES: dict[str, tuple[tuple[str, str], ...]] = {
    "planar7": (("ee", "xy"),),
    "planar_two_arm": (("left_ee", "xy"), ("right_ee", "xy"), ("hip", "xy")),
    "kuka_iiwa": (("ee", "xyz"),),
    "icub": (("left_hand", "xyz"), ("right_hand", "xyz")),
}
SOLVERS: tuple[tuple[str, str, dict[str, Any]], ...] = (
    ("bayes", "bayes", {}),
    ("qp-daqp", "qp", {"backend": "daqp"}),
    ("strict", "strict", {}),
    ("damped", "damped", {"lam": 1e-2}),
    ("hqp", "hqp", {}),
)


def nominal(robot) -> np.ndarray:
    """A posture away from singularities and limits."""
    lo, hi = robot.position_limits
    q = robot.neutral() if robot.name == "icub" else np.full(robot.nv, 0.3)
    return np.clip(q, lo + 0.1, hi - 0.1)


def controller(robot, solver, limits: bool = False) -> WholeBodyController:
    """The bench's controller at 1 kHz; ``limits``: the robot's position, velocity and torque limits on."""
    q0 = nominal(robot)
    tasks = []
    for frame, coords in ROBOT_FRAMES[robot.name]:
        x = robot.frame_position(q0, frame)
        rows = ["xyz".index(c) for c in coords]
        tasks.append(ExpertPDTask(robot, frame, target=x[rows] + 0.05, kp=100.0, cov=1e-3, coords=coords, name=frame))
    return WholeBodyController(robot, PosturePrior(q0, kp=10.0, cov=1.0), tasks, solver,
                               limits="robot" if limits else None, dt=1e-3)


def calls_per_step(fn, states) -> float:
    """Function calls per call of ``fn(q, qd)`` as ``cProfile`` counts them (Python functions and builtins —
    ``PyCFunction`` methods such as ``ndarray.copy`` —, not operators nor pinocchio's Boost.Python
    functions): one untimed warm-up call, then every state once under the profiler; the profiler's own
    ``disable`` call is not counted (issue 15: the count is what keeps a ratio on a slower interpreter)."""
    import cProfile
    import pstats

    fn(*states[-1])
    prof = cProfile.Profile()
    prof.enable()
    for q, qd in states:
        fn(q, qd)
    prof.disable()
    return (pstats.Stats(prof).total_calls - 1) / len(states)


def floor_us(ctrl: WholeBodyController, states, repeat: int = 3) -> float | None:
    """µs per state of the compiled calls a planned ``bayes`` step cannot do without, timed alone: the plan's
    kinematic pass (pinocchio's forward kinematics, joint Jacobians and frame getters), the compiled cascade
    on the step's own prior and constraints, and the inverse dynamics (``pin.rnea``) — what is left of the
    step when every line of Python around them is gone.  None when the step is not on the fused route."""
    plan = ctrl.plan
    if not (ctrl._fused and plan.kinematics and plan.all_compiled):
        return None
    run = ctrl.solver._compiled.run
    rcond = ctrl.solver.config["rcond"]
    inputs = []
    for q, qd in states:
        prior, cons = plan.terms(q, qd, 0.0)
        n = prior.mean.shape[0]
        inputs.append((q, qd, prior.mean, prior.cov, cons, np.empty((n, n + 1)), ctrl.step(q, qd, 0.0).qdd))

    def calls(q: np.ndarray, qd: np.ndarray, mean: np.ndarray, cov: np.ndarray, cons: list, X: np.ndarray,
              qdd: np.ndarray) -> None:
        plan._pass(q, qd)
        run(X, mean, cov, cons, True, rcond)
        plan.rnea(q, qd, qdd)

    return median_us(calls, inputs, min_calls=repeat * len(inputs), min_time=0.0)


def step_us(fn, states, repeat: int = 3) -> float:
    """µs per call of ``fn(q, qd)``: every state ``repeat`` times (:func:`~comparisons.bench.timer.median_us`)."""
    return median_us(fn, states, min_calls=repeat * len(states), min_time=0.0)


def placo_step(robot, set_joint: bool = False, limits: bool = False) -> Any:
    """placo's KinematicsSolver on the same URDF, frames and posture; returns ``step(q, qd)``.

    ``limits``: placo's joint and velocity limits on (``enable_joint_limits``,
    ``enable_velocity_limits``; placo's kinematics solver has no torque limits).

    The state goes in as one assignment of ``state.q`` (placo's floating base
    first, then the joints in our order, checked), or with ``set_joint=True``
    joint by joint.
    """
    import placo

    text = Path(robot.urdf_path).read_text()
    text = re.sub(r"<visual.*?</visual>", "", text, flags=re.S)
    text = re.sub(r"<collision.*?</collision>", "", text, flags=re.S)
    pr = placo.RobotWrapper("", placo.Flags.ignore_collisions, text)
    solver = placo.KinematicsSolver(pr)
    solver.mask_fbase(True)
    solver.dt = 1e-3
    solver.enable_joint_limits(limits)
    solver.enable_velocity_limits(limits)
    q0 = nominal(robot)
    names = list(robot.joint_names)
    if list(pr.model.names)[2:] != names or pr.model.nq != robot.nq + 7:
        raise RuntimeError(f"placo's joint order for {robot.name!r} differs from ours; cannot set its state by vector")
    for frame, _ in ROBOT_FRAMES[robot.name]:
        fr = robot.model.frames[robot.frame_id(frame)]
        name = fr.name if pr.model.existFrame(fr.name) else robot.model.frames[fr.parentFrame].name
        task = solver.add_position_task(name, robot.frame_position(q0, frame) + 0.05)
        task.configure(frame, "soft", 1.0)
    posture = solver.add_joints_task()
    posture.set_joints({n: float(v) for n, v in zip(names, q0)})
    posture.configure("posture", "soft", 1e-3)
    qfull = np.array(pr.state.q)  # [base position, base quaternion, joints]

    def step_vector(q: np.ndarray, qd: np.ndarray) -> None:
        qfull[7:] = q
        pr.state.q = qfull
        pr.update_kinematics()
        solver.solve(True)

    def step_set_joint(q: np.ndarray, qd: np.ndarray) -> None:
        for n, v in zip(names, q):
            pr.set_joint(n, float(v))
        pr.update_kinematics()
        solver.solve(True)

    return step_set_joint if set_joint else step_vector


def sim_speed(robot, seconds: float = 0.5, repeat: int = 3) -> float:
    """Simulated seconds per wall second: pybullet at 1 kHz under the ``bayes`` controller (limits on), through the
    control loop :func:`wbc.loop.run` — the median of ``repeat`` runs of ``seconds`` simulated seconds each,
    from rest at the nominal posture."""
    ctrl = controller(robot, make_solver("bayes"), limits=True)
    speeds = []
    with robots.BulletPlant(robot, dt=1e-3) as plant:
        for _ in range(repeat):
            t0 = time.perf_counter()
            out = run_loop(ctrl, plant, nominal(robot), None, seconds, mode="torque")
            speeds.append(seconds / (time.perf_counter() - t0))
            if not out.ok:
                raise WbcError(f"bench control: the {robot.name} loop stopped: {out.reason}")
    return float(np.median(speeds))


#: The floating-base rows: (label, solver, options, contact formulation).
FLOATING_SOLVERS: tuple[tuple[str, str, dict[str, Any], str], ...] = (
    ("bayes", "bayes", {}, "two_stage"),
    ("qp-daqp", "qp", {"backend": "daqp"}, "two_stage"),
    ("qp-daqp-joint", "qp", {"backend": "daqp"}, "joint"),
)
#: µ of the soles and the palm, the soles' size (m) in the floating-base rows.
FLOATING_CONTACTS = {"sole_mu": 0.8, "hand_mu": 0.5, "length": 0.16, "width": 0.072}


def floating_problem(robot) -> tuple[np.ndarray, list, list, list, list]:
    """``(q0, our contacts, our tasks, placo contacts, placo tasks)`` of the floating-base rows."""
    from wbc.contacts import PointContact, SurfaceContact

    q0 = robots.presets.icub_standing_configuration(robot)
    c = FLOATING_CONTACTS
    ours = [SurfaceContact(f, mu=c["sole_mu"], length=c["length"], width=c["width"]) for f in ("l_sole", "r_sole")]
    ours.append(PointContact("l_hand", mu=c["hand_mu"]))
    theirs = [{"kind": "planar", "frame": f, "length": c["length"], "width": c["width"], "mu": c["sole_mu"]}
              for f in ("l_sole", "r_sole")]
    theirs.append({"kind": "point", "frame": "l_hand", "mu": c["hand_mu"]})
    target = robot.frame_position(q0, "r_hand") + np.array([-0.05, 0.0, 0.05])
    tasks = [ExpertPDTask(robot, "r_hand", target=target, kp=100.0, cov=1e-3, name="r_hand")]
    placo_tasks = [{"kind": "position", "frame": "r_hand", "target": target, "kp": 100.0, "weight": 1e3},
                   {"kind": "posture", "target": q0[7:], "kp": 10.0, "weight": 1.0}]
    return q0, ours, tasks, theirs, placo_tasks


def floating_states(robot, q0: np.ndarray, frames: tuple[str, ...], n: int, seed: int) -> list:
    """Joint perturbations of ``q0`` (σ 0.02 rad) with velocities (σ 0.1 rad/s) projected so that ``frames`` rest."""
    rng = np.random.default_rng(seed)
    lo, hi = robot.position_limits
    out = []
    for _ in range(n):
        q = q0.copy()
        q[7:] = np.clip(q0[7:] + 0.02 * rng.standard_normal(robot.nv - 6), lo[6:], hi[6:])
        qd = np.zeros(robot.nv)
        qd[6:] = 0.1 * rng.standard_normal(robot.nv - 6)
        J = np.vstack([robot.frame_jacobian(q, f)[:3 if f == "l_hand" else 6] for f in frames])
        qd -= np.linalg.pinv(J) @ (J @ qd)
        out.append((q, qd))
    return out


def floating_rows(n_states: int = 200, seed: int = 0) -> list[dict[str, Any]]:
    """The ``icub_floating`` rows (module docstring)."""
    from comparisons.placo_dynamics import placo_dynamics_us

    robot = robots.load("icub", floating_base=True)
    q0, contacts, tasks, placo_contacts, placo_tasks = floating_problem(robot)
    states = floating_states(robot, q0, ("l_sole", "r_sole", "l_hand"), n_states, seed)
    try:
        placo_us = placo_dynamics_us(robot, placo_contacts, placo_tasks, states)
        placo_err = None
    except Exception as e:  # reported, not hidden
        placo_us, placo_err = float("nan"), str(e)
    rows = []
    for label, sname, opts, form in FLOATING_SOLVERS:
        ctrl = WholeBodyController(robot, PosturePrior(q0, kp=10.0, cov=1.0), tasks, make_solver(sname, **opts),
                                   contacts=contacts, contact_formulation=form, dt=1e-3)
        us = step_us(lambda q, qd: ctrl.step(q, qd, 0.0), states)
        # placo_us: for these rows the peer is placo's DynamicsSolver (the torque-level one), the same figure
        row = {"robot": "icub_floating", "solver": label, "limits": True, "contact_formulation": form,
               "step_us": us, "placo_dynamics_us": placo_us, "ratio_to_placo_dynamics": us / placo_us,
               "placo_us": placo_us, "ratio_to_placo": us / placo_us}
        if placo_err:
            row["placo_error"] = placo_err
        rows.append(row)
    return rows


def run(robot_names=tuple(ROBOT_FRAMES), n_states: int = 200, seed: int = 0, sim_seconds: float = 0.5,
        sim_repeat: int = 3, floating: bool = True, pose_collision: bool = True) -> dict[str, Any]:
    rows = []
    speed = {}
    for name in robot_names:
        robot = robots.load(name)
        rng = np.random.default_rng(seed)
        q0 = nominal(robot)
        lo, hi = robot.position_limits
        states = [(np.clip(q0 + 0.05 * rng.standard_normal(robot.nv), lo, hi), 0.1 * rng.standard_normal(robot.nv))
                  for _ in range(n_states)]
        for limits in (False, True):
            try:
                placo_us = step_us(placo_step(robot, limits=limits), states)
                placo_sj_us = step_us(placo_step(robot, set_joint=True, limits=limits), states)
            except Exception as e:  # reported, not hidden
                placo_us = placo_sj_us = float("nan")
                placo_err = str(e)
            else:
                placo_err = None
            for label, sname, opts in SOLVERS:
                ctrl = controller(robot, make_solver(sname, **opts), limits)
                us = step_us(lambda q, qd: ctrl.step(q, qd, 0.0), states)
                calls = calls_per_step(lambda q, qd: ctrl.step(q, qd, 0.0), states)
                row = {"robot": name, "solver": label, "limits": limits, "step_us": us, "calls_per_step": calls,
                       "placo_us": placo_us,
                       "ratio_to_placo": us / placo_us, "placo_set_joint_us": placo_sj_us,
                       "ratio_to_placo_set_joint": us / placo_sj_us}
                if label == "bayes" and not limits:
                    fl = floor_us(ctrl, states)
                    if fl is not None:
                        row["floor_us"] = fl
                        row["floor_ratio_to_placo"] = fl / placo_us
                if placo_err:
                    row["placo_error"] = placo_err
                rows.append(row)
        speed[name] = sim_speed(robot, sim_seconds, sim_repeat)
    rows += floating_rows(n_states, seed) if floating else []
    rows += pose_collision_rows(n_states, seed) if pose_collision else []
    return {"benchmark": "control", "rows": rows, "sim_speed": speed, "n_states": n_states, "kernel": KERNEL,
            "machine": machine_reference(),
            "note": "step = kinematics + tasks + solve + torques (Eq. 14); placo = state.q assignment + "
                    "KinematicsSolver update + solve; placo_set_joint = the same with set_joint per joint; "
                    "limits: ours the robot's position, velocity and torque limits, placo's its joint and "
                    "velocity limits"}


def table(result: dict[str, Any]) -> str:
    out = ["| robot | solver | limits | step µs | calls | placo µs | ratio | placo (set_joint) µs | ratio |",
           "|---|---|---|---|---|---|---|---|---|"]
    floating = [r for r in result["rows"] if r["robot"] == "icub_floating"]
    pose = [r for r in result["rows"] if r["robot"] == "iiwa_pose_collision"]
    for r in result["rows"]:
        if r["robot"] in ("icub_floating", "iiwa_pose_collision"):
            continue
        calls = r.get("calls_per_step")
        out.append(f"| {r['robot']} | {r['solver']} | {'on' if r['limits'] else 'off'} | {r['step_us']:.1f} | "
                   f"{'' if calls is None else f'{calls:.0f}'} | {r['placo_us']:.1f} | "
                   f"{r['ratio_to_placo']:.2f}× | {r['placo_set_joint_us']:.1f} | {r['ratio_to_placo_set_joint']:.2f}× |")
    if floating:
        out += ["", "| robot | solver | contacts | step µs | placo DynamicsSolver µs | ratio |", "|---|---|---|---|---|---|"]
        out += [f"| {r['robot']} | {r['solver']} | {r['contact_formulation']} | {r['step_us']:.1f} | "
                f"{r['placo_dynamics_us']:.1f} | {r['ratio_to_placo_dynamics']:.2f}× |" for r in floating]
    if pose:
        out += ["", "| robot | solver | collision pairs | step µs | placo DynamicsSolver µs | ratio |",
                "|---|---|---|---|---|---|"]
        out += [f"| {r['robot']} | {r['solver']} | {r['pairs']} | {r['step_us']:.1f} | {r['placo_us']:.1f} | "
                f"{r['ratio_to_placo']:.2f}× |" for r in pose]
    floors = [r for r in result["rows"] if "floor_us" in r]
    if floors:
        out += ["", "| robot | bayes step µs | its compiled calls alone µs (pinocchio's pass, cascade, rnea) | "
                "placo µs | floor ratio |", "|---|---|---|---|---|"]
        out += [f"| {r['robot']} | {r['step_us']:.1f} | {r['floor_us']:.1f} | {r['placo_us']:.1f} | "
                f"{r['floor_ratio_to_placo']:.2f}× |" for r in floors]
    out += ["", "| robot | simulated s per wall s (1 kHz pybullet + bayes) |", "|---|---|"]
    out += [f"| {k} | {v:.1f} |" for k, v in result["sim_speed"].items()]
    if "machine" in result:  # beside the ratios: what this machine's interpreter and numpy cost (issue 15)
        out += ["", describe_machine(result["machine"])]
    return "\n".join(out)


def main(json_path: str | None = None, quick: bool = False) -> dict[str, Any]:
    if quick:
        result = run(("planar7", "kuka_iiwa"), n_states=50, sim_seconds=0.2, sim_repeat=1, floating=False,
                     pose_collision=False)
    else:
        result = run(tuple(ROBOT_FRAMES))
    print(table(result))
    print(f"(bayes and damped on the {KERNEL} kernel)")
    if json_path:
        Path(json_path).write_text(json.dumps(result, indent=2))
        print(f"wrote {json_path}")
    return result
