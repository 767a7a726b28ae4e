"""The training configuration, in groups, and its presets.

`TrainConfig` holds what every agent shares (algorithm, scene, budget, networks) and one
group per part: `learner` (the off-policy agents: ddpg, td3, icm_td3, irm_td3), `intrinsic`
(the bonus of icm_td3 and irm_td3), `a3c`, `eval` (the held-out test), and `env`, the scene's
own typed config (`irm_nav.envs.NavConfig` or a scene's subclass of it). On a command line a
group's field is `group.field=value` (`learner.batch_size=256`, `env.reward_mode=sparse`).

Fields marked `traced` in a group's `TRACED` are carried into the programs as traced scalars
(`hyper()`), so that `jax.vmap` can train several values in one program (the sweep does);
every other field fixes shapes or code paths.

Presets (`PRESETS`): `gpu` (the defaults: thousands of environments, large batches), `cpu`
(under 10 minutes on a 2-core CPU), `paper` (the Gazebo TD3 code's one environment, batch 40,
one update per step) and `test` (tiny, for the tests).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Literal

import jax
from jax import numpy as jp

from irm_nav import envs
from irm_nav.agents.common import A3CHyper, Hyper, IntrinsicHyper, LearnerHyper
from irm_nav.typed_config import ConfigError, from_dict, replace_checked, require, require_range, to_dict

Algo = Literal["irm_td3", "icm_td3", "td3", "ddpg", "a3c"]


@dataclasses.dataclass(frozen=True)
class LearnerConfig:
    """The off-policy agents (ddpg, td3, icm_td3, irm_td3): replay, TD3's update, exploration."""

    batch_size: int = 4096  # transitions per gradient update
    updates_per_step: int = 2  # gradient updates per vectorised step (of num_envs transitions)
    buffer_size: int = 2_000_000  # replay capacity (transitions)
    learning_starts: int = 200_000  # env steps of uniform random actions before updates start
    actor_lr: float = 3e-4
    critic_lr: float = 3e-4
    n_step: int = 3  # TD targets over n steps (the paper's TD3 is one-step: the paper preset uses 1)
    tau: float = 0.005  # Polyak rate of the target networks
    policy_noise: float = 0.2  # target policy smoothing (TD3)
    noise_clip: float = 0.5
    policy_delay: int | None = None  # critic updates per actor / target update; None: the algorithm's own (TD3 family 2, DDPG 1)
    expl_noise_start: float = 1.0  # Gaussian exploration noise std, decaying linearly ...
    expl_noise_end: float = 0.1
    expl_noise_decay_steps: int = 20_000_000  # ... over this many env steps
    expl_noise_per_env: tuple[float, ...] = ()  # (low, high): each environment's own std, drawn per episode, instead of the decay
    critic_layernorm: bool = False  # LayerNorm in the critic's hidden layers
    critic_atoms: int = 0  # > 0: a distributional (C51) critic with this many atoms on [critic_v_min, critic_v_max]
    critic_v_min: float = -150.0
    critic_v_max: float = 150.0

    TRACED = ("actor_lr", "critic_lr", "tau", "policy_noise", "noise_clip", "expl_noise_start", "expl_noise_end")

    def hyper(self) -> LearnerHyper:
        return LearnerHyper(*map(jp.float32, (self.actor_lr, self.critic_lr, self.tau, self.policy_noise, self.noise_clip,
                                               self.expl_noise_start, self.expl_noise_end)))

    def check(self) -> None:
        for name in ("batch_size", "updates_per_step", "buffer_size", "n_step"):
            require(getattr(self, name) >= 1, f"{name} must be >= 1, got {getattr(self, name)}")
        require(self.batch_size <= self.buffer_size, f"batch_size ({self.batch_size}) must not exceed buffer_size ({self.buffer_size})")
        require(self.learning_starts >= 0, f"learning_starts must be >= 0, got {self.learning_starts}")
        require(self.policy_delay is None or self.policy_delay >= 1, f"policy_delay must be >= 1 (or None: the algorithm's own), got {self.policy_delay}")
        for name in ("actor_lr", "critic_lr"):
            require(0 < getattr(self, name) < math.inf, f"{name} must be > 0, got {getattr(self, name)}")
        require(0 < self.tau <= 1, f"tau must be in (0, 1], got {self.tau}")
        require_range("expl_noise_per_env", self.expl_noise_per_env, 0.0, optional=True)
        require(self.critic_atoms == 0 or self.critic_atoms >= 2, f"critic_atoms must be 0 (a scalar critic) or >= 2, got {self.critic_atoms}")
        require(self.critic_v_min < self.critic_v_max, f"critic_v_min ({self.critic_v_min}) must be < critic_v_max ({self.critic_v_max})")


