"""A3C in its synchronous form (A2C): an advantage actor-critic with n-step returns over
the vmapped environments. A3C's asynchronous threads were a way to get many environments
on CPUs; with N environments stepped together the update is the same, without staleness.

One iteration: `agent.n_steps` steps of all N environments with the Gaussian policy
(tanh-squashed), n-step returns bootstrapped from V (also at timeouts), and
`agent.minibatches` Adam steps on policy-gradient + value + entropy losses, each on the
rollout of one slice of the environments (1: one step on the whole rollout, A2C).

`agent.normalize` (the default) puts the +-100 terminal rewards on a unit scale, as PPO
implementations do: rewards are divided by the running std of each environment's
discounted return (restarted at episode ends), so returns and values stay near unit size
under the 0.5 gradient-norm clip, and advantages are standardised over each batch.

Data-parallel (a mesh axis name): each of `config.devices` devices rolls out
num_envs / devices environments and the gradients are averaged over the devices, which
is the gradient of the loss over all environments (equal shares); parameters stay equal.
"""

from __future__ import annotations

import math
from typing import Any

import jax
import optax
from flax import struct
from jax import numpy as jp

from irm_nav.agents import collectives, losses, privileged
from irm_nav.agents.api import AgentConfig, Algorithm
from irm_nav.agents.common import RunningMeanStd, adam, episode_metrics, filled
from irm_nav.agents.networks import GaussianPolicy, Value
from irm_nav.envs.wrappers import AutoReset
from irm_nav.typed_config import Traced, group, require


@group
class A3CConfig(AgentConfig):
    """A3C (synchronous: A2C) with n-step returns (`agent.` on the command line)."""

    n_steps: int = 5  # steps of every environment per rollout
    lr: Traced = 3e-4
    entropy_coef: Traced = 0.01
    value_coef: Traced = 0.5
    normalize: bool = True  # rewards scaled by the running std of the discounted return, advantages standardised per batch
    minibatches: int = 1  # gradient steps per rollout, each on one of this many slices of it (whole environments)
    max_grad_norm: float = 0.5  # the global gradient norm is clipped to this

    # cpu: the best of a learning rate x entropy coefficient grid (3 x 3, 3 seeds each) on the
    # validation pairs, minibatches of 4 whole environments (docs/RESULTS.md)
    PRESETS = {"cpu": {"minibatches": 4, "lr": 3e-4, "entropy_coef": 0.03}}

    def env_steps_per_iteration(self, num_envs: int) -> int:
        return self.n_steps * num_envs

    def check(self) -> None:
        require(self.n_steps >= 1, f"n_steps must be >= 1, got {self.n_steps}")
        require(self.minibatches >= 1, f"minibatches must be >= 1, got {self.minibatches}")
        require(0 < self.lr < math.inf, f"lr must be > 0, got {self.lr}")
        require(self.max_grad_norm > 0, f"max_grad_norm must be > 0, got {self.max_grad_norm}")


@struct.dataclass
class A3CState:
    env_state: object
    params: dict  # {"policy": ..., "value": ...}
    opt: optax.OptState
    hyper: Any  # TrainConfig.Hyper
    rng: jax.Array
    env_steps: jp.ndarray
    episode_return: jp.ndarray
    episode_intrinsic: jp.ndarray  # stays zero: A3C uses external reward only
    return_rms: RunningMeanStd  # of the discounted return: the reward scale (agent.normalize)
    discounted_return: jp.ndarray  # (N,) of the running episodes
    updates: jp.ndarray  # int32: gradient steps so far


