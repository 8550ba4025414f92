"""What a replay needs besides ``q(t)``: the robot and the static scene, as plain JSON.

A rollout saved for the viewer is an ordinary recording (:mod:`wbc.recorder`,
format ``wbc.recording``) with the channels ``t`` (s) and ``q`` (nq,) and a
``"scene"`` object in its ``meta`` (docs/files.md, "Scenes in recordings")::

    rec = Recorder(meta={"scene": Scene.of(robot, plant).as_dict()})
    run(controller, plant, q0, None, duration, rec)
    rec.save("run.npz")                    # then:  wbc view run.npz

or, in one call, :func:`save_replay` / :func:`load_replay`.  :func:`capture`
records every :func:`wbc.loop.run` inside a ``with`` block (the
experiments' rollouts, unchanged): ``wbc compare EXPERIMENT --view`` uses it.

A :class:`Scene` holds

* the robot (:class:`RobotSpec`): its name, the URDF's path *and text*, the
  base (fixed or a free flyer: pinocchio's convention, ``q = [p, quaternion
  (x, y, z, w), joints]``), the package directories of its meshes, and the
  preset it came from when it is one of :data:`robots.PRESETS`;
* the floor (its height, m, and colour) if the plant's world has one;
* every obstacle of the plant's world as primitive shapes (:class:`Shape`:
  spheres and boxes, a table as its five boxes), each with its world pose
  (position, m; unit quaternion ``(x, y, z, w)``) and colour, read back from
  pybullet's own visual shapes — the shapes the distances were measured on.

Static only: a loose box's pose is that at the start of the run.
:meth:`RobotSpec.load` rebuilds a robot whose ``q`` has the recorded layout:
from the URDF's path when it exists on this machine, else from the preset,
else from the stored text (then meshes given by relative paths are lost).
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from wbc.errors import FileFormatError, InputError
from wbc.loop import Observer, RolloutResult, watching
from wbc.recorder import Recorder

from .model import PinocchioRobot

#: Version of the ``meta["scene"]`` layout written by :meth:`Scene.as_dict`.
SCENE_VERSION = 1
#: Shape kinds a scene holds.
SHAPE_KINDS = ("sphere", "box")
#: s: the default spacing of the states :func:`capture` keeps (50 frames per second of the rollout).
FRAME_PERIOD = 0.02

#: robot name -> (preset, options) for the presets whose name differs from the robot's
_PRESET_OF_NAME = {"icub_floating": ("icub", {"floating_base": True})}


def _floats(value: Any, n: int, what: str) -> list[float]:
    try:
        a = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise InputError(f"{what} must be {n} numbers, got {value!r}") from None
    if a.size != n or not np.isfinite(a).all():
        raise InputError(f"{what} must be {n} finite numbers, got {value!r}")
    return [float(x) for x in a]


@dataclass(frozen=True)
class Shape:
    """A primitive in the world: a sphere (``size = (radius,)``, m) or a box (``size`` = half extents (3,), m).

    ``position`` (3,) m and ``quaternion`` (x, y, z, w) place its centre in the world; ``rgba`` in [0, 1].
    """

    name: str
    kind: str
    size: tuple[float, ...]
    position: tuple[float, float, float]
    quaternion: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
    rgba: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.6)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name or "/" in self.name:
            raise InputError(f"a shape's name must be a non-empty string without '/', got {self.name!r}")
        if self.kind not in SHAPE_KINDS:
            raise InputError(f"shape {self.name!r}: kind must be one of {SHAPE_KINDS}, got {self.kind!r}")
        size = _floats(self.size, 1 if self.kind == "sphere" else 3, f"shape {self.name!r}: size")
        if min(size) <= 0:
            raise InputError(f"shape {self.name!r}: size must be positive (m), got {size}")
        quat = _floats(self.quaternion, 4, f"shape {self.name!r}: quaternion")
        norm = math.sqrt(sum(x * x for x in quat))
        if not norm > 0:
            raise InputError(f"shape {self.name!r}: quaternion must be non-zero, got {quat}")
        object.__setattr__(self, "size", tuple(size))
        object.__setattr__(self, "position", tuple(_floats(self.position, 3, f"shape {self.name!r}: position")))
        object.__setattr__(self, "quaternion", tuple(x / norm for x in quat))
        rgba = _floats(self.rgba, 4, f"shape {self.name!r}: rgba")
        object.__setattr__(self, "rgba", tuple(min(1.0, max(0.0, x)) for x in rgba))

    def as_dict(self) -> dict[str, Any]:
        return {"name": self.name, "kind": self.kind, "size": list(self.size), "position": list(self.position),
                "quaternion": list(self.quaternion), "rgba": list(self.rgba)}

    @staticmethod
    def from_dict(d: Mapping[str, Any]) -> "Shape":
        return Shape(d["name"], d["kind"], tuple(d["size"]), tuple(d["position"]),
                     tuple(d.get("quaternion", (0, 0, 0, 1))), tuple(d.get("rgba", (1, 0, 0, 0.6))))

    def transform(self) -> np.ndarray:
        """(4, 4) the shape's pose in the world (homogeneous, m)."""
        x, y, z, w = self.quaternion
        T = np.eye(4)
        T[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
        T[:3, 3] = self.position
        return T


@dataclass(frozen=True)
class RobotSpec:
    """Enough to rebuild a robot with the recorded ``q`` layout (see the module docstring)."""

    name: str
    urdf_path: str
    urdf: str
    fixed_base: bool
    nq: int
    package_dirs: tuple[str, ...] = ()
    preset: str | None = None
    preset_options: Mapping[str, Any] = field(default_factory=dict)

    @staticmethod
    def of(robot: PinocchioRobot) -> "RobotSpec":
        from .presets import PRESETS

        preset, options = _PRESET_OF_NAME.get(robot.name, (robot.name, {}))
        path = Path(robot.urdf_path)
        try:
            text = path.read_text()
        except OSError as e:
            raise FileFormatError(path, f"the robot's URDF cannot be read for the scene: {e}") from None
        return RobotSpec(robot.name, str(path), text, robot.fixed_base, robot.nq, tuple(robot.package_dirs),
                         preset if preset in PRESETS else None, dict(options) if preset in PRESETS else {})

    def as_dict(self) -> dict[str, Any]:
        return {"name": self.name, "urdf_path": self.urdf_path, "urdf": self.urdf, "fixed_base": self.fixed_base,
                "nq": self.nq, "package_dirs": list(self.package_dirs), "preset": self.preset,
                "preset_options": dict(self.preset_options)}

    @staticmethod
    def from_dict(d: Mapping[str, Any]) -> "RobotSpec":
        return RobotSpec(str(d["name"]), str(d["urdf_path"]), str(d["urdf"]), bool(d["fixed_base"]), int(d["nq"]),
                         tuple(str(p) for p in d.get("package_dirs", ())), d.get("preset"),
                         dict(d.get("preset_options", {})))

    def load(self) -> PinocchioRobot:
        """The robot: from ``urdf_path`` if that file exists, else the preset, else the stored URDF text.

        :class:`~wbc.errors.FileFormatError` if the rebuilt robot's ``nq`` differs from the recorded one.
        """
        from . import load as load_preset
        from . import urdf as _urdf
        from .loading import from_urdf

        if Path(self.urdf_path).is_file():
            robot = from_urdf(self.urdf_path, fixed_base=self.fixed_base, name=self.name,
                              package_dirs=self.package_dirs)
        elif self.preset is not None:
            robot = load_preset(self.preset, **self.preset_options)
        else:
            path = _urdf.write_unique(self.urdf, f"scene-{self.name}")
            robot = from_urdf(path, fixed_base=self.fixed_base, name=self.name, package_dirs=self.package_dirs)
        if robot.nq != self.nq:
            raise FileFormatError(self.urdf_path, f"the robot {self.name!r} rebuilt for the scene has nq = "
                                                  f"{robot.nq}, the recording's has {self.nq}")
        return robot


@dataclass(frozen=True)
class Scene:
    """The robot, the floor (``floor_height`` m, or None) and the obstacles of a rollout."""

    robot: RobotSpec
    shapes: tuple[Shape, ...] = ()
    floor_height: float | None = None
    floor_rgba: tuple[float, float, float, float] = (0.8, 0.8, 0.8, 1.0)

    def __post_init__(self) -> None:
        names = [s.name for s in self.shapes]
        if len(set(names)) != len(names):
            raise InputError(f"scene shapes need distinct names, got {names}")

    @staticmethod
    def of(robot: PinocchioRobot, plant: Any = None) -> "Scene":
        """The scene of ``robot`` in ``plant``'s pybullet world (a plant, a faulty plant around one, a
        :class:`robots.geometry.BulletWorld`, or None for the robot alone)."""
        world = _world_of(plant)
        shapes: list[Shape] = []
        floor = None
        if world is not None:
            shapes = list(_obstacle_shapes(world))
            floor = world.floor
        return Scene(RobotSpec.of(robot), tuple(shapes),
                     None if floor is None else float(floor.height),
                     (0.8, 0.8, 0.8, 1.0) if floor is None else tuple(floor.rgba))

    def as_dict(self) -> dict[str, Any]:
        """Plain JSON: ``{"version": 1, "robot": {...}, "shapes": [...], "floor": {...} | None}``."""
        floor = None if self.floor_height is None else {"height": self.floor_height, "rgba": list(self.floor_rgba)}
        return {"version": SCENE_VERSION, "robot": self.robot.as_dict(),
                "shapes": [s.as_dict() for s in self.shapes], "floor": floor}

    @staticmethod
    def from_dict(d: Any, source: object = "scene") -> "Scene":
        """The inverse of :meth:`as_dict`; :class:`~wbc.errors.FileFormatError` (naming ``source``) otherwise."""
        if not isinstance(d, Mapping):
            raise FileFormatError(source, f"meta 'scene' must be a JSON object, got {type(d).__name__}")
        version = d.get("version")
        if not isinstance(version, int) or isinstance(version, bool) or version < 1:
            raise FileFormatError(source, f"meta 'scene' has version {version!r}, expected an integer >= 1")
        if version > SCENE_VERSION:
            raise FileFormatError(source, f"meta 'scene' version {version} is newer than this code reads "
                                          f"(<= {SCENE_VERSION}); upgrade probprio-wbc")
        try:
            floor = d.get("floor")
            return Scene(RobotSpec.from_dict(d["robot"]), tuple(Shape.from_dict(s) for s in d.get("shapes", ())),
                         None if floor is None else float(floor["height"]),
                         (0.8, 0.8, 0.8, 1.0) if floor is None else tuple(floor.get("rgba", (0.8, 0.8, 0.8, 1.0))))
        except (KeyError, TypeError, ValueError) as e:  # InputError is a ValueError
            raise FileFormatError(source, f"meta 'scene' is malformed: {type(e).__name__}: {e}") from None


def _world_of(plant: Any) -> Any:
    """The :class:`~robots.geometry.BulletWorld` behind ``plant`` (through fault wrappers), or None."""
    from .geometry import BulletWorld

    seen = 0
    while plant is not None and seen < 10:
        if isinstance(plant, BulletWorld):
            return plant
        world = getattr(plant, "_world", None)
        if isinstance(world, BulletWorld):
            return world
        plant, seen = getattr(plant, "plant", None), seen + 1
    return None


def _mul(pa, qa, pb_, qb):
    """Compose two poses (position, quaternion x y z w): ``a ∘ b``."""
    import pybullet as pb

    return pb.multiplyTransforms(pa, qa, pb_, qb)


def _obstacle_shapes(world: Any) -> Iterator[Shape]:
    """Every obstacle of ``world`` as shapes, read from pybullet (visual shapes in the world frame)."""
    import pybullet as pb

    c = world.client
    for body, kind in sorted(world.obstacles.items()):
        pos, orn = pb.getBasePositionAndOrientation(body, physicsClientId=c)  # the base's inertial frame
        info = pb.getDynamicsInfo(body, -1, physicsClientId=c)
        inv = pb.invertTransform(info[3], info[4])
        link_pos, link_orn = _mul(pos, orn, *inv)  # the base link's frame, which the visual frames refer to
        visuals = pb.getVisualShapeData(body, physicsClientId=c)
        for i, v in enumerate(visuals):
            geom, dims, local_pos, local_orn, rgba = v[2], v[3], v[5], v[6], v[7]
            p, o = _mul(link_pos, link_orn, local_pos, local_orn)
            name = f"{kind}_{body}" + (f"_{i}" if len(visuals) > 1 else "")
            if geom == pb.GEOM_SPHERE:
                yield Shape(name, "sphere", (dims[0],), p, o, rgba)
            elif geom == pb.GEOM_BOX:
                yield Shape(name, "box", tuple(0.5 * d for d in dims[:3]), p, o, rgba)
            # other pybullet shapes (meshes, capsules) are not made by BulletWorld: left out


# ------------------------------------------------------------------------------------- replays
@dataclass(frozen=True, eq=False)
class Replay:
    """A rollout to show: times ``t`` (T,) s, configurations ``q`` (T, nq), its :class:`Scene`, a ``label``."""

    t: np.ndarray
    q: np.ndarray
    scene: Scene
    label: str = "rollout"

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=float)
        q = np.asarray(self.q, dtype=float)
        if t.ndim != 1 or q.ndim != 2 or q.shape[0] != t.size or t.size == 0:
            raise InputError(f"a replay needs t (T,) and q (T, nq) with T >= 1, got {t.shape} and {q.shape}")
        if q.shape[1] != self.scene.robot.nq:
            raise InputError(f"replay {self.label!r}: q has {q.shape[1]} columns, the robot "
                             f"{self.scene.robot.name!r} has nq = {self.scene.robot.nq}")
        if not (np.isfinite(t).all() and np.isfinite(q).all()):
            raise InputError(f"replay {self.label!r}: t and q must be finite")
        if t.size > 1 and not (np.diff(t) > 0).all():
            raise InputError(f"replay {self.label!r}: t must be strictly increasing")
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "q", q)

    def recorder(self) -> Recorder:
        """A :class:`~wbc.recorder.Recorder` holding ``t``, ``q`` and the scene (``meta["scene"]``)."""
        rec = Recorder(meta={"scene": self.scene.as_dict(), "label": self.label})
        for t, q in zip(self.t, self.q):
            rec.append(t=t, q=q)
        return rec


