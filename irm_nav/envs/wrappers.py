"""Training wrappers.

Brax's `AutoResetWrapper` restarts every episode from the state its first reset drew, so
each environment would replay one start/goal pair forever. `AutoReset` below draws a fresh
start and goal (and fresh boxes) for every episode instead.

Where an episode's draw comes from (`draws`):
  episode  the k-th episode of an environment is reset from fold_in(its pairs key, k), the
           pairs key being fixed by the environment's first reset: every run of a seed sees
           the same sequence of start/goal pairs per environment, whatever the method and
           however long its episodes last (common random numbers across arms, so that a
           comparison paired by seed shares more than its first steps)
  time     the key the environment holds at the step the episode starts (its stream
           advances every step), so arms whose episodes end at other times draw other pairs
"""

from __future__ import annotations

from typing import Literal

import jax
from brax.envs.base import State, Wrapper
from jax import numpy as jp

Draws = Literal["episode", "time"]
PAIRS_STREAM = 0x9A125  # folds the pairs key out of an environment's first reset key


class AutoReset(Wrapper):
    """Starts a new, freshly sampled episode in the same step that ends one.

    After `step`, `obs` and `pipeline_state` belong to the new episode where `done` is set,
    while `reward`, `done`, `metrics` and `info` describe the transition that just happened
    (its outcome, step count, path length). `info["last_obs"]` is the observation that
    transition reached, which agents need to bootstrap through timeouts.

    Cost: the reset (sampling, one forward pass, one lidar scan) is computed for every
    environment at every step and selected where done, as vmapped code must.
    """

    def __init__(self, env, draws: Draws = "episode"):
        super().__init__(env)
        if draws not in ("episode", "time"):
            raise ValueError(f"draws={draws!r}; choose one of: episode, time")
        self.draws = draws

    def reset(self, rng: jax.Array) -> State:
        state = self.env.reset(rng)
        state.info["last_obs"] = state.obs
        if self.draws == "episode":
            state.info["pairs_key"] = jax.random.fold_in(rng, PAIRS_STREAM)
            state.info["episode"] = jp.int32(0)
        return state

    def step(self, state: State, action: jax.Array, pair=None) -> State:
        """One step; `pair` (a `nav_env.Pair`, optional) is the pair the next episode takes
        where the episode ends and its `use` is set (the training curriculum's)."""
        state = self.env.step(state, action)
        done = state.done > 0
        extra = {}
        if self.draws == "episode":
            episode = state.info["episode"] + done.astype(jp.int32)
            rng, k_reset = state.info["rng"], jax.random.fold_in(state.info["pairs_key"], episode)
            extra["episode"] = episode
        else:
            rng, k_reset = jax.random.split(state.info["rng"])
        fresh = self.env.reset(k_reset) if pair is None else self.env.reset(k_reset, pair)
        pick = lambda new, old: jp.where(done, new, old)
        info = {**state.info, **extra, "rng": jp.where(done, fresh.info["rng"], rng), "last_obs": state.obs}
        return state.replace(
            pipeline_state=jax.tree.map(pick, fresh.pipeline_state, state.pipeline_state),
            obs=pick(fresh.obs, state.obs),
            info=info,
        )
