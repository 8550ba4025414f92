"""The robot and its scene in the browser, through meshcat; a saved rollout replayed with a time slider.

::

    from robots.viewer import Viewer
    from robots.scene import load_replay
    with Viewer() as v:                       # starts a meshcat server on localhost (a subprocess)
        v.add(load_replay("run.npz"))          # the robot's visual meshes and the scene's obstacles
        v.animate()                            # one meshcat animation: play / pause / time slider
        print(v.url)                           # open it in a browser; v.static_html() is a standalone file

or from the command line, ``wbc view run.npz [more.npz | DIR ...] [--html FILE] [--open]``.

meshcat is imported when a :class:`Viewer` is made, never at import time:
nothing headless needs it.

The replay is a meshcat *animation* (``meshcat.animation.Animation``), not a
slider driving ``set_transform`` from Python: the whole trajectory goes to the
browser once, which then plays and scrubs it by itself (meshcat's "Animations"
panel: play, pause, a time slider, speed, loop).  It keeps working after the
Python side stops sending, survives a page reload (the server keeps the
scene), and goes into the standalone HTML of :meth:`Viewer.static_html` —
``wbc view --html`` writes a file that replays without any server.  A slider
would need the Python process alive and one round trip per frame, and
meshcat 0.3.2's Python API has no slider control.

Keys are placed at the recorded times, ``key = (t − t_0) · fps`` frames
(three.js divides by ``fps``), so the replay plays in real time whatever the
spacing of the states.  Each added replay is its own node
``/meshcat/rollouts/<label>`` of meshcat's scene tree: several rollouts of
one trial play together on one time axis, and the "Scene" panel shows or
hides each one (the first is shown, the others start hidden unless
``visible=True``).  The obstacles and the floor go under
``/meshcat/scene/`` once (from the first replay's scene).

The robot's placement at ``q``: for each visual geometry of the URDF (read
by pinocchio, ``buildGeomFromUrdf`` with the robot's package directories),
``T = oMg(q) · diag(meshScale, 1)`` — the world pose of the geometry times
its mesh scale, as pinocchio's own ``MeshcatVisualizer`` places it (its
loader puts the meshes and primitives into meshcat).
"""

from __future__ import annotations

import contextlib
import math
import subprocess
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from wbc.errors import InputError, WbcError

from wbc.loop import Observer, RolloutResult, watching

from .model import PinocchioRobot
from .scene import FRAME_PERIOD, Replay, ReplayCapture, Scene

#: frames per second of the animation's clock (key times are ``t · FPS``; only the keys' times matter)
FPS = 50.0


def _meshcat() -> Any:
    """meshcat and its submodules, imported on first use; a clear error if it is missing."""
    import warnings

    try:
        with warnings.catch_warnings():  # meshcat 0.3.2 imports zmq.eventloop.ioloop, deprecated by pyzmq
            warnings.simplefilter("ignore", DeprecationWarning)
            import meshcat
            import meshcat.animation
            import meshcat.geometry
    except ImportError as e:
        raise WbcError(f"the viewer needs meshcat (pip install meshcat==0.3.2, a dependency of placo): {e}") from e
    return meshcat


def _color(rgba: Sequence[float]) -> int:
    r, g, b = (int(round(255 * min(1.0, max(0.0, float(c))))) for c in rgba[:3])
    return (r << 16) | (g << 8) | b


@dataclass
class _Robot:
    """One replay in the viewer: its pinocchio visualizer (model, data, visual geometry) and its node."""

    label: str
    replay: Replay
    viz: Any
    nodes: list[tuple[str, int, np.ndarray]]  # (meshcat path, geometry id, 4x4 scale)

    def transforms(self, q: np.ndarray) -> list[tuple[str, np.ndarray]]:
        """``[(node, T)]``: every visual geometry's world pose at ``q`` (m), times its mesh scale."""
        import pinocchio as pin

        viz = self.viz
        pin.forwardKinematics(viz.model, viz.data, q)
        pin.updateGeometryPlacements(viz.model, viz.data, viz.visual_model, viz.visual_data)
        return [(path, viz.visual_data.oMg[gid].homogeneous @ S) for path, gid, S in self.nodes]


