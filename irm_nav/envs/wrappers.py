"""Training wrappers.

Brax's `AutoResetWrapper` restarts every episode from the state its first reset drew, so
each environment would replay one start/goal pair forever. `AutoReset` below draws a fresh
start and goal (and fresh boxes) for every episode instead.
"""

from __future__ import annotations

import jax
from brax.envs.base import State, Wrapper
from jax import numpy as jp


class AutoReset(Wrapper):
    """Starts a new, freshly sampled episode in the same step that ends one.

    After `step`, `obs` and `pipeline_state` belong to the new episode where `done` is set,
    while `reward`, `done`, `metrics` and `info` describe the transition that just happened
    (its outcome, step count, path length). `info["last_obs"]` is the observation that
    transition reached, which agents need to bootstrap through timeouts.

    Cost: the reset (sampling, one forward pass, one lidar scan) is computed for every
    environment at every step and selected where done, as vmapped code must.
    """

    def reset(self, rng: jax.Array) -> State:
        state = self.env.reset(rng)
        state.info["last_obs"] = state.obs
        return state

    def step(self, state: State, action: jax.Array) -> State:
        state = self.env.step(state, action)
        rng, k_reset = jax.random.split(state.info["rng"])
        fresh = self.env.reset(k_reset)
        done = state.done > 0
        pick = lambda new, old: jp.where(done, new, old)
        info = {**state.info, "rng": jp.where(done, fresh.info["rng"], rng), "last_obs": state.obs}
        return state.replace(
            pipeline_state=jax.tree.map(pick, fresh.pipeline_state, state.pipeline_state),
            obs=pick(fresh.obs, state.obs),
            info=info,
        )
