"""The meshcat viewer, headless: a real server on localhost, the scene and the frames read back from it.

One server for the module (starting one costs 1–5 s on a loaded machine); it
must start — a server that cannot is a failure with the reason, not a skip —
and it must be gone when the module ends.  What the server holds is read back
through its standalone page (``static_html``: every command it keeps, as
msgpack in base64), so the tests check what a browser would be sent.
"""

from __future__ import annotations

import base64
import re

import numpy as np
import pytest

import robots
from robots.scene import Replay, Scene, save_replay
from wbc.errors import InputError


@pytest.fixture(scope="module")
def viewer():
    from robots.viewer import Viewer

    try:
        v = Viewer()
    except Exception as e:  # noqa: BLE001 - say why, do not skip
        pytest.fail(f"the meshcat server did not start on localhost: {type(e).__name__}: {e}")
    proc = v.server_process
    assert proc is not None and proc.poll() is None
    yield v
    v.close()
    assert proc.poll() is not None, "the meshcat server outlived Viewer.close()"


def commands(html: str) -> list[dict]:
    import umsgpack

    blobs = re.findall(r'fetch\("data:application/octet-binary;base64,([A-Za-z0-9+/=]*)"\)', html)
    return [umsgpack.unpackb(base64.b64decode(b)) for b in blobs]


def _quat_matrix(x, y, z, w):
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def test_the_iiwa_replay_reaches_the_server_with_its_obstacle_and_its_frames(viewer, tmp_path):
    """The animation's keys put link 7's mesh where the robot model puts link 7, at the recorded times.

    Independent paths: the viewer's own pinocchio model and geometry placements against
    PinocchioRobot's frame queries on the robot built for the plant; 1e-9 m / 1e-9."""
    robot = robots.load("kuka_iiwa")
    with robots.BulletPlant(robot) as plant:
        plant.world.add_sphere([0.55, 0.2, 0.5], 0.08)
        scene = Scene.of(robot, plant)
    viewer.clear()
    rng = np.random.default_rng(7)
    t = np.array([0.0, 0.013, 0.4, 1.25])
    q = rng.uniform(-1.5, 1.5, (4, 7))
    label = viewer.add(Replay(t, q, scene, "iiwa"))
    keys = viewer.animate()
    assert label == "iiwa" and keys == 4
    cmds = commands(viewer.static_html())

    sphere = [c for c in cmds if c["type"] == "set_object" and c["path"].startswith("/meshcat/scene/sphere_")]
    assert len(sphere) == 1 and sphere[0]["object"]["geometries"][0]["radius"] == pytest.approx(0.08)
    placed = [c for c in cmds if c["type"] == "set_transform" and c["path"] == sphere[0]["path"]]
    assert np.reshape(placed[0]["matrix"], (4, 4)).T[:3, 3] == pytest.approx([0.55, 0.2, 0.5], abs=1e-6)

    meshes = [c["path"] for c in cmds if c["type"] == "set_object" and "/rollouts/iiwa/visuals/" in c["path"]]
    assert len(meshes) == 8  # base and 7 links, from the URDF's meshes
    (anim,) = [c for c in cmds if c["type"] == "set_animation"]
    clips = {a["path"]: a["clip"] for a in anim["animations"]}
    link7 = [p for p in clips if "/visuals/lbr_iiwa_link_7" in p]
    assert len(link7) == 1
    tracks = {tr["name"]: tr["keys"] for tr in clips[link7[0]]["tracks"]}
    fps = clips[link7[0]]["fps"]
    assert [k["time"] / fps for k in tracks[".position"]] == pytest.approx(t)
    for k in range(len(t)):
        p = np.array(tracks[".position"][k]["value"])
        R = _quat_matrix(*tracks[".quaternion"][k]["value"])
        # the URDF's visual of link 7 sits at the link's origin, unrotated
        assert p == pytest.approx(robot.frame_position(q[k], "lbr_iiwa_link_7"), abs=1e-9)
        assert R == pytest.approx(robot.frame_rotation(q[k], "lbr_iiwa_link_7"), abs=1e-9)


def test_several_rollouts_are_nodes_the_first_shown_the_others_hidden(viewer):
    planar = robots.load("planar7")
    scene = Scene.of(planar)
    viewer.clear()
    t = np.linspace(0.0, 1.0, 5)
    for i, name in enumerate(("before", "after")):
        viewer.add(Replay(t, np.outer(t, np.full(7, 0.2 * (i + 1))), scene, name))
    with pytest.raises(InputError, match="already"):
        viewer.add(Replay(t, np.zeros((5, 7)), scene, "after"))
    viewer.animate()
    cmds = commands(viewer.static_html())
    visible = {c["path"]: c["value"] for c in cmds if c["type"] == "set_property" and c["property"] == "visible"}
    assert visible["/meshcat/rollouts/before"] is True and visible["/meshcat/rollouts/after"] is False
    (anim,) = [c for c in cmds if c["type"] == "set_animation"]
    tips = {a["path"]: a["clip"] for a in anim["animations"] if a["path"].endswith("/visuals/link_7_0")}
    assert set(tips) == {"/meshcat/rollouts/before/visuals/link_7_0", "/meshcat/rollouts/after/visuals/link_7_0"}
    # the two arms end apart: the last key differs by what q differs
    ends = [np.array(c["tracks"][0]["keys"][-1]["value"]) for c in tips.values()]
    assert np.linalg.norm(ends[0] - ends[1]) > 0.1


