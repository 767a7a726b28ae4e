"""Evaluation episodes and their figures.

A test set (`make_test_set`) is the reset keys of the test episodes, drawn from a seed that
training never uses, with each start/goal pair's shortest collision-free path and whether
it needs a detour: shortest path >= `detour_ratio` x the straight line, both measured to
the goal disc (less `goal_radius`). With pairs="detour" it holds detour pairs only.

`run_episodes` plays the test set's episodes at once (vmapped), each until its first end
(goal, collision or the step limit), and returns per-episode arrays. A policy is either
obs -> action (the agents' deterministic policies), a `MemoryPolicy` (a policy with a
carried state: an observation history or a recurrent core's hidden state, started by
`init_carry(episodes)` and passed from step to step), or, wrapped as a `StatePolicy`,
(states, context, key) -> action: it sees the env state (the planner reads the robot's
pose), a per-episode context (the planner's path) and a key (the random policy).

`summarize` turns the episodes into the paper's test figures, each with a 95 % interval
(`irm_nav.evaluation.stats`): Wilson for rates, Student t for means over episodes; NaN where a figure
is undefined (no successes: no ASS). Given the shortest paths it adds SPL, success weighted
by path length (Anderson et al. 2018, "On evaluation of embodied navigation agents"): the
mean over episodes of S_i * l_i / max(p_i, l_i), with S_i success, p_i the path driven and
l_i the shortest collision-free path that reaches the goal; given the detour mask, the
rates on the detour pairs alone (`summary["detour"]`).
"""

from __future__ import annotations

from typing import Callable, NamedTuple

import jax
import numpy as np
from jax import numpy as jp

from irm_nav.envs import COLLISION, GOAL, TIMEOUT
from irm_nav.evaluation.geodesic import FreeSpaceGrid
from irm_nav.evaluation.stats import mean_or_nan, t_interval, wilson_interval


class Metric(NamedTuple):
    key: str  # in `summarize`'s dict, with its interval under key + "_ci"
    label: str
    interval: str  # how the interval is computed
    count: str | None = None  # a rate's count of episodes


METRICS = (
    Metric("success_rate", "success rate (SR)", "Wilson", "successes"),
    Metric("collision_rate", "collision rate (CR)", "Wilson", "collisions"),
    Metric("timeout_rate", "timeouts (rate)", "Wilson", "timeouts"),
    Metric("ass", "average steps of successes (ASS)", "t"),
    Metric("cs", "average steps of collisions (CS)", "t"),
    Metric("path_length", "mean path length (m)", "t"),
    Metric("spl", "SPL", "t"),
)


class StatePolicy(NamedTuple):
    """A policy that sees more than the observation: `act(states, context, key)` -> actions
    for the batch of episodes, `context` a per-episode pytree (leading axis: episodes) or None."""

    act: Callable


class MemoryPolicy(NamedTuple):
    """A policy whose action depends on what it saw before: `init_carry(n)` is the carried
    state of n episodes at their start, `apply(obs, carry)` -> (actions, the carry after
    these observations). Every episode of `run_episodes` starts from `init_carry`; a caller
    that restarts an episode restarts its carry."""

    init_carry: Callable
    apply: Callable


class TestSet(NamedTuple):
    keys: jax.Array  # (N, 2) reset keys of the test episodes
    start: np.ndarray  # (N, 2)
    goal: np.ndarray  # (N, 2)
    layout: np.ndarray  # (N,) the episode's wall layout (0 in scenes with one)
    shortest: np.ndarray  # (N,) l_i of SPL: shortest path into the goal disc (m), NaN without one
    detour: np.ndarray  # (N,) bool: the pair needs a detour
    detour_ratio: float
    grid_resolution: float  # m, of the free-space grid the shortest paths were searched on
    grid_clearance: float  # m, from the obstacles of that grid's free cells
    yaw: np.ndarray | None = None  # (N,) the start's heading (rad); with start, goal and layout, the pair as another simulator needs it


def _act(policy, state, context, key, carry):
    """(actions, the policy's carry after them): only a `MemoryPolicy` carries anything."""
    if isinstance(policy, MemoryPolicy):
        return policy.apply(state.obs, carry)
    return (policy.act(state, context, key) if isinstance(policy, StatePolicy) else policy(state.obs)), carry


