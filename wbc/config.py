"""Configuration files (TOML) that select a solver backend and its options.

::

    [solver]
    name = "qp"          # bayes | qp | strict | damped | hqp
    backend = "daqp"     # every other key is an option of that solver

    [limits]             # optional: the robot's limits (on by default)
    on = true            # false: no limits (WholeBodyController(..., limits=None))
    horizon = 0.01       # s, the position damper's horizon (default 10 dt)
    position = true
    velocity = true
    torque = true        # −τ ≤ M q̈ + h ≤ τ
    acceleration = 50.0  # rad/s², optional symmetric bound

    [contacts]           # optional: how contact-consistent torques are computed (docs/contacts.md)
    formulation = "two_stage"   # or "joint": one QP over (q̈, f), solvers qp and hqp
    force_std = 1000.0   # N, the joint formulation's force prior
    torque_std = 31.6    # N·m, the joint formulation's torque cost (omit: none)
    force_objective = "forces"  # or "torques": the two-stage forces with the most headroom

Unknown sections, unknown keys and values of the wrong type are rejected with
a :class:`wbc.errors.ConfigError` that names the key.  Other layers (the
comparison suite) declare their own sections through ``sections``.
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .errors import ConfigError, InputError
from .joint_limits import JointLimits
from .solvers import SOLVERS, Solver, solver_class

#: The keys of a ``[limits]`` table and their types.
LIMIT_KEYS: dict[str, tuple[type, ...]] = {"on": (bool,), "horizon": (int, float), "position": (bool,),
                                           "velocity": (bool,), "torque": (bool,), "acceleration": (int, float)}


@dataclass(frozen=True)
class SolverConfig:
    """A solver name and its options, checked against the backend's declared options."""

    name: str = "bayes"
    options: dict[str, Any] = field(default_factory=dict)

    def make(self) -> Solver:
        return solver_class(self.name)(**self.options)

    def as_dict(self) -> dict[str, Any]:
        return {"name": self.name, **self.options}


def _type_ok(value: Any, default: Any) -> bool:
    if default is None:
        return True
    if isinstance(default, bool):
        return isinstance(value, bool)
    if isinstance(default, (int, float)):
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    return isinstance(value, type(default))


def solver_config(table: Mapping[str, Any], where: str = "[solver]") -> SolverConfig:
    """Check a ``[solver]`` table: a known ``name`` and only that backend's options, of the right types."""
    if not isinstance(table, Mapping):
        raise ConfigError(f"{where} must be a table, got {type(table).__name__}")
    name = table.get("name", "bayes")
    if not isinstance(name, str):
        raise ConfigError(f"{where} name must be a string, got {name!r}")
    if name not in SOLVERS:
        raise ConfigError(f"{where} name: unknown solver {name!r}; valid: {', '.join(sorted(SOLVERS))}")
    cls = solver_class(name)
    options = {k: v for k, v in table.items() if k != "name"}
    for key, value in options.items():
        if key not in cls.options:
            raise ConfigError(
                f"{where} unknown key {key!r} for solver {name!r}; valid keys: name, {', '.join(sorted(cls.options))}"
            )
        default = cls.options[key]
        if not _type_ok(value, default):
            raise ConfigError(
                f"{where} {key} must be of type {type(default).__name__} (like the default {default!r}), got {value!r}"
            )
    cfg = SolverConfig(name, dict(options))
    cfg.make()  # the backend's own checks (value ranges, choices)
    return cfg


