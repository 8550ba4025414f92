"""Your own demonstrations: the CSV format, the .npz format, ``wbc fit`` and ``wbc show`` (comparisons.userdata)."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from comparisons.cli import main
from comparisons.demos import DemoSet, load_demos, save_demos
from comparisons.userdata import (
    FitOptions,
    fit_file,
    fit_movement,
    load_csv,
    load_demo_file,
    movement,
    plot_promp,
    save_csv,
)
from wbc.errors import FileFormatError, InputError, UnknownNameError
from wbc.promp import PriorWarning, ProMP


def reach_demos(n: int = 8, seed: int = 0, labels: list[str] | None = None) -> DemoSet:
    """``n`` smooth 2-D movements of different lengths and durations: x = a sin(π z), y = b z² + c, z the phase."""
    rng = np.random.default_rng(seed)
    times, values, params = [], [], []
    for _ in range(n):
        T = rng.uniform(0.9, 1.3)
        t = np.linspace(0.0, T, int(rng.integers(40, 70)))
        a, b, c = rng.normal(0.3, 0.05), rng.normal(-0.2, 0.03), rng.normal(0.1, 0.01)
        times.append(t)
        values.append(on_phase((a, b, c), t / T))
        params.append([a, b, c])
    labels = labels or [f"take-{i}" for i in range(n)]
    return DemoSet("reach", times, {"x": values}, {"dim_names": {"x": ["px", "py"]}, "demo_labels": labels,
                                                   "params": params})


def on_phase(params, z: np.ndarray) -> np.ndarray:
    """One demonstration of :func:`reach_demos` at phases ``z``: (len(z), 2)."""
    a, b, c = params
    return np.column_stack([a * np.sin(np.pi * z), b * z**2 + c])


def write(tmp_path: Path, text: str, name: str = "demos.csv") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


# ----------------------------------------------------------------------------- round trips
def test_csv_round_trip_is_exact_and_keeps_names_and_labels(tmp_path):
    demos = reach_demos()
    path = save_csv(demos, tmp_path / "d.csv")
    back = load_csv(path)
    assert back.meta["dim_names"] == {"x": ["px", "py"]}
    assert back.meta["demo_labels"] == demos.meta["demo_labels"]
    assert len(back) == len(demos)
    for t0, t1, x0, x1 in zip(demos.times, back.times, demos.channels["x"], back.channels["x"]):
        assert np.array_equal(t0, t1) and np.array_equal(x0, x1)  # repr of a float64 reads back to its bits


_label = st.text(st.characters(whitelist_categories=("L", "N"), whitelist_characters="-_."), min_size=1, max_size=6)
_name = st.text(st.characters(whitelist_categories=("L",)), min_size=1, max_size=5).filter(lambda n: n not in ("t", "demo"))
_float = st.floats(allow_nan=False, allow_infinity=False, width=64)


@settings(max_examples=25, deadline=None)
@given(labels=st.lists(_label, min_size=1, max_size=4, unique=True), names=st.lists(_name, min_size=1, max_size=3,
       unique=True), data=st.data())
def test_any_demo_set_survives_a_csv_round_trip_bit_for_bit(tmp_path_factory, labels, names, data):
    """Random labels, dimension names, lengths, times and values (any finite float64)."""
    times, values = [], []
    for _ in labels:
        n = data.draw(st.integers(1, 5))
        steps = data.draw(st.lists(st.floats(1e-6, 10.0), min_size=n, max_size=n))
        times.append(np.cumsum(steps) - steps[0])
        values.append(np.array(data.draw(st.lists(st.lists(_float, min_size=len(names), max_size=len(names)),
                                                  min_size=n, max_size=n))))
    demos = DemoSet("h", times, {"x": values}, {"dim_names": {"x": names}, "demo_labels": labels})
    path = save_csv(demos, tmp_path_factory.mktemp("csv") / "h.csv")
    back = load_csv(path)
    assert back.meta["demo_labels"] == labels and back.meta["dim_names"]["x"] == names
    for a, b in zip(demos.times + demos.channels["x"], back.times + back.channels["x"]):
        assert np.array_equal(a, b)


def test_csv_to_npz_to_csv_gives_the_same_file(tmp_path):
    """CSV → DemoSet → probprio-demos .npz → DemoSet → CSV: the text is the same, byte for byte."""
    first = save_csv(reach_demos(), tmp_path / "a.csv")
    save_demos(load_csv(first), tmp_path / "d.npz")
    second = save_csv(load_demos(tmp_path / "d.npz"), tmp_path / "b.csv")
    assert first.read_bytes() == second.read_bytes()
    m = movement(load_demo_file(tmp_path / "d.npz"))
    assert m.names == ("px", "py")


def test_csv_columns_in_any_order_comments_and_blank_lines(tmp_path):
    p = write(tmp_path, "# units: s, m\nx,t,demo,y\n\n1.5,0,a,2\n1.6,0.1,a,2.1\n3,0,b,4\n3.1,0.2,b,4.2\n")
    d = load_csv(p)
    assert d.meta["dim_names"]["x"] == ["x", "y"] and d.meta["demo_labels"] == ["a", "b"]
    assert np.array_equal(d.channels["x"][1], [[3, 4], [3.1, 4.2]]) and np.array_equal(d.times[1], [0, 0.2])


def test_npz_without_names_gets_channel_index_names_and_dims_select_columns(tmp_path):
    demos = reach_demos()
    plain = DemoSet("r", demos.times, {"q": demos.channels["x"], "other": demos.channels["x"]})
    save_demos(plain, tmp_path / "p.npz")
    loaded = load_demo_file(tmp_path / "p.npz")
    with pytest.raises(InputError, match=r"channels \['other', 'q'\]"):
        movement(loaded)
    m = movement(loaded, "q", ["q[1]"])
    assert m.names == ("q[1]",) and m.values[0].shape[1] == 1
    assert np.array_equal(m.values[3][:, 0], demos.channels["x"][3][:, 1])


# ----------------------------------------------------------------------------- bad files
@pytest.mark.parametrize("text, match", [
    ("", "is empty"),
    ("# only a comment\n", "is empty"),
    ("0,0.0,1.0\n0,0.1,1.1\n", "line 1 holds numbers, not a header"),
    ("demo,x\n0,1\n", "no column 't'"),
    ("t,x\n0,1\n", "no column 'demo'"),
    ("demo,t\n0,0\n", "names no dimension"),
    ("demo,t,x,x\n0,0,1,1\n", "names a column twice: \\['x'\\]"),
    ("demo,t,x\n", "header but no rows"),
    ("demo,t,x,y\n0,0.0,1,2\n0,0.1,1\n", "line 3 has 3 fields, the header .line 1. has 4 .a ragged row."),
    ("demo,t,x\n0,0.0,1\n0,0.1,nan\n", "line 3, column 'x': 'nan' is not a finite number"),
    ("demo,t,x\n0,0.0,1\n0,0.1,inf\n", "line 3, column 'x': 'inf' is not a finite number"),
    ("demo,t,x\n0,0.0,1\n0,0.1,\n", "line 3, column 'x': '' is not a number"),
    ("demo,t,x\n0,0.0,1\n0,abc,2\n", "line 3, column 't': 'abc' is not a number"),
    ("demo,t,x\n0,0.0,1\n0,0.0,2\n", "line 3, column 't': t = 0.0 s is not after"),
    ("demo,t,x\n0,0.0,1\n1,0.0,1\n0,0.1,2\n", "line 4: demonstration '0' appears again after '1'"),
    ("demo,t,x\n,0.0,1\n", "line 2, column 'demo': empty"),
    ("demo;t;x\n0;0.0;1\n", "one column 'demo;t;x': the columns must be separated by commas"),
])
def test_a_bad_csv_is_refused_naming_the_line_and_column(tmp_path, text, match):
    p = write(tmp_path, text)
    with pytest.raises(FileFormatError, match=match) as e:
        load_csv(p)
    assert str(p) in str(e.value)


def test_missing_file_and_unknown_suffix_are_named(tmp_path):
    with pytest.raises(FileFormatError, match="no such file"):
        load_csv(tmp_path / "absent.csv")
    with pytest.raises(FileFormatError, match="unknown kind of demonstration file '.txt'"):
        load_demo_file(write(tmp_path, "demo,t,x\n", "d.txt"))


def test_one_demonstration_is_refused_by_fit(tmp_path):
    p = write(tmp_path, "demo,t,x\nonly,0.0,1\nonly,0.5,2\nonly,1.0,3\n")
    with pytest.raises(InputError, match=r"1 demonstration\(s\) \('only'\).*at least 2"):
        fit_file(p)


def test_a_demonstration_of_one_sample_is_refused_by_label(tmp_path):
    p = write(tmp_path, "demo,t,x\na,0.0,1\na,0.5,2\nb,0.0,1\n")
    with pytest.raises(InputError, match="demonstration 'b' has 1 sample"):
        fit_file(p)


def test_an_unknown_dimension_lists_the_columns(tmp_path):
    p = save_csv(reach_demos(), tmp_path / "d.csv")
    with pytest.raises(UnknownNameError, match="pz") as e:
        fit_file(p, dims=["px", "pz"])
    assert "px" in str(e.value) and "py" in str(e.value)


# ----------------------------------------------------------------------------- fitting
def test_the_fitted_promp_reproduces_the_demonstrations_mean_and_spread(tmp_path):
    """The ProMP's mean μ_x(t) against the demonstrations' mean, and its σ against their standard
    deviation, on a phase grid (each demonstration evaluated exactly at those phases; lengths 40–70
    samples and durations 0.9–1.3 s differ).

    Tolerances set after measuring with 15 basis functions and ρ = 0.5 (blocks): the mean within
    1e-3 (measured 6e-4 at the ends, where the basis functions cannot pin sin(πz) to 0; the data are
    O(0.3)); σ within 12 % of the demonstrations' ddof=1 standard deviation where that is above 5e-3
    (measured 6 %: Σ_w divides the scatter by N − 1 + κ = N, not N − 1, and adds the prior)."""
    demos = reach_demos(n=12, seed=3)
    m = movement(demos)
    p = fit_movement(m, FitOptions(n_basis=15))
    z = np.linspace(0.0, 1.0, 101)
    X = np.asarray([on_phase(params, z) for params in demos.meta["params"]])
    t = z * p.duration
    mean = p.mean(t)[:, :2]
    assert np.abs(mean - X.mean(axis=0)).max() < 1e-3
    sd = X.std(axis=0, ddof=1)
    sigma = np.sqrt(np.diagonal(p.cov(t), axis1=1, axis2=2)[:, :2])
    ok = sd > 5e-3
    assert ok.sum() > 100
    assert np.abs(sigma[ok] / sd[ok] - 1).max() < 0.12
    assert p.dim_names == ("px", "py") and p.info["demo_labels"][0] == "take-0"


def test_fit_options_reach_promp_fit(tmp_path):
    m = movement(reach_demos(n=6))
    a = fit_movement(m, FitOptions(n_basis=8, shrinkage=0.0))
    b = ProMP.fit(m.times, m.values, n_basis=8, shrinkage=0.0)
    assert np.array_equal(a.mean_w, b.mean_w) and np.array_equal(a.cov_w, b.cov_w)
    c = fit_movement(m, FitOptions(n_basis=8, shrinkage=1.0, shrinkage_target="diagonal"))
    assert np.count_nonzero(c.cov_w - np.diag(np.diag(c.cov_w))) == 0


# ----------------------------------------------------------------------------- the command line
def test_wbc_fit_then_wbc_show_through_the_cli(tmp_path, capsys):
    csv_path = save_csv(reach_demos(), tmp_path / "demos.csv")
    out = tmp_path / "p.npz"
    assert main(["fit", str(csv_path), "--out", str(out), "--n-basis", "10", "--shrinkage", "0.3"]) == 0
    p = ProMP.load(out)
    assert p.dim_names == ("px", "py") and p.basis.n_basis == 10 and p.info["shrinkage"] == 0.3
    assert p == fit_file(csv_path, FitOptions(n_basis=10, shrinkage=0.3))
    assert main(["show", str(out), "--demos", str(csv_path)]) == 0
    png = tmp_path / "p.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    text = capsys.readouterr().out
    assert "px" in text and "wrote" in text
    # a second fit onto the same file is refused before anything runs; --overwrite allows it
    assert main(["fit", str(csv_path), "--out", str(out)]) == 1
    assert "exists" in capsys.readouterr().err
    assert main(["fit", str(csv_path), "--out", str(out), "--overwrite", "--dims", "py"]) == 0
    assert ProMP.load(out).dim_names == ("py",)


def test_wbc_fit_reports_a_bad_file_as_an_error_not_a_traceback(tmp_path, capsys):
    bad = write(tmp_path, "demo,t,x\n0,0.0,1\n0,0.1,nan\n")
    assert main(["fit", str(bad), "--out", str(tmp_path / "p.npz")]) == 1
    err = capsys.readouterr().err
    assert err.startswith("wbc: error:") and "line 3, column 'x'" in err
    assert not (tmp_path / "p.npz").exists()


def test_wbc_fit_notes_a_prior_dominated_fit(tmp_path, capsys):
    csv_path = save_csv(reach_demos(n=3), tmp_path / "d.csv")
    with warnings.catch_warnings():
        warnings.simplefilter("error", PriorWarning)  # the note goes to stderr, not as a warning
        assert main(["fit", str(csv_path), "--out", str(tmp_path / "p.npz")]) == 0
    assert "wbc: note: ProMP.fit: only 3 demonstration(s)" in capsys.readouterr().err


def test_plot_refuses_demonstrations_of_another_size(tmp_path):
    m = movement(reach_demos())
    with pytest.raises(InputError, match="2 dimensions, the ProMP 1"):
        plot_promp(fit_movement(movement(reach_demos(), dims=["px"])), tmp_path / "f.png", demos=m)
    assert not (tmp_path / "f.png").exists()


def test_wbc_fit_select_chooses_by_rule_p1_and_records_it(tmp_path, capsys):
    """``--select`` = ``choose_promp_settings`` (rule P1, leave-one-out here) on the same demonstrations, the
    other options in every candidate; the choice and its rule are printed and kept in the primitive's info."""
    from comparisons.experiments.protocol import choose_promp_settings, p1_grid

    demos = reach_demos(n=4, seed=2)
    csv_path = save_csv(demos, tmp_path / "d.csv")
    out = tmp_path / "p.npz"
    assert main(["fit", str(csv_path), "--out", str(out), "--select", "--ridge", "1e-6"]) == 0
    m = movement(demos)
    sel = choose_promp_settings(m.times, m.values, [{**c, "width": 1.0, "ridge": 1e-6, "prior_scale": 0.01,
                                                     "prior_strength": 1.0} for c in p1_grid()])
    p = ProMP.load(out)
    assert p.basis.n_basis == sel.best["n_basis"] and p.info["shrinkage"] == sel.best["shrinkage"]
    assert p.info["ridge"] == 1e-6 and p.info["selection"]["rule"] == sel.rule
    assert "chosen by rule P1" in capsys.readouterr().out
    assert main(["fit", str(csv_path), "--out", str(tmp_path / "q.npz"), "--select", "--shrinkage", "0.2"]) == 1
    assert "--select chooses" in capsys.readouterr().err