def test_wbc_view_writes_a_standalone_page_through_a_running_server(viewer, tmp_path, capsys):
    """``wbc view FILE --html PAGE --no-wait --zmq-url URL``: the page holds the replay (its label)."""
    from comparisons.cli import main

    planar = robots.load("planar7")
    t = np.linspace(0.0, 0.5, 6)
    save_replay(tmp_path / "r.npz", Replay(t, np.outer(t, np.ones(7)), Scene.of(planar), "from-cli"))
    page = tmp_path / "page.html"
    assert main(["view", str(tmp_path / "r.npz"), "--html", str(page), "--no-wait",
                 "--zmq-url", viewer.zmq_url]) == 0
    assert "6 frames" in capsys.readouterr().out
    paths = {c.get("path") for c in commands(page.read_text())}
    assert "/meshcat/rollouts/from-cli/visuals/link_7_0" in paths
    assert main(["view", str(tmp_path / "missing.npz"), "--no-wait", "--zmq-url", viewer.zmq_url]) == 1
    assert "missing.npz: no such file" in capsys.readouterr().err


def test_a_live_run_is_pushed_as_it_goes_paced_to_real_time_and_then_replayable(viewer):
    """live(): the server holds the last state's pose; the run took at least its simulated time (a lower
    bound, safe on a loaded machine); afterwards the whole run is the robot's replay."""
    import time

    from robots.viewer import live
    from tasks import PosturePrior
    from wbc.controller import WholeBodyController
    from wbc.loop import run

    viewer.clear()
    planar = robots.load("planar7", gravity=(0.0, 0.0, 0.0))
    ctl = WholeBodyController(planar, PosturePrior(np.full(7, 0.2), kp=5.0, cov=1.0), [], "bayes", limits=None)
    with robots.KinematicPlant(planar, dt=0.005) as plant, live(viewer, period=0.02) as views:
        t0 = time.perf_counter()
        out = run(ctl, plant, np.zeros(7), None, 0.3, mode="acceleration")
        wall = time.perf_counter() - t0
    (lv,) = views
    assert out.ok, out.reason
    assert wall >= 0.3 - 0.021  # the last push is at most one period before the end
    assert lv.pushed == len(lv.t) == 16  # t = 0, 0.02, ..., 0.3
    cmds = commands(viewer.static_html())
    tip = "/meshcat/rollouts/live-000-bayes/visuals/link_7_0"
    last = [c for c in cmds if c["type"] == "set_transform" and c["path"] == tip][-1]
    T = np.reshape(last["matrix"], (4, 4)).T
    robot = viewer._robots["live-000-bayes"]
    assert T == pytest.approx(robot.transforms(out.q)[-1][1], abs=1e-12)  # the last state, not the first
    assert np.abs(T - robot.transforms(np.zeros(7))[-1][1]).max() > 1e-3
    assert viewer.animate() == 16


class Browser:
    """A websocket client in a thread, standing in for the page: it keeps every message the server sends."""

    def __init__(self, page_url: str):
        import asyncio
        import threading

        from tornado.websocket import websocket_connect

        self.messages: list[dict] = []
        connected = threading.Event()
        url = page_url.replace("http://", "ws://").split("/static")[0] + "/"
        self._loop = asyncio.new_event_loop()
        self._conn = None

        async def listen():
            import umsgpack

            self._conn = await websocket_connect(url)
            connected.set()
            while (msg := await self._conn.read_message()) is not None:  # None: closed
                self.messages.append(umsgpack.unpackb(msg))

        self._thread = threading.Thread(target=self._loop.run_until_complete, args=(listen(),), daemon=True)
        self._thread.start()
        assert connected.wait(20), f"no websocket connection to {url}"

    def close(self) -> None:
        self._loop.call_soon_threadsafe(self._conn.close)
        self._thread.join(10)
        self._loop.close()


def test_a_page_that_is_open_receives_every_live_state_as_it_comes(viewer):
    """What a browser gets: the robot's meshes, then one set_transform per kept state for each geometry,
    the last at the run's last state."""
    import time

    from robots.viewer import live
    from tasks import PosturePrior
    from wbc.controller import WholeBodyController
    from wbc.loop import run

    viewer.clear()
    browser = Browser(viewer.url)
    try:
        deadline = time.monotonic() + 20  # the page is connected once it receives what the server is sent
        while not any(m.get("path") == "/meshcat/probe" for m in browser.messages):
            assert time.monotonic() < deadline, "the websocket client never received a message"
            viewer._vis["probe"].set_property("visible", False)
            time.sleep(0.1)
        planar = robots.load("planar7", gravity=(0.0, 0.0, 0.0))
        ctl = WholeBodyController(planar, PosturePrior(np.full(7, -0.2), kp=5.0, cov=1.0), [], "bayes",
                                  limits=None)
        with robots.KinematicPlant(planar, dt=0.01) as plant, live(viewer, period=0.05, realtime=False) as views:
            out = run(ctl, plant, np.zeros(7), None, 0.2, mode="acceleration")
        assert out.ok, out.reason
        tip = "/meshcat/rollouts/live-000-bayes/visuals/link_7_0"
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:
            moves = [m for m in browser.messages if m.get("type") == "set_transform" and m.get("path") == tip]
            if len(moves) >= 1 + views[0].pushed + 1:  # add() places it, each kept state, end() once more
                break
            time.sleep(0.05)
    finally:
        browser.close()
    assert any(m.get("type") == "set_object" and m.get("path") == tip for m in browser.messages)
    assert views[0].pushed == len(views[0].t) >= 5  # t = 0, 0.05, ..., 0.2 (and the end if off that grid)
    assert len(moves) >= 1 + views[0].pushed + 1  # (run after the other tests, the page got one more: 8)
    T = np.reshape(moves[-1]["matrix"], (4, 4)).T
    assert T == pytest.approx(viewer._robots["live-000-bayes"].transforms(out.q)[-1][1], abs=1e-12)
