"""``wbc diff``: two runs' figures compared, timing aside — the check behind every "the same JSON" claim."""

import json
import math

import pytest

from comparisons.cli import main
from comparisons.resultdiff import compare, differences, digest
from wbc.errors import InputError

RUN = {"experiment": "x", "figures": {"a": {"mean": 1.5, "ci95": [1.0, 2.0], "n": 3}, "nan": math.nan,
                                      "flags": [True, False], "none": None},
       "timing": {"wall_s": 12.0, "executor": "process"}}


def _write(path, data):
    path.write_text(json.dumps(data))
    return path


def test_the_same_figures_with_another_timing_are_identical_and_share_a_digest(tmp_path):
    other = json.loads(json.dumps(RUN))
    other["timing"] = {"wall_s": 99.0, "executor": "ray", "address": None}
    a, b = _write(tmp_path / "a.json", RUN), _write(tmp_path / "b.json", other)
    same, text = compare(a, b)
    assert same and "identical (timing aside)" in text and digest(RUN) == digest(other)
    assert main(["diff", str(a), str(b)]) == 0
    assert list(differences(RUN, other, ignore=())) != []  # the timing is what differed


@pytest.mark.parametrize("change, where", [
    (lambda d: d["figures"]["a"]["ci95"].__setitem__(1, 2.0000000000000004), "/figures/a/ci95[1]: 2.0 against"),
    (lambda d: d["figures"]["a"].__setitem__("n", 3.0), "/figures/a/n: int 3 against float 3.0"),
    (lambda d: d["figures"]["flags"].__setitem__(0, 1), "/figures/flags[0]: bool true against int 1"),
    (lambda d: d["figures"].__setitem__("nan", 0.0), "/figures/nan: NaN against 0.0"),
    (lambda d: d["figures"]["a"].__setitem__("std", 0.0), "/figures/a/std: only in the second"),
    (lambda d: d["figures"]["a"]["ci95"].__setitem__(0, -1.0), "/figures/a/ci95[0]: 1.0 against -1.0"),
    (lambda d: d["figures"].pop("none"), "/figures/none: only in the first"),
    (lambda d: d["figures"]["flags"].append(False), "/figures/flags: 2 items against 3"),
])
def test_one_ulp_a_type_a_nan_a_key_or_an_item_is_a_difference(tmp_path, change, where, capsys):
    other = json.loads(json.dumps(RUN))
    change(other)
    a, b = _write(tmp_path / "a.json", RUN), _write(tmp_path / "b.json", other)
    same, text = compare(a, b)
    assert not same and where in text and "1 difference " in text
    assert digest(RUN) != digest(other)
    assert main(["diff", str(a), str(b)]) == 1 and where in capsys.readouterr().out


def test_directories_pair_their_results_by_name_and_skip_the_incomplete_markers(tmp_path):
    for d in ("one", "two"):
        (tmp_path / d).mkdir()
        _write(tmp_path / d / "x.json", RUN)
    _write(tmp_path / "one" / "y.incomplete.json", {"incomplete": True})
    assert compare(tmp_path / "one", tmp_path / "two")[0]
    _write(tmp_path / "two" / "z.json", RUN)
    same, text = compare(tmp_path / "one", tmp_path / "two")
    assert not same and "z.json: only in the second" in text and "x.json: identical" in text


def test_ignore_names_the_keys_left_out(tmp_path):
    other = json.loads(json.dumps(RUN))
    other["figures"]["a"]["mean"] = 7.0
    a, b = _write(tmp_path / "a.json", RUN), _write(tmp_path / "b.json", other)
    assert not compare(a, b)[0]
    assert compare(a, b, ignore=("timing", "figures"))[0]
    assert main(["diff", "--ignore", "timing", "--ignore", "figures", str(a), str(b)]) == 0


def test_minus_zero_is_not_zero(tmp_path):
    """``-0.0`` and ``0.0`` are equal in Python but written differently: a difference, as the digests say."""
    zero, minus = {"x": {"v": 0.0}}, {"x": {"v": -0.0}}
    assert list(differences(zero, minus)) == ["/x/v: 0.0 against -0.0"] and digest(zero) != digest(minus)


def test_what_cannot_be_compared_is_a_clear_error(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    (tmp_path / "bad.json").write_text("{not json")
    good = _write(tmp_path / "good.json", RUN)
    with pytest.raises(InputError, match="no result JSON in this directory"):
        compare(tmp_path / "empty", tmp_path / "empty")
    with pytest.raises(InputError, match="not a JSON file"):
        compare(tmp_path / "bad.json", good)
    with pytest.raises(InputError, match="a file with a file"):
        compare(good, tmp_path / "empty")
    (tmp_path / "empty" / "odd.json").mkdir()  # a directory named like a result: refused by name
    with pytest.raises(InputError, match="odd.json: cannot be read"):
        compare(tmp_path / "empty", tmp_path / "empty")
    assert main(["diff", str(tmp_path / "missing.json"), str(good)]) == 1
    assert "missing.json: no such file or directory" in capsys.readouterr().err
