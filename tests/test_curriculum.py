"""The learnability curriculum (irm_nav/agents/curriculum.py): the pool's bookkeeping against
hand-computed counts, its draws against p (1 - p) and the uniform share, the episode that
takes a proposed pair, and the settings that stop with one line."""

import jax
import numpy as np
import pytest
from jax import numpy as jp

from irm_nav.agents.curriculum import Curriculum, CurriculumConfig, CurriculumState
from irm_nav.envs.nav_env import GOAL, TIMEOUT, Pair
from irm_nav.envs.wrappers import AutoReset
from irm_nav.training.config import make_config
from irm_nav.typed_config import ConfigError

N = 4


@pytest.fixture(scope="module")
def setup(get_env):
    c = get_env("empty")
    states = c.reset_batch(jax.random.split(jax.random.PRNGKey(0), N))
    return c.env, states


def ended(states, done, outcome):
    info = {**states.info, "outcome": jp.asarray(outcome, jp.int32)}
    return states.replace(done=jp.asarray(done, jp.float32), info=info)


def test_the_pool_scores_replayed_pairs_and_adds_fresh_ones_by_hand(setup):
    env, states = setup
    pool = Curriculum(CurriculumConfig(pool=6, memory=0.5), env, N)
    s = pool.init(states)
    # by hand: entries 0..2 filled; environments 0 and 1 replay entries 2 and 0; 2 and 3 play fresh pairs
    s = s.replace(wins=jp.array([1.0, 0, 2, 0, 0, 0]), tries=jp.array([2.0, 1, 4, 0, 0, 0]), cursor=jp.int32(3),
                  source=jp.array([2, 0, -1, -1], jp.int32))
    current = s.current
    proposed = Pair(current.start, current.goal, current.layout, jp.array([True, False, True, False]))
    index = jp.array([1, 0, 2, 0], jp.int32)
    # environments 0 (entry 2, goal), 2 (fresh, timeout) and 3 (fresh, goal) end; 1 runs on
    new, metrics = pool.update(s, proposed, index, ended(states, [1, 0, 1, 1], [GOAL, 0, TIMEOUT, GOAL]))
    np.testing.assert_allclose(new.wins, [1.0, 0, 0.5 * 2 + 1, 0, 1, 0])
    np.testing.assert_allclose(new.tries, [2.0, 1, 0.5 * 4 + 1, 1, 1, 0])
    assert int(new.cursor) == 5
    np.testing.assert_allclose(new.start[3], current.start[2])
    np.testing.assert_allclose(new.goal[4], current.goal[3])
    # the next episodes: env 0 replays entry 1 (use), env 2 entry 2 (use), env 3 a fresh draw, env 1 unchanged
    np.testing.assert_array_equal(new.source, [1, 0, 2, -1])
    assert float(metrics["count/curriculum_episodes"]) == 1 and float(metrics["count/curriculum_goals"]) == 1
    p = (np.array([1.0, 0, 2, 1, 1]) + 1) / (np.array([2.0, 1, 3, 1, 1]) + 2)
    np.testing.assert_allclose(metrics["curriculum/learnability"], np.mean(p * (1 - p)), rtol=1e-6)
    np.testing.assert_allclose(metrics["curriculum/filled"], 5 / 6)


def test_the_ring_wraps_and_keeps_the_newest(setup):
    env, states = setup
    pool = Curriculum(CurriculumConfig(pool=4), env, N)
    s = pool.init(states).replace(cursor=jp.int32(3))
    new, _ = pool.update(s, Pair(*s.current[:3], jp.zeros(N, bool)), jp.zeros(N, jp.int32), ended(states, [1, 1, 1, 1], [GOAL] * N))
    # fresh pairs of environments 0..3 go to slots 3, 0, 1, 2
    np.testing.assert_allclose(new.goal[np.array([3, 0, 1, 2])], s.current.goal)
    assert int(new.cursor) == 3