def run_episodes(env, policy, keys: jax.Array, trace: int = 0, context=None, policy_key: jax.Array | None = None) -> dict:
    """Per-episode outcome, steps, path length, start and goal positions and distance, and
    the wall layout (0 in scenes with one), of the episodes reset from `keys` (N, 2).

    With `trace` > 0 also `trace_position` (trace, max_steps + 1, 2) and `trace_qpos`
    (trace, max_steps + 1, nq): the base position and qpos of the first `trace` episodes
    from their start on, meaningful up to each one's `steps` (the env is not reset after an
    episode's end, only no longer counted)."""
    num_episodes = keys.shape[0]
    states = jax.vmap(env.reset)(keys)
    pos0 = jax.vmap(lambda d: env.base_pose(d)[0])(states.pipeline_state)
    goal = jax.vmap(env.goal_position)(states.pipeline_state)
    layout = jax.vmap(env.layout)(states.pipeline_state)
    zeros = jp.zeros(num_episodes, jp.int32)
    step = jax.vmap(env.step)
    policy_key = jax.random.PRNGKey(0) if policy_key is None else policy_key

    def traced(state):
        data = jax.tree.map(lambda x: x[:trace], state.pipeline_state)
        return jax.vmap(lambda d: env.base_pose(d)[0])(data), data.qpos

    def body(carry, t):
        state, active, outcome, steps, path, memory = carry
        action, memory = _act(policy, state, context, jax.random.fold_in(policy_key, t), memory)
        state = step(state, action)
        ended = active & (state.done > 0)
        outcome = jp.where(ended, state.info["outcome"], outcome)
        steps = jp.where(ended, state.info["step_count"], steps)
        path = jp.where(ended, state.info["path_length"], path)
        return (state, active & ~ended, outcome, steps, path, memory), traced(state) if trace else None

    memory = policy.init_carry(num_episodes) if isinstance(policy, MemoryPolicy) else None
    init = (states, jp.ones(num_episodes, bool), zeros, zeros, jp.zeros(num_episodes), memory)
    (_, _, outcome, steps, path, _), trail = jax.lax.scan(body, init, jp.arange(env.config.max_steps))
    out = {
        "outcome": outcome,
        "steps": steps,
        "path_length": path,
        "start": pos0,
        "goal": goal,
        "start_goal_distance": jp.linalg.norm(goal - pos0, axis=-1),
        "layout": layout,
    }
    if trace:
        for name, first, rest in zip(("trace_position", "trace_qpos"), traced(states), trail):
            out[name] = jp.swapaxes(jp.concatenate([first[None], rest]), 0, 1)
    return out


def episode_starts(env, keys: jax.Array):
    """The reset states (`mjx.Data`, batched) of the episodes of `keys`."""
    return jax.jit(jax.vmap(env.reset))(keys).pipeline_state


def make_test_set(env, seed: int, episodes: int, pairs: str = "all", detour_ratio: float = 1.3, grid: FreeSpaceGrid | None = None) -> TestSet:
    """The first `episodes` start/goal pairs drawn from `seed` (pairs="detour": the first that
    need a detour), with their shortest paths. Keys are `split(PRNGKey(seed), n)`, whose
    first k are those of any longer split (JAX's default, partitionable threefry), so a
    larger draw keeps the pairs of a smaller one."""
    grid = grid or FreeSpaceGrid(env)
    key = jax.random.PRNGKey(seed)
    drawn = episodes if pairs == "all" else 8 * episodes
    while True:
        keys = jax.random.split(key, drawn)
        data = episode_starts(env, keys)
        start, yaw = (np.asarray(x) for x in jax.vmap(env.base_pose)(data))
        goal, layout = np.asarray(jax.vmap(env.goal_position)(data)), np.asarray(jax.vmap(env.layout)(data))
        shortest = shortest_success_paths(env, {"start": start, "goal": goal, "layout": layout}, grid)
        straight = np.maximum(np.linalg.norm(goal - start, axis=-1) - env.config.goal_radius, 1e-9)
        detour = np.isfinite(shortest) & (shortest >= detour_ratio * straight)
        chosen = np.arange(episodes) if pairs == "all" else np.flatnonzero(detour)[:episodes]
        if len(chosen) == episodes:
            break
        if drawn >= 512 * episodes:
            raise ValueError(f"fewer than {episodes} of {drawn} pairs drawn from seed {seed} need a detour of {detour_ratio}x in {env.config.mjcf!r}")
        drawn *= 4
    picked = (x[chosen] for x in (keys, start, goal, layout, shortest, detour))
    return TestSet(*picked, detour_ratio, grid.resolution, grid.clearance, yaw[chosen])


