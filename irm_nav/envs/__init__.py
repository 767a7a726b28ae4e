"""Scene registry: `make(name, **overrides)`, `build(name, config)`, `make_from_spec(spec,
config)`, `names()` and `register(name, env_class, default_config)`.

Each scene is one module with a `default_config()` (its NavConfig, or a subclass with
fields of its own, naming its MJCF file) and its environment class; the one line per scene
in `_REGISTRY` below is all that the commands (`make train ENV=`, `make scenes`, `--help`,
the sweep's SCENES=) read. A scene defined elsewhere (a test's, a user's) joins with
`register` (docs/EXTENDING.md). Every scene is also registered with Brax
(`brax.envs.get_environment(name, **overrides)`).
"""

from __future__ import annotations

import dataclasses
import typing
from typing import Callable

from brax import envs as brax_envs

from irm_nav.typed_config import ConfigError, coerce, replace_checked
from irm_nav.envs import dynamic_obstacles, empty, procedural_maze, random_boxes, static_maze, trap_probe
from irm_nav.envs.nav_env import COLLISION, GOAL, RUNNING, TIMEOUT, NavConfig, NavEnv

_REGISTRY: dict[str, tuple[type[NavEnv], Callable[[], NavConfig]]] = {
    "static_maze": (static_maze.StaticMaze, static_maze.default_config),
    "random_boxes": (random_boxes.RandomBoxes, random_boxes.default_config),
    "empty": (empty.Empty, empty.default_config),
    "dynamic_obstacles": (dynamic_obstacles.DynamicObstacles, dynamic_obstacles.default_config),
    "procedural_maze": (procedural_maze.ProceduralMaze, procedural_maze.default_config),
    "trap_probe": (trap_probe.TrapProbe, trap_probe.default_config),
}


def names() -> list[str]:
    """Registered environment names, the default (`static_maze`) first."""
    return list(_REGISTRY)


def default_config(name: str) -> NavConfig:
    return _lookup(name)[1]()


def make(name: str, **overrides) -> NavEnv:
    """Builds environment `name` with config fields overridden by keyword."""
    env_class, config_fn = _lookup(name)
    return env_class(replace_checked(config_fn(), **overrides))


def build(name: str, config: NavConfig) -> NavEnv:
    """Builds environment `name` from a config of its type (`default_config(name)`, changed)."""
    env_class, config_fn = _lookup(name)
    if type(config) is not type(config_fn()):
        raise ConfigError(f"{name} takes a {type(config_fn()).__name__}, got a {type(config).__name__}")
    return env_class(config)


def parse_spec(spec: str) -> tuple[str, dict]:
    """A scene spec, `name` or `name:layouts` (scenes with layout pools: `procedural_maze:test`),
    as (name, the overrides it stands for); one-line errors for unknown names and pools."""
    name, sep, pool = spec.partition(":")
    hints = typing.get_type_hints(type(default_config(name)))
    if not sep:
        return name, {}
    if "layouts" not in hints:
        raise ConfigError(f"scene spec {spec!r}: {name} has one layout; ':{pool}' applies to scenes with layout pools")
    return name, {"layouts": coerce("layouts", pool, hints["layouts"])}


def make_from_spec(spec: str, config: NavConfig, trained_on: str) -> NavEnv:
    """Builds the scene of `spec` with the fields that `config` (of scene `trained_on`)
    changed from that scene's defaults, where the new scene has them, but for `mjcf`: how
    a policy trained on one scene is tested on another with the same observation."""
    name, own = parse_spec(spec)
    base = default_config(trained_on)
    fields = {f.name for f in dataclasses.fields(default_config(name))} - {"mjcf"}
    changed = {f.name: getattr(config, f.name) for f in dataclasses.fields(config)
               if f.name in fields and getattr(config, f.name) != getattr(base, f.name)}
    return make(name, **{**changed, **own})


def register(name: str, env_class: type[NavEnv], config_fn: Callable[[], NavConfig]) -> None:
    """Adds (or replaces) a scene: its environment class and the function of its default config."""
    if not (isinstance(env_class, type) and issubclass(env_class, NavEnv)):
        raise TypeError(f"register({name!r}, ...) takes a NavEnv subclass, got {env_class!r}")
    _REGISTRY[name] = (env_class, config_fn)
    brax_envs.register_environment(name, lambda _n=name, **kw: make(_n, **kw))


def unregister(name: str) -> None:
    """Removes a scene `register` added."""
    _REGISTRY.pop(name, None)


def _lookup(name: str):
    if name not in _REGISTRY:
        raise ConfigError(f"unknown environment {name!r}; choose one of: {', '.join(names())}")
    return _REGISTRY[name]


for _name in _REGISTRY:
    brax_envs.register_environment(_name, lambda _n=_name, **kw: make(_n, **kw))

__all__ = ["COLLISION", "GOAL", "RUNNING", "TIMEOUT", "NavConfig", "NavEnv", "build", "default_config", "make", "make_from_spec", "names",
           "parse_spec", "register", "unregister"]
