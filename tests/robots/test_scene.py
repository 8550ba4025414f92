"""Scenes in recordings (robots.scene) and the loop's watchers (wbc.loop.watching); no meshcat here."""

from __future__ import annotations

import json

import numpy as np
import pytest

import robots
from robots.scene import RobotSpec, Replay, Scene, Shape, capture, load_replay, save_replay
from tasks import PosturePrior
from wbc.controller import WholeBodyController
from wbc.errors import FileFormatError, InputError
from wbc.loop import Observer, run, watching
from wbc.recorder import Recorder


@pytest.fixture(scope="module")
def planar():
    return robots.load("planar7", gravity=(0.0, 0.0, 0.0))


def _controller(robot, q_goal):
    return WholeBodyController(robot, PosturePrior(q_goal, kp=5.0, cov=1.0), [], "bayes", limits=None)


def test_the_scene_holds_each_obstacle_where_pybullet_has_it():
    """Sphere, rotated box and table read back from pybullet: centre, half extents, orientation, colour.

    pybullet keeps poses in float32 (0.6 comes back as 0.6000000238): 1e-6 m."""
    robot = robots.load("kuka_iiwa")
    yaw = np.pi / 5
    quat = (0.0, 0.0, np.sin(yaw / 2), np.cos(yaw / 2))
    with robots.BulletPlant(robot) as plant:
        s = plant.world.add_sphere([0.5, 0.0, 0.6], 0.1, rgba=(0, 1, 0, 0.5))
        b = plant.world.add_box([0.2, -0.4, 0.3], [0.05, 0.1, 0.15], orientation=quat)
        t = plant.world.add_table([0.7, 0.3], [0.6, 0.4], 0.5, top_thickness=0.04, leg_width=0.05)
        plant.world.add_floor()
        scene = Scene.of(robot, plant)
    shapes = {sh.name: sh for sh in scene.shapes}
    assert set(shapes) == {f"sphere_{s}", f"box_{b}", *(f"table_{t}_{i}" for i in range(5))}
    sphere, box = shapes[f"sphere_{s}"], shapes[f"box_{b}"]
    assert sphere.kind == "sphere" and sphere.size == pytest.approx((0.1,), abs=1e-6)
    assert sphere.position == pytest.approx((0.5, 0.0, 0.6), abs=1e-6)
    assert sphere.rgba == pytest.approx((0, 1, 0, 0.5), abs=1e-6)
    assert box.size == pytest.approx((0.05, 0.1, 0.15), abs=1e-6)
    R = box.transform()[:3, :3]
    assert R @ [1, 0, 0] == pytest.approx([np.cos(yaw), np.sin(yaw), 0], abs=1e-6)
    top = shapes[f"table_{t}_0"]
    assert top.size == pytest.approx((0.3, 0.2, 0.02), abs=1e-6)
    assert top.position == pytest.approx((0.7, 0.3, 0.48), abs=1e-6)  # upper surface at 0.5 m
    legs = [shapes[f"table_{t}_{i}"] for i in range(1, 5)]
    assert sorted((round(l.position[0], 4), round(l.position[1], 4)) for l in legs) == [
        (0.425, 0.125), (0.425, 0.475), (0.975, 0.125), (0.975, 0.475)]
    assert all(l.position[2] == pytest.approx(0.23, abs=1e-6) for l in legs)  # half of (0.5 - 0.04)
    assert scene.floor_height == 0.0
    assert scene.robot.name == "kuka_iiwa" and scene.robot.fixed_base and scene.robot.nq == 7
    assert scene.robot.preset == "kuka_iiwa"


def test_the_scene_is_found_behind_a_faulty_plant_and_a_kinematic_plant_without_geometry_has_none(planar):
    with robots.KinematicPlant(planar) as plant:
        assert Scene.of(planar, plant).shapes == ()  # no geometry query yet: no pybullet world, no obstacle
        plant.add_sphere([1.0, 2.0, 0.0], 0.2)
        faulty = robots.with_faults(plant, robots.faults.Delay(steps=2))
        (sphere,) = Scene.of(planar, faulty).shapes
    assert sphere.position == pytest.approx((1.0, 2.0, 0.0), abs=1e-6)


