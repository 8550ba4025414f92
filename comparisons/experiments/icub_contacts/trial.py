"""One trial: fresh single-arm demonstrations of the six tasks, every chosen combination reproduced in pybullet."""

from __future__ import annotations

from typing import Any

import numpy as np

from wbc.blas import blas_threads
from wbc.config import SolverConfig

from ...demos import icub_balance_loop as loop
from ...demos import icub_palm as ip
from ...experiment import run_preparation
from . import protocol as pr
from .scenario import CONTACTS, OBJECTS, ICubContactsSettings, combo_key, objects_root

_MODELS: dict[str, Any] = {}


def models() -> tuple[Any, Any]:
    """The fixed-root iCub (the teacher's kinematics) and the floating one, with the contact frames (once per
    process)."""
    if not _MODELS:
        _MODELS["fixed"] = ip.load_fixed()
        _MODELS["free"] = ip.load_free(_MODELS["fixed"])
    return _MODELS["fixed"], _MODELS["free"]


def run_figures(out: loop.Outcome) -> dict[str, Any]:
    """The JSON figures of one run (cm, N, s)."""
    return {"ok": out.ok, "reason": out.reason, "t_end": out.t_end, "fell": out.fell,
            "left_error_cm": out.left_error_cm, "right_error_cm": out.right_error_cm,
            "min_support_margin_cm": out.min_support_margin_cm, "hand_normal_force_n": out.hand_normal_force_n,
            "touch_s": out.touch_s, "floor_touch": None if out.floor_touch is None else list(out.floor_touch)}


def trial(index: int, seed: int, settings: ICubContactsSettings, solver: SolverConfig,
          context: dict[str, Any] | None = None) -> dict[str, Any]:
    """Single-threaded BLAS whatever the process inherited (the joint prior's tables are many small products).
    ``context``: the preparation's K^SC choice (:func:`.protocol.context`; None: made here)."""
    if context is None:
        context = run_preparation(pr.context(settings, solver)) or pr.fixed_choice(settings)
    with blas_threads(1):
        return _trial(index, seed, settings, solver, context)


def _trial(index: int, seed: int, settings: ICubContactsSettings, solver: SolverConfig,
           context: dict[str, Any]) -> dict[str, Any]:
    fixed, free = models()
    rng = np.random.default_rng(seed)
    combos = settings.chosen()
    objects = objects_root()
    need = {("left", c) for c, _ in combos} | {("right", o) for _, o in combos}
    demos = {}
    for side, names in (("left", CONTACTS), ("right", OBJECTS)):
        for name in names:  # in a fixed order; only the chosen tasks draw, so a subset's data differ from the full run's
            d = loop.demonstrate(fixed, free, side, name, settings.demos, rng, settings.record_dt, settings.ik_dt,
                                 objects=objects) if (side, name) in need else None
            demos[(side, name)] = d
    ksc = context["ksc"]
    out: dict[str, Any] = {"cases": {}, "no_support": {}, "demos": {}, "paths": {},
                           "protocol": {"ksc_fraction": ksc, "ksc_rule": context["rule"],
                                        "p2": context["p2"] if index == 0 else None, "p1": {}}}
    for (side, name), d in demos.items():
        if d is not None:  # the smallest CoM margin in the feet of each demonstration, cm
            out["demos"][name] = loop.feet_margins(free, fixed, d)
    # each hand's controller, chosen (P1) and fitted once for the combinations sharing it
    hands, records = pr.hands(settings, demos, ksc)
    out["protocol"]["p1"].update(records)
    for contact, obj in combos:
        key = combo_key(contact, obj)
        learned, rec = pr.learned(settings, fixed, free, demos[("left", contact)], demos[("right", obj)],
                                  hands[("left", contact)], hands[("right", obj)], ksc, key)
        out["protocol"]["p1"][f"joint/{key}"] = rec
        ours = loop.reproduce(fixed, free, learned, support=True, polygon=settings.support_polygon,
                              solver=solver.make(), dt=settings.dt, limits=settings.limits)
        out["cases"][key] = run_figures(ours)
        if index == 0:
            out["paths"][key] = {"com": ours.com_track.tolist(), "hands": ours.hand_track.tolist(),
                                 "q_end": ours.q_track[-1].tolist()}
        if settings.no_support:
            alone = loop.reproduce(fixed, free, learned, support=False, polygon=settings.support_polygon,
                                   solver=solver.make(), dt=settings.dt, limits=settings.limits)
            out["no_support"][key] = run_figures(alone)
            if index == 0:
                out["paths"][key]["com_no_support"] = alone.com_track.tolist()
    return out
