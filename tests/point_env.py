"""A point that drives toward a goal in the plane: the smallest environment the agents
accept (brax API, the NavEnv's `info` keys). Tests of the training machinery that do not
depend on the physics use it because it compiles in a fraction of the MJX scene's time."""

from __future__ import annotations

import jax
from brax.envs.base import State
from jax import numpy as jp

from irm_nav.envs import GOAL, TIMEOUT


class PointGoal:
    observation_size, action_size = 5, 2  # position, goal, time; (dx, dy)
    max_steps = 20

    def reset(self, rng: jax.Array) -> State:
        rng, key = jax.random.split(rng)
        data = jp.concatenate([jax.random.uniform(key, (4,), minval=-1.0, maxval=1.0), jp.zeros(1)])
        info = {"rng": rng, "truncation": jp.zeros(()), "outcome": jp.zeros((), jp.int32), "step_count": jp.zeros((), jp.int32)}
        return State(pipeline_state=data, obs=data, reward=jp.zeros(()), done=jp.zeros(()), metrics={}, info=info)

    def step(self, state: State, action: jax.Array) -> State:
        data = state.pipeline_state.at[:2].add(0.2 * action).at[4].add(1.0)  # the episode's time lives in the data, as in NavEnv
        distance = jp.linalg.norm(data[:2] - data[2:4])
        goal, timeout = distance < 0.3, data[4] >= self.max_steps
        outcome = jp.where(goal, GOAL, jp.where(timeout, TIMEOUT, 0))
        info = {**state.info, "truncation": (timeout & ~goal).astype(jp.float32), "outcome": outcome, "step_count": data[4].astype(jp.int32)}
        reward = jp.where(goal, 10.0, -distance)
        return state.replace(pipeline_state=data, obs=data, reward=reward, done=(goal | timeout).astype(jp.float32), info=info)