def test_a_loose_box_is_placed_by_its_link_frame_not_its_centre_of_mass():
    """A box with mass whose pybullet inertial frame is its centre: the shape sits where it was created."""
    robot = robots.load("kuka_iiwa")
    with robots.BulletPlant(robot) as plant:
        plant.world.add_box([0.4, 0.4, 0.05], [0.05, 0.05, 0.05], mass=1.0, solid=True)
        (box,) = Scene.of(robot, plant).shapes
    assert box.position == pytest.approx((0.4, 0.4, 0.05), abs=1e-6)


def test_a_scene_survives_json_exactly(planar):
    with robots.KinematicPlant(planar) as plant:
        plant.add_sphere([2.0, 1.0, 0.0], 0.3)
        scene = Scene.of(planar, plant)
    again = Scene.from_dict(json.loads(json.dumps(scene.as_dict())))
    assert again == scene
    assert again.shapes[0].size == (0.3,)


def test_a_newer_or_malformed_scene_is_refused_with_the_reason(planar):
    d = Scene.of(planar).as_dict()
    with pytest.raises(FileFormatError, match="version 2 is newer"):
        Scene.from_dict({**d, "version": 2}, "x.npz")
    with pytest.raises(FileFormatError, match="malformed"):
        Scene.from_dict({**d, "shapes": [{"name": "s", "kind": "cone", "size": [1], "position": [0, 0, 0]}]})
    with pytest.raises(FileFormatError, match="malformed.*robot"):
        Scene.from_dict({"version": 1})
    with pytest.raises(InputError, match="size must be positive"):
        Shape("s", "sphere", (0.0,), (0, 0, 0))


def test_the_robot_is_rebuilt_from_the_stored_urdf_when_its_file_is_gone(planar, tmp_path):
    """The URDF's text in the scene is enough: same kinematics at random configurations."""
    spec = RobotSpec.of(planar)
    gone = RobotSpec(spec.name, str(tmp_path / "moved.urdf"), spec.urdf, spec.fixed_base, spec.nq)
    rebuilt = gone.load()
    rng = np.random.default_rng(3)
    for q in rng.uniform(-2, 2, (5, planar.nq)):
        assert rebuilt.frame_position(q, "link_7") == pytest.approx(planar.frame_position(q, "link_7"), abs=1e-12)
    wrong = RobotSpec(spec.name, spec.urdf_path, spec.urdf, spec.fixed_base, spec.nq + 1)
    with pytest.raises(FileFormatError, match="nq = 7, the recording's has 8"):
        wrong.load()


def test_the_floating_icub_is_rebuilt_with_its_free_flyer():
    robot = robots.load("icub", floating_base=True)
    spec = RobotSpec.of(robot)
    assert (spec.preset, dict(spec.preset_options), spec.fixed_base, spec.nq) == ("icub", {"floating_base": True},
                                                                                  False, 39)
    assert spec.load().nq == 39


def test_capture_keeps_the_states_of_a_run_at_its_period_first_and_last_included(planar):
    """The kept states are the loop's own: equal to the recorder's at the same steps, and the run's last."""
    q0 = np.zeros(planar.nq)
    ctl = _controller(planar, np.full(planar.nq, 0.2))
    rec = Recorder()
    with robots.KinematicPlant(planar, dt=0.005) as plant, capture(period=0.02) as runs:
        out = run(ctl, plant, q0, None, 0.11, rec, mode="acceleration")  # 22 steps: the end is off the 20 ms grid
    (cap,) = runs
    assert out.ok, out.reason
    replay = cap.replay()
    data = rec.arrays()
    assert replay.label == "000-bayes-posture" and cap.result is out
    assert replay.t[0] == 0.0 and replay.t[-1] == pytest.approx(out.t_end) == pytest.approx(0.11)
    assert replay.t.size == 7  # 0, 0.02, ..., 0.1, and the last state at 0.11 s
    assert np.array_equal(replay.q[-1], out.q)
    assert np.diff(replay.t)[:-1] == pytest.approx(0.02)          # every 4th step of 5 ms
    kept = [int(round(t / 0.005)) for t in replay.t[:-1]]
    assert np.array_equal(replay.q[:-1], data["q"][kept])
    assert (replay.q[-1] > 0).all()  # moved towards the goal