class Viewer:
    """A meshcat window holding replays (see the module docstring).

    ``zmq_url=None`` starts a meshcat server as a subprocess on localhost
    (stopped by :meth:`close`, or at the end of a ``with`` block); a URL
    (``tcp://127.0.0.1:6000``) connects to a running ``meshcat-server``.
    ``open=True`` opens the page in the default browser.
    """

    def __init__(self, zmq_url: str | None = None, *, open: bool = False):
        meshcat = _meshcat()
        try:
            with contextlib.redirect_stdout(None):  # meshcat prints the URL; we keep it in .url
                self._vis = meshcat.Visualizer(zmq_url=zmq_url)
        except Exception as e:  # noqa: BLE001 - a server that does not start is the viewer's failure
            raise WbcError(f"the meshcat server could not start or be reached ({zmq_url or 'a local subprocess'}): "
                           f"{type(e).__name__}: {e}") from e
        self._robots: dict[str, _Robot] = {}
        self._scene: Scene | None = None
        self._closed = False
        if open:
            self._vis.open()

    # ----------------------------------------------------------------- the window
    @property
    def url(self) -> str:
        """The page to open in a browser (``http://127.0.0.1:7000/static/`` for the first server)."""
        return self._vis.url()

    @property
    def zmq_url(self) -> str:
        return self._vis.window.zmq_url

    @property
    def server_process(self) -> subprocess.Popen | None:
        """The meshcat server this viewer started (None when it connected to a running one)."""
        return getattr(self._vis.window, "server_proc", None)

    @property
    def labels(self) -> tuple[str, ...]:
        return tuple(self._robots)

    def static_html(self) -> str:
        """The scene as one standalone HTML page (the server's copy: objects, transforms, the animation)."""
        return self._vis.static_html()

    def serve(self) -> None:
        """Block until Ctrl-C (or until the server this viewer started stops); the page stays live."""
        try:
            while self.server_process is None or self.server_process.poll() is None:
                time.sleep(0.5)
        except KeyboardInterrupt:
            pass

    def clear(self) -> None:
        """Remove every replay, the scene and the animation (the server and the page stay)."""
        self._vis.delete()
        self._robots.clear()
        self._scene = None

    def close(self) -> None:
        """Stop the server this viewer started (idempotent) and close the connection."""
        if self._closed:
            return
        self._closed = True
        window = self._vis.window
        with contextlib.suppress(Exception):
            window.zmq_socket.close(linger=0)
        proc = self.server_process
        if proc is not None and proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
        if proc is not None:
            for stream in (proc.stdout, proc.stderr):
                if stream is not None:
                    stream.close()

    def __enter__(self) -> "Viewer":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    # ----------------------------------------------------------------- content
    def add(self, replay: Replay, *, visible: bool | None = None) -> str:
        """Load ``replay``'s robot under ``rollouts/<label>`` at its first state; returns the label.

        The first replay also brings the scene (obstacles, floor).  ``visible`` (default: only the
        first replay) is the node's initial visibility.  :class:`InputError` for a label already shown.
        """
        if not isinstance(replay, Replay):
            raise InputError(f"Viewer.add takes a robots.scene.Replay, got {type(replay).__name__}")
        label = replay.label.replace("/", "_") or f"rollout{len(self._robots)}"
        if label in self._robots:
            raise InputError(f"a replay labelled {label!r} is in the viewer already")
        if self._scene is None:
            self._add_scene(replay.scene)
        robot = self._load_robot(replay, label)
        self._robots[label] = robot
        shown = (len(self._robots) == 1) if visible is None else bool(visible)
        self._vis[f"rollouts/{label}"].set_property("visible", shown)
        self.show(label, replay.q[0])
        return label

    def show(self, label: str, q: Sequence[float]) -> None:
        """Put the robot ``label`` at ``q`` (nq,) now."""
        robot = self._robot(label)
        qa = np.asarray(q, dtype=float)
        if qa.shape != (robot.viz.model.nq,) or not np.isfinite(qa).all():
            raise InputError(f"q must be {robot.viz.model.nq} finite numbers for {label!r}, got shape {qa.shape}")
        for path, T in robot.transforms(qa):
            self._vis[path].set_transform(T)

    def animate(self, *, play: bool = True, repetitions: int = 1) -> int:
        """Send every added replay as one animation on one time axis; returns the number of key frames."""
        meshcat = _meshcat()
        if not self._robots:
            raise InputError("nothing to animate: add a replay first")
        anim = meshcat.animation.Animation(default_framerate=FPS)
        t0 = min(float(r.replay.t[0]) for r in self._robots.values())
        keys = 0
        for robot in self._robots.values():
            for t, q in zip(robot.replay.t, robot.replay.q):
                with anim.at_frame(self._vis, (float(t) - t0) * FPS) as frame:
                    for path, T in robot.transforms(q):
                        frame[path].set_transform(T)
                keys += 1
        self._vis.set_animation(anim, play=play, repetitions=int(repetitions))
        return keys

    def _robot(self, label: str) -> _Robot:
        try:
            return self._robots[label]
        except KeyError:
            from wbc.errors import UnknownNameError

            raise UnknownNameError("replay", label, self._robots) from None

    def _add_scene(self, scene: Scene) -> None:
        g = _meshcat().geometry
        for s in scene.shapes:
            geom = g.Sphere(s.size[0]) if s.kind == "sphere" else g.Box([2 * h for h in s.size])
            material = g.MeshLambertMaterial(color=_color(s.rgba), opacity=float(s.rgba[3]))
            node = self._vis[f"scene/{s.name}"]
            node.set_object(geom, material)
            node.set_transform(s.transform())
        if scene.floor_height is not None:
            node = self._vis["scene/floor"]
            node.set_object(g.Box([4.0, 4.0, 0.002]),
                            g.MeshLambertMaterial(color=_color(scene.floor_rgba), opacity=float(scene.floor_rgba[3])))
            T = np.eye(4)
            T[2, 3] = scene.floor_height - 0.001
            node.set_transform(T)
        self._scene = scene

    def _load_robot(self, replay: Replay, label: str) -> _Robot:
        import pinocchio as pin
        from pinocchio.visualize import MeshcatVisualizer

        robot = replay.scene.robot.load()
        dirs = [str(d) for d in robot.package_dirs] + [str(Path(robot.urdf_path).parent)]  # relative mesh paths
        try:
            visual = pin.buildGeomFromUrdf(robot.model, str(robot.urdf_path), pin.GeometryType.VISUAL, None, dirs)
        except (RuntimeError, ValueError) as e:
            raise WbcError(f"the visual geometry of {robot.name!r} cannot be read from {robot.urdf_path}: {e}") from e
        viz = MeshcatVisualizer(robot.model, None, visual)
        viz.initViewer(viewer=self._vis)
        root = f"rollouts/{label}"
        with _quiet_warnings():
            viz.loadViewerModel(rootNodeName=root)
        nodes = []
        for gid, geom in enumerate(visual.geometryObjects):
            S = np.diag([*np.asarray(geom.meshScale, dtype=float), 1.0])
            nodes.append((viz.getViewerNodeName(geom, pin.GeometryType.VISUAL), gid, S))
        return _Robot(label, replay, viz, nodes)


