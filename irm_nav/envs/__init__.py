"""Environment registry: `make(name, **overrides)` and `names()`.

Each scene is one module with a `default_config()` and its environment class. Every
environment is also registered with Brax (`brax.envs.get_environment(name, **overrides)`).
"""

from __future__ import annotations

from typing import Callable

from brax import envs as brax_envs

from irm_nav.config import ConfigError, replace_checked
from irm_nav.envs import empty, random_boxes, static_maze
from irm_nav.envs.nav_env import COLLISION, GOAL, RUNNING, TIMEOUT, NavConfig, NavEnv

_REGISTRY: dict[str, tuple[type[NavEnv], Callable[[], NavConfig]]] = {
    "static_maze": (static_maze.StaticMaze, static_maze.default_config),
    "random_boxes": (random_boxes.RandomBoxes, random_boxes.default_config),
    "empty": (empty.Empty, empty.default_config),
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


def _lookup(name: str):
    if name not in _REGISTRY:
        raise ConfigError(f"unknown environment {name!r}; choose one of: {', '.join(names())}")
    return _REGISTRY[name]


for _name in _REGISTRY:
    brax_envs.register_environment(_name, lambda _n=_name, **kw: make(_n, **kw))

__all__ = ["COLLISION", "GOAL", "RUNNING", "TIMEOUT", "NavConfig", "NavEnv", "default_config", "make", "names"]
