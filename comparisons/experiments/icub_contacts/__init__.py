"""``icub-contacts`` (Sec. V-D, Table II): a supporting contact with the left hand while the right hand reaches.

The iCub (32 joints, hip fixed at the origin) makes a supporting contact with
its left palm at one of three places on a table (blue, green, red) while its
right hand reaches one of three objects (marker, ball, cake).  Every task is
demonstrated **with one arm at a time**, 10 demonstrations per task
(:mod:`comparisons.demos.icub_reaching` fixes and documents the scenario);
no combination of the two arms is ever demonstrated.  From the demonstrations
of each task a 3-D ProMP over that hand's position is learned; each of the
nine combinations (left task i, right task j) is reproduced by prioritizing
the two hand ProMPs (left contact first) over a joint-space prior, with the
configured solver.

Joint-space prior: a posture prior (:class:`tasks.PosturePrior`), PD towards
the home posture (``prior_kp`` = 10, critically damped) with a diagonal
covariance: legs and neck *held* (σ = ``prior_std.held`` = 0.1 rad/s²),
torso and arms *free* (σ = ``prior_std.free`` = 100 rad/s², about ten
times the largest joint accelerations the demonstrations use: RMS 1–7
rad/s², 99th percentile 10–17 rad/s² on the torso and arm joints, measured
on noise-free demonstrations).  It is set by hand, not learned: the
single-arm demonstrations hold no information on how the two arms share the
torso.  What the paper learns — the time-varying relative accuracy of the
two hand tasks — comes from the hand ProMPs (their Σ_u).  A tighter
σ_free lets the prior's PD pull towards home leak into the tasks (by
Σx (Σx + JΣqJᵀ)⁻¹; the exact ProMP gains do not pull a state back while it
stays inside the cm-wide demonstrated distribution, so the leak
accumulates): σ_free = 10 rad/s² is the ablation ``tight_prior``
(``ablation_prior_free``); how σ_free came to be set is told in
docs/experiments.md.  The paper's kind
of prior, a joint ProMP learned from the demonstrations, is the case
``joint_prior`` below.  Both hand controllers use robust tracking (Eq.
10–12, ``K^SC`` from the 2 s time scale).  Hand ProMPs: 20 basis functions
over the 2 s (the demonstrations' wobble has 0.1 s features; with 12 basis
functions the diagonal shrinkage of ``fit_promp`` (ρ = 0.5) inflated the
mid-movement standard deviation of the ProMP from the demonstrated 3 cm to
10 cm, with 20 it stays at 3 cm; shrinkage towards the per-dimension blocks,
``shrinkage_target = "blocks"``, keeps it exactly and is the alternative),
retimed to the nominal 2 s so that both hands end together.

A trial is one reproduction of all nine combinations with its own, freshly
drawn demonstration set (so the ± over trials is the spread over what the
teacher happened to show; the kinematic plant itself is deterministic).
Cases per trial:

* ``ours``: both hand tasks, the configured solver (default ``bayes``);
* ``strict``: the same task means as hard constraints, left over right
  (null-space projection, identity weighting) — the standard alternative;
* ``alone``: each hand task alone over the prior (the other arm held by the
  prior only), to show what combining costs;
* ``tight_prior``: ``ours`` with σ_free = 10 rad/s² (an ablation, above);
* ``joint_prior``: ``ours`` with the paper's kind of joint-space prior instead
  of the posture prior: one joint ProMP over all 32 joints fitted to every
  single-arm demonstration (60; ``joint_n_basis`` basis functions, the same
  shrinkage), robust tracking.  Its mean moves each arm half-way (half the
  demonstrations move it, half hold it at rest); the report gives its
  variance at the hands against the hand tasks' (measured);
* ``joint_prior_right_first``: the same with the right task first in the
  cascade, to show what the order does in the recursive update (Eq. 7–9 with
  the marginal covariance of Eq. 8);
* ``joint_prior_posterior``: the joint ProMP prior with ``bayes`` and the
  posterior covariance (single-step conditioning, order-invariant).

Modules: :mod:`.scenario` (the combinations, Table II, the settings, the
prior), :mod:`.trial`, :mod:`.summary`, :mod:`.report` (the conclusions and
the thresholds that decide them), :mod:`.plots`.

Errors: distance of each hand at the end of the reproduction to its target
(the contact location, the object), cm — Table II; also to the end of its
ProMP's mean (what the controller was asked to do).  Balance: the centre of
mass projected on the ground against the support polygon of the two soles
(signed distance, positive inside), over the whole movement and at the end,
and at the end with the left hand's contact point added to the polygon.  The
contact is **kinematic only**: the root is fixed, no contact force is
simulated, so "would enlarge the support" is geometry, not a balance
simulation.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from wbc.config import SolverConfig

from ...experiment import Experiment
from . import plots as _plots
from . import report as _report
from . import summary as _summary
from . import trial as _trial
from .scenario import COMBOS, CONTACTS, FULL, OBJECTS, PAPER, SMOKE, ICubContactsSettings, PriorStd, combo_key

__all__ = ["COMBOS", "CONTACTS", "FULL", "ICubContacts", "ICubContactsSettings", "OBJECTS", "PAPER", "PriorStd",
           "SMOKE", "combo_key"]


class ICubContacts(Experiment):
    name = "icub-contacts"
    section = "V-D, Table II"
    summary = "iCub: left-hand supporting contact + right-hand reach, nine combinations from single-arm demos"

    def settings(self, smoke: bool) -> ICubContactsSettings:
        return SMOKE if smoke else FULL

    def trial(self, index: int, seed: int, settings: ICubContactsSettings, solver: SolverConfig) -> dict[str, Any]:
        return _trial.trial(index, seed, settings, solver)

    def summarize(self, trials: Sequence[dict[str, Any]], settings: ICubContactsSettings) -> dict[str, Any]:
        return _summary.summarize(trials, settings)

    def report(self, figures: Mapping[str, Any], settings: ICubContactsSettings, solver: SolverConfig) -> str:
        return _report.report(figures, settings, solver)

    def plots(self, figures: Mapping[str, Any], trials: Sequence[dict[str, Any]], settings: ICubContactsSettings,
              out: Path) -> list[str]:
        return _plots.plots(figures, trials, settings, out)
