"""Pieces every agent shares: traced hyperparameters, exploration schedule, episode metrics."""

from __future__ import annotations

from typing import NamedTuple

import jax
from jax import numpy as jp

from irm_nav.envs import COLLISION, GOAL, TIMEOUT


class Hyper(NamedTuple):
    """Continuous hyperparameters, carried as traced scalars so that `jax.vmap` can run
    several settings in one program. Built from the config by `train.hyper_from_config`."""

    actor_lr: jp.ndarray
    critic_lr: jp.ndarray
    discount: jp.ndarray
    tau: jp.ndarray
    policy_noise: jp.ndarray
    noise_clip: jp.ndarray
    expl_noise_start: jp.ndarray
    expl_noise_end: jp.ndarray
    intrinsic_weight: jp.ndarray
    intrinsic_lr: jp.ndarray
    icm_beta: jp.ndarray
    icm_eta: jp.ndarray
    intrinsic_gamma: jp.ndarray
    a3c_lr: jp.ndarray
    entropy_coef: jp.ndarray
    value_coef: jp.ndarray


def linear_schedule(start, end, step, decay_steps: int):
    """From `start` at step 0 to `end` at `decay_steps`, constant after."""
    fraction = jp.minimum(step.astype(jp.float32) / max(decay_steps, 1), 1.0)
    return start + (end - start) * fraction


def episode_metrics(env_state, reward, intrinsic, episode_return, episode_intrinsic):
    """Accumulates per-environment episode returns and reports the episodes that just ended.

    Returns (episode_return, episode_intrinsic, metrics); `count/` and `sum/` metrics are
    added up over a logging interval, the rest averaged."""
    done = env_state.done
    outcome = env_state.info["outcome"]
    episode_return = episode_return + reward
    episode_intrinsic = episode_intrinsic + intrinsic
    ended = lambda x: jp.sum(done * x)
    metrics = {
        "count/env_steps": jp.asarray(done.size, jp.float32),
        "count/episodes": jp.sum(done),
        "count/goals": ended(outcome == GOAL),
        "count/collisions": ended(outcome == COLLISION),
        "count/timeouts": ended(outcome == TIMEOUT),
        "sum/episode_return": ended(episode_return),
        "sum/episode_intrinsic": ended(episode_intrinsic),
        "sum/episode_length": ended(env_state.info["step_count"]),
        "sum/reward_external": jp.sum(reward),
        "sum/reward_intrinsic": jp.sum(intrinsic),
    }
    keep = 1.0 - done
    return episode_return * keep, episode_intrinsic * keep, metrics


def marked(tree, flag: bool):
    """`tree` with every leaf replaced by `flag`: for the agents' `device_local`."""
    return jax.tree.map(lambda _: flag, tree)