@dataclasses.dataclass(frozen=True)
class IntrinsicConfig:
    """The intrinsic bonus of icm_td3 and irm_td3 (irm_nav/agents/intrinsic.py): the critic
    learns r_ext + w(t) * bonus, the bonus in units of the external return's running std."""

    weight: float = 0.1  # w: the bonus's scale as a fraction of the external return's
    scale: Literal["extrinsic", "none"] = "extrinsic"  # none: the bonus is the normalised r_int itself (~1 % of +-100)
    schedule: Literal["constant", "linear"] = "constant"  # linear: w decays to 0 over decay_steps
    decay_steps: int = 0  # env steps (all environments together) of the linear decay
    episodic: bool = True  # False: intrinsic returns run on across episodes (needs value=separate)
    value: Literal["shared", "separate"] = "shared"  # separate: a second critic output learns the bonus
    reward: Literal["stored", "recomputed"] = "stored"  # recomputed: from the current modules at each replay
    inputs: Literal["no_command", "full"] = "no_command"  # no_command: ICM / REM skip the previous-command slots
    lr: float = 3e-4
    icm_beta: float = 0.2  # ICM loss: (1 - beta) * inverse + beta * forward
    icm_eta: float = 0.01  # ICM reward scale (before normalisation)
    gamma: float = 0.99  # discount of the returns whose running stds scale the bonus; of the intrinsic head
    hidden: tuple[int, ...] = (256, 256)  # ICM and REM networks
    features: int = 64  # ICM's encoding and REM's output

    TRACED = ("weight", "lr", "icm_beta", "icm_eta", "gamma")

    def hyper(self) -> IntrinsicHyper:
        return IntrinsicHyper(*map(jp.float32, (self.weight, self.lr, self.icm_beta, self.icm_eta, self.gamma)))

    def check(self) -> None:
        require(self.weight >= 0, f"weight must be >= 0, got {self.weight}")
        require(0 < self.lr < math.inf, f"lr must be > 0, got {self.lr}")
        require(0 <= self.icm_beta <= 1, f"icm_beta must be in [0, 1], got {self.icm_beta}")
        require(len(self.hidden) >= 1 and min(self.hidden) >= 1, f"hidden must list positive layer sizes, got {self.hidden}")
        require(self.schedule == "constant" or self.decay_steps >= 1, f"schedule=linear needs decay_steps >= 1, got {self.decay_steps}")
        require(self.episodic or self.value == "separate", "episodic=false needs value=separate: a non-episodic bonus needs its own value head")


@dataclasses.dataclass(frozen=True)
class A3CConfig:
    """A3C (synchronous: A2C) with n-step returns."""

    n_steps: int = 5  # steps of every environment per rollout
    lr: float = 3e-4
    entropy_coef: float = 0.01
    value_coef: float = 0.5
    normalize: bool = True  # rewards scaled by the running std of the discounted return, advantages standardised per batch
    minibatches: int = 1  # gradient steps per rollout, each on one of this many slices of it (whole environments)

    TRACED = ("lr", "entropy_coef", "value_coef")

    def hyper(self) -> A3CHyper:
        return A3CHyper(*map(jp.float32, (self.lr, self.entropy_coef, self.value_coef)))

    def check(self) -> None:
        require(self.n_steps >= 1, f"n_steps must be >= 1, got {self.n_steps}")
        require(self.minibatches >= 1, f"minibatches must be >= 1, got {self.minibatches}")
        require(0 < self.lr < math.inf, f"lr must be > 0, got {self.lr}")


