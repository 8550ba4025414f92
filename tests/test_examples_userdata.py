"""The examples of your own robot and your own demonstrations run, headless, and do what they say."""

import sys
from pathlib import Path


sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))

import fit_and_track  # noqa: E402
import own_robot  # noqa: E402

from comparisons.userdata import load_csv  # noqa: E402


def test_the_shipped_csv_is_what_the_generator_writes(tmp_path):
    """examples/data/iiwa_reach.csv is reproducible: ``--write-data`` writes the same bytes."""
    fit_and_track.main(["--write-data", str(tmp_path / "d.csv")])
    assert (tmp_path / "d.csv").read_bytes() == fit_and_track.DATA.read_bytes()
    demos = load_csv(fit_and_track.DATA)
    assert len(demos) == 10 and demos.meta["dim_names"] == {"x": ["x", "y", "z"]}


def test_fit_and_track_follows_the_learned_mean_within_its_spread():
    """Measured (kinematic plant, 2 ms, bayes): from the ProMP's start state the end effector stays within
    1.12 cm (0.53 σ, σ = √tr Σ_x) of the ProMP's mean; from rest at Q0 (``--from-rest``, not rerun here)
    within 4.09 cm (1.99 σ).  Bounds: 2 cm and 1 σ."""
    res = fit_and_track.main([])
    assert res["max_error_cm"] < 2.0 and res["max_error_sigmas"] < 1.0
    assert res["dims"] == "x,y,z"


def test_own_robot_reaches_with_the_ur5_of_example_robot_data_in_pybullet():
    """Measured: 0.00 cm left after 2 s, 0.19 cm after the 1 s run here (bound 0.5 cm); fastest joint at 20 %
    of its velocity limit."""
    res = own_robot.main(["--duration", "1.0"])
    assert res["nq"] == 6 and res["error_cm"] < 0.5 and res["speed_vs_limit"] < 1.0


def test_own_robot_reaches_with_an_mjcf_arm_on_the_kinematic_plant():
    """pybullet_data's pusher.xml (a 7-joint arm in MJCF) through robots.from_mjcf; measured 0.00 cm after 2 s,
    0.19 cm after the 1 s run here (bound 0.5 cm)."""
    import pybullet_data

    path = Path(pybullet_data.getDataPath()) / "mjcf" / "pusher.xml"
    res = own_robot.main(["--mjcf", str(path), "--frame", "fingertip", "--duration", "1.0"])
    assert res["nq"] == 7 and res["error_cm"] < 0.5
