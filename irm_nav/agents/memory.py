"""What an off-policy agent remembers between steps while it acts: nothing (`NoMemory`), the
last k observations (`History`, `agent.history=k`), or a recurrent core's hidden state
(`irm_nav.agents.recurrent.RecurrentMemory`, `agent.recurrent=gru`). Each is a carry per
environment with the same six functions, so that the agent's acting, its stored
transitions and its evaluation policy are written once:

    init(n)                                  the carry of n environments at their episodes' start
    observe(learner_state, carry, obs)       -> (carry, the actor's input at this step)
    next_input(carry, next_obs)              the learner's input at the observation a step reached
    record(carry)                            what a stored step keeps of the carry it started from
    after_step(carry, action, done)          the carry for the next step (reset where `done`)
    policy(learner, learner_state)           the deterministic policy: obs -> action, or a MemoryPolicy

History. The input is the concatenation of the last k observations, oldest first. At an
episode's first step the k slots all hold its first observation, so that nothing of the
episode before shows (`fresh` marks the environments whose next observation starts one).
The learner sees inputs of k x the observation's size; its replay stores them.
"""

from __future__ import annotations

from typing import NamedTuple

from jax import numpy as jp

from irm_nav.evaluation.protocol import MemoryPolicy


class NoMemory:
    """The memoryless agent: the actor reads the observation."""

    def init(self, n: int):
        return None

    def observe(self, learner_state, carry, obs):
        return carry, obs

    def next_input(self, carry, next_obs):
        return next_obs

    def record(self, before) -> dict:
        return {}

    def after_step(self, carry, action, done):
        return carry

    def policy(self, learner, learner_state):
        return learner.policy(learner_state)


class Stack(NamedTuple):
    frames: jp.ndarray  # (N, k, obs_size), oldest first
    fresh: jp.ndarray  # (N,) bool: the next observation starts an episode


def push(frames: jp.ndarray, obs: jp.ndarray) -> jp.ndarray:
    """The frames (N, k, d) with the oldest dropped and `obs` (N, d) appended."""
    return jp.concatenate([frames[:, 1:], obs[:, None]], axis=1)


class History:
    """The last `k` observations as the actor's input (`agent.history=k`)."""

    def __init__(self, k: int, obs_size: int):
        self.k, self.obs_size = k, obs_size

    def init(self, n: int) -> Stack:
        return Stack(jp.zeros((n, self.k, self.obs_size)), jp.ones(n, bool))

    def observe(self, learner_state, carry: Stack, obs) -> tuple[Stack, jp.ndarray]:
        tiled = jp.broadcast_to(obs[:, None], carry.frames.shape)
        frames = jp.where(carry.fresh[:, None, None], tiled, push(carry.frames, obs))
        return Stack(frames, jp.zeros_like(carry.fresh)), self.flat(frames)

    def next_input(self, carry: Stack, next_obs) -> jp.ndarray:
        return self.flat(push(carry.frames, next_obs))

    def record(self, before) -> dict:
        return {}

    def after_step(self, carry: Stack, action, done) -> Stack:
        return carry._replace(fresh=done > 0)

    def flat(self, frames: jp.ndarray) -> jp.ndarray:
        return frames.reshape(frames.shape[0], self.k * self.obs_size)

    def newest(self, x: jp.ndarray) -> jp.ndarray:
        """The newest observation of inputs (..., k * obs_size)."""
        return x[..., -self.obs_size :]

    def policy(self, learner, learner_state) -> MemoryPolicy:
        act = learner.policy(learner_state)

        def apply(obs, carry):
            carry, x = self.observe(None, carry, obs)
            return act(x), carry

        return MemoryPolicy(self.init, apply)
