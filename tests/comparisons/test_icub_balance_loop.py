"""The closed-loop pieces' fixed parts (comparisons/demos/icub_balance_loop.py); a run is tested through
icub-contacts' smoke run (tests/comparisons/test_icub_contacts.py)."""

from __future__ import annotations

import pytest

from comparisons.demos import icub_balance_loop as lp
from comparisons.demos import icub_balance_scenario as sc
from comparisons.demos import icub_palm as ip
from comparisons.demos import icub_reaching as base
from wbc.errors import UnknownNameError


def test_the_timeline_holds_both_demonstrations():
    """The right hand starts at RIGHT_DELAY and its longest demonstration (+5 %) ends inside the horizon."""
    assert sc.RIGHT_DELAY + 1.05 * base.DURATION < lp.HORIZON


def test_the_heel_contact_starts_off_and_the_soles_on():
    fixed = ip.load_fixed()
    heel = lp.heel_contact(fixed)
    assert not heel.active and heel.frame == "left_palm_heel" and heel.length > 0 and heel.width > 0
    assert all(c.active for c in lp.sole_contacts())
    with pytest.raises(UnknownNameError, match="prior"):
        lp.reproduce(fixed, ip.load_free(fixed), lp.Learned(None, None, None, {}), prior="wide")
