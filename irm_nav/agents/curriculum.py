"""A learnability curriculum over the training start/goal pairs (`curriculum.` on the command
line; off with `curriculum.pool=0`, the default).

A pool of `pool` pairs (start, goal, wall layout) that training episodes have played, each
with its recent success rate p, lives on the device beside the replay. When an environment's
episode ends, its next episode takes

- with probability `uniform`, a fresh draw of the scene (the distribution the test pairs come
  from), which joins the pool when it ends (replacing the oldest entry, a ring);
- otherwise a pair of the pool drawn with probability proportional to its learnability
  p (1 - p): pairs the policy solves sometimes, not always and not never (Tzannetos et al.;
  on JaxNav, 2408.15099, sampling by p (1 - p) beats other curricula).

p is the posterior mean under a uniform prior, (wins + 1) / (tries + 2), over decayed counts:
each new outcome of a pair keeps `memory` of its earlier wins and tries, so p follows the
policy as it learns. The heading, the boxes and the noise of a replayed pair are drawn anew.
What the test protocol plays is unchanged: held-out pairs of the scene's own distribution.
Logged per call: the pool's filled share, its mean p and mean p (1 - p), and the episodes
that came from the pool (`count/curriculum_episodes`, `count/curriculum_goals`).

Each device keeps its own pool in data-parallel training (its environments fill it).
"""

from __future__ import annotations

import dataclasses

import jax
from flax import struct
from jax import numpy as jp

from irm_nav.envs.nav_env import GOAL, Pair
from irm_nav.typed_config import require


@dataclasses.dataclass(frozen=True)
class CurriculumConfig:
    """The learnability curriculum (`curriculum.`); docs/TRAINING.md."""

    pool: int = 0  # start/goal pairs kept and scored (per device); 0: off, every episode draws a fresh pair
    uniform: float = 0.3  # share of episodes that draw a fresh pair (which then joins the pool)
    memory: float = 0.8  # each new outcome of a pair keeps this share of its earlier wins and tries

    def check(self) -> None:
        require(self.pool >= 0, f"pool must be >= 0 (0: no curriculum), got {self.pool}")
        require(0 < self.uniform <= 1, f"uniform must be in (0, 1] (fresh draws fill the pool), got {self.uniform}")
        require(0 <= self.memory < 1, f"memory must be in [0, 1), got {self.memory}")


@struct.dataclass
class CurriculumState:
    start: jp.ndarray  # (pool, 2) the pairs' starts
    goal: jp.ndarray  # (pool, 2) their goals
    layout: jp.ndarray  # (pool,) int32 their wall layouts
    wins: jp.ndarray  # (pool,) decayed goals reached
    tries: jp.ndarray  # (pool,) decayed episodes played; 0: an empty slot
    cursor: jp.ndarray  # () int32 where the next fresh pair goes (a ring)
    source: jp.ndarray  # (num_envs,) int32 the pool entry each environment's episode replays; -1: a fresh draw
    current: Pair  # each environment's episode's pair (start, goal, layout)


class Curriculum:
    """The pool's functions for `num_envs` environments of `env` (a NavEnv)."""

    def __init__(self, config: CurriculumConfig, env, num_envs: int):
        self.config, self.env, self.num_envs = config, env, num_envs

    def pairs_of(self, env_state) -> Pair:
        """The pair of each environment's episode, read off states at the episode's start
        (the base stands on its start there)."""
        data = env_state.pipeline_state
        start = jax.vmap(lambda d: self.env.base_pose(d)[0])(data)
        goal, layout = jax.vmap(self.env.goal_position)(data), jax.vmap(self.env.layout)(data)
        return Pair(start, goal, layout, jp.zeros(layout.shape, bool))

    def init(self, env_state) -> CurriculumState:
        n, zero = self.config.pool, jp.zeros(())
        return CurriculumState(
            start=jp.zeros((n, 2), zero.dtype), goal=jp.zeros((n, 2), zero.dtype), layout=jp.zeros(n, jp.int32),
            wins=jp.zeros(n), tries=jp.zeros(n), cursor=jp.int32(0),
            source=jp.full(self.num_envs, -1, jp.int32), current=self.pairs_of(env_state),
        )

    @staticmethod
    def success(state: CurriculumState) -> jp.ndarray:
        """p of each entry: (wins + 1) / (tries + 2)."""
        return (state.wins + 1.0) / (state.tries + 2.0)

    def learnability(self, state: CurriculumState) -> jp.ndarray:
        """p (1 - p) of each entry, 0 for empty slots."""
        p = self.success(state)
        return jp.where(state.tries > 0, p * (1.0 - p), 0.0)

    def propose(self, state: CurriculumState, key: jax.Array) -> tuple[Pair, jp.ndarray]:
        """(the pair each environment's next episode takes if its episode ends now, the pool
        index it comes from): a pool pair by learnability, or (use False) a fresh draw."""
        k_uniform, k_pick = jax.random.split(key)
        score = self.learnability(state)
        index = jax.random.categorical(k_pick, jp.log(jp.where(score > 0, score, 1e-30)), shape=(self.num_envs,))
        fresh = (jax.random.uniform(k_uniform, (self.num_envs,)) < self.config.uniform) | (jp.sum(score) <= 0)
        return Pair(state.start[index], state.goal[index], state.layout[index], ~fresh), index

    def update(self, state: CurriculumState, proposed: Pair, index: jp.ndarray, env_state) -> tuple[CurriculumState, dict]:
        """The pool after a step: the outcomes of the episodes that ended scored (replayed
        pairs) or added (fresh pairs), and each environment's new episode noted."""
        n = self.config.pool
        done = env_state.done > 0
        won = (env_state.info["outcome"] == GOAL).astype(state.wins.dtype)
        replayed = done & (state.source >= 0)
        slot = jp.where(replayed, state.source, n)  # n: out of range, dropped
        touched = jp.zeros(n, bool).at[slot].set(True, mode="drop")
        keep = jp.where(touched, self.config.memory, 1.0)
        wins = (state.wins * keep).at[slot].add(won, mode="drop")
        tries = (state.tries * keep).at[slot].add(1.0, mode="drop")
        # fresh pairs that ended join the ring with their one outcome
        joins = done & (state.source < 0)
        ring = (state.cursor + jp.cumsum(joins) - 1) % n
        slot = jp.where(joins, ring, n)
        put = lambda pool, x: pool.at[slot].set(x, mode="drop")
        current = state.current
        new = state.replace(
            start=put(state.start, current.start), goal=put(state.goal, current.goal), layout=put(state.layout, current.layout),
            wins=put(wins, won), tries=put(tries, jp.ones_like(won)), cursor=(state.cursor + jp.sum(joins)) % n,
        )
        begun = self.pairs_of(env_state)
        now = jax.tree.map(lambda a, b: jp.where(done.reshape(-1, *([1] * (a.ndim - 1))), a, b), begun, current)
        new = new.replace(source=jp.where(done, jp.where(proposed.use, index, -1), state.source).astype(jp.int32), current=now)
        filled = new.tries > 0
        count = jp.maximum(jp.sum(filled), 1)
        metrics = {
            "curriculum/filled": jp.mean(filled),
            "curriculum/success": jp.sum(jp.where(filled, self.success(new), 0.0)) / count,
            "curriculum/learnability": jp.sum(self.learnability(new)) / count,
            "count/curriculum_episodes": jp.sum(replayed).astype(jp.float32),
            "count/curriculum_goals": jp.sum(replayed * won).astype(jp.float32),
        }
        return new, metrics
