"""The task's reward: a sum of named terms, each scaled by its coefficient in NavConfig, each
logged (`reward/<term>` in the env's metrics and the training logs).

    goal       goal_reward (+100) on the step that reaches the goal
    collision  collision_reward (-100) on the step that collides
    velocity   v_coef * v                                  dense reward only, not on a goal or
    turning    -w_coef * |w|                               collision step (there only that
    obstacle   -obstacle_coef * max(obstacle_dist - d, 0)  term counts, as in the public Gazebo TD3 code)

with (v, w) the commanded velocities and d the lidar's shortest range. The sparse reward
(`reward_mode=sparse`) keeps the first two.
"""

from __future__ import annotations

from jax import numpy as jp

TERMS = ("goal", "collision", "velocity", "turning", "obstacle")


def terms(config, goal, collision, v, w, min_range) -> dict:
    """The reward's terms of one step (a dict of scalars; the reward is their sum)."""
    f = lambda x: x.astype(jp.zeros(()).dtype)
    out = {"goal": f(goal) * config.goal_reward, "collision": f(collision) * config.collision_reward}
    if config.reward_mode == "dense":
        moving = ~(goal | collision)
        out["velocity"] = jp.where(moving, config.v_coef * v, 0.0)
        out["turning"] = jp.where(moving, -config.w_coef * jp.abs(w), 0.0)
        out["obstacle"] = jp.where(moving, -config.obstacle_coef * jp.maximum(config.obstacle_dist - min_range, 0.0), 0.0)
    return out
