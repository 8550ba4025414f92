"""Typed experiment settings: one frozen record per experiment, overrides checked by field type.

Each experiment declares its settings as a frozen dataclass deriving from
:class:`Settings`, with a full-size and a smoke-size instance.  Overrides —
the ``[experiment]`` table of a TOML config, ``run_experiment(overrides=...)``,
``--trials`` — go through :meth:`Settings.replace`, which checks every key
against the fields and every value against the field's type and raises
:class:`wbc.errors.ConfigError` naming the key, before any trial runs.

Field types understood: ``bool``, ``int``, ``float`` (an int is taken and
stored as a float), ``str``, ``Literal[...]``, ``tuple[T, ...]`` (a list or
tuple of ``T``), ``T | None`` and nested frozen dataclasses (a table with
their fields).  :meth:`Settings.as_dict` gives the JSON form (tuples as
lists, nested records as tables).
"""

from __future__ import annotations

import dataclasses
import types
from collections.abc import Mapping
from typing import Any, ClassVar, Literal, TypeVar, Union, get_args, get_origin, get_type_hints

from wbc.errors import ConfigError

S = TypeVar("S", bound="Settings")

#: What ``make_plant`` builds: pybullet under torque control, or exact integration of q̈.
PlantKind = Literal["bullet", "kinematic"]
#: What ``ProMP.fit`` shrinks Σ_w towards.
ShrinkageTarget = Literal["diagonal", "blocks"]


@dataclasses.dataclass(frozen=True)
class Settings:
    """The settings of one experiment (a subclass per experiment; its fields are the keys of the JSON's settings).

    ``trials`` is the number of trials (≥ 1).  ``limits``: every controller of
    the experiment enforces the robot's position, velocity and effort limits
    (the controller's default, ``limits="robot"``); ``false`` turns them off
    (``limits=None``) — the report says which.  Subclasses list in ``positive``
    the fields that must be > 0 (periods in seconds, sizes).
    """

    trials: int
    limits: bool = dataclasses.field(default=True, kw_only=True)

    positive: ClassVar[tuple[str, ...]] = ()

    def __post_init__(self) -> None:
        hints = get_type_hints(type(self))
        for f in dataclasses.fields(self):
            _check(getattr(self, f.name), hints[f.name], f.name)
        if self.trials < 1:
            raise ConfigError(f"trials must be at least 1, got {self.trials}")
        for name in self.positive:
            v = getattr(self, name)
            if v is not None and not all(x > 0 for x in (v if isinstance(v, tuple) else (v,))):
                raise ConfigError(f"{name} must be positive, got {_shown(v)}")

    def replace(self: S, overrides: Mapping[str, Any] | None = None, where: str = "[experiment]",
                experiment: str | None = None) -> S:
        """A copy with ``overrides`` applied, each key and value checked (``ConfigError`` naming the key;
        ``where`` and ``experiment`` say where the overrides came from and what they were for)."""
        if not overrides:
            return self
        hints = get_type_hints(type(self))
        names = [f.name for f in dataclasses.fields(self)]
        unknown = sorted(set(overrides) - set(names))
        if unknown:
            raise ConfigError(f"{where} unknown key {', '.join(map(repr, unknown))}"
                              + (f" for {experiment!r}" if experiment else "")
                              + f"; valid keys: {', '.join(sorted(names))}")
        values = {k: _coerce(v, hints[k], f"{where} {k}") for k, v in overrides.items()}
        try:
            return dataclasses.replace(self, **values)
        except ConfigError as e:
            raise ConfigError(f"{where} {e}") from None

    def as_dict(self) -> dict[str, Any]:
        """The JSON form: every field, tuples as lists, nested records as tables."""
        return _plain(dataclasses.asdict(self))


def _plain(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, (tuple, list)):
        return [_plain(v) for v in x]
    return x


def _shown(v: Any) -> str:
    return repr(v)


def _describe(tp: Any) -> str:
    origin = get_origin(tp)
    if origin is Literal:
        return "one of " + ", ".join(map(repr, get_args(tp)))
    if origin in (Union, types.UnionType):
        args = [a for a in get_args(tp) if a is not type(None)]
        return " or ".join(_describe(a) for a in args) + " (or none)" * (len(args) < len(get_args(tp)))
    if origin is tuple:
        item = get_args(tp)[0]
        plural = {bool: "true/false values", int: "integers", float: "numbers", str: "strings"}
        return f"a non-empty list of {plural.get(item, _describe(item))}"
    if dataclasses.is_dataclass(tp):
        return "a table with keys " + ", ".join(f.name for f in dataclasses.fields(tp))
    return {bool: "true or false", int: "an integer", float: "a number", str: "a string"}.get(tp, str(tp))


def _coerce(value: Any, tp: Any, what: str) -> Any:
    """``value`` as type ``tp`` (lists to tuples, ints to floats, tables to records), or ``ConfigError`` on ``what``."""
    origin = get_origin(tp)
    bad = ConfigError(f"{what} must be {_describe(tp)}, got {_shown(value)}")
    if tp is bool:
        if not isinstance(value, bool):
            raise bad
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise bad
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise bad
        return value
    if origin is Literal:
        if value not in get_args(tp) or isinstance(value, bool):
            raise bad
        return value
    if origin in (Union, types.UnionType):
        args = get_args(tp)
        if value is None and type(None) in args:
            return None
        for a in args:
            if a is type(None):
                continue
            try:
                return _coerce(value, a, what)
            except ConfigError:
                pass
        raise bad
    if origin is tuple:
        item = get_args(tp)[0]
        if not isinstance(value, (list, tuple)) or not value:
            raise bad
        return tuple(_coerce(v, item, f"{what}[{i}]") for i, v in enumerate(value))
    if dataclasses.is_dataclass(tp):
        if isinstance(value, tp):
            return value
        if not isinstance(value, Mapping):
            raise bad
        hints = get_type_hints(tp)
        names = {f.name for f in dataclasses.fields(tp)}
        unknown = sorted(set(value) - names)
        missing = sorted(names - set(value))
        if unknown or missing:
            raise ConfigError(f"{what} must have the keys {', '.join(sorted(names))}"
                              + (f"; unknown: {', '.join(map(repr, unknown))}" if unknown else "")
                              + (f"; missing: {', '.join(missing)}" if missing else ""))
        return tp(**{k: _coerce(v, hints[k], f"{what}.{k}") for k, v in value.items()})
    raise TypeError(f"settings field type {tp!r} is not supported")  # a defect in a Settings class


def _check(value: Any, tp: Any, name: str) -> None:
    """A constructed record's field holds its declared type exactly (a defect in the experiment otherwise)."""
    try:
        ok = _coerce(value, tp, name) == value and (type(value) is not int or tp is not float)
    except ConfigError as e:
        raise ConfigError(str(e)) from None
    if not ok:
        raise ConfigError(f"{name} must be {_describe(tp)}, got {_shown(value)}")


__all__ = ["PlantKind", "Settings", "ShrinkageTarget"]
