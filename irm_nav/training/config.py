"""The training configuration, in groups, and its presets.

`TrainConfig` holds what every agent shares (algorithm, scene, budget, networks) and one
group per part: `agent` (the chosen algorithm's own config: `TD3Config`, `A3CConfig`, ... from
the registry in irm_nav/agents), `intrinsic` (the bonus of the off-policy agents), `eval`
(the held-out test), and `env`, the scene's own typed config (`irm_nav.envs.NavConfig` or a
scene's subclass of it). On a command line a group's field is `group.field=value`
(`agent.batch_size=256`, `env.reward_mode=sparse`).

Fields annotated `Traced` are carried into the programs as traced scalars (`hyper(config)`,
irm_nav/typed_config.py), so that `jax.vmap` can train several values in one program (the
sweep does); every other field fixes shapes or code paths.

Presets (`PRESETS` here for the shared fields, the agent config's own `PRESETS` for its
group): `gpu` (the defaults: thousands of environments, large batches), `cpu` (under 10
minutes on a 2-core CPU), `paper` (the Gazebo TD3 code's one environment, batch 40, one
update per step) and `test` (tiny, for the tests).
"""

from __future__ import annotations

import dataclasses
from typing import Literal

import jax

from irm_nav import agents, envs
from irm_nav.agents.api import AgentConfig
from irm_nav.agents.curriculum import CurriculumConfig
from irm_nav.agents.intrinsic import IntrinsicConfig
from irm_nav.agents.off_policy import OffPolicyConfig
from irm_nav.agents.privileged import PrivilegedConfig
from irm_nav.agents.td3 import TD3Config
from irm_nav.typed_config import ConfigError, Traced, from_dict, group, hyper, replace_checked, require, to_dict


@dataclasses.dataclass(frozen=True)
class EvalConfig:
    """Held-out start/goal pairs, in two disjoint sets that training never draws from: the
    validation pairs, read during training and by every choice (early stopping, presets,
    weights), and the test pairs, read once, at the end, for the reported figure."""

    episodes: int = 1000  # test pairs: the reported figure, played once after training
    seed: int = 2_000_003  # the test pairs come from this seed
    validation_episodes: int = 1000  # validation pairs: the evaluations during training and every choice
    validation_seed: int = 3_000_017  # the validation pairs come from this seed
    every_calls: int = 25  # evaluate on the validation pairs every this many calls (log lines); 0: only at the end
    target_success: float = 0.0  # stop once validation success reaches this (0: train the full budget)
    test: bool = True  # play the test pairs at the end; false for a run that serves a choice (it then never sees them)
    detour_ratio: float = 1.3  # a pair needs a detour if its shortest path >= this x the straight line
    pairs: Literal["all", "detour"] = "all"  # detour: both sets hold detour pairs only

    def check(self) -> None:
        for name in ("episodes", "validation_episodes"):
            require(getattr(self, name) >= 1, f"{name} must be >= 1, got {getattr(self, name)}")
        require(self.seed != self.validation_seed, f"seed and validation_seed must differ (the sets are disjoint), both are {self.seed}")
        require(self.every_calls >= 0, f"every_calls must be >= 0, got {self.every_calls}")
        require(0 <= self.target_success <= 1, f"target_success must be in [0, 1], got {self.target_success}")
        require(self.detour_ratio >= 1, f"detour_ratio must be >= 1, got {self.detour_ratio}")


def _training_env(name: str = "static_maze") -> envs.NavConfig:
    """A scene's config as training uses it: networks get the normalised observation."""
    return dataclasses.replace(envs.default_config(name), normalize_obs=True)


