"""The library-adaptation scenario's docstring says what its constants are (issue 13: they disagreed once)."""

import re

import numpy as np

from comparisons.demos import iiwa_library as scen


def _cm(x: float) -> str:
    return f"{100 * x:g} cm"


def test_documented_constants_are_the_codes():
    doc = " ".join(scen.__doc__.split())
    assert f"σ = {_cm(scen.VIA_STD)} per axis, ``VIA_STD``" in doc
    assert f"radius {_cm(scen.OBSTACLE_RADIUS)}" in doc
    assert f"closer than {_cm(scen.AVOID_MARGIN)} (``AVOID_MARGIN``)" in doc
    side = _cm(scen.AREA)
    assert f"{side} × {side} square" in doc
    assert f"σ = {_cm(scen.AVOID_VIA_STD)})" in doc
    via = re.search(r"``AVOID_VIA`` at \(([^)]*)\) m", doc)
    assert via and np.allclose([float(v) for v in via.group(1).split(",")], scen.AVOID_VIA)
    below = scen.OBSTACLE_CENTER[2] - scen.OBSTACLE_RADIUS - scen.AVOID_VIA[2]
    nearer = scen.OBSTACLE_CENTER[0] - scen.AVOID_VIA[0]
    assert f"{_cm(round(below, 4))} below the sphere's bottom" in doc
    assert f"{_cm(round(nearer, 4))} nearer the robot than its centre" in doc
    assert np.array_equal(scen.VIA_MEAN, scen.OBSTACLE_CENTER)  # "placed at VIA_MEAN"