def shortest_success_paths(env, episodes: dict, grid: FreeSpaceGrid | None = None) -> np.ndarray:
    """l_i of SPL for each episode: the shortest collision-free path (`irm_nav.evaluation.geodesic`)
    from its start into the goal disc, i.e. to the goal less `goal_radius`, since an episode
    succeeds on entering the disc, in the episode's wall layout. NaN for pairs the grid
    finds no path between."""
    grid = grid or FreeSpaceGrid(env)
    to_goal = grid.shortest_paths(np.asarray(episodes["start"]), np.asarray(episodes["goal"]), episodes.get("layout"))
    return np.maximum(to_goal - env.config.goal_radius, 0.0)


def spl_terms(success: np.ndarray, path_length: np.ndarray, shortest: np.ndarray) -> np.ndarray:
    """S_i * l_i / max(p_i, l_i) per episode; NaN where l_i is undefined."""
    ratio = shortest / np.maximum(np.maximum(path_length, shortest), 1e-9)
    return np.where(np.isfinite(shortest), np.where(success, ratio, 0.0), np.nan)


DETOUR_FIGURES = ("success_rate", "collision_rate", "timeout_rate")


def summarize(episodes: dict, shortest: np.ndarray | None = None, detour: np.ndarray | None = None) -> dict:
    """The figures of `METRICS` with their intervals (`<key>_ci`), and the counts behind them.

    Rates and counts are over all episodes; ASS and CS over the successes and collisions;
    path length is each episode's odometer at its end. SPL only with `shortest` (l_i per
    episode), averaged over the `spl_episodes` episodes whose l_i is defined. With `detour`
    (a bool per episode), `detour` holds the counts and rates of the detour pairs alone."""
    outcome = np.asarray(episodes["outcome"])
    steps = np.asarray(episodes["steps"])
    path = np.asarray(episodes["path_length"], dtype=float)
    out = _rates(outcome)
    samples = {"ass": steps[outcome == GOAL], "cs": steps[outcome == COLLISION], "path_length": path}
    if shortest is not None:
        terms = spl_terms(outcome == GOAL, path, np.asarray(shortest, dtype=float))
        samples["spl"] = terms
        out["spl_episodes"] = int(np.sum(np.isfinite(terms)))
    for key, values in samples.items():
        out[key] = mean_or_nan(values)
        out[f"{key}_ci"] = t_interval(values)
    if detour is not None:
        out["detour"] = _rates(outcome[np.asarray(detour, bool)])
    return out


def _rates(outcome: np.ndarray) -> dict:
    n = len(outcome)
    counts = {"successes": GOAL, "collisions": COLLISION, "timeouts": TIMEOUT}
    out = {"episodes": n, **{name: int(np.sum(outcome == code)) for name, code in counts.items()}}
    for metric in METRICS[:3]:
        out[metric.key] = out[metric.count] / n if n else float("nan")
        out[f"{metric.key}_ci"] = wilson_interval(out[metric.count], n)
    return out


def format_table(summary: dict) -> str:
    """The figures of one summary as an aligned text table (value, 95 % interval, its kind)."""
    lines = [f"{'metric':<34} {'value':>9}   95 % interval"]
    for metric in METRICS:
        if metric.key not in summary:
            continue
        value, (lo, hi) = summary[metric.key], summary[f"{metric.key}_ci"]
        if metric.count:
            text = f"{100 * value:8.1f}%   [{100 * lo:.1f}, {100 * hi:.1f}] % ({metric.interval}); {summary[metric.count]} of {summary['episodes']}"
        else:
            text = f"{value:9.2f}   [{lo:.2f}, {hi:.2f}] ({metric.interval})"
        lines.append(f"{metric.label:<34} {text}")
    if "spl_episodes" in summary:
        lines.append(f"{'SPL averaged over':<34} {summary['spl_episodes']:>9}   episodes whose pair has a path")
    if "detour" in summary:
        d = summary["detour"]
        lines.append(f"{'detour pairs':<34} {d['episodes']:>9}   of {summary['episodes']}")
        for metric in METRICS[:3]:
            value, (lo, hi) = d[metric.key], d[f"{metric.key}_ci"]
            text = f"{100 * value:8.1f}%   [{100 * lo:.1f}, {100 * hi:.1f}] % (Wilson); {d[metric.count]} of {d['episodes']}" if d["episodes"] else "      n/a"
            lines.append(f"{'  ' + metric.label:<34} {text}")
    return "\n".join(lines)