class A3CAgent:
    def __init__(self, config, env, axis_name: str | None = None):
        self.config, self.axis_name = config, axis_name
        self.ac = config.agent
        self.env = AutoReset(privileged.training_env(env, config), config.pair_draws)
        self.num_envs = config.num_envs // (config.devices if axis_name else 1)  # this device's
        self.env_steps_per_iteration = self.ac.env_steps_per_iteration(config.num_envs)  # all devices' environments, n steps each
        self.policy_net = GaussianPolicy(tuple(config.hidden), env.action_size)
        self.value_net = Value(tuple(config.hidden))
        self.obs_size = env.observation_size

    def _optimizer(self, lr):
        return optax.chain(optax.clip_by_global_norm(self.ac.max_grad_norm), adam(lr))

    def init(self, key: jax.Array, hyper) -> A3CState:
        k_env, k_policy, k_value, k_next = jax.random.split(key, 4)
        obs = jp.zeros((1, self.obs_size))
        params = {"policy": self.policy_net.init(k_policy, obs), "value": self.value_net.init(k_value, obs)}
        zeros = jp.zeros(self.num_envs)
        return A3CState(
            env_state=jax.vmap(self.env.reset)(jax.random.split(collectives.own_key(k_env, self.axis_name), self.num_envs)),
            params=params,
            opt=self._optimizer(hyper.agent.lr).init(params),
            hyper=hyper,
            rng=k_next,
            env_steps=jp.zeros((), jp.int32),
            episode_return=zeros,
            episode_intrinsic=zeros,
            return_rms=RunningMeanStd.create(),
            discounted_return=zeros,
            updates=jp.zeros((), jp.int32),
        )

    def per_device(self, state: A3CState) -> A3CState:
        """True where each device holds its own leaves in data-parallel training: its
        environments and their episodes."""
        return filled(state, False).replace(
            env_state=filled(state.env_state, True), episode_return=True, episode_intrinsic=True, discounted_return=True
        )

    def params(self, state: A3CState) -> dict:
        """The trained parameters by module, for the divergence check."""
        return {"A3C": state.params}

    def updates(self, state: A3CState) -> jp.ndarray:
        """Gradient steps so far."""
        return state.updates

    def policy(self, state: A3CState):
        """The deterministic policy tanh(mean), for evaluation: obs -> action."""
        params = state.params["policy"]
        return lambda obs: jp.tanh(self.policy_net.apply(params, obs)[0])

    def iteration(self, state: A3CState) -> tuple[A3CState, dict]:
        h = state.hyper
        rng, k_rollout = jax.random.split(state.rng)
        k_rollout = collectives.own_key(k_rollout, self.axis_name)

        def env_step(carry, key):
            env_state, episode_return, episode_intrinsic = carry
            mean, log_std = self.policy_net.apply(state.params["policy"], env_state.obs)
            u = mean + jp.exp(log_std) * jax.random.normal(key, mean.shape)
            next_state = jax.vmap(self.env.step)(env_state, jp.tanh(u))
            zeros = jp.zeros(self.num_envs)
            episode_return, episode_intrinsic, metrics = episode_metrics(next_state, next_state.reward, zeros, episode_return, episode_intrinsic)
            truncation = next_state.info["truncation"]
            record = (env_state.obs, u, next_state.reward, next_state.done * (1.0 - truncation), truncation, next_state.info["last_obs"])
            return (next_state, episode_return, episode_intrinsic), (record, metrics)

        keys = jax.random.split(k_rollout, self.ac.n_steps)
        (env_state, episode_return, episode_intrinsic), (rollout, step_metrics) = jax.lax.scan(
            env_step, (state.env_state, state.episode_return, state.episode_intrinsic), keys
        )
        obs, u, reward, terminal, truncation, last_obs = rollout
        return_rms, discounted_return = state.return_rms, state.discounted_return
        if self.ac.normalize:
            reward, return_rms, discounted_return = scale_rewards(
                reward, jp.maximum(terminal, truncation), return_rms, discounted_return, h.discount, self.axis_name
            )
        value = lambda o: self.value_net.apply(state.params["value"], o)
        returns = losses.n_step_returns(reward, terminal, truncation, value(last_obs), value(env_state.obs), h.discount)
        k = self.ac.minibatches
        # (T, N, ...) -> (k, T * N / k, ...): slice k holds all T steps of its N / k environments
        slices = lambda x: jp.swapaxes(x, 0, 1).reshape(k, -1, *x.shape[2:])

        def gradient_step(carry, batch):
            params, opt = carry
            (loss, parts), grads = jax.value_and_grad(losses.a2c_loss, has_aux=True)(
                params, self.policy_net.apply, self.value_net.apply, *batch, h.agent.value_coef, h.agent.entropy_coef, self.ac.normalize, self.axis_name
            )
            updates, opt = self._optimizer(h.agent.lr).update(collectives.mean(grads, self.axis_name), opt, params)
            return (optax.apply_updates(params, updates), opt), {**parts, "loss/a3c": loss}

        (params, opt), parts = jax.lax.scan(gradient_step, (state.params, state.opt), (slices(obs), slices(u), slices(returns)))
        metrics = collectives.total({name: jp.sum(v) for name, v in step_metrics.items()}, self.axis_name)
        metrics.update(collectives.mean({f"update/{name}": jp.mean(v) for name, v in parts.items()}, self.axis_name))
        metrics.update({"count/updates": jp.asarray(k, jp.float32), "count/update_iterations": jp.ones(())})
        new_state = state.replace(
            env_state=env_state,
            params=params,
            opt=opt,
            rng=rng,
            env_steps=state.env_steps + self.env_steps_per_iteration,
            episode_return=episode_return,
            episode_intrinsic=episode_intrinsic,
            return_rms=return_rms,
            discounted_return=discounted_return,
            updates=state.updates + k,
        )
        return new_state, metrics


def scale_rewards(reward, done, rms: RunningMeanStd, discounted_return, gamma, axis_name: str | None = None):
    """Rewards (T, N) divided by the running std of each environment's discounted return
    R_t = gamma * R_{t-1} + r_t (restarted after an episode's last step), with the statistics
    updated by this rollout's R first. Returns (scaled rewards, statistics, R after the rollout)."""

    def accumulate(ret, x):
        r, d = x
        ret = ret * gamma + r
        return ret * (1.0 - d), ret

    discounted_return, seen = jax.lax.scan(accumulate, discounted_return, (reward, done))
    rms = rms.update(seen, axis_name)
    return reward / jp.sqrt(rms.var + 1e-8), rms, discounted_return


A3C = Algorithm(A3CAgent, A3CConfig, "A3C in its synchronous form (A2C) over the vmapped environments, n-step returns")
