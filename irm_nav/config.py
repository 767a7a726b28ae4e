"""Typed, validated configuration: frozen dataclasses, overrides by name, KEY=VALUE command lines.

A config class lists its fields with types and defaults and may define `check()`, which
raises `ConfigError` for values out of range. `replace_checked` applies overrides with a
one-line error for unknown fields, wrong types and bad choices, before anything compiles.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from typing import Any, Literal, get_args, get_origin


class ConfigError(ValueError):
    """A bad configuration value; the message is one line naming the field and the valid choices."""


def replace_checked(config, **overrides):
    """Returns `config` with `overrides` applied, each type-checked; then runs `config.check()`."""
    fields = {f.name: f for f in dataclasses.fields(config)}
    hints = typing.get_type_hints(type(config))
    cleaned = {}
    for name, value in overrides.items():
        if name not in fields:
            raise ConfigError(
                f"unknown field {name!r} for {type(config).__name__}; valid fields: {', '.join(sorted(fields))}"
            )
        cleaned[name] = coerce(name, value, hints[name])
    new = dataclasses.replace(config, **cleaned)
    check = getattr(new, "check", None)
    if check is not None:
        check()
    return new


def coerce(name: str, value: Any, hint) -> Any:
    """Checks `value` against a type hint; strings (from a command line) are parsed."""
    origin = get_origin(hint)
    if origin is Literal:
        choices = get_args(hint)
        if value not in choices:
            raise ConfigError(f"{name}={value!r} is not valid; choose one of: {', '.join(map(repr, choices))}")
        return value
    if origin in (typing.Union, types.UnionType):
        options = [a for a in get_args(hint) if a is not type(None)]
        if value is None or (isinstance(value, str) and value.lower() == "none"):
            if len(options) < len(get_args(hint)):
                return None
        errors = []
        for option in options:
            try:
                return coerce(name, value, option)
            except ConfigError as error:
                errors.append(str(error))
        raise ConfigError(errors[0])
    if origin is tuple:
        items = value.split(",") if isinstance(value, str) else value
        if not isinstance(items, (tuple, list)):
            raise ConfigError(f"{name} must be a comma-separated list, got {value!r}")
        (item,) = {a for a in get_args(hint) if a is not Ellipsis}
        return tuple(coerce(name, v, item) for v in items)
    if hint is bool:
        if isinstance(value, str) and value.lower() in ("true", "1", "yes", "false", "0", "no"):
            return value.lower() in ("true", "1", "yes")
        if not isinstance(value, bool):
            raise ConfigError(f"{name} must be a bool (true/false), got {value!r}")
        return value
    if hint in (int, float):
        if isinstance(value, str):
            try:
                return hint(value)
            except ValueError:
                pass
        valid = isinstance(value, int) if hint is int else isinstance(value, (int, float))
        if isinstance(value, bool) or not valid:
            raise ConfigError(f"{name} must be {'an integer' if hint is int else 'a number'}, got {value!r}")
        return hint(value)
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"{name} must be a string, got {value!r}")
        return value
    raise TypeError(f"unsupported config type {hint} for {name}")


def require(condition: bool, message: str) -> None:
    """Raises ConfigError(message) unless condition holds: for `check()` methods."""
    if not condition:
        raise ConfigError(message)


def require_range(name: str, value: tuple, minimum: float, maximum: float = float("inf"), optional: bool = False) -> None:
    """Checks a (low, high) range field: low <= high, both within [minimum, maximum]. With
    `optional`, the empty tuple (the feature off) is valid too."""
    if optional and value == ():
        return
    shape = "(low, high), or empty for off" if optional else "(low, high)"
    require(len(value) == 2, f"{name} must be two numbers {shape}, got {value}")
    low, high = value
    bounds = f"{minimum} <= low <= high" + (f" <= {maximum}" if maximum < float("inf") else "")
    require(minimum <= low <= high <= maximum, f"{name} must satisfy {bounds}, got {value}")


def parse_key_values(argv: list[str]) -> dict[str, str]:
    """Parses `KEY=VALUE` words (as `make train ENV=static_maze` passes them) into a dict."""
    out = {}
    for word in argv:
        key, sep, value = word.partition("=")
        if not sep or not key:
            raise ConfigError(f"expected KEY=VALUE, got {word!r}")
        out[key] = value
    return out


def describe(config) -> str:
    """One line per field: name, type and default (for --help)."""
    hints = typing.get_type_hints(type(config))
    lines = []
    for f in dataclasses.fields(config):
        hint = hints[f.name]
        kind = "|".join(map(repr, get_args(hint))) if get_origin(hint) is Literal else getattr(hint, "__name__", str(hint))
        lines.append(f"  {f.name:<24} {kind:<28} default {getattr(config, f.name)!r}")
    return "\n".join(lines)
