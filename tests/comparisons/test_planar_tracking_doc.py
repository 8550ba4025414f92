"""The tracking scenario's docstring says what its constants are, and no variance is written over time (issue 13)."""

import re

import numpy as np

from comparisons.demos import planar_tracking as scen


def _doc() -> str:
    return " ".join(scen.__doc__.split())


def test_documented_constants_are_the_codes():
    doc = _doc()
    assert f"(``START_STD`` = {1000 * scen.START_STD:g} mrad)" in doc
    assert f"σ = ``TIGHT_STD`` = {100 * scen.TIGHT_STD:g} cm per axis" in doc
    assert f"σ = ``LOOSE_STD`` = {100 * scen.LOOSE_STD:g} cm per axis" in doc
    assert f"σ = ``GOAL_STD`` = {100 * scen.GOAL_STD:g} cm per axis" in doc
    assert f"σ = ``LOOSE_PHASE_STD`` = {scen.LOOSE_PHASE_STD:g} ({1000 * scen.LOOSE_PHASE_STD * scen.DURATION:g} ms" in doc
    lo, hi = scen.LOOSE_PHASE_RANGE
    assert f"clipped to [{lo:g}, {hi:g}]" in doc
    assert f"(``FREE_STD`` = {100 * scen.FREE_STD:g} cm)" in doc
    assert f"(``POSTURE_STD`` = {scen.POSTURE_STD:g} rad)" in doc
    assert f"``NOISE_EE`` = {1000 * scen.NOISE_EE:g} mm" in doc and f"``NOISE_Q`` = {1000 * scen.NOISE_Q:g} mrad" in doc
    assert f"``DURATION`` = {scen.DURATION:g} s" in doc and f"``VIA_TIME`` = {scen.VIA_TIME:g} s" in doc
    assert scen.TIGHT_PHASE == 1 / 3 and scen.LOOSE_PHASE == 2 / 3 and "at phase τ = 1/3" in doc
    assert "around 2/3" in doc and "free knots at τ = 1/6, 1/2 and 5/6" in doc
    assert np.allclose(scen.FREE_PHASES, (1 / 6, 1 / 2, 5 / 6))
    shift = re.findall(r"\((−?\+?\d+), (−?\+?\d+)\) cm", doc)
    got = [np.array([float(a.replace("−", "-")), float(b.replace("−", "-"))]) / 100 for a, b in shift]
    want = [scen.VIA_POINTS[v] - scen.LOOSE for v in ("via_a", "via_b")]
    assert len(got) == 2 and all(np.allclose(g, w) for g, w in zip(got, want))


def test_no_envelope_and_every_free_knot_has_the_same_spread():
    """Nothing in the generator shapes a variance over time: no envelope or wobble, and the free knots' offsets
    from their neighbours' midpoints have one σ (a Monte-Carlo check over 4000 draws, ±10 %)."""
    assert not hasattr(scen, "envelope") and not hasattr(scen, "wobble")
    rng = np.random.default_rng(0)
    x0 = np.array([3.57, 4.06])
    off = []
    for _ in range(4000):
        t = scen.draw_task(x0, rng)
        anchors = [x0, t["tight"], t["loose"], t["goal"]]
        off.append([t["free"][i] - 0.5 * (anchors[i] + anchors[i + 1]) for i in range(3)])
    sd = np.asarray(off).std(axis=0)  # (3 knots, 2 axes)
    assert np.allclose(sd, scen.FREE_STD, rtol=0.1)


def test_the_reference_passes_through_every_knot_at_rest_at_both_ends():
    rng = np.random.default_rng(1)
    x0 = np.array([3.57, 4.06])
    t = scen.draw_task(x0, rng)
    path = scen.reference(x0, t)
    assert np.allclose(path(0.0), x0) and np.allclose(path(scen.TIGHT_PHASE), t["tight"])
    assert np.allclose(path(t["loose_phase"]), t["loose"]) and np.allclose(path(1.0), t["goal"])
    for i, ph in enumerate(scen.FREE_PHASES):
        assert np.allclose(path(ph), t["free"][i])
    for end in (0.0, 1.0):
        assert np.allclose(path(end, 1), 0.0, atol=1e-9) and np.allclose(path(end, 2), 0.0, atol=1e-9)