def save_replay(path: str | os.PathLike, replay: Replay) -> Path:
    """Write ``replay`` as a ``wbc.recording`` file (channels ``t``, ``q``; meta ``scene``, ``label``)."""
    return replay.recorder().save(path)


def load_replay(path: str | os.PathLike, robot: PinocchioRobot | None = None) -> Replay:
    """A recording with channels ``t`` and ``q`` and its scene (``meta["scene"]``), as a :class:`Replay`.

    A recording without a scene (any older one) needs ``robot`` (then the scene is that robot alone).
    :class:`~wbc.errors.FileFormatError` names the file and what is missing.
    """
    data, meta = Recorder.load(path)
    missing = [c for c in ("t", "q") if c not in data]
    if missing:
        raise FileFormatError(path, f"a replay needs the channels 't' and 'q'; this recording has no "
                                    f"{' and '.join(repr(m) for m in missing)} (it has {sorted(data)})")
    if "scene" in meta:
        scene = Scene.from_dict(meta["scene"], path)
    elif robot is not None:
        scene = Scene(RobotSpec.of(robot))
    else:
        raise FileFormatError(path, "the recording has no 'scene' in its meta (saved without one): name the "
                                    "robot (wbc view FILE --robot NAME)")
    t, q = data["t"], data["q"]
    if t.ndim != 1 or q.ndim != 2 or q.shape[1] != scene.robot.nq:
        raise FileFormatError(path, f"channels t {t.shape} and q {q.shape} do not fit the robot "
                                    f"{scene.robot.name!r} (nq = {scene.robot.nq})")
    try:
        return Replay(t, q, scene, str(meta.get("label", Path(path).stem)))
    except InputError as e:
        raise FileFormatError(path, str(e)) from None