@dataclasses.dataclass(frozen=True)
class EvalConfig:
    """The held-out test: start/goal pairs of a seed training never draws from."""

    episodes: int = 1000  # held-out start/goal pairs for evaluation
    seed: int = 2_000_003  # held-out pairs come from this seed, never used in training
    every_calls: int = 25  # evaluate every this many calls (log lines); 0: only at the end
    target_success: float = 0.0  # stop once held-out success reaches this (0: train the full budget)
    detour_ratio: float = 1.3  # a test pair needs a detour if its shortest path >= this x the straight line
    pairs: Literal["all", "detour"] = "all"  # detour: test on detour pairs only

    def check(self) -> None:
        require(self.episodes >= 1, f"episodes must be >= 1, got {self.episodes}")
        require(self.every_calls >= 0, f"every_calls must be >= 0, got {self.every_calls}")
        require(0 <= self.target_success <= 1, f"target_success must be in [0, 1], got {self.target_success}")
        require(self.detour_ratio >= 1, f"detour_ratio must be >= 1, got {self.detour_ratio}")


def _training_env(name: str = "static_maze") -> envs.NavConfig:
    """A scene's config as training uses it: networks get the normalised observation."""
    return dataclasses.replace(envs.default_config(name), normalize_obs=True)


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """Training configuration. Defaults are the `gpu` preset: thousands of environments,
    large batches. `paper` restores the Gazebo TD3 code's one environment and batch 40."""

    algo: Algo = "irm_td3"
    env_name: str = "static_maze"  # the registered scene (irm_nav.envs.names()); CLI: ENV=
    seed: int = 0
    total_env_steps: int = 100_000_000  # all environments together
    num_envs: int = 4096
    hidden: tuple[int, ...] = (800, 600)  # the agent's networks (actor and critics; A3C's policy and value)
    discount: float = 0.99
    iterations_per_call: int = 50  # iterations per jitted call (= one log line)
    checkpoint_every_s: float = 120.0
    devices: int = 1  # data-parallel training over this many devices (irm_nav.training.distributed); 1: one device
    learner: LearnerConfig = LearnerConfig()  # the off-policy agents
    intrinsic: IntrinsicConfig = IntrinsicConfig()  # the bonus of icm_td3 and irm_td3
    a3c: A3CConfig = A3CConfig()
    eval: EvalConfig = EvalConfig()  # the held-out test
    env: envs.NavConfig = dataclasses.field(default_factory=_training_env)  # the scene's own fields

    TRACED = ("discount",)

    def hyper(self) -> Hyper:
        """The traced scalars of every group."""
        return Hyper(jp.float32(self.discount), self.learner.hyper(), self.intrinsic.hyper(), self.a3c.hyper())

    def check(self) -> None:
        for name in ("total_env_steps", "num_envs", "iterations_per_call", "devices"):
            require(getattr(self, name) >= 1, f"{name} must be >= 1, got {getattr(self, name)}")
        require(self.env_name in envs.names(), f"unknown environment {self.env_name!r}; choose one of: {', '.join(envs.names())}")
        require(type(self.env) is type(envs.default_config(self.env_name)),
                f"env holds a {type(self.env).__name__}, but {self.env_name} takes a {type(envs.default_config(self.env_name)).__name__}")
        require(len(self.hidden) >= 1 and min(self.hidden) >= 1, f"hidden must list positive layer sizes, got {self.hidden}")
        require(0 < self.discount <= 1, f"discount must be in (0, 1], got {self.discount}")
        require(self.num_envs <= self.learner.buffer_size, f"num_envs ({self.num_envs}) must not exceed learner.buffer_size ({self.learner.buffer_size}): one step must fit")
        for name, value in (("num_envs", self.num_envs), ("learner.batch_size", self.learner.batch_size), ("learner.buffer_size", self.learner.buffer_size)):
            require(value % self.devices == 0, f"{name} ({value}) must be a multiple of devices ({self.devices}): each device takes an equal share")
        intrinsic = self.algo in ("icm_td3", "irm_td3")
        require(
            self.intrinsic.reward == "stored" or self.intrinsic.value == "separate" or self.learner.n_step == 1 or not intrinsic,
            f"intrinsic.reward=recomputed needs learner.n_step=1 or intrinsic.value=separate (an n-step sum holds stored bonuses), got n_step={self.learner.n_step}",
        )
        require(not (self.learner.critic_atoms and self.intrinsic.value == "separate" and intrinsic),
                "learner.critic_atoms > 0 (a distributional critic) and intrinsic.value=separate do not combine; choose one")
        require(
            self.algo != "a3c" or (self.num_envs // self.devices) % self.a3c.minibatches == 0,
            f"a3c.minibatches ({self.a3c.minibatches}) must divide each device's environments ({self.num_envs // self.devices}): a slice is whole environments",
        )


def traced_fields() -> set[str]:
    """Dotted names of the fields carried as traced scalars (a sweep vmaps lists of these)."""
    groups = {"learner": LearnerConfig, "intrinsic": IntrinsicConfig, "a3c": A3CConfig}
    return {*TrainConfig.TRACED, *(f"{group}.{name}" for group, cls in groups.items() for name in cls.TRACED)}


PRESETS: dict[str, dict] = {
    # thousands of environments on one GPU (the defaults above)
    "gpu": {},
    # under 10 minutes on a 2-core CPU, compiling included: few environments, small networks,
    # many cheap updates (one per 4 env steps); docs/TRAINING.md has the measurements
    "cpu": {
        "total_env_steps": 480_000, "num_envs": 16, "hidden": (64, 64), "iterations_per_call": 500,
        "learner": dict(batch_size=128, updates_per_step=4, buffer_size=200_000, learning_starts=10_000, actor_lr=1e-3, critic_lr=1e-3,
                        expl_noise_decay_steps=300_000),
        "intrinsic": dict(lr=1e-3, hidden=(64, 64)),
        "eval": dict(episodes=200, every_calls=20),
    },
    # the Gazebo TD3 code's setting: one environment, batch 40, one update per environment step
    "paper": {
        "total_env_steps": 1_000_000, "num_envs": 1, "hidden": (800, 600), "iterations_per_call": 1000,
        "learner": dict(batch_size=40, updates_per_step=1, buffer_size=1_000_000, learning_starts=10_000, actor_lr=1e-3, critic_lr=1e-3,
                        n_step=1, expl_noise_decay_steps=500_000),
        "intrinsic": dict(lr=1e-3),
        "eval": dict(every_calls=50),
    },
    # tiny networks and budgets for tests
    "test": {
        "total_env_steps": 6_400, "num_envs": 16, "hidden": (32, 32), "iterations_per_call": 50, "checkpoint_every_s": 0.0,
        "learner": dict(batch_size=64, updates_per_step=1, buffer_size=10_000, learning_starts=320, actor_lr=1e-3, critic_lr=1e-3,
                        expl_noise_decay_steps=3_000),
        "intrinsic": dict(lr=1e-3, hidden=(32, 32), features=8),
        "eval": dict(episodes=32, every_calls=0),
    },
}


def default_preset() -> str:
    return "gpu" if jax.default_backend() == "gpu" else "cpu"


def make_config(preset: str | None = None, **overrides) -> TrainConfig:
    """A checked config: the preset's values, then `overrides` (fields by name or dotted
    path, groups as dicts; strings are parsed). The env group starts from the chosen
    scene's own config (`env_name`), so its overrides apply to that scene's fields."""
    preset = preset or default_preset()
    if preset not in PRESETS:
        raise ConfigError(f"unknown preset {preset!r}; choose one of: {', '.join(PRESETS)}")
    merged = _merge(PRESETS[preset], overrides)
    name = merged.pop("env_name", "static_maze")
    base = TrainConfig(env_name=name, env=_training_env(name)) if name in envs.names() else TrainConfig(env_name=name)
    return replace_checked(base, **merged)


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


def config_from_json(data: dict) -> TrainConfig:
    """The config a run saved (config.json): its scene first, then every group."""
    if isinstance(data.get("env"), str):
        raise ConfigError("this config.json has the flat fields of an older irm_nav (env is a name); it predates the grouped config")
    name = data.get("env_name", "static_maze")
    base = TrainConfig(env_name=name, env=envs.default_config(name))
    return from_dict(base, data)


def run_name(config: TrainConfig) -> str:
    return f"{config.env_name}-{config.algo}-s{config.seed}"
