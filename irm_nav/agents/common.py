"""Pieces every agent shares: Adam with a traced learning rate, running statistics, the
linear schedule, episode metrics."""

from __future__ import annotations

from typing import NamedTuple

import jax
import optax
from jax import numpy as jp

from irm_nav.agents import collectives
from irm_nav.envs import COLLISION, GOAL, TIMEOUT

OBS_CLIP = 5.0  # normalised observations are clipped to +-OBS_CLIP (as RND does)


def adam(lr) -> optax.GradientTransformation:
    """Adam whose learning rate lives in its state, so it can be traced and vmapped."""
    return optax.inject_hyperparams(optax.adam)(learning_rate=lr)


class RunningMeanStd(NamedTuple):
    """Mean and variance over everything seen so far (parallel Welford updates)."""

    mean: jp.ndarray
    var: jp.ndarray
    count: jp.ndarray

    @classmethod
    def create(cls, shape=()) -> "RunningMeanStd":
        return cls(jp.zeros(shape), jp.ones(shape), jp.full((), 1e-4))

    def update(self, batch: jp.ndarray, axis_name: str | None = None, window: int = 0) -> "RunningMeanStd":
        """Adds `batch`; with an axis name, the batches of all devices (of equal size). With
        `window` > 0 the statistics hold about the last `window` samples: what came before
        counts as at most `window` samples (an exponential forgetting of that horizon)."""
        batch = batch.reshape(-1, *self.mean.shape)
        b_mean = collectives.mean(jp.mean(batch, axis=0), axis_name)
        b_var = collectives.mean(jp.mean(jp.square(batch - b_mean), axis=0), axis_name)
        b_count = collectives.total(batch.shape[0], axis_name)
        count = jp.minimum(self.count, window) if window else self.count
        self = self._replace(count=count)
        total = self.count + b_count
        delta = b_mean - self.mean
        mean = self.mean + delta * b_count / total
        m2 = self.var * self.count + b_var * b_count + jp.square(delta) * self.count * b_count / total
        return RunningMeanStd(mean, m2 / total, total)

    def normalize(self, x: jp.ndarray, clip: float = OBS_CLIP) -> jp.ndarray:
        return jp.clip((x - self.mean) / jp.sqrt(self.var + 1e-8), -clip, clip)


def linear_schedule(start, end, step, decay_steps: int):
    """From `start` at step 0 to `end` at `decay_steps`, constant after."""
    fraction = jp.minimum(step.astype(jp.float32) / max(decay_steps, 1), 1.0)
    return start + (end - start) * fraction


def episode_metrics(env_state, reward, intrinsic, episode_return, episode_intrinsic):
    """Accumulates per-environment episode returns and reports the episodes that just ended.
    `intrinsic` is the weighted bonus the critic learns from (0 for agents without one).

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
        "sum/reward_external_abs": jp.sum(jp.abs(reward)),
        "sum/reward_intrinsic": jp.sum(intrinsic),
        "sum/reward_intrinsic_abs": jp.sum(jp.abs(intrinsic)),
        # the reward's terms (irm_nav/envs/reward.py, and the shaping of agents/privileged.py), where the env reports them
        **{f"sum/reward_{k.removeprefix('reward/')}": jp.sum(v) for k, v in env_state.metrics.items() if k.startswith("reward/")},
    }
    keep = 1.0 - done
    return episode_return * keep, episode_intrinsic * keep, metrics


def filled(tree, flag: bool):
    """`tree` with every leaf replaced by `flag`: for the agents' `per_device` masks."""
    return jax.tree.map(lambda _: flag, tree)