@contextlib.contextmanager
def _quiet_warnings():
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        yield


class LiveView(ReplayCapture):
    """Shows a run as it happens (see :func:`live`): the states a :class:`~robots.scene.ReplayCapture`
    keeps are pushed to the viewer as they come; with ``realtime``, the loop waits so that simulated
    time never runs ahead of the wall clock.  At the end, the whole run becomes the robot's replay
    (``viewer.animate()`` then plays it back with the time slider)."""

    def __init__(self, viewer: "Viewer", scene: Scene, period: float, label: str, realtime: bool):
        super().__init__(scene, period, label)
        self.viewer, self.realtime = viewer, realtime
        self._clock: tuple[float, float] | None = None  # (wall, simulated) at the first state
        self.pushed = 0

    def state(self, k: int, t: float, q: np.ndarray, qd: np.ndarray) -> None:
        kept = len(self.t)
        super().state(k, t, q, qd)
        if len(self.t) == kept:
            return
        if self._clock is None:
            self.viewer.add(Replay(np.array([t]), np.array([q]), self.scene, self.label), visible=True)
            self._clock = (time.perf_counter(), float(t))
        elif self.realtime:
            ahead = (float(t) - self._clock[1]) - (time.perf_counter() - self._clock[0])
            if ahead > 0:
                time.sleep(ahead)
        self.viewer.show(self.label, q)
        self.pushed += 1

    def end(self, rollout: RolloutResult) -> None:
        super().end(rollout)
        if self._clock is not None:
            self.viewer.show(self.label, self.q[-1])
            self.viewer._robots[self.label].replay = self.replay()


