"""The library-adaptation scenario's docstring says what its constants are (issue 13: they disagreed once)."""

import re

import numpy as np

from comparisons.demos import iiwa_library as scen


def _cm(x: float) -> str:
    return f"{100 * x:g} cm"


def _doc() -> str:
    return " ".join(scen.__doc__.split())


def _triple(doc: str, name: str) -> np.ndarray:
    m = re.search(rf"``{name}`` at \(([^)]*)\) m", doc) or re.search(rf"at \(([^)]*)\) m, ``{name}``", doc)
    assert m, name
    return np.array([float(v) for v in m.group(1).split(",")])


def test_documented_constants_are_the_codes():
    doc = _doc()
    assert f"radius {_cm(scen.OBSTACLE_RADIUS)}" in doc
    assert f"closer than {_cm(scen.AVOID_MARGIN)} (``AVOID_MARGIN``" in doc
    side = _cm(scen.AREA)
    assert f"{side} × {side} square" in doc
    assert f"σ = {_cm(scen.AVOID_VIA_STD)} per axis, ``AVOID_VIA_STD``" in doc
    assert np.allclose(_triple(doc, "AVOID_VIA"), scen.AVOID_VIA)
    assert np.allclose(_triple(doc, "HOME_EE"), scen.HOME_EE)
    assert f"σ = {scen.VIA_STD:g} rad per joint (``VIA_STD``)" in doc
    assert f"σ = {scen.START_STD:g} rad (``START_STD``)" in doc
    assert f"σ = {scen.POSTURE_STD:g} rad for the library (``POSTURE_STD``)" in doc
    assert f"{scen.AVOID_POSTURE_STD:g} rad for the avoidance (``AVOID_POSTURE_STD``)" in doc
    pct = f"{100 * scen.DURATION_SPREAD:g} %"
    assert f"× (1 + U(−{pct}, {pct})) (``DURATION_SPREAD``)" in doc
    assert f"pass {100 * scen.SPEED_USE:g} % of a rated joint speed (``SPEED_USE``)" in doc
    assert f"U(−{scen.WARP_MAX:g}, {scen.WARP_MAX:g}) (``WARP_MAX``; the same for the avoidance" in doc
    assert scen.AVOID_WARP_MAX == scen.WARP_MAX  # "the same for the avoidance"
    assert f"σ = {scen.DRIFT_STD:g} rad (``DRIFT_STD``)" in doc
    assert f"``DRIFT_TERMS`` = {scen.DRIFT_TERMS}" in doc
    lo, hi = scen.DRIFT_BAND
    assert f"U({lo:g}, {hi:g}) Hz (``DRIFT_BAND``)" in doc
    assert f"{scen.NOISE_Q * 1e3:g} mrad on the joints (``NOISE_Q``)" in doc
    assert f"{scen.NOISE_EE * 1e3:g} mm on the end effector (``NOISE_EE``)" in doc
    assert "at half-way" in doc and scen.OBSTACLE_FRACTION == 0.5
    assert f"(``OBSTACLE_FRACTION`` = {scen.OBSTACLE_FRACTION:g}" in doc
    assert np.allclose(scen.GOAL_REGION_CENTER, np.mean(list(scen.OBJECTS.values()), axis=0))  # "the mean"


def test_the_generator_has_no_variance_envelope():
    """Issue 13: how loose a primitive is over time is not written into the generator; the envelopes and the
    enveloped wobble of the old generator are gone, and nothing in the module multiplies a noise by a
    function of the phase."""
    for name in ("library_envelope", "avoidance_envelope", "wobble"):
        assert not hasattr(scen, name), name
    import inspect

    src = inspect.getsource(scen)
    assert "envelope" not in src.split('"""', 2)[2]  # the code after the module docstring
    assert "sin(np.pi * tau)" not in src


def test_the_authored_demonstrations_kept_for_comparison_share_home_goals_and_goal_draws():
    """``[experiment] demonstrations = "authored"`` must differ from the default only in the demonstrations and
    the obstacle, so that the two runs are paired on the same test goals."""
    import numpy as np

    from comparisons.demos import iiwa_library_authored as old
    from comparisons.experiments.library_adaptation import LibrarySettings, _obstacle, scenario

    assert np.array_equal(old.HOME_Q, scen.HOME_Q) and old.AREA == scen.AREA
    assert all(np.array_equal(old.OBJECTS[o], scen.OBJECTS[o]) for o in scen.OBJECTS)
    a, b = np.random.default_rng(5), np.random.default_rng(5)
    assert all(np.array_equal(old.sample_goal(o, a), scen.sample_goal(o, b)) for o in scen.OBJECTS for _ in range(3))
    assert scenario("authored") is old and scenario("drawn") is scen
    assert not np.allclose(_obstacle(LibrarySettings(trials=1, demonstrations="authored"))[0],
                           _obstacle(LibrarySettings(trials=1))[0])


def test_the_goals_clear_option_s_documented_constants_are_the_codes():
    """The module docstring's paragraph on ``obstacle = "goals-clear"`` (rules O1, O1′, O2 of docs/protocol.md)."""
    doc = _doc()
    cm = ", ".join(f"{100 * m:g}" for m in scen.AVOID_MARGINS[:-1]) + f", {100 * scen.AVOID_MARGINS[-1]:g} cm"
    assert f"first margin of {cm} (``AVOID_MARGINS``)" in doc
    assert f"clears the sphere by {_cm(scen.MEAN_CLEARANCE)} (``MEAN_CLEARANCE``)" in doc
    assert f"``MEAN_PHASES`` = {scen.MEAN_PHASES} phases" in doc
    assert f"by {_cm(scen.PLACEMENT_CLEARANCE)} (``PLACEMENT_CLEARANCE``" in doc
    assert f"``PLACEMENT_DEMOS`` = {scen.PLACEMENT_DEMOS} avoidance" in doc
    assert f"``PLACEMENT_SEED`` = {scen.PLACEMENT_SEED})" in doc
    offs = scen.PLACEMENT_OFFSETS
    assert offs == tuple(np.arange(len(offs)) * 0.01) and f"0, 1, …, {100 * offs[-1]:g} cm (``PLACEMENT_OFFSETS``)" in doc
    assert f"δ = {_cm(scen.GOALS_CLEAR_OFFSET)} (``GOALS_CLEAR_OFFSET``)" in doc
    assert f"f = {scen.GOALS_CLEAR_FRACTION:g} (``GOALS_CLEAR_FRACTION``)" in doc
    assert np.allclose(_triple(doc, "GOALS_CLEAR_CENTER"), scen.GOALS_CLEAR_CENTER)
    assert f"runs {_cm(round(scen.OBSTACLE_RADIUS - scen.GOALS_CLEAR_OFFSET, 9))} deep" in doc
    f = scen.PLACEMENT_FRACTIONS
    dist = [round(abs(x - 0.5), 9) for x in f]
    assert f[0] == 0.5 and dist == sorted(dist)  # "nearest the middle first"
    assert all(a < b for a, b, da, db in zip(f, f[1:], dist, dist[1:]) if da == db)  # "nearer home first" on a tie