def test_draws_follow_learnability_and_the_uniform_share(setup):
    env, states = setup
    uniform, n = 0.25, 20_000
    pool = Curriculum(CurriculumConfig(pool=4, uniform=uniform), env, n)
    s = CurriculumState(start=jp.zeros((4, 2)), goal=jp.zeros((4, 2)), layout=jp.zeros(4, jp.int32), wins=jp.array([0.0, 2, 8, 0]),
                        tries=jp.array([8.0, 2, 8, 0]), cursor=jp.int32(0), source=jp.full(n, -1, jp.int32), current=None)
    pair, index = pool.propose(s, jax.random.PRNGKey(3))
    use = np.asarray(pair.use)
    assert abs(1 - use.mean() - uniform) < 0.015
    p = (np.array([0.0, 2, 8]) + 1) / (np.array([8.0, 2, 8]) + 2)
    expected = p * (1 - p) / np.sum(p * (1 - p))
    seen = np.bincount(np.asarray(index)[use], minlength=4) / use.sum()
    np.testing.assert_allclose(seen[:3], expected, atol=0.015)
    assert seen[3] == 0  # an empty slot is never drawn
    empty = s.replace(tries=jp.zeros(4))
    assert not np.asarray(pool.propose(empty, jax.random.PRNGKey(4))[0].use).any()  # nothing to replay: all fresh


def test_an_ending_episode_takes_the_proposed_pair(setup, get_env):
    env, states = setup
    step = jax.jit(jax.vmap(AutoReset(env).step))
    auto = jax.jit(jax.vmap(AutoReset(env).reset))(jax.random.split(jax.random.PRNGKey(1), N))
    auto = auto.replace(pipeline_state=auto.pipeline_state.replace(time=auto.pipeline_state.time + 299 * env.config.control_dt))
    start = jp.array([[1.0, 1.0], [-2.0, 0.5], [0.0, -3.0], [2.5, 2.5]])
    goal = jp.array([[-1.0, -1.0], [2.0, -0.5], [0.0, 3.0], [-2.5, -2.5]])
    use = jp.array([True, False, True, False])
    after = step(auto, jp.zeros((N, 2)), Pair(start, goal, jp.zeros(N, jp.int32), use))
    assert np.all(np.asarray(after.done) == 1)  # every episode timed out
    pos = np.asarray(after.pipeline_state.qpos[:, :2])
    got_goal = np.asarray(jax.vmap(env.goal_position)(after.pipeline_state))
    np.testing.assert_allclose(pos[[0, 2]], np.asarray(start)[[0, 2]], atol=1e-6)
    np.testing.assert_allclose(got_goal[[0, 2]], np.asarray(goal)[[0, 2]], atol=1e-6)
    # use False: the episode's own draw, the env's reset at the key of its second episode
    # (fold_in(pairs_key, 1), the wrapper's draws="episode")
    own = get_env("empty").reset_batch(jax.vmap(jax.random.fold_in, (0, None))(auto.info["pairs_key"], 1))
    np.testing.assert_allclose(pos[[1, 3]], np.asarray(own.pipeline_state.qpos[[1, 3], :2]))


def test_bad_curriculum_settings_stop_with_one_line():
    with pytest.raises(ConfigError, match=r"curriculum.pool \(8\) must be >= the environments of a device \(16\)"):
        make_config("test", algo="td3", **{"curriculum.pool": 8})
    with pytest.raises(ConfigError, match="curriculum.pool needs an off-policy algorithm"):
        make_config("test", algo="a3c", **{"curriculum.pool": 64})
    with pytest.raises(ConfigError, match=r"uniform must be in \(0, 1\]"):
        make_config("test", algo="td3", **{"curriculum.pool": 64, "curriculum.uniform": 0})


@pytest.mark.slow
def test_a_training_run_with_both_levers_fills_the_pool_and_logs_them():
    from irm_nav.training.metrics import summarize_call
    from irm_nav.training.trainer import device_trainer

    config = make_config("test", algo="td3", **{"curriculum.pool": 32, "privileged.shaping": 1.0})
    trainer = device_trainer(config)
    state, metrics = jax.jit(trainer.train)(jax.random.PRNGKey(0))
    pool = state.curriculum
    # each fresh episode that ended joined the ring once: the filled slots count them (up to the pool's size)
    fresh = float(np.sum(metrics["count/episodes"]) - np.sum(metrics["count/curriculum_episodes"]))
    assert fresh > 0 and int(np.sum(np.asarray(pool.tries) > 0)) == min(32, int(fresh))
    assert np.sum(metrics["count/curriculum_episodes"]) > 0  # the pool was replayed
    assert np.sum(metrics["count/curriculum_goals"]) <= np.sum(metrics["count/curriculum_episodes"])
    np.testing.assert_allclose(metrics["curriculum/filled"][-1], np.mean(np.asarray(pool.tries) > 0))
    last = summarize_call({k: v[-1] for k, v in metrics.items()})
    assert last["reward/shaping"] != 0 and "reward/goal" in last  # the shaping term is logged beside the task's terms
    assert last["curriculum/episodes"] == metrics["count/curriculum_episodes"][-1]