@contextlib.contextmanager
def live(viewer: "Viewer", period: float = FRAME_PERIOD, realtime: bool = True) -> Iterator[list[LiveView]]:
    """Within the block, every :func:`wbc.loop.run` (of a :class:`~robots.model.PinocchioRobot`) is shown
    in ``viewer`` as it runs, one state every ``period`` s of simulated time, paced to the wall clock
    when ``realtime``; yields the list of :class:`LiveView` (one per run, labelled as
    :func:`robots.scene.capture` labels them, prefixed ``live-``).  Each push is one ``set_transform``
    per visual geometry (a zmq round trip each: about 1 ms for the iiwa's 8)."""
    if not (isinstance(period, (int, float)) and math.isfinite(period) and period > 0):
        raise InputError(f"period must be a finite number of seconds > 0, got {period!r}")
    views: list[LiveView] = []

    def factory(controller: Any, plant: Any) -> Observer | None:
        robot = getattr(controller, "robot", None)
        if not isinstance(robot, PinocchioRobot):
            return None
        solver = getattr(getattr(controller, "solver", None), "name", "run")
        view = LiveView(viewer, Scene.of(robot, plant), period, f"live-{len(views):03d}-{solver}", realtime)
        views.append(view)
        return view

    with watching(factory):
        yield views


def view(replays: Sequence[Replay], *, zmq_url: str | None = None, open: bool = False,
         html: str | None = None, wait: bool = True, out: Any = print) -> str:
    """Show ``replays`` as one animation: prints the URL, then waits for Ctrl-C (``wait``) or returns.

    ``html`` also writes the standalone page there (and returns without waiting unless ``wait``).
    Returns the page's URL.
    """


    if not replays:
        raise InputError("nothing to view: no replay given")
    with Viewer(zmq_url, open=open) as v:
        for r in replays:
            v.add(r)
        keys = v.animate()
        url = v.url
        out(f"wbc view: {len(replays)} rollout(s), {keys} frames, on {url}"
            + (" (Open Controls → Animations: play, time slider; Scene → rollouts: show/hide each)"))
        if html is not None:
            Path(html).write_text(v.static_html())
            out(f"wbc view: wrote {html} (a standalone page: open it in a browser, no server needed)")
        if wait:
            out("wbc view: serving until Ctrl-C")
            v.serve()
    return url


def add_view_arguments(parser: Any) -> None:
    """``--view`` and ``--html FILE`` on an example's ``argparse`` parser (what :func:`shown` takes)."""
    parser.add_argument("--view", action="store_true", help="show the run live in the browser (meshcat), then replay it")
    parser.add_argument("--html", metavar="FILE", help="write the replay as a standalone HTML page (no waiting)")


@contextlib.contextmanager
def shown(live_view: bool = False, html: str | None = None, *, prompt: bool = True) -> Iterator[None]:
    """An example's runs in the browser: every :func:`wbc.loop.run` inside the block is shown live
    (``live_view``: a new meshcat server; with ``prompt``, Enter starts the block once the page is open)
    and/or written as a standalone page (``html``); after the block, with ``live_view``, the replay is
    served until Ctrl-C.  With neither, the block runs as it is and meshcat is never imported."""
    if not live_view and not html:
        yield
        return
    from .scene import capture

    viewer = Viewer() if live_view else None
    if viewer is not None and prompt:
        input(f"open {viewer.url} in a browser, then press Enter to start the run ")
    with (live(viewer) if viewer is not None else contextlib.nullcontext()),\
            (capture() if html else contextlib.nullcontext([])) as runs:
        yield
    if html:
        view([r.replay() for r in runs], html=html, wait=False)
    if viewer is not None:
        with viewer:
            viewer.animate()  # then the replay: Open Controls -> Animations has the time slider
            print("replaying; Ctrl-C ends")
            viewer.serve()
