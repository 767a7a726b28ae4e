"""An algorithm and a scene defined here, outside the package, each joined with one registry
call, run through every command: `make train` (irm_nav.train), `--help`, the evaluation
tool and the sweep with its Table 1. The oracle: the commands' own outputs name them, and
the toy agent's hand-written update is the one that ran (its update count, its parameter)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import jax
import pytest
from flax import struct
from jax import numpy as jp

from experiments import evaluate, sweep
from irm_nav import agents, envs, train
from irm_nav.agents.api import AgentConfig, Algorithm
from irm_nav.agents.common import episode_metrics, filled
from irm_nav.envs.nav_env import NavConfig, NavEnv
from irm_nav.envs.wrappers import AutoReset
from irm_nav.typed_config import Traced, group

ROOT = Path(__file__).resolve().parents[1]


@group
class ToyConfig(AgentConfig):
    """A steering gain learned by a finite-difference hill climb: w = heading * gain."""

    step: Traced = 0.5  # the gain's change per update
    speed: float = 0.6  # the forward action, in [-1, 1]


@struct.dataclass
class ToyState:
    env_state: object
    gain: jp.ndarray
    hyper: object
    rng: jax.Array
    env_steps: jp.ndarray
    updates: jp.ndarray
    episode_return: jp.ndarray
    episode_intrinsic: jp.ndarray


class ToyAgent:
    """Steers at the goal (the heading slot of the observation) with a gain that climbs
    toward the better of gain +- step on the iteration's mean reward."""

    def __init__(self, config, env, axis_name=None):
        self.config, self.env = config, AutoReset(env, config.pair_draws)
        self.heading = env.config.n_bins + 1
        self.env_steps_per_iteration = config.agent.env_steps_per_iteration(config.num_envs)

    def init(self, key, hyper):
        zeros = jp.zeros(self.config.num_envs)
        env_state = jax.vmap(self.env.reset)(jax.random.split(key, self.config.num_envs))
        return ToyState(env_state, jp.zeros(()), hyper, key, jp.zeros((), jp.int32), jp.zeros((), jp.int32), zeros, zeros)

    def act(self, gain, obs):
        return jp.stack([jp.full(obs.shape[:-1], self.config.agent.speed), jp.clip(gain * obs[..., self.heading], -1, 1)], axis=-1)

    def iteration(self, state):
        half = self.config.num_envs // 2
        gains = jp.where(jp.arange(self.config.num_envs) < half, state.gain + state.hyper.agent.step, state.gain - state.hyper.agent.step)
        env_state = jax.vmap(self.env.step)(state.env_state, jax.vmap(self.act)(gains, state.env_state.obs))
        up, down = jp.mean(env_state.reward[:half]), jp.mean(env_state.reward[half:])
        gain = state.gain + jp.where(up > down, 1.0, -1.0) * state.hyper.agent.step
        zeros = jp.zeros(self.config.num_envs)
        episode_return, episode_intrinsic, metrics = episode_metrics(env_state, env_state.reward, zeros, state.episode_return, state.episode_intrinsic)
        metrics.update({"count/updates": jp.ones(()), "count/update_iterations": jp.ones(()), "update/toy/gain": gain})
        return state.replace(env_state=env_state, gain=gain, env_steps=state.env_steps + self.config.num_envs, updates=state.updates + 1,
                             episode_return=episode_return, episode_intrinsic=episode_intrinsic), metrics

    def policy(self, state):
        return lambda obs: self.act(state.gain, obs)

    def params(self, state):
        return {"gain": state.gain}

    def updates(self, state):
        return state.updates

    def per_device(self, state):
        return filled(state, False).replace(env_state=filled(state.env_state, True), episode_return=True, episode_intrinsic=True)


@dataclasses.dataclass(frozen=True)
class OneWallConfig(NavConfig):
    """The example scene of docs/examples: one wall across the arena."""

    mjcf: str = str(ROOT / "docs" / "examples" / "one_wall.xml")


class OneWall(NavEnv):
    pass


@pytest.fixture(scope="module")
def registered():
    agents.register("toy", Algorithm(ToyAgent, ToyConfig, "steers at the goal with a hill-climbed gain (a test's)"))
    envs.register("one_wall", OneWall, OneWallConfig)
    yield
    agents.unregister("toy")
    envs.unregister("one_wall")


TOY = ["ALGO=toy", "ENV=one_wall", "PRESET=test", "STEPS=1600", "env.max_steps=40", "eval.episodes=8"]


@pytest.mark.slow
def test_a_registered_algorithm_and_scene_run_through_every_command(registered, tmp_path, capsys):
    train.main(["--help"])
    help_text = capsys.readouterr().out
    assert "toy " in help_text and "steers at the goal" in help_text and "agent.step" in help_text and "one_wall" in help_text

    summary = train.main([*TOY, f"OUT={tmp_path}"])
    run_dir = tmp_path / "one_wall-toy-s0"
    assert summary["updates"] == 1600 // 16 and summary["test"]["episodes"] == 8
    assert json.loads((run_dir / "config.json").read_text())["agent"] == {"step": 0.5, "speed": 0.6}

    result = evaluate.main([f"RUN={run_dir}", "EPISODES=8"])
    assert result["config"]["algo"] == "toy" and result["metrics"]["episodes"] == 8

    out = sweep.main(["--quick", f"OUT={tmp_path / 'sweep'}", "NAME=toy", "METHODS=toy,toy:agent.step=0.1", "SCENES=one_wall", "SEEDS=1",
                      "STEPS=800", "EPISODES=8", "TRACE=0", "BOOTSTRAP=100", "env.max_steps=40", "PAIR_WITH=toy"])
    assert out["trained"] == ["one_wall-dense-toy", "one_wall-dense-toy-agent.step=0.1"]
    table = (tmp_path / "sweep" / "toy" / "table1.md").read_text()
    assert "| toy |" in table and "| toy (agent.step=0.1) |" in table
