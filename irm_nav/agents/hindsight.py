"""Hindsight relabelling (HER, Andrychowicz et al. 2017) for the off-policy agents
(`agent.hindsight=H`, H > 0; off by default).

Every step, besides its own transition, the replay gets one relabelled copy of the step H - 1
steps back in the same environment, (s_t, a_t, s_t+1) with its goal moved to where the
robot stood k steps later ("future" goals), k drawn uniformly from 1 .. H - 1 among the k
whose steps t .. t+k-1 all lie in the episode (no end among them). The copy's goal
features (distance and heading error, observation.py) are recomputed at s_t and s_t+1 from
the stored poses, and its reward and terminal flag are the task's for that goal:

    r' = collision term + goal_reward * reached' + (the dense terms, unless reached' or a collision)
    terminal' = collision or reached',   reached' = |p_t+1 - g'| < goal_radius and no collision

(the dense terms, reward.py, do not depend on the goal). Where no k is valid (step t ended
its episode) the copy is the step's own transition. All on the device, in the one-jit
step: a window of the last H steps per environment. One-step targets only (`n_step=1`)
and the plain observation (`history=1`, no recurrent core): a relabelled n-step sum or
stacked history would need every step of it relabelled.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
from jax import numpy as jp

from irm_nav.agents.replay import Transition
from irm_nav.envs import observation


class Record(NamedTuple):
    """What a relabelled copy needs of one step (leading axis: environments)."""

    transition: Transition  # the step's own (one-step) transition
    position: jp.ndarray  # (2,) the robot's position at s_t
    yaw: jp.ndarray  # () its yaw at s_t
    next_position: jp.ndarray  # (2,) at s_t+1 (meaningless where the step ended its episode)
    next_yaw: jp.ndarray
    done: jp.ndarray  # the step ended its episode
    collision: jp.ndarray  # the step collided
    collision_term: jp.ndarray  # its reward's collision term
    dense_terms: jp.ndarray  # its reward's velocity + turning + obstacle terms


class Hindsight:
    def __init__(self, horizon: int, env, num_envs: int):
        self.horizon, self.env, self.num_envs = horizon, env, num_envs
        cfg = env.config
        self._n = cfg.n_bins
        self._scale = observation.scale(cfg, env.arena_diagonal) if cfg.normalize_obs else jp.ones(cfg.n_bins + 4)

    def record(self, before, after, transition: Transition) -> Record:
        """A step's record from the env states before it and after it (AutoReset's: where the
        step ended an episode, `after` holds the next episode's first state)."""
        pose = jax.vmap(self.env.base_pose)
        (p0, y0), (p1, y1) = pose(before.pipeline_state), pose(after.pipeline_state)
        m = after.metrics
        dense = sum(m.get(f"reward/{k}", jp.zeros(self.num_envs)) for k in ("velocity", "turning", "obstacle"))
        return Record(transition, p0, y0, p1, y1, after.done, m["collision"], m["reward/collision"], dense)

    def init(self, example: Record) -> Record:
        return jax.tree.map(lambda x: jp.zeros((self.horizon, *x.shape), x.dtype), example)

    def push(self, window: Record, record: Record) -> Record:
        return jax.tree.map(lambda w, x: jp.concatenate([w[1:], x[None]], axis=0), window, record)

    def relabel(self, window: Record, key: jax.Array) -> Transition:
        """The relabelled copy of each environment's oldest step of the window (module docstring)."""
        h, old = self.horizon, jax.tree.map(lambda x: x[0], window)
        # valid k: no episode end among steps 0 .. k-1 of the window
        alive = jp.cumprod(1.0 - window.done[: h - 1], axis=0) > 0  # (h - 1, N): steps 0..j all in the episode
        count = jp.sum(alive, axis=0)  # the number of valid k (k = 1 .. count)
        k = 1 + jp.floor(jax.random.uniform(key, (self.num_envs,)) * jp.maximum(count, 1)).astype(jp.int32)
        k = jp.minimum(k, h - 1)
        goal = window.position[k, jp.arange(self.num_envs)]  # where the robot stood k steps later
        valid = count > 0
        cfg = self.env.config
        reached = (jp.linalg.norm(old.next_position - goal, axis=-1) < cfg.goal_radius) & (old.collision <= 0)
        f = lambda x: x.astype(old.transition.reward.dtype)
        moving = f(~reached) * f(old.collision <= 0)
        reward = old.collision_term + cfg.goal_reward * f(reached) + moving * old.dense_terms
        terminal = jp.maximum(f(reached), f(old.collision > 0))
        t = old.transition
        obs = self._with_goal(t.obs, old.position, old.yaw, goal)
        next_obs = self._with_goal(t.next_obs, old.next_position, old.next_yaw, goal)
        pick = lambda new, same: jp.where(valid.reshape(-1, *([1] * (new.ndim - 1))), new, same)
        return t._replace(obs=pick(obs, t.obs), reward=pick(reward, t.reward), next_obs=pick(next_obs, t.next_obs),
                          terminal=pick(terminal, t.terminal), step_obs=pick(next_obs, t.step_obs))

    def _with_goal(self, obs, position, yaw, goal):
        to_goal = goal - position
        distance = jp.linalg.norm(to_goal, axis=-1)
        heading = observation.wrap(jp.arctan2(to_goal[:, 1], to_goal[:, 0]) - yaw)
        n = self._n
        return obs.at[:, n].set(distance / self._scale[n]).at[:, n + 1].set(heading / self._scale[n + 1])
