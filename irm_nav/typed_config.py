"""Typed, validated configuration: frozen dataclasses, nested groups, overrides by name.

A config class lists its fields with types, defaults and a trailing comment each (the
--help text), and may define `check()`, which raises `ConfigError` for values out of range.
A field may itself be a config (a group: `TrainConfig.agent`). `replace_checked` applies
overrides, by name or by dotted path into groups ("agent.batch_size"), or a dict for a
whole group, with a one-line error for unknown fields, wrong types and bad choices, before
anything compiles. A config whose fields' defaults depend on another field's value defines
`follow(before, given)`, which brings them along after a change (NavConfig's follow `robot`). `to_dict` / `from_dict` turn a config into JSON-ready dicts and back.

Traced fields. A field annotated `Traced` (a float) is carried into the compiled programs
as a traced scalar, so that `jax.vmap` can train several of its values in one program; every
other field fixes shapes or code paths. A class decorated with `@group` gets, from its one
declaration, `Class.Hyper`: a NamedTuple (a JAX pytree) of its traced fields and of its
nested groups' `Hyper`s; `hyper(config)` builds it with float32 leaves, and
`traced_fields(config)` lists the dotted names.
"""

from __future__ import annotations

import dataclasses
import inspect
import re
import types
import typing
from typing import Annotated, Any, Literal, get_args, get_origin

TRACED = "traced"
Traced = Annotated[float, TRACED]  # a float field carried into the programs as a traced scalar


def group(cls):
    """Class decorator: a frozen dataclass with `Hyper`, the NamedTuple of its traced part
    (its `Traced` fields, and the `Hyper` of each field whose type is a group)."""
    cls = dataclasses.dataclass(frozen=True)(cls)
    hints = typing.get_type_hints(cls, include_extras=True)
    names = tuple(f.name for f in dataclasses.fields(cls) if _is_traced(hints[f.name]) or _is_group(hints[f.name]))
    hyper_class = typing.NamedTuple(f"{cls.__name__}Hyper", [(name, Any) for name in names])
    hyper_class.__module__, hyper_class.__qualname__ = cls.__module__, f"{cls.__qualname__}.Hyper"
    cls.Hyper = hyper_class
    return cls


def _is_traced(hint) -> bool:
    return get_origin(hint) is Annotated and TRACED in hint.__metadata__


def _is_group(hint) -> bool:
    return isinstance(hint, type) and "Hyper" in vars(hint)


def hyper(config):
    """The traced part of a `@group` config: its `Hyper` with float32 scalars (a pytree)."""
    from jax import numpy as jp

    values = {}
    for name in type(config).Hyper._fields:
        value = getattr(config, name)
        values[name] = hyper(value) if _is_group(type(value)) else jp.float32(value)
    return type(config).Hyper(**values)


def traced_fields(config, prefix: str = "") -> set[str]:
    """Dotted names of a `@group` config's traced fields (a sweep vmaps lists of these)."""
    out = set()
    for name in type(config).Hyper._fields if _is_group(type(config)) else ():
        value = getattr(config, name)
        out |= traced_fields(value, f"{prefix}{name}.") if _is_group(type(value)) else {prefix + name}
    return out


class ConfigError(ValueError):
    """A bad configuration value; the message is one line naming the field and the valid choices."""


def replace_checked(config, **overrides):
    """Returns `config` with `overrides` applied, each type-checked; then runs `check()` of
    every config it changed. Keys are field names, or dotted paths into groups; a group's
    value may be a dict of its own overrides or a config of its type."""
    nested: dict[str, dict] = {}
    direct = {}
    for key, value in overrides.items():
        head, dot, rest = key.partition(".")
        if dot:
            nested.setdefault(head, {})[rest] = value
        elif isinstance(value, dict) and _is_config_field(config, head):
            nested.setdefault(head, {}).update(value)
        else:
            direct[key] = value
    fields = {f.name: f for f in dataclasses.fields(config)}
    hints = typing.get_type_hints(type(config))
    cleaned = {}
    for name, value in direct.items():
        if name not in fields:
            raise ConfigError(f"unknown field {name!r} for {type(config).__name__}; valid fields: {', '.join(sorted(fields))}")
        cleaned[name] = coerce(name, value, hints[name])
    for name, group in nested.items():
        if name not in fields or not dataclasses.is_dataclass(getattr(config, name)):
            groups = [f for f in fields if dataclasses.is_dataclass(getattr(config, f))]
            raise ConfigError(f"{name!r} is not a group of {type(config).__name__}; groups: {', '.join(groups)}")
        base = cleaned.get(name, getattr(config, name))
        cleaned[name] = _prefixed(name, lambda: replace_checked(base, **group))
    new = dataclasses.replace(config, **cleaned)
    follow = getattr(new, "follow", None)
    if follow is not None:
        new = follow(config, set(cleaned))
    check = getattr(new, "check", None)
    if check is not None:
        check()
    return new


