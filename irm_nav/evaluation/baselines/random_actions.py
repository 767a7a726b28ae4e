"""`random`: uniform actions in [-1, 1]^2 at every step, the floor of the table."""

from __future__ import annotations

import jax

from irm_nav.evaluation.protocol import StatePolicy


def make_random(env) -> StatePolicy:
    """A fresh uniform action per episode and step (the key differs at every step)."""

    def act(states, context, key):
        del context
        return jax.random.uniform(key, (states.obs.shape[0], env.action_size), minval=-1.0, maxval=1.0)

    return StatePolicy(act)
