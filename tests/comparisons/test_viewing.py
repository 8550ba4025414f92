"""``wbc compare EXPERIMENT --view``: trial 0 rerun in-process, its rollouts captured, saved and shown."""

from __future__ import annotations

import numpy as np
import pytest

from comparisons import registry
from comparisons.cli import main
from comparisons.runner import plan_experiment, run_experiment
from comparisons.viewing import capture_trial, view_trial
from robots.scene import load_replay


@pytest.fixture
def rolling(monkeypatch):
    monkeypatch.setitem(registry.EXPERIMENTS, "rolling", ("tests.comparisons.rolling", "Rolling"))
    return "rolling"


def test_the_rerun_of_trial_0_makes_the_rollouts_the_run_made(rolling, tmp_path):
    """The captured rollouts end where the run's trial 0 ended (its stored figures), with the scene's sphere."""
    stored = run_experiment(rolling, trials=1, workers=1)["trials"][0]
    plan = plan_experiment(rolling, trials=1)
    files, result = capture_trial(plan, tmp_path / "out")
    assert result == stored
    assert [f.name for f in files] == ["rolling-trial0-000-bayes-posture.npz", "rolling-trial0-001-damped-posture.npz"]
    for f, end in zip(files, stored["ends"]):
        replay = load_replay(f)
        assert np.array_equal(replay.q[-1], end)
        assert replay.t[-1] == pytest.approx(0.1)
        (sphere,) = replay.scene.shapes
        assert sphere.size == (0.25,) and sphere.position == pytest.approx((2.0, 1.0, 0.0))


def test_view_trial_says_when_the_rerun_differs_and_shows_it(rolling, tmp_path):
    from robots.viewer import Viewer

    plan = plan_experiment(rolling, trials=1)
    said: list[str] = []
    page = tmp_path / "page.html"
    with Viewer() as server:  # one server; view_trial connects to it and returns at once
        files = view_trial(plan, {"index": 0, "ends": []}, tmp_path, html=str(page), wait=False,
                           zmq_url=server.zmq_url, out_fn=said.append)
    assert len(files) == 2 and page.stat().st_size > 0
    assert any("WARNING: the rerun of trial 0 gave figures different" in s for s in said)
    assert any("2 rollout(s)" in s for s in said)


def test_view_goes_with_one_experiment_and_html_with_view(capsys):
    assert main(["compare", "all", "--view"]) == 1
    assert "--view replays one experiment's trial" in capsys.readouterr().err
    assert main(["compare", "tracking", "--view", "--seeds", "2"]) == 1
    assert "leave out --seeds" in capsys.readouterr().err
    assert main(["compare", "tracking", "--html", "x.html"]) == 1
    assert "--html and --open go with --view" in capsys.readouterr().err
