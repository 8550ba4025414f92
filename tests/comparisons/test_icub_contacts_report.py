"""icub-contacts: every conclusion the report draws follows its stated rule, on both sides of its threshold."""

import copy

import pytest

from comparisons.experiments.icub_contacts import CONTACTS, OBJECTS, SMOKE
from comparisons.experiments.icub_contacts.report import NEGLIGIBLE_CM, findings, reading
from comparisons.experiments.icub_contacts.scenario import KEYS


def m(v):
    return {"mean": v, "std": 0.0, "n": 1}


def case(left=1.0, right=1.0, dev=0.5, margin=2.0):
    return {"left_error_cm": m(left), "right_error_cm": m(right), "left_deviation_cm": m(dev),
            "right_deviation_cm": m(dev), "com_margin_min_cm": m(margin), "com_margin_end_cm": m(margin),
            "com_margin_end_with_contact_cm": m(margin + 3.0), "com_outside_rate": 0.0, "failed": 0}


def summary(cases=("ours", "strict", "tight_prior", "joint_prior", "joint_prior_right_first",
                   "joint_prior_posterior")):
    """A summary in the shape of ``summarize``'s: every case alike, every demonstration alike."""
    return {
        "combos": {k: {c: case() for c in cases} for k in KEYS},
        "alone": {n: {"error_cm": m(1.0), "deviation_cm": m(0.5), "com_margin_min_cm": m(2.0), "failed": 0}
                  for n in CONTACTS + OBJECTS},
        "demos": {n: {"end_error_cm": m(1.0), "promp_end_error_cm": m(0.5), "com_margin_min_cm": m(1.0)}
                  for n in CONTACTS + OBJECTS},
        "overall": {"left_error_cm": m(1.0), "right_error_cm": m(1.0), "failed": 0, "com_outside_rate": 0.0},
        "prior_to_task_variance": {"ours": {"left": 10.0, "right": 10.0}},
    }


def text(figs):
    return "\n".join(reading(figs, SMOKE))


def set_all(figs, case_name, side, value, measure="error_cm"):
    for k in KEYS:
        figs["combos"][k][case_name][f"{side}_{measure}"] = m(value)


@pytest.mark.parametrize(("change", "free"), [(0.0, True), (0.9 * NEGLIGIBLE_CM, True), (1.1 * NEGLIGIBLE_CM, False)])
def test_combining_is_read_as_free_only_below_the_threshold(change, free):
    figs = summary()
    figs["combos"][KEYS[4]]["ours"]["left_deviation_cm"] = m(0.5 + change)
    f = findings(figs)
    assert f.combining_cost_cm == pytest.approx(change) and f.combining_is_free is free
    assert ("as well as each alone" in text(figs)) is free
    assert ("Combining costs up to" in text(figs)) is not free


def test_without_the_alone_case_nothing_is_said_about_combining():
    figs = summary()
    figs["alone"] = {}
    assert findings(figs).combining_is_free is None
    assert "alone" not in text(figs) and "Combining" not in text(figs)


@pytest.mark.parametrize(("strict_left", "agrees"), [(1.05, True), (1.5, False)])
def test_the_strict_hierarchy_has_nothing_to_arbitrate_only_when_it_ends_where_ours_does(strict_left, agrees):
    figs = summary()
    set_all(figs, "strict", "left", strict_left)
    assert findings(figs).strict_agrees is agrees
    assert ("nothing to arbitrate" in text(figs)) is agrees


@pytest.mark.parametrize(("right_first", "verdict"), [
    ((0.8, 1.2), "worse"),    # left is worse when first (1.0 > 0.8), right is worse when first (1.2 > 1.0)
    ((1.2, 0.8), "better"),   # both better when first: the old rule called this "worse"
    ((0.8, 0.8), None),       # left worse first, right better first: no verdict
])
def test_which_task_came_out_worse_for_being_first(right_first, verdict):
    figs = summary()
    set_all(figs, "joint_prior_right_first", "left", right_first[0])
    set_all(figs, "joint_prior_right_first", "right", right_first[1])
    f = findings(figs)
    assert f.first_in_cascade == verdict and f.order_matters is True
    assert ("came out worse" in text(figs)) is (verdict == "worse")
    assert ("came out better" in text(figs)) is (verdict == "better")
    assert "with Eq. 8 it does here." in text(figs)


def test_an_order_change_below_the_threshold_is_read_as_none():
    figs = summary()
    set_all(figs, "joint_prior_right_first", "left", 1.0 + 0.5 * NEGLIGIBLE_CM)
    f = findings(figs)
    assert f.order_matters is False
    assert f"the change here is below {NEGLIGIBLE_CM:g} cm." in text(figs)


def test_the_com_leaving_the_polygon_and_coming_closer_than_the_demonstrations():
    figs = summary()
    f = findings(figs)
    assert not f.com_left_polygon and not f.bends_further_than_demonstrated  # margins 2.0 against 1.0
    assert "never left" in text(figs) and "held in place it does not" in text(figs)
    assert "further than any demonstration" not in text(figs)
    figs = copy.deepcopy(figs)
    figs["overall"]["com_outside_rate"] = 0.2
    figs["combos"][KEYS[2]]["ours"]["com_margin_min_cm"] = m(-0.5)
    f = findings(figs)
    assert f.com_left_polygon and f.bends_further_than_demonstrated and f.worst_margin == (KEYS[2], -0.5)
    assert "the CoM left the feet's polygon" in text(figs) and "held in place it does (" in text(figs)
    assert "further than any demonstration" in text(figs)


def test_the_error_against_the_paper_says_smaller_or_larger_as_it_is():
    figs = summary()
    assert findings(figs).error_ratio[1] == "smaller" and "× smaller)" in text(figs)
    figs["overall"]["left_error_cm"] = figs["overall"]["right_error_cm"] = m(6.0)
    ratio, direction = findings(figs).error_ratio
    assert direction == "larger" and ratio == pytest.approx(6.0 / findings(figs).paper_error_cm)
    assert f"({ratio:.1f}× larger)" in text(figs)


def test_cases_the_run_did_not_have_are_not_read():
    figs = summary(cases=("ours",))
    f = findings(figs)
    assert f.strict_agrees is None and f.joint is None and f.order_matters is None and f.tight_error_cm is None
    out = text(figs)
    assert "strict" not in out and "joint ProMP" not in out and "Order of the cascade" not in out