def _is_config_field(config, name: str) -> bool:
    return dataclasses.is_dataclass(config) and name in {f.name for f in dataclasses.fields(config)} and dataclasses.is_dataclass(getattr(config, name))


def _prefixed(group: str, build):
    """Runs `build`, naming the group in an unknown-field error (`learner.batch_sise`)."""
    try:
        return build()
    except ConfigError as error:
        text = str(error)
        if text.startswith("unknown field '"):
            text = text.replace("unknown field '", f"unknown field '{group}.", 1)
        raise ConfigError(text) from None


def to_dict(config) -> dict:
    """A config as nested dicts (groups) of JSON values (tuples as lists)."""
    out = {}
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        out[f.name] = to_dict(value) if dataclasses.is_dataclass(value) else list(value) if isinstance(value, tuple) else value
    return out


def from_dict(config, data: dict, ignore: tuple[str, ...] = ()):
    """`config` with the values of `data` (as `to_dict` writes them) applied; keys that are
    not fields (a file of an older version) are left out, as are `ignore`."""
    names = {f.name for f in dataclasses.fields(config)}
    overrides = {}
    for key, value in data.items():
        if key not in names or key in ignore:
            continue
        if isinstance(value, dict) and dataclasses.is_dataclass(getattr(config, key)):
            overrides[key] = from_dict(getattr(config, key), value)
        else:
            overrides[key] = tuple(value) if isinstance(value, list) else value
    return replace_checked(config, **overrides)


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
        if isinstance(value, str) and value.strip().lower() in ("", "none"):
            return ()  # the empty list (`intrinsic.modules=none`)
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
    if isinstance(hint, type) and dataclasses.is_dataclass(hint):
        if not isinstance(value, hint):
            raise ConfigError(f"{name} must be a {hint.__name__}, got {value!r}")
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


def describe(config, prefix: str = "") -> str:
    """One line per field: its name (dotted into groups), type, default and comment (for --help)."""
    hints = typing.get_type_hints(type(config))
    traced = set(type(config).Hyper._fields) if _is_group(type(config)) else set()
    notes = field_comments(type(config))
    lines = []
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        if dataclasses.is_dataclass(value):
            heading = notes.get(f.name, "")
            lines.append(f"  {prefix}{f.name}.*{'  ' + heading if heading else ''}")
            lines.append(describe(value, f"{prefix}{f.name}."))
            continue
        hint = hints[f.name]
        kind = "|".join(map(repr, get_args(hint))) if get_origin(hint) is Literal else getattr(hint, "__name__", str(hint))
        kind += " (traced)" if f.name in traced else ""
        note = notes.get(f.name, "")
        lines.append(f"  {prefix + f.name:<34} {kind:<24} default {value!r}" + (f"  # {note}" if note else ""))
    return "\n".join(lines)


def field_comments(cls) -> dict[str, str]:
    """The trailing comment of each field's line in the source of `cls` and its bases: the
    field's documentation."""
    notes: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if not dataclasses.is_dataclass(klass):
            continue
        try:
            source = inspect.getsource(klass).splitlines()
        except (OSError, TypeError):
            continue
        names = {f.name for f in dataclasses.fields(klass)}
        for line in source:
            match = re.match(r"\s+(\w+)\s*:[^#]*#\s*(.*)$", line)
            if match and match.group(1) in names:
                notes[match.group(1)] = match.group(2).strip()
    return notes
