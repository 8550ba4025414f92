"""Rule P1 (docs/protocol.md) as data-efficiency, expert and robustness apply it: one call per primitive that
chooses its ProMP settings, fits it, and says how the settings were chosen.

Three ways a primitive's settings (``n_basis``, Σ_w shrinkage ρ, its target) are set:

* ``protocol = "fixed"``: the experiment's values of before the protocol (a field given in ``[experiment]``
  replaces the fixed value);
* ``protocol = "protocol"``, at least 3 training demonstrations: rule P1,
  :func:`~comparisons.experiments.protocol.choose_promp_settings` (the highest mean held-out log-likelihood,
  leave-one-out for N ≤ 10, 5-fold above) over the grid of
  :func:`~comparisons.experiments.protocol.p1_grid`; a field given in ``[experiment]`` holds that choice
  and P1 chooses the others (how rule P4's sensitivity sweeps set one choice, the others at the protocol's
  values); all three given: no cross-validation;
* ``protocol = "protocol"``, fewer than 3 demonstrations (cross-validation impossible): the settings P1 chose
  on a validation demonstration set of the same task (``fallback``, a record of this module).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from wbc.errors import ConfigError
from wbc.promp import ProMP

from .common import fit_promp
from .protocol import P1_N_BASIS, P1_SHRINKAGE, P1_TARGETS, choose_promp_settings, p1_grid

#: The settings that name a primitive's ProMP setting (the keys of a record's ``setting``).
KEYS = ("n_basis", "shrinkage", "shrinkage_target")
#: The values of the ``protocol`` settings field.
RULES = ("protocol", "fixed")


def candidates(given: Mapping[str, Any], grid: Mapping[str, Sequence[Any]] | None = None) -> list[dict[str, Any]]:
    """P1's candidates with the ``given`` (non-None) settings held: ``p1_grid`` over ``grid`` (default the
    protocol's: ``n_basis``, ``shrinkage``, ``targets``) restricted to the given values."""
    g = {"n_basis": P1_N_BASIS, "shrinkage": P1_SHRINKAGE, "targets": P1_TARGETS, **(grid or {})}
    n = (given["n_basis"],) if given.get("n_basis") is not None else tuple(g["n_basis"])
    rho = (given["shrinkage"],) if given.get("shrinkage") is not None else tuple(g["shrinkage"])
    tgt = (given["shrinkage_target"],) if given.get("shrinkage_target") is not None else tuple(g["targets"])
    return p1_grid(n, rho, tgt)


def choose(times: Sequence[np.ndarray], demos: Sequence[np.ndarray], *, protocol: str,
           given: Mapping[str, Any], fixed: Mapping[str, Any], grid: Mapping[str, Sequence[Any]] | None = None,
           fallback: Mapping[str, Any] | None = None, name: str = "") -> dict[str, Any]:
    """The record of one primitive's setting: ``{"setting": {n_basis, shrinkage, shrinkage_target}, "rule",
    "held_out_nats", "demos"}`` (``held_out_nats``: the mean held-out log-likelihood per demonstration of the
    chosen candidate, None where nothing was cross-validated).

    ``given``: the settings fields (None: not given); ``fixed``: the values of ``protocol = "fixed"``;
    ``fallback``: the record chosen on a validation set, used below 3 demonstrations.
    """
    if protocol not in RULES:
        raise ConfigError(f"protocol must be one of {', '.join(map(repr, RULES))}, got {protocol!r}")
    N = len(demos)
    if protocol == "fixed":
        setting = {k: given[k] if given.get(k) is not None else fixed[k] for k in KEYS}
        return {"setting": setting, "rule": "fixed (protocol = \"fixed\")", "held_out_nats": None, "demos": N}
    cands = candidates(given, grid)
    if len(cands) == 1:
        return {"setting": dict(cands[0]), "rule": "set in [experiment]", "held_out_nats": None, "demos": N}
    if N < 3:
        if fallback is None:
            raise ConfigError(f"rule P1 cannot cross-validate {name or 'a primitive'} from {N} demonstration(s) "
                              "and no validation choice was given")
        return {"setting": dict(fallback["setting"]), "held_out_nats": fallback.get("held_out_nats"), "demos": N,
                "rule": f"P1 on the validation set ({fallback['demos']} demonstrations): fewer than 3 here"}
    sel = choose_promp_settings(times, demos, cands)
    score = next(mean for cand, mean, _ in sel.scores if cand == sel.best)
    return {"setting": {k: sel.best[k] for k in KEYS}, "held_out_nats": float(score), "demos": N,
            "rule": f"P1, {'leave-one-out' if sel.folds == N else f'{sel.folds}-fold'} over {len(cands)} candidates"}


def fit(times: Sequence[np.ndarray], demos: Sequence[np.ndarray], record: Mapping[str, Any]) -> ProMP:
    """The ProMP of ``record``'s setting (:func:`~comparisons.experiments.common.fit_promp`)."""
    s = record["setting"]
    return fit_promp(times, demos, int(s["n_basis"]), float(s["shrinkage"]), str(s["shrinkage_target"]))


def label(record: Mapping[str, Any]) -> str:
    """``"15, 0.5, diagonal"``: a record's setting as a report prints it."""
    s = record["setting"]
    return f"{s['n_basis']}, {s['shrinkage']:g}, {s['shrinkage_target']}"


def lines(records: Mapping[str, Mapping[str, Any]]) -> list[str]:
    """Markdown rows of a report's P1 table: primitive, setting (n, ρ, target), held-out score, rule."""
    out = ["| primitive | demonstrations | n_basis, ρ, target | held-out log-likelihood (nats per demonstration) "
           "| rule |", "|---|---|---|---|---|"]
    for name, r in records.items():
        score = "–" if r.get("held_out_nats") is None else f"{r['held_out_nats']:.1f}"
        out.append(f"| {name} | {r['demos']} | {label(r)} | {score} | {r['rule']} |")
    return out


def tally(records: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Many fits of one primitive role (e.g. over trials): how often each setting was chosen, and the mean
    held-out score, ``{"settings": {label: count}, "held_out_nats": mean or None, "fits": n, "rules": [...]}``."""
    counts: dict[str, int] = {}
    for r in records:
        counts[label(r)] = counts.get(label(r), 0) + 1
    scores = [r["held_out_nats"] for r in records if r.get("held_out_nats") is not None]
    rules = sorted({r["rule"] for r in records})
    return {"settings": dict(sorted(counts.items(), key=lambda kv: -kv[1])), "fits": len(records),
            "held_out_nats": float(np.mean(scores)) if scores else None, "rules": rules}
