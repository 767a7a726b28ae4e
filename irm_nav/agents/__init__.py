"""Algorithms by name: `ALGORITHMS` (the registry), `get(name)`, `names()`, `register(name,
algorithm)` and `make_agent(config, env, axis_name=None)`, which builds `config.algo`'s agent.

Each entry is an `Algorithm` (irm_nav/agents/api.py): the agent class, the class of its
`agent.` config group, a one-line summary, the fields its name starts from, and whether it
takes the intrinsic bonus. Every command (`make train`, `--help`, the sweep and Table 1,
evaluate, bench) reads this registry, so an algorithm is its file plus one line below
(docs/EXTENDING.md). The off-policy algorithms share one agent (`off_policy.py`) around a
learner: TD3 and DDPG in `td3.py`, SAC in `sac.py`; `a3c.py` is on-policy.
"""

from __future__ import annotations

from irm_nav.agents import a3c, sac, td3
from irm_nav.agents.api import Agent, AgentConfig, Algorithm
from irm_nav.typed_config import ConfigError

ALGORITHMS: dict[str, Algorithm] = {
    "ddpg": td3.DDPG,
    "a3c": a3c.A3C,
    "td3": td3.TD3,
    "icm_td3": td3.ICM_TD3,
    "irm_td3": td3.IRM_TD3,  # the paper's method
    "sac": sac.SAC,
    "td3_teacher": td3.TD3_TEACHER,  # the detour levers' pick
}


def names() -> list[str]:
    """Registered algorithm names, in the paper's Table 1 order, then the later ones."""
    return list(ALGORITHMS)


def get(name: str) -> Algorithm:
    if name not in ALGORITHMS:
        raise ConfigError(f"unknown algorithm {name!r}; choose one of: {', '.join(ALGORITHMS)}")
    return ALGORITHMS[name]


def register(name: str, algorithm: Algorithm) -> None:
    """Adds (or replaces) an algorithm, e.g. one defined outside the package (a test's)."""
    if not isinstance(algorithm, Algorithm):
        raise TypeError(f"register({name!r}, ...) takes an Algorithm, got {type(algorithm).__name__}")
    ALGORITHMS[name] = algorithm


def unregister(name: str) -> None:
    """Removes an algorithm `register` added."""
    ALGORITHMS.pop(name, None)


def make_agent(config, env, axis_name: str | None = None) -> Agent:
    """The agent of `config.algo` (an `irm_nav.training.config.TrainConfig`) in `env`."""
    return get(config.algo).agent(config, env, axis_name)


__all__ = ["ALGORITHMS", "Agent", "AgentConfig", "Algorithm", "get", "make_agent", "names", "register", "unregister"]
