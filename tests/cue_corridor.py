"""A memory probe: a corridor whose correct turn is shown only at its start.

Step t = 0 .. LENGTH - 1 of an episode observes (the cue at t = 0 and 0 after it, t /
(LENGTH - 1), 1 at the junction and 0 before it); the cue is -1 or +1, drawn at reset.
The action at the junction, the last step, turns left where action[0] > 0 and right
otherwise: +1 and outcome GOAL if the turn's sign is the cue's, -1 and COLLISION if not;
the episode ends there. The steps before it reward 0 whatever the action.

The junction's observation is the same for both cues, so a policy that maps the current
observation to an action turns the same way for both: it is right for exactly one cue,
half of the episodes of a balanced set of cues. A policy that remembers the first
observation can be right every time.
"""

from __future__ import annotations

from types import SimpleNamespace

import jax
from brax.envs.base import State
from jax import numpy as jp

from irm_nav.envs import COLLISION, GOAL

LENGTH = 4


class CueCorridor:
    observation_size, action_size = 3, 2
    config = SimpleNamespace(max_steps=LENGTH)  # what the evaluation reads of a NavConfig

    def reset(self, rng: jax.Array) -> State:
        rng, key = jax.random.split(rng)
        cue = jp.where(jax.random.uniform(key) < 0.5, -1.0, 1.0)
        data = jp.stack([cue, jp.zeros(())])  # the cue, the step
        info = {"rng": rng, "truncation": jp.zeros(()), "outcome": jp.zeros((), jp.int32), "step_count": jp.zeros((), jp.int32),
                "path_length": jp.zeros(())}
        return State(pipeline_state=data, obs=self.observe(data), reward=jp.zeros(()), done=jp.zeros(()), metrics={}, info=info)

    def observe(self, data: jp.ndarray) -> jp.ndarray:
        t = data[1]
        return jp.stack([jp.where(t == 0, data[0], 0.0), t / (LENGTH - 1), (t == LENGTH - 1).astype(jp.float32)])

    def step(self, state: State, action: jax.Array) -> State:
        data = state.pipeline_state
        junction = data[1] == LENGTH - 1
        correct = (action[0] > 0) == (data[0] > 0)
        reward = jp.where(junction, jp.where(correct, 1.0, -1.0), 0.0)
        outcome = jp.where(junction, jp.where(correct, GOAL, COLLISION), 0).astype(jp.int32)
        data = data.at[1].add(1.0)
        info = {**state.info, "outcome": outcome, "step_count": data[1].astype(jp.int32)}
        return state.replace(pipeline_state=data, obs=self.observe(data), reward=reward, done=junction.astype(jp.float32), info=info)

    # the pose, goal and layout the evaluation records: a corridor has none of them
    def base_pose(self, data):
        return jp.zeros(2), jp.zeros(())

    def goal_position(self, data):
        return jp.zeros(2)

    def layout(self, data):
        return jp.zeros((), jp.int32)
