"""One device's training functions, pure and jittable (`device_trainer`), and the test of
a trainer's policy on held-out pairs.

    init(key, hyper)  -> state                       pure
    interval(state)   -> (state, metrics)            pure: `iterations_per_call` iterations in lax.scan,
                                                     one logging interval
    train(key, hyper) -> (state, metrics per call)   pure: init + every interval in lax.scan, so
                                                     jax.vmap(train) runs several seeds / hyperparameters
                                                     in one program

Built with a mesh axis name, the functions are one device's share of data-parallel
training (irm_nav.training.distributed): their collectives run over that axis.
"""

from __future__ import annotations

import math
from typing import Callable, NamedTuple

import jax

from irm_nav import envs
from irm_nav.evaluation import protocol
from irm_nav.agents import make_agent
from irm_nav.evaluation.protocol import TestSet
from irm_nav.training.config import TrainConfig
from irm_nav.training.metrics import reduce_metrics


class Trainer(NamedTuple):
    config: TrainConfig
    env: envs.NavEnv
    agent: object
    init: Callable
    interval: Callable
    train: Callable
    num_calls: int


def make_env(config: TrainConfig) -> envs.NavEnv:
    return envs.build(config.env_name, config.env)


def env_steps_per_call(config: TrainConfig) -> int:
    """Env steps (all environments together) of one `interval` (the agent config says what
    one iteration steps: an a3c iteration steps every environment n times)."""
    return config.agent.env_steps_per_iteration(config.num_envs) * config.iterations_per_call


def device_trainer(config: TrainConfig, env: envs.NavEnv | None = None, axis_name: str | None = None) -> Trainer:
    """The training functions of `config` on one device, or (with `axis_name`) of one
    device's share of data-parallel training."""
    config.check()
    env = env or make_env(config)
    agent = make_agent(config, env, axis_name)
    num_calls = max(1, math.ceil(config.total_env_steps / env_steps_per_call(config)))

    def init(key, hyper=None):
        return agent.init(key, config.hyper() if hyper is None else hyper)

    def interval(state):
        state, metrics = jax.lax.scan(lambda s, _: agent.iteration(s), state, None, length=config.iterations_per_call)
        return state, reduce_metrics(metrics)

    def train(key, hyper=None):
        return jax.lax.scan(lambda s, _: interval(s), init(key, hyper), None, length=num_calls)

    return Trainer(config, env, agent, init, interval, train, num_calls)


def make_test_set(trainer: Trainer, env: envs.NavEnv | None = None, which: str = "test", grid=None) -> TestSet:
    """The held-out pairs of the config in `env` (default: the trainer's), with shortest
    paths and detour pairs: which="test" (eval.seed, eval.episodes) or "validation"
    (eval.validation_seed, eval.validation_episodes); both follow eval.pairs and eval.detour_ratio.
    `grid`: the env's free-space grid, if built already (one serves every set of an env)."""
    e = trainer.config.eval
    if which not in SETS:
        raise ValueError(f"which={which!r}; choose one of: {', '.join(SETS)}")
    seed, episodes = (e.seed, e.episodes) if which == "test" else (e.validation_seed, e.validation_episodes)
    return protocol.make_test_set(env or trainer.env, seed, episodes, e.pairs, e.detour_ratio, grid)


SETS = ("validation", "test")  # the held-out pair sets, in the order a run reads them


def make_player(trainer: Trainer, trace: int = 0):
    """A jitted (state, keys) -> per-episode arrays: the deterministic policy on the episodes
    reset from `keys`; one compiled program serves every set of the same size."""
    return jax.jit(lambda state, keys: protocol.run_episodes(trainer.env, trainer.agent.policy(state), keys, trace))


def make_evaluate(trainer: Trainer, test_set: TestSet, trace: int = 0):
    """A jitted (state) -> per-episode arrays: the deterministic policy on the set's
    episodes (the same pairs at every evaluation); `trace` also records the path of the
    first episodes (`run_episodes`)."""
    return jax.jit(lambda state: protocol.run_episodes(trainer.env, trainer.agent.policy(state), test_set.keys, trace))


def summarize_test(episodes: dict, test_set: TestSet) -> dict:
    """The test figures, with SPL and the detour pairs' rates."""
    return protocol.summarize(episodes, test_set.shortest, test_set.detour)