def limits_config(table: Mapping[str, Any], where: str = "[limits]") -> JointLimits | None:
    """Check a ``[limits]`` table: :class:`JointLimits` (its control period left to the controller), or
    None for ``on = false``."""
    if not isinstance(table, Mapping):
        raise ConfigError(f"{where} must be a table, got {type(table).__name__}")
    for key, value in table.items():
        if key not in LIMIT_KEYS:
            raise ConfigError(f"{where} unknown key {key!r}; valid keys: {', '.join(LIMIT_KEYS)}")
        types = LIMIT_KEYS[key]
        if not isinstance(value, types) or (bool not in types and isinstance(value, bool)):
            raise ConfigError(f"{where} {key} must be {'true or false' if bool in types else 'a number'}, "
                              f"got {value!r}")
    if not table.get("on", True):
        return None
    try:
        return JointLimits(**{k: v for k, v in table.items() if k != "on"})
    except InputError as e:
        raise ConfigError(f"{where} {e}") from None


#: The keys of a ``[contacts]`` table, their types, and the controller keyword each sets.
CONTACT_KEYS: dict[str, tuple[tuple[type, ...], str]] = {
    "formulation": ((str,), "contact_formulation"), "force_std": ((int, float), "force_std"),
    "torque_std": ((int, float), "torque_std"), "force_objective": ((str,), "force_objective"),
}


def contacts_config(table: Mapping[str, Any], where: str = "[contacts]") -> dict[str, Any]:
    """Check a ``[contacts]`` table: the :class:`wbc.controller.WholeBodyController` keywords it sets."""
    if not isinstance(table, Mapping):
        raise ConfigError(f"{where} must be a table, got {type(table).__name__}")
    out: dict[str, Any] = {}
    for key, value in table.items():
        if key not in CONTACT_KEYS:
            raise ConfigError(f"{where} unknown key {key!r}; valid keys: {', '.join(CONTACT_KEYS)}")
        types, kw = CONTACT_KEYS[key]
        if not isinstance(value, types) or isinstance(value, bool):
            raise ConfigError(f"{where} {key} must be {'a string' if str in types else 'a number'}, got {value!r}")
        out[kw] = value
    formulation = out.get("contact_formulation", "two_stage")
    if formulation not in ("two_stage", "joint"):
        raise ConfigError(f"{where} formulation must be 'two_stage' or 'joint', got {formulation!r}")
    if out.get("force_objective", "forces") not in ("forces", "torques"):
        raise ConfigError(f"{where} force_objective must be 'forces' or 'torques', got {out['force_objective']!r}")
    for kw in ("force_std", "torque_std"):
        if kw in out and not out[kw] > 0:
            raise ConfigError(f"{where} {kw} must be positive, got {out[kw]!r}")
    return out


def load_config(path: str | Path, sections: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Read a TOML config; returns ``{"solver": SolverConfig, "limits": ..., <section>: table, ...}``.

    ``"limits"`` is :func:`limits_config` of the ``[limits]`` table, or ``"robot"`` (the
    controller's default, the robot's own limits) when the file has none; ``"contacts"`` the
    controller keywords of the ``[contacts]`` table (:func:`contacts_config`; ``{}`` without one).

    ``sections`` maps further allowed section names to a validator
    ``callable(table) -> value`` (or None to accept the table as it is).
    """
    p = Path(path)
    try:
        raw = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"config file {p} does not exist") from None
    except (IsADirectoryError, PermissionError, UnicodeDecodeError) as e:
        raise ConfigError(f"config file {p} cannot be read: {e}") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"config file {p} is not valid TOML: {e}") from None
    allowed = {"solver", "limits", "contacts"} | set(sections or {})
    unknown = sorted(set(raw) - allowed)
    if unknown:
        raise ConfigError(f"config file {p}: unknown section or key {', '.join(map(repr, unknown))}; valid: {', '.join(sorted(allowed))}")
    try:
        out: dict[str, Any] = {"solver": solver_config(raw.get("solver", {})),
                               "limits": limits_config(raw["limits"]) if "limits" in raw else "robot",
                               "contacts": contacts_config(raw["contacts"]) if "contacts" in raw else {}}
    except ConfigError as e:
        raise ConfigError(f"config file {p}: {e}") from None
    for name, check in (sections or {}).items():
        if name in raw:
            out[name] = check(raw[name]) if check else raw[name]
    return out
