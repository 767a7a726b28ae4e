"""On-device replay: flashbax's item buffer over flat (n-step) transitions, and a
time-ordered buffer of single steps per environment, from which windows of consecutive
steps are sampled (the recurrent learner's sequences)."""

from __future__ import annotations

from typing import Any, NamedTuple

import flashbax
import jax
from flax import struct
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
    teacher_action: jp.ndarray | None = None  # the teacher's action at `obs` (privileged.teacher only; agents/privileged.py)


def make_buffer(capacity: int, sample_size: int, min_size: int):
    """Uniform replay of single transitions, added `num_envs` at a time, sampled `sample_size` at a time."""
    return flashbax.make_item_buffer(max_length=capacity, min_length=min_size, sample_batch_size=sample_size, add_batches=True)


def example_transition(obs_size: int, action_size: int, step_fields: bool = False, continued: bool = False, teacher: bool = False) -> Transition:
    """A zero transition of the stored structure: with `step_fields` the one-step bonus and
    terminal, with `continued` the continued observation too, with `teacher` the teacher's action."""
    zero, obs, action = jp.zeros(()), jp.zeros(obs_size), jp.zeros(action_size)
    extra = dict(step_intrinsic=zero, step_terminal=zero) if step_fields else {}
    return Transition(obs, action, zero, zero, obs, zero, zero, obs, **extra, continued_obs=obs if continued else None,
                      teacher_action=action if teacher else None)


def n_step(window: Transition, done: jp.ndarray, discount) -> Transition:
    """Folds a window of single-step transitions (leading axis: n steps, oldest first) into
    one n-step transition from the oldest: rewards summed with discount**k until the first
    episode end inside the window, bootstrapping from the observation reached there."""
    weights = step_weights(done, discount)
    stop = last_step(done)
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
        teacher_action=None if window.teacher_action is None else window.teacher_action[0],
    )


def step_weights(done: jp.ndarray, discount) -> jp.ndarray:
    """discount**k for the steps k of a window (leading axis) up to its first episode end, 0 after."""
    n = done.shape[0]
    alive = jp.cumprod(jp.concatenate([jp.ones_like(done[:1]), 1.0 - done[:-1]]), axis=0)  # before any end
    powers = discount ** jp.arange(n, dtype=jp.float32).reshape(n, *([1] * (done.ndim - 1)))
    return alive * powers


def last_step(done: jp.ndarray) -> jp.ndarray:
    """Index of the last step a window (leading axis) takes: its first episode end, or its last step."""
    ends = done > 0
    return jp.where(jp.any(ends, axis=0), jp.argmax(ends, axis=0), done.shape[0] - 1)


class Step(NamedTuple):
    """One environment step as the time-ordered buffer stores it (None fields are not stored)."""

    obs: jp.ndarray
    action: jp.ndarray
    reward: jp.ndarray  # external reward
    intrinsic: jp.ndarray  # the bonus at collection (0 without one)
    next_obs: jp.ndarray  # the observation reached (the final one at an episode end)
    terminal: jp.ndarray  # 1 at goal or collision
    done: jp.ndarray  # 1 where the episode ended at this step (terminal or timeout): the next step starts another
    # the recurrent learner's: the previous action (0 at an episode's first step) and the
    # cores' hidden states before this step's input (0 at an episode's first step)
    prev_action: jp.ndarray | None = None
    actor_hidden: jp.ndarray | None = None
    critic_hidden: jp.ndarray | None = None


@struct.dataclass
class SequenceState:
    data: Any  # the stored steps, (capacity, num_envs, ...): row t holds every environment's step t
    head: jp.ndarray  # int32: the row the next step goes to
    count: jp.ndarray  # int32: rows written, at most the capacity


class SequenceBuffer:
    """The last `capacity` steps of each of `num_envs` environments, in time order (a ring
    over rows). A window of `length` consecutive steps of one environment is sampled
    uniformly among those written: its logical start s (0: the oldest row kept) is drawn
    from [0, count - length], so a window never wraps past the newest step into the oldest.
    Windows may hold episode ends: a step's `done` says that the step after it starts
    another episode, and whoever reads a window resets there."""

    def __init__(self, capacity: int, num_envs: int):
        self.capacity, self.num_envs = capacity, num_envs

    def init(self, example: Step) -> SequenceState:
        data = jax.tree.map(lambda x: jp.zeros((self.capacity, self.num_envs, *x.shape), x.dtype), example)
        return SequenceState(data, jp.zeros((), jp.int32), jp.zeros((), jp.int32))

    def add(self, state: SequenceState, steps: Step) -> SequenceState:
        """Appends one step of every environment (leading axis: num_envs)."""
        data = jax.tree.map(lambda d, x: d.at[state.head].set(x), state.data, steps)
        return SequenceState(data, (state.head + 1) % self.capacity, jp.minimum(state.count + 1, self.capacity))

    def can_sample(self, state: SequenceState, length: int) -> jp.ndarray:
        return state.count >= length

    def rows(self, state: SequenceState, start: jp.ndarray, length: int) -> jp.ndarray:
        """Physical rows (..., length) of the windows at logical starts `start`."""
        return (state.head - state.count + start[..., None] + jp.arange(length)) % self.capacity

    def gather(self, state: SequenceState, env: jp.ndarray, rows: jp.ndarray):
        """The steps at `rows` (num, length) of environments `env` (num,): (num, length, ...)."""
        return jax.tree.map(lambda d: d[rows, env[:, None]], state.data)

    def sample(self, state: SequenceState, key: jax.Array, num: int, length: int):
        """(the windows (num, length, ...), their environments (num,), their logical starts (num,))."""
        k_env, k_start = jax.random.split(key)
        env = jax.random.randint(k_env, (num,), 0, self.num_envs)
        start = jax.random.randint(k_start, (num,), 0, jp.maximum(state.count - length + 1, 1))
        return self.gather(state, env, self.rows(state, start, length)), env, start