@group
class TrainConfig:
    """Training configuration. Defaults are the `gpu` preset: thousands of environments,
    large batches. `paper` restores the Gazebo TD3 code's one environment and batch 40."""

    algo: str = "irm_td3"  # the registered algorithm (irm_nav.agents.names()); CLI: ALGO=
    env_name: str = "static_maze"  # the registered scene (irm_nav.envs.names()); CLI: ENV=
    seed: int = 0
    total_env_steps: int = 100_000_000  # all environments together
    num_envs: int = 4096
    hidden: tuple[int, ...] = (800, 600)  # the agent's networks (actor and critics; A3C's policy and value)
    discount: Traced = 0.99
    iterations_per_call: int = 50  # iterations per jitted call (= one log line)
    checkpoint_every_s: float = 120.0
    devices: int = 1  # data-parallel training over this many devices (irm_nav.training.distributed); 1: one device
    pair_draws: Literal["episode", "time"] = "episode"  # episode: the k-th episode of an environment has the same start/goal pair in every run of a seed (irm_nav/envs/wrappers.py)
    agent: AgentConfig = TD3Config()  # the algorithm's own fields (the class its registry entry names)
    intrinsic: IntrinsicConfig = IntrinsicConfig(modules=("icm", "rem"))  # the bonus of the off-policy agents
    eval: EvalConfig = EvalConfig()  # the held-out test
    curriculum: CurriculumConfig = CurriculumConfig()  # training pairs by learnability (off-policy agents; irm_nav/agents/curriculum.py)
    privileged: PrivilegedConfig = PrivilegedConfig()  # the map in training only: geodesic shaping (irm_nav/agents/privileged.py)
    env: envs.NavConfig = dataclasses.field(default_factory=_training_env)  # the scene's own fields

    def check(self) -> None:
        for name in ("total_env_steps", "num_envs", "iterations_per_call", "devices"):
            require(getattr(self, name) >= 1, f"{name} must be >= 1, got {getattr(self, name)}")
        require(self.seed not in (self.eval.seed, self.eval.validation_seed),
                f"seed {self.seed} is the seed of the {'test' if self.seed == self.eval.seed else 'validation'} pairs; training must not draw from it")
        algorithm = agents.get(self.algo)
        require(type(self.agent) is algorithm.config,
                f"agent holds a {type(self.agent).__name__}, but {self.algo} takes a {algorithm.config.__name__}")
        require(self.env_name in envs.names(), f"unknown environment {self.env_name!r}; choose one of: {', '.join(envs.names())}")
        require(type(self.env) is type(envs.default_config(self.env_name)),
                f"env holds a {type(self.env).__name__}, but {self.env_name} takes a {type(envs.default_config(self.env_name)).__name__}")
        require(len(self.hidden) >= 1 and min(self.hidden) >= 1, f"hidden must list positive layer sizes, got {self.hidden}")
        require(0 < self.discount <= 1, f"discount must be in (0, 1], got {self.discount}")
        require(algorithm.intrinsic or not self.intrinsic.modules,
                f"{self.algo} takes no intrinsic bonus; intrinsic.modules must be empty, got {','.join(self.intrinsic.modules)}")
        batch = getattr(self.agent, "batch_size", None)
        buffer = getattr(self.agent, "buffer_size", None)
        if buffer is not None:
            require(self.num_envs <= buffer, f"num_envs ({self.num_envs}) must not exceed agent.buffer_size ({buffer}): one step must fit")
        for name, value in (("num_envs", self.num_envs), ("agent.batch_size", batch), ("agent.buffer_size", buffer)):
            require(value is None or value % self.devices == 0, f"{name} ({value}) must be a multiple of devices ({self.devices}): each device takes an equal share")
        if self.intrinsic.modules:
            require(
                self.intrinsic.reward == "stored" or self.intrinsic.value == "separate" or getattr(self.agent, "n_step", 1) == 1,
                f"intrinsic.reward=recomputed needs agent.n_step=1 or intrinsic.value=separate (an n-step sum holds stored bonuses), got n_step={getattr(self.agent, 'n_step', 1)}",
            )
            require(not (getattr(self.agent, "critic_atoms", 0) and self.intrinsic.value == "separate"),
                    "agent.critic_atoms > 0 (a distributional critic) and intrinsic.value=separate do not combine; choose one")
        if getattr(self.agent, "recurrent", "none") != "none":
            a = self.agent
            rows = a.buffer_size // self.num_envs
            require(a.sequence <= rows, f"agent.sequence ({a.sequence}) must not exceed the steps the buffer keeps per environment, agent.buffer_size // num_envs = {rows}")
            require((a.batch_size // self.devices) % a.trained_steps() == 0,
                    f"agent.batch_size / devices ({a.batch_size // self.devices}) must be a multiple of the steps each sequence trains ({a.trained_steps()})")
            require(not (self.intrinsic.modules and self.intrinsic.value == "separate"),
                    "agent.recurrent and intrinsic.value=separate do not combine (the intrinsic head learns from n-step transitions); use intrinsic.value=shared")
            require(getattr(self.agent, "critic_atoms", 0) == 0, "agent.recurrent and agent.critic_atoms > 0 (a distributional critic) do not combine; choose one")
        if self.curriculum.pool:
            require(isinstance(self.agent, OffPolicyConfig), f"curriculum.pool needs an off-policy algorithm (the pool lives in its replay step); {self.algo} is not one")
            require(self.curriculum.pool >= self.num_envs // self.devices,
                    f"curriculum.pool ({self.curriculum.pool}) must be >= the environments of a device ({self.num_envs // self.devices}): each step may add one pair per environment")
        if self.privileged.teacher:
            require(isinstance(self.agent, TD3Config) and self.agent.recurrent == "none",
                    f"privileged.teacher takes the memoryless TD3 learner ({', '.join(n for n in agents.names() if agents.get(n).config is TD3Config)};"
                    f" agent.history allowed), not {self.algo}"
                    + (" with agent.recurrent" if isinstance(self.agent, TD3Config) else ""))
        minibatches = getattr(self.agent, "minibatches", None)
        require(
            minibatches is None or (self.num_envs // self.devices) % minibatches == 0,
            f"agent.minibatches ({minibatches}) must divide each device's environments ({self.num_envs // self.devices}): a slice is whole environments",
        )

    def hyper(self):
        """The traced scalars of every group (`TrainConfig.Hyper`)."""
        return hyper(self)


PRESETS: dict[str, dict] = {
    # thousands of environments on one GPU (the defaults above)
    "gpu": {},
    # under 10 minutes on a 2-core CPU, compiling included: few environments, small networks,
    # many cheap updates (one per 4 env steps); docs/TRAINING.md has the measurements
    "cpu": {
        "total_env_steps": 480_000, "num_envs": 16, "hidden": (64, 64), "iterations_per_call": 500,
        "intrinsic": dict(lr=1e-3, hidden=(64, 64)),
        "eval": dict(episodes=200, validation_episodes=200, every_calls=20),
    },
    # the Gazebo TD3 code's setting: one environment, batch 40, one update per environment step
    "paper": {
        "total_env_steps": 1_000_000, "num_envs": 1, "hidden": (800, 600), "iterations_per_call": 1000,
        "intrinsic": dict(lr=1e-3),
        "eval": dict(every_calls=50),
    },
    # tiny networks and budgets for tests
    "test": {
        "total_env_steps": 6_400, "num_envs": 16, "hidden": (32, 32), "iterations_per_call": 50, "checkpoint_every_s": 0.0,
        "intrinsic": dict(lr=1e-3, hidden=(32, 32), features=8),
        "eval": dict(episodes=32, validation_episodes=32, every_calls=0),
    },
}


def default_preset() -> str:
    return "gpu" if jax.default_backend() == "gpu" else "cpu"


def make_config(preset: str | None = None, **overrides) -> TrainConfig:
    """A checked config: the algorithm's own starting fields (its registry entry's
    `defaults`), the preset's values (the shared ones and the agent group's), then
    `overrides` (fields by name or dotted path, groups as dicts; strings are parsed). The env
    group starts from the chosen scene's own config (`env_name`), the agent group from the
    chosen algorithm's (`algo`)."""
    preset = preset or default_preset()
    if preset not in PRESETS:
        raise ConfigError(f"unknown preset {preset!r}; choose one of: {', '.join(PRESETS)}")
    algo = overrides.pop("algo", TrainConfig.algo)
    algorithm = agents.get(algo)
    start = _merge(_nested(algorithm.defaults), {"agent": algorithm.config.PRESETS.get(preset, {})})
    merged = _merge(_merge(start, PRESETS[preset]), overrides)
    name = merged.pop("env_name", "static_maze")
    base = TrainConfig(algo=algo, agent=algorithm.config(), intrinsic=IntrinsicConfig(), env_name=name,
                       **({"env": _training_env(name)} if name in envs.names() else {}))
    return replace_checked(base, **merged)


def _nested(dotted: dict) -> dict:
    """{"agent.heads": 1} -> {"agent": {"heads": 1}}."""
    out: dict = {}
    for key, value in dotted.items():
        head, _, rest = key.partition(".")
        out.setdefault(head, {})[rest] = value
    return out


def _merge(preset: dict, overrides: dict) -> dict:
    """The preset's values with the overrides on top, groups merged field by field."""
    out = {k: dict(v) if isinstance(v, dict) else v for k, v in preset.items()}
    for key, value in overrides.items():
        head, dot, rest = key.partition(".")
        if dot:
            out.setdefault(head, {})
            if isinstance(out[head], dict):
                out[head][rest] = value
                continue
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = {**out[key], **value}
        else:
            out[key] = value
    return out


def config_to_json(config: TrainConfig) -> dict:
    return to_dict(config)


# groups of older config.json files, by algorithm: the fields now in `agent`
_OLD_AGENT_GROUPS = ("learner", "a3c")
_OLD_ALGORITHM_FIELDS = {"policy_delay": None}  # None meant "the algorithm's own"; it now has a value per algorithm


def config_from_json(data: dict) -> TrainConfig:
    """The config a run saved (config.json): its algorithm and scene first, then every group.
    Files of the earlier layout (the groups `learner` and `a3c`, `env.scene`) are read into
    `agent` and `env.mjcf`."""
    if isinstance(data.get("env"), str):
        raise ConfigError("this config.json has the flat fields of an older irm_nav (env is a name); it predates the grouped config")
    data = dict(data)
    algo = data.get("algo", TrainConfig.algo)
    algorithm = agents.get(algo)
    if "agent" not in data and any(group in data for group in _OLD_AGENT_GROUPS):
        old = dict(data.get("a3c" if algo == "a3c" else "learner", {}))
        for key, value in _OLD_ALGORITHM_FIELDS.items():
            if old.get(key, value) is value:
                old.pop(key, None)
        data["agent"] = old
    if isinstance(data.get("env"), dict) and "scene" in data["env"]:  # the MJCF file's field, before it was named mjcf
        data["env"] = {("mjcf" if k == "scene" else k): v for k, v in data["env"].items()}
    if "modules" not in data.get("intrinsic", {"modules": ()}):
        data["intrinsic"] = {**data["intrinsic"], "modules": list(algorithm.defaults.get("intrinsic.modules", ()))}
    defaults = make_config("gpu", algo=algo, env_name=data.get("env_name", "static_maze"))
    base = dataclasses.replace(defaults, env=envs.default_config(defaults.env_name))
    return from_dict(base, data)


def describe_algorithms() -> str:
    """For --help: each registered algorithm, its summary, and the `agent.*` fields it has
    beyond the default algorithm's."""
    from irm_nav.typed_config import describe

    shown = TrainConfig().agent
    lines = ["algorithms (ALGO=):"]
    lines += [f"  {name:<10} {algorithm.summary}" for name, algorithm in agents.ALGORITHMS.items()]
    for config_class in dict.fromkeys(a.config for a in agents.ALGORITHMS.values()):
        if config_class is type(shown):
            continue
        users = ", ".join(name for name, a in agents.ALGORITHMS.items() if a.config is config_class)
        lines += ["", f"agent.* fields of {users} ({config_class.__name__}):", describe(config_class(), "agent.")]
    return "\n".join(lines)


def run_name(config: TrainConfig) -> str:
    """<env>-<algo>-s<seed>, with the robot after the algorithm where it is not the P3DX."""
    robot = "" if config.env.robot == "p3dx" else f"-{config.env.robot}"
    return f"{config.env_name}-{config.algo}{robot}-s{config.seed}"
