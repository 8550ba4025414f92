"""``wbc view`` and ``wbc compare --view``: saved rollouts, and an experiment's trial, in the browser.

``wbc compare EXPERIMENT --view`` does not watch the run itself: the trials
run in worker processes, thousands of times faster than a browser could
follow, and most experiments run tens of rollouts per trial.  When the
experiment has finished (its files written as without ``--view``), trial 0
is run once more in this process with :func:`robots.scene.capture` watching
every :func:`wbc.loop.run` it makes.  A trial is a pure function of its
index, seed, settings and solver (:class:`comparisons.experiment.Experiment`),
so the rerun makes the same rollouts as the run did: its figures are
compared with those the run stored for trial 0, and a difference is
reported.  Each rollout is saved as ``OUT/rollouts/<experiment>-trial0-<k>-<solver>-<prior>.npz``
(a ``wbc.recording`` with its scene: ``wbc view`` replays it later) and all
of them are shown as one animation, the first visible, the others in the
scene tree to tick on.  The cost is one more trial.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from wbc.errors import FileFormatError

from .runner import Plan, _jsonable


def _replay_files(paths: Sequence[str | os.PathLike]) -> list[Path]:
    files: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            found = sorted(p.glob("*.npz"))
            if not found:
                raise FileFormatError(p, "is a directory without .npz recordings")
            files.extend(found)
        else:
            files.append(p)
    return files


def load_replays(paths: Sequence[str | os.PathLike], robot: str | None = None) -> list[Any]:
    """The replays of ``paths`` (files, or directories of ``.npz`` files), with distinct labels.

    ``robot`` (a preset name) is the robot of recordings saved without a scene.
    """
    import robots
    from robots.scene import Replay, load_replay

    fallback = robots.load(robot) if robot is not None else None
    replays: list[Replay] = []
    seen: set[str] = set()
    for f in _replay_files(paths):
        r = load_replay(f, fallback)
        label = r.label if r.label not in seen else f"{r.label}-{f.stem}"
        k = 2
        while label in seen:
            label, k = f"{r.label}-{k}", k + 1
        seen.add(label)
        replays.append(Replay(r.t, r.q, r.scene, label))
    return replays


def view_files(paths: Sequence[str | os.PathLike], *, robot: str | None = None, html: str | None = None,
               open: bool = False, wait: bool = True, zmq_url: str | None = None) -> str:
    """``wbc view``: replay the recordings at ``paths`` in the browser; returns the page's URL."""
    from robots.viewer import view

    return view(load_replays(paths, robot), zmq_url=zmq_url, open=open, html=html, wait=wait)


def _same(a: Any, b: Any) -> bool:
    """Whether two trial results are the same JSON (NaN equal to NaN)."""
    def norm(x: Any) -> Any:
        return json.loads(json.dumps(x, default=_jsonable))

    def eq(x: Any, y: Any) -> bool:
        if isinstance(x, float) and isinstance(y, float):
            return x == y or (math.isnan(x) and math.isnan(y))
        if isinstance(x, dict) and isinstance(y, dict):
            return x.keys() == y.keys() and all(eq(x[k], y[k]) for k in x)
        if isinstance(x, list) and isinstance(y, list):
            return len(x) == len(y) and all(eq(u, v) for u, v in zip(x, y))
        return x == y

    return eq(norm(a), norm(b))


def capture_trial(plan: Plan, out: Path, index: int = 0) -> tuple[list[Path], dict[str, Any]]:
    """Rerun trial ``index`` of ``plan`` in this process, capturing every rollout; save each under
    ``out/rollouts/``.  Returns the files (in the order the trial ran them) and the trial's result."""
    from robots.scene import capture, save_replay

    exp = plan.experiment
    with capture() as runs:
        result = exp.trial(index, plan.seeds[index], plan.settings, plan.solver)
    folder = out / "rollouts"
    folder.mkdir(parents=True, exist_ok=True)
    files = []
    for cap in runs:
        replay = cap.replay()
        files.append(save_replay(folder / f"{plan.name}-trial{index}-{replay.label}.npz", replay))
    return files, result


def view_trial(plan: Plan, stored: dict[str, Any] | None, out: Path, *, html: str | None = None,
               open: bool = False, wait: bool = True, zmq_url: str | None = None, out_fn: Any = print) -> list[Path]:
    """``wbc compare EXPERIMENT --view``: see the module docstring.  Returns the saved rollout files."""
    from robots.viewer import view

    out_fn(f"wbc compare --view: rerunning trial 0 of {plan.name} in this process to record its rollouts")
    files, result = capture_trial(plan, out)
    if stored is not None and not _same(result, stored):
        out_fn("wbc compare --view: WARNING: the rerun of trial 0 gave figures different from the run's; "
               "the replay shows the rerun")
    if not files:
        out_fn(f"wbc compare --view: trial 0 of {plan.name} ran no control loop (wbc.loop.run): nothing to show")
        return files
    out_fn(f"wbc compare --view: {len(files)} rollouts saved in {out / 'rollouts'}/")
    view(load_replays(files), zmq_url=zmq_url, open=open, html=html, wait=wait, out=out_fn)
    return files
