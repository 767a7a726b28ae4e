"""Evaluation episodes: the deterministic policy on start/goal pairs from a held-out seed.

`run_episodes` plays `num_episodes` episodes at once (vmapped), each until its first end
(goal, collision or the step limit), and returns per-episode arrays.
"""

from __future__ import annotations

from typing import Callable

import jax
import numpy as np
from jax import numpy as jp

from irm_nav.envs import COLLISION, GOAL, TIMEOUT


def run_episodes(env, policy: Callable, key: jax.Array, num_episodes: int) -> dict:
    """Per-episode outcome, steps, path length, start and goal positions and distance."""
    states = jax.vmap(env.reset)(jax.random.split(key, num_episodes))
    pos0 = jax.vmap(lambda d: env.base_pose(d)[0])(states.pipeline_state)
    goal = jax.vmap(env.goal_position)(states.pipeline_state)
    zeros = jp.zeros(num_episodes, jp.int32)
    step = jax.vmap(env.step)

    def body(carry, _):
        state, active, outcome, steps, path = carry
        state = step(state, policy(state.obs))
        ended = active & (state.done > 0)
        outcome = jp.where(ended, state.info["outcome"], outcome)
        steps = jp.where(ended, state.info["step_count"], steps)
        path = jp.where(ended, state.info["path_length"], path)
        return (state, active & ~ended, outcome, steps, path), None

    init = (states, jp.ones(num_episodes, bool), zeros, zeros, jp.zeros(num_episodes))
    (_, _, outcome, steps, path), _ = jax.lax.scan(body, init, None, length=env.config.max_steps)
    return {
        "outcome": outcome,
        "steps": steps,
        "path_length": path,
        "start": pos0,
        "goal": goal,
        "start_goal_distance": jp.linalg.norm(goal - pos0, axis=-1),
    }


def summarize(episodes: dict) -> dict:
    """SR, CR, timeouts, ASS (mean steps of successes), CS (mean steps of collisions)."""
    outcome = np.asarray(episodes["outcome"])
    steps = np.asarray(episodes["steps"])
    n = len(outcome)
    mean_or_nan = lambda x: float(np.mean(x)) if len(x) else float("nan")
    return {
        "episodes": n,
        "success_rate": float(np.mean(outcome == GOAL)),
        "collision_rate": float(np.mean(outcome == COLLISION)),
        "timeouts": int(np.sum(outcome == TIMEOUT)),
        "timeout_rate": float(np.mean(outcome == TIMEOUT)),
        "ass": mean_or_nan(steps[outcome == GOAL]),
        "cs": mean_or_nan(steps[outcome == COLLISION]),
    }
