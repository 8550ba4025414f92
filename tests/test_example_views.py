"""Every example that runs ``wbc.loop.run`` takes ``--view`` / ``--html`` (robots.viewer.shown), and the page is written."""

import ast
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
sys.path.insert(0, str(EXAMPLES))


def _calls(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    return {n.func.id for n in ast.walk(tree) if isinstance(n, ast.Call) and isinstance(n.func, ast.Name)}


@pytest.mark.parametrize("path", sorted(p for p in EXAMPLES.glob("*.py") if "run" in _calls(p)), ids=lambda p: p.stem)
def test_an_example_that_runs_the_loop_offers_the_viewer(path):
    calls = _calls(path)
    assert {"add_view_arguments", "shown"} <= calls, f"{path.name} runs wbc.loop.run without --view/--html"


def test_html_writes_the_replay_of_the_run(tmp_path):
    """A real meshcat server on localhost (about 1 s), closed when the example returns."""
    import avoid_obstacle

    page = tmp_path / "run.html"
    out = avoid_obstacle.main(["--duration", "0.3", "--html", str(page)])
    assert out["ok"]
    text = page.read_text()
    assert page.stat().st_size > 10_000 and "meshcat" in text.lower()
