"""The fixed parts of Sec. V-D on the floating base: the nine combinations, the paper's Table II, the settings."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np

from ...demos import icub_balance_scenario as sc
from ...demos.icub_balance_whole import OBJECTS_WORLD
from ...settings import Settings, ShrinkageTarget
from ..protocol import P1_N_BASIS, P1_SHRINKAGE, P1_TARGETS

CONTACTS = tuple(sc.CONTACTS)   # blue, green, red: the left heel's places on the table
OBJECTS = tuple(OBJECTS_WORLD)  # marker, ball, cake: the right grasp frame's (rule 2, third version)
COMBOS = tuple((c, o) for c in CONTACTS for o in OBJECTS)
#: Table II of the paper: (left mean, left std, right mean, right std), cm
PAPER = {
    ("blue", "marker"): (2.38, 0.91, 3.09, 1.22), ("blue", "ball"): (2.34, 0.96, 3.18, 1.10),
    ("blue", "cake"): (2.05, 0.71, 3.56, 1.45), ("green", "marker"): (2.21, 0.64, 1.70, 0.81),
    ("green", "ball"): (2.47, 0.89, 2.28, 1.26), ("green", "cake"): (2.97, 0.84, 3.85, 1.02),
    ("red", "marker"): (3.67, 0.76, 2.89, 1.66), ("red", "ball"): (2.82, 0.75, 2.43, 1.13),
    ("red", "cake"): (3.31, 1.26, 4.23, 1.62),
}


def combo_key(contact: str, obj: str) -> str:
    """``"blue-marker"``: the key of a combination in the JSON."""
    return f"{contact}-{obj}"


KEYS = tuple(combo_key(*c) for c in COMBOS)


def objects_root() -> dict[str, np.ndarray]:
    """The objects in the demonstrations' root_link coordinates (world − ROOT_IN_WORLD)."""
    return {k: v - sc.ROOT_IN_WORLD for k, v in OBJECTS_WORLD.items()}


@dataclass(frozen=True)
class ICubContactsSettings(Settings):
    """``icub-contacts``: ``trials`` demonstration sets; per set and task ``demos`` single-arm demonstrations
    (recorded every ``record_dt`` s from the whole-body teacher's IK at ``ik_dt`` s); the combinations
    ``combos`` (None: all nine) reproduced with the hand contact (``ours``) and, if ``no_support``, without it
    (the ablation); the support-polygon limit on the CoM if ``support_polygon``; pybullet at ``dt`` s.

    The free choices (:mod:`comparisons.experiments.icub_contacts.protocol`): ``protocol = "protocol"`` chooses
    each primitive's ProMP setting by rule P1 over ``p1_n_basis`` × ``p1_shrinkage`` × ``p1_targets`` and K^SC's
    time constant by rule P2 among "off" and the fractions ``p2_ksc``, reproducing ``validation_combos`` from
    a validation demonstration set of stream ``validation_seed``; ``"fixed"``: the choices of before the
    protocol.  ``n_basis``, ``shrinkage``, ``shrinkage_target``, ``ksc_fraction`` (a fraction or "off") hold
    that choice where given."""

    demos: int = 10
    record_dt: float = 0.01
    ik_dt: float = 0.002
    dt: float = 0.001
    no_support: bool = True
    support_polygon: bool = True
    combos: tuple[str, ...] | None = None
    protocol: Literal["protocol", "fixed"] = "protocol"
    n_basis: int | None = None
    shrinkage: float | None = None
    shrinkage_target: ShrinkageTarget | None = None
    ksc_fraction: float | Literal["off"] | None = None
    p1_n_basis: tuple[int, ...] = P1_N_BASIS
    p1_shrinkage: tuple[float, ...] = P1_SHRINKAGE
    p1_targets: tuple[ShrinkageTarget, ...] = P1_TARGETS
    p2_ksc: tuple[float, ...] = (0.05, 0.1, 0.2, 0.4)
    validation_seed: int = 0
    validation_combos: tuple[str, ...] = ("blue-marker", "green-ball", "red-cake")

    positive = ("demos", "record_dt", "ik_dt", "dt", "n_basis", "p1_n_basis", "p2_ksc")

    def chosen(self) -> tuple[tuple[str, str], ...]:
        """The combinations this run reproduces."""
        if self.combos is None:
            return COMBOS
        known = {combo_key(*c): c for c in COMBOS}
        from wbc.errors import UnknownNameError

        for k in self.combos:
            if k not in known:
                raise UnknownNameError("combination", k, list(known))
        return tuple(known[k] for k in self.combos)

    def __post_init__(self) -> None:
        super().__post_init__()
        from wbc.errors import ConfigError, UnknownNameError

        known = [combo_key(*c) for c in COMBOS]
        for k in self.validation_combos:
            if k not in known:
                raise UnknownNameError("validation combination", k, known)
        if len(set(self.validation_combos)) != len(self.validation_combos) or not self.validation_combos:
            raise ConfigError(f"validation_combos must name distinct combinations, at least one, got "
                              f"{list(self.validation_combos)}")
        f = self.ksc_fraction
        if f is not None and f != "off" and not (isinstance(f, (int, float)) and math.isfinite(f) and f > 0):
            raise ConfigError(f"ksc_fraction must be a positive fraction of the duration, or \"off\", got {f!r}")
        for name, values in (("shrinkage", (self.shrinkage,)), ("p1_shrinkage", self.p1_shrinkage)):
            bad = [v for v in values if v is not None and not 0.0 <= v <= 1.0]
            if bad:
                raise ConfigError(f"{name} must lie in [0, 1] (Σ_w shrinkage ρ), got {bad[0]!r}")
        for name, values in (("n_basis", (self.n_basis,)), ("p1_n_basis", self.p1_n_basis)):
            bad = [v for v in values if v is not None and v < 2]
            if bad:
                raise ConfigError(f"{name} must be at least 2 basis functions, got {bad[0]!r}")
        if self.validation_seed < 0:
            raise ConfigError(f"validation_seed must be >= 0, got {self.validation_seed}")
        cv = self.protocol == "protocol" and None in (self.n_basis, self.shrinkage, self.shrinkage_target)
        if cv and self.demos < 3:
            raise ConfigError(f"rule P1 cross-validates each primitive on its demonstrations: demos = {self.demos} "
                              "is fewer than 3 (give n_basis, shrinkage and shrinkage_target, or protocol = \"fixed\")")


FULL = ICubContactsSettings(trials=5)
#: a check that the pieces run, not figures: one combination, three demonstrations per task, P1 over 2
#: candidates, K^SC given (no P2 runs; tests/comparisons/test_icub_contacts.py runs P2 itself)
SMOKE = replace(FULL, trials=1, demos=3, record_dt=0.02, ik_dt=0.005, combos=("green-ball",), p1_n_basis=(10, 20),
                p1_shrinkage=(0.5,), p1_targets=("diagonal",), ksc_fraction=0.1)