def test_watchers_nest_and_leave_with_their_block(planar):
    seen: list[str] = []

    class Count(Observer):
        def __init__(self, tag):
            self.tag = tag

        def end(self, rollout):
            seen.append(self.tag)

    ctl = _controller(planar, np.zeros(planar.nq))
    with robots.KinematicPlant(planar, dt=0.01) as plant:
        with watching(lambda c, p: Count("outer")):
            with watching(lambda c, p: None):  # a factory may decline
                with watching(lambda c, p: Count("inner")):
                    run(ctl, plant, np.zeros(planar.nq), None, 0.02, mode="acceleration")
            run(ctl, plant, np.zeros(planar.nq), None, 0.02, mode="acceleration")
        run(ctl, plant, np.zeros(planar.nq), None, 0.02, mode="acceleration")
    assert seen == ["outer", "inner", "outer"]
    with pytest.raises(InputError, match="callable"):
        with watching(3):
            pass


def test_a_replay_file_round_trips_exactly_and_old_recordings_need_a_robot(planar, tmp_path):
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.01, 0.03, 30))
    q = rng.normal(size=(30, planar.nq))
    with robots.KinematicPlant(planar) as plant:
        plant.add_sphere([1.0, 1.0, 0.0], 0.2)
        replay = Replay(t, q, Scene.of(planar, plant), "mine")
    path = save_replay(tmp_path / "r.npz", replay)
    back = load_replay(path)
    assert np.array_equal(back.t, t) and np.array_equal(back.q, q)  # float64 bits
    assert back.scene == replay.scene and back.label == "mine"

    plain = Recorder(meta={"robot": "planar7"})
    for tk, qk in zip(t, q):
        plain.append(t=tk, q=qk)
    plain.save(tmp_path / "old.npz")
    with pytest.raises(FileFormatError, match="no 'scene'.*--robot"):
        load_replay(tmp_path / "old.npz")
    assert load_replay(tmp_path / "old.npz", planar).scene.robot.name == "planar7"

    other = Recorder(meta={"scene": replay.scene.as_dict()})
    other.append(t=0.0, qd=np.zeros(planar.nq))
    other.save(tmp_path / "noq.npz")
    with pytest.raises(FileFormatError, match="no 'q'"):
        load_replay(tmp_path / "noq.npz")


def test_a_replay_refuses_columns_that_do_not_fit_its_robot(planar):
    scene = Scene.of(planar)
    with pytest.raises(InputError, match="q has 6 columns.*nq = 7"):
        Replay(np.arange(3.0), np.zeros((3, 6)), scene)
    with pytest.raises(InputError, match="strictly increasing"):
        Replay(np.array([0.0, 0.0]), np.zeros((2, 7)), scene)



def test_meshcat_is_imported_only_inside_the_viewer_functions_and_never_by_the_engine():
    """Read from the source (ast): no module imports meshcat (or pinocchio.visualize) at its top level,
    and only robots/viewer.py imports it at all; so ``import robots``, the scene, the command line and
    every headless run never need it."""
    import ast
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]

    def viewer_imports(tree):
        for node in ast.walk(tree):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            if any(n.split(".")[0] == "meshcat" or n.startswith("pinocchio.visualize") for n in names):
                yield node

    where = {}
    for pkg in ("wbc", "robots", "tasks", "comparisons"):
        for path in sorted((root / pkg).rglob("*.py")):
            text = path.read_text()
            if "meshcat" not in text and "visualize" not in text:  # no import of either: nothing to parse
                continue
            tree = ast.parse(text, str(path))
            found = list(viewer_imports(tree))
            top = [n for n in found if n in tree.body]
            assert not top, f"{path.relative_to(root)} imports meshcat at its top level (line {top[0].lineno})"
            if found:
                where[str(path.relative_to(root))] = len(found)
    assert set(where) == {"robots/viewer.py"}, where
