"""``icub-contacts`` (Sec. V-D, Table II): the floating iCub leans on a table with its left hand to reach far.

The iCub stands on pybullet's floor on both feet at 1 kHz under torque control, a table in front of it
(:mod:`comparisons.demos.icub_balance_scenario`: knees bent, the table top 0.374 m above the floor).  With the
heel of its left palm (:mod:`comparisons.demos.icub_palm`) it makes a supporting contact at one of three places
on the table (blue, green, red) while its right hand (the grasp frame, palm down) reaches one of three objects
(marker, ball, cake) placed where **no posture of the whole body keeps the centre of mass over the feet**
(rule 2, third version: :func:`comparisons.demos.icub_balance_whole.place_object`; with the legs free the
iCub reached the second version's objects with its CoM at the centre of its feet).

Demonstrations, one arm at a time, ``demos`` per task and trial, by the whole-body teacher
(:mod:`comparisons.demos.icub_balance_whole`: the soles fixed, the legs moving; the left reach with the CoM
held where it stands, the right reach with the CoM taken to where the most balanced posture at the object
has it, outside the feet — the teacher holds the robot), the right one starting 2.1 s after the left
(``RIGHT_DELAY``: the teacher waits until the left hand is on the table).  No combination is ever
demonstrated.  Learned from them (:mod:`comparisons.demos.icub_balance_loop`): per hand a 6-D ProMP over
the task frame's position and its palm normal; the joint-space prior a ProMP over the 32 joints from the
demonstrations of the two tasks combined — the paper's kind of prior — with robust tracking (Eq. 10–12).
The right task starts at 2.1 s (before it, it is absent).  Contacts: the soles from the start, the heel
switched on when pybullet reports the touch; the two-stage contact-consistent torques; the support-polygon
limit keeps the CoM 1 cm inside the active contacts.

Cases: ``cases`` (with the hand's contact) and ``ablations.no_support`` (the same tasks, no hand contact:
the reach must then fall or be cut short).  Figures per combination: ``left_error_cm`` (the heel to its
contact point), ``right_error_cm`` (the grasp frame to the object), ``fall_rate``, ``min_support_margin_cm``,
``hand_normal_force_n`` (the largest planned normal force at the heel), each ``{mean, std, ci95, n}`` over the
trials (a proportion: the Wilson interval).  The free choices and how they were set (some after prototype
runs on green–ball, seed 0, reported there): docs/experiments.md, "icub-contacts".
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from wbc.config import SolverConfig

from ...experiment import Experiment, Preparation
from . import plots as _plots
from . import protocol as _protocol
from . import report as _report
from . import summary as _summary
from . import trial as _trial
from .scenario import (
    COMBOS,
    CONTACTS,
    FULL,
    KEYS,
    OBJECTS,
    PAPER,
    SMOKE,
    ICubContactsSettings,
    combo_key,
)

__all__ = ["COMBOS", "CONTACTS", "FULL", "KEYS", "OBJECTS", "PAPER", "SMOKE", "ICubContacts", "ICubContactsSettings",
           "combo_key"]


class ICubContacts(Experiment):
    name = "icub-contacts"
    section = "Sec. V-D, Table II"
    summary = "floating iCub in pybullet: left-hand supporting contact + right-hand reach beyond the feet, nine combinations"
    seeds_by = "trials"
    #: Rule P3/P4's headline figures: over every combination, each hand's final error and the fall and failure
    #: rates of ours, and the paired no-support − ours differences (their claim: the side of 0 at the default).
    headline = ("overall/right_error_cm", "overall/left_error_cm", "overall/fall_rate", "overall/failure_rate",
                "paired")
    #: Rule P4's sweeps (docs/protocol.md, "icub-contacts under the protocol"), each a settings field that holds
    #: its choice for all three primitives, the others by the rules: K^SC's fraction 0.05–1 and off (P2's grid
    #: and beyond it), the basis count 11–56 (P1's grid is 5–25; 45 is the choice of before the protocol), the
    #: shrinkage 0–0.9 and both targets.  The posture width is not a choice here (the joint prior's widths are
    #: learned), nor is the 1 cm support margin (the design's, as in the paper).
    sensitivity = {"ksc_fraction": (0.05, 0.1, 0.2, 0.4, 1.0, "off"), "n_basis": (11, 15, 20, 25, 34, 45, 56),
                   "shrinkage": (0.0, 0.25, 0.5, 0.75, 0.9), "shrinkage_target": ("diagonal", "blocks")}

    def settings(self, smoke: bool) -> ICubContactsSettings:
        return SMOKE if smoke else FULL

    def prepare(self, settings: ICubContactsSettings, solver: SolverConfig) -> Preparation | None:
        """Rule P2 once per run (:func:`.protocol.prepare`), where it runs; the trials take its K^SC."""
        return _protocol.context(settings, solver)

    def trial(self, index: int, seed: int, settings: ICubContactsSettings, solver: SolverConfig,
              context: dict[str, Any] | None = None) -> dict[str, Any]:
        return _trial.trial(index, seed, settings, solver, context)

    def summarize(self, trials: Sequence[dict[str, Any]], settings: ICubContactsSettings) -> dict[str, Any]:
        return _summary.summarize(trials, settings)

    def report(self, figures: Mapping[str, Any], settings: ICubContactsSettings, solver: SolverConfig) -> str:
        return _report.report(figures, settings, solver)

    def plots(self, figures: Mapping[str, Any], trials: Sequence[dict[str, Any]], settings: ICubContactsSettings,
              out: Path) -> list[str]:
        return _plots.plots(figures, trials, settings, out)
