"""On-device replay buffer: flashbax's item buffer over flat transitions."""

from __future__ import annotations

from typing import NamedTuple

import flashbax
from jax import numpy as jp


class Transition(NamedTuple):
    """An n-step transition (n = 1: the usual one). Rewards are discounted sums over the
    steps taken, which stop early at an episode's end."""

    obs: jp.ndarray
    action: jp.ndarray
    reward: jp.ndarray  # external reward
    intrinsic: jp.ndarray  # normalised intrinsic reward at collection time (0 without IRM)
    next_obs: jp.ndarray  # the observation after the steps (the final one at an episode end)
    terminal: jp.ndarray  # 1 at goal or collision; 0 at timeouts, which bootstrap
    discount: jp.ndarray  # discount ** (steps taken), for the bootstrap
    step_obs: jp.ndarray  # the observation one step after `obs` (ICM and REM learn on single steps)
    # Only for an agent that learns the bonus with its own value head (None, so not stored,
    # otherwise): the one-step bonus and terminal flag of the first step, and the
    # observation the agent acted from next, the next episode's first after an end
    step_intrinsic: jp.ndarray | None = None
    step_terminal: jp.ndarray | None = None
    continued_obs: jp.ndarray | None = None  # for non-episodic bonuses only


def make_buffer(capacity: int, sample_size: int, min_size: int):
    """Uniform replay of single transitions, added `num_envs` at a time, sampled `sample_size` at a time."""
    return flashbax.make_item_buffer(max_length=capacity, min_length=min_size, sample_batch_size=sample_size, add_batches=True)


def example_transition(obs_size: int, action_size: int, step_fields: bool = False, continued: bool = False) -> Transition:
    """A zero transition of the stored structure: with `step_fields` the one-step bonus and
    terminal, with `continued` the continued observation too."""
    zero, obs = jp.zeros(()), jp.zeros(obs_size)
    extra = dict(step_intrinsic=zero, step_terminal=zero) if step_fields else {}
    return Transition(obs, jp.zeros(action_size), zero, zero, obs, zero, zero, obs, **extra, continued_obs=obs if continued else None)


def n_step(window: Transition, done: jp.ndarray, discount) -> Transition:
    """Folds a window of single-step transitions (leading axis: n steps, oldest first) into
    one n-step transition from the oldest: rewards summed with discount**k until the first
    episode end inside the window, bootstrapping from the observation reached there."""
    n = done.shape[0]
    alive = jp.cumprod(jp.concatenate([jp.ones_like(done[:1]), 1.0 - done[:-1]]), axis=0)  # before any end
    powers = discount ** jp.arange(n, dtype=jp.float32).reshape(n, *([1] * (done.ndim - 1)))
    weights = alive * powers
    ends = done > 0
    stop = jp.where(jp.any(ends, axis=0), jp.argmax(ends, axis=0), n - 1)  # index of the last step taken
    at_stop = lambda x: jp.take_along_axis(x, stop.reshape(1, *stop.shape, *([1] * (x.ndim - 1 - stop.ndim))), axis=0)[0]
    return Transition(
        obs=window.obs[0],
        action=window.action[0],
        reward=jp.sum(weights * window.reward, axis=0),
        intrinsic=jp.sum(weights * window.intrinsic, axis=0),
        next_obs=at_stop(window.next_obs),
        terminal=at_stop(window.terminal),
        discount=discount ** (stop + 1).astype(jp.float32),
        step_obs=window.next_obs[0],
        step_intrinsic=None if window.step_intrinsic is None else window.step_intrinsic[0],
        step_terminal=None if window.step_terminal is None else window.step_terminal[0],
        continued_obs=None if window.continued_obs is None else window.continued_obs[0],
    )
