"""What an algorithm is to the rest of the package: the `Agent` interface, its config group's
base (`AgentConfig`), and its registry entry (`Algorithm`).

An algorithm is one file that defines a config group (a `@group` subclass of `AgentConfig`:
the `agent.` fields on the command line), an agent class with the `Agent` methods, and one
`Algorithm` naming both; `irm_nav/agents/__init__.py` maps its name to that entry (one
line), and everything else (`make train`, `--help`, the sweep and its Table 1, the
evaluation and benchmark tools) reads the registry. docs/EXTENDING.md walks through it.
"""

from __future__ import annotations

import dataclasses
from types import MappingProxyType
from typing import Any, Callable, ClassVar, Mapping, Protocol

import jax

from irm_nav.typed_config import group


class Agent(Protocol):
    """One device's training functions of an algorithm, pure and jittable."""

    env_steps_per_iteration: int  # env steps (all devices' environments together) of one `iteration`

    def init(self, key: jax.Array, hyper) -> Any:
        """The training state (a pytree) from a key and the traced hyperparameters
        (`TrainConfig.Hyper`, whose `agent` part is this algorithm's config's `Hyper`)."""

    def iteration(self, state) -> tuple[Any, dict]:
        """One vectorised step of the environments and its gradient updates; metrics named
        `count/*` and `sum/*` are summed over a logging call, `update/*` averaged over the
        iterations that updated, the rest averaged (irm_nav.training.metrics)."""

    def policy(self, state) -> Callable[[jax.Array], jax.Array]:
        """The deterministic policy for evaluation: observation(s) -> action(s) in [-1, 1]."""

    def params(self, state) -> dict:
        """The trained parameters by module name (for the divergence check)."""

    def updates(self, state) -> jax.Array:
        """Gradient steps so far."""

    def per_device(self, state) -> Any:
        """The state's structure with True at the leaves each device holds its own of in
        data-parallel training (its environments, replay shard); False elsewhere."""


@group
class AgentConfig:
    """Base of every algorithm's config group. `PRESETS` holds the group's values per preset
    (`gpu`, `cpu`, `paper`, `test`); a preset it does not name leaves the defaults."""

    PRESETS: ClassVar[dict[str, dict]] = {}

    def env_steps_per_iteration(self, num_envs: int) -> int:
        """Env steps of one iteration over `num_envs` environments (one step each)."""
        return num_envs

    def check(self) -> None:
        """Raises ConfigError for values out of range (one line naming the field)."""


@dataclasses.dataclass(frozen=True)
class Algorithm:
    """A registry entry: what `ALGO=<name>` builds."""

    agent: Callable[..., Agent]  # (config: TrainConfig, env, axis_name: str | None) -> Agent
    config: type  # the class of its `agent.` group (a @group subclass of AgentConfig)
    summary: str  # one line, for --help and the docs
    defaults: Mapping[str, Any] = dataclasses.field(default_factory=lambda: MappingProxyType({}))  # dotted fields this name starts from ({"agent.heads": 1})
    intrinsic: bool = False  # it takes the intrinsic bonus (`intrinsic.modules`)