class ReplayCapture(Observer):
    """Keeps every state at least ``period`` s after the last kept one (the first and the last always)."""

    def __init__(self, scene: Scene, period: float, label: str):
        self.scene, self.period, self.label = scene, float(period), label
        self.t: list[float] = []
        self.q: list[np.ndarray] = []
        self._last: tuple[float, np.ndarray] | None = None
        self.result: RolloutResult | None = None

    def state(self, k: int, t: float, q: np.ndarray, qd: np.ndarray) -> None:
        if not self.t or t - self.t[-1] >= self.period - 1e-9:
            self.t.append(float(t))
            self.q.append(np.array(q, dtype=float))
            self._last = None
        else:
            self._last = (float(t), np.array(q, dtype=float))

    def end(self, rollout: RolloutResult) -> None:
        if self._last is not None:
            self.t.append(self._last[0])
            self.q.append(self._last[1])
            self._last = None
        self.result = rollout

    def replay(self) -> Replay:
        return Replay(np.array(self.t), np.array(self.q), self.scene, self.label)


@contextmanager
def capture(period: float = FRAME_PERIOD) -> Iterator[list[ReplayCapture]]:
    """Within the block, every :func:`wbc.loop.run` whose robot is a :class:`PinocchioRobot` is captured:
    yields the list that gains one :class:`ReplayCapture` per run (``.replay()`` after the run ends),
    labelled ``<k>-<solver>-<prior task>`` (``000-bayes-posture``, ``001-damped-avoid_joint``, ... ``k`` in
    the order the runs started).

    ``period`` s: the spacing of the kept states (default :data:`FRAME_PERIOD`, 50 per second).
    """
    if not (isinstance(period, (int, float)) and math.isfinite(period) and period >= 0):
        raise InputError(f"period must be a finite number of seconds >= 0, got {period!r}")
    captured: list[ReplayCapture] = []

    def factory(controller: Any, plant: Any) -> Observer | None:
        robot = getattr(controller, "robot", None)
        if not isinstance(robot, PinocchioRobot):
            return None
        solver = getattr(getattr(controller, "solver", None), "name", "run")
        prior = getattr(getattr(controller, "prior_task", None), "name", None)
        label = f"{len(captured):03d}-{solver}" + (f"-{prior}" if isinstance(prior, str) and prior else "")
        cap = ReplayCapture(Scene.of(robot, plant), period, label.replace("/", "_"))
        captured.append(cap)
        return cap

    with watching(factory):
        yield captured
