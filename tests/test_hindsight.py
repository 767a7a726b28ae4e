"""Hindsight relabelling (irm_nav/agents/hindsight.py): a relabelled copy against the env's own
observation and reward for the goal it is given, the future goals drawn within the episode,
the replay of a run holding copies whose rewards match their goal distances, and the
settings that stop with one line."""

import jax
import numpy as np
import pytest
from jax import numpy as jp

from irm_nav.agents.hindsight import Hindsight, Record
from irm_nav.agents.replay import Transition
from irm_nav.envs import observation
from irm_nav.training.config import make_config
from irm_nav.training.trainer import device_trainer
from irm_nav.typed_config import ConfigError

N, H = 3, 4


@pytest.fixture(scope="module")
def env(get_env):
    return get_env("empty", normalize_obs=True).env


def window(env, positions, done, collision=None, dense=0.5):
    """A window of H steps: robots at `positions` (H + 1, n, 2) facing +x, episode ends `done` (H, n)."""
    positions = jp.asarray(positions, jp.float32)
    n = positions.shape[1]
    obs = jp.zeros((H, n, env.observation_size)).at[..., : env.config.n_bins].set(0.7)
    zero = jp.zeros((H, n))
    t = Transition(obs, jp.zeros((H, n, 2)), zero - 1.0, zero, obs + 0.1, zero, zero + 0.99, obs + 0.1)
    collision = zero if collision is None else jp.asarray(collision, jp.float32)
    return Record(t, positions[:-1], zero, positions[1:], zero, jp.asarray(done, jp.float32), collision, -100.0 * collision, zero + dense)


def goal_features(env, position, yaw, goal):
    """The env's own (normalised) goal distance and heading error for a pose and a goal."""
    raw, _ = observation.build(env.config, jp.zeros(env.config.n_bins), jp.asarray(position), jp.float32(yaw), jp.asarray(goal), jp.zeros(2),
                               env.arena_diagonal)
    return np.asarray(raw)[env.config.n_bins : env.config.n_bins + 2]


def test_a_copy_carries_the_env_observation_and_reward_for_its_new_goal(env):
    her = Hindsight(H, env, N)
    # env 0 drives +x in 1 m steps; env 1 steps 0.2 m (its k = 1 goal is within the goal radius); env 2 ends its episode at step 0
    x = np.arange(H + 1, dtype=np.float32)
    positions = np.stack([np.stack([x, 0 * x], -1), np.stack([0.2 * x, 1 + 0 * x], -1), np.stack([x, 2 + 0 * x], -1)], axis=1)
    done = np.zeros((H, N)); done[0, 2] = 1
    w = window(env, positions, done)
    for seed in range(6):
        copy = her.relabel(w, jax.random.PRNGKey(seed))
        for e in range(2):
            # the goal is a position the robot reached 1 .. H - 1 steps later in the episode
            d = np.linalg.norm(np.asarray(copy.next_obs[e, 20]) * env.arena_diagonal)  # the new goal's distance at s_t+1
            k = int(round(float(np.asarray(copy.obs[e, 20]) * env.arena_diagonal) / (1.0 if e == 0 else 0.2)))
            assert 1 <= k <= H - 1
            goal = positions[k, e]
            np.testing.assert_allclose(copy.obs[e, 20:22], goal_features(env, positions[0, e], 0.0, goal), atol=1e-6)
            np.testing.assert_allclose(copy.next_obs[e, 20:22], goal_features(env, positions[1, e], 0.0, goal), atol=1e-6)
            # the rest of the observation is the step's own (the lidar, the command)
            np.testing.assert_array_equal(np.delete(np.asarray(copy.obs[e]), [20, 21]), np.delete(np.asarray(w.transition.obs[0, e]), [20, 21]))
            reached = d < env.config.goal_radius
            assert float(copy.reward[e]) == pytest.approx(100.0 if reached else 0.5) and float(copy.terminal[e]) == float(reached)
        # env 2 ended its episode at the copied step: no later goal is its own, so the copy is the step itself
        np.testing.assert_array_equal(copy.obs[2], w.transition.obs[0, 2])
        assert float(copy.reward[2]) == -1.0


def test_a_collision_stays_a_collision_under_any_goal(env):
    her = Hindsight(H, env, N)
    positions = np.zeros((H + 1, N, 2), np.float32) + np.arange(H + 1, dtype=np.float32)[:, None, None] * 0.1
    collision = np.zeros((H, N)); collision[0] = 1
    copy = her.relabel(window(env, positions, np.zeros((H, N)), collision), jax.random.PRNGKey(0))
    np.testing.assert_allclose(copy.reward, -100.0)  # no goal reward, no dense terms on a collision step
    np.testing.assert_allclose(copy.terminal, 1.0)


def test_future_goals_are_uniform_over_the_steps_left_in_the_episode(env):
    n = 6000
    her = Hindsight(H, env, n)
    positions = np.broadcast_to(np.arange(H + 1, dtype=np.float32)[:, None, None] * np.array([1.0, 0.0], np.float32), (H + 1, n, 2))
    done = np.zeros((H, n)); done[2] = 1  # the episode ends with step 2: s_t+1 and s_t+2 are in it, s_t+3 is not: k is 1 or 2
    copy = her.relabel(window(env, positions, done), jax.random.PRNGKey(1))
    k = np.round(np.asarray(copy.obs[:, 20]) * env.arena_diagonal).astype(int)
    assert set(np.unique(k)) == {1, 2} and abs(np.mean(k == 1) - 0.5) < 0.03


@pytest.mark.slow  # a training iteration
def test_a_runs_replay_holds_copies_whose_rewards_match_their_goals():
    config = make_config("test", algo="td3", **{"agent.hindsight": 6, "agent.n_step": 1, "env.reward_mode": "sparse", "agent.learning_starts": 10_000})
    trainer = device_trainer(config)
    state = jax.jit(trainer.init)(jax.random.PRNGKey(0))
    step = jax.jit(trainer.agent.iteration)
    for _ in range(40):
        state, _ = step(state)
    n = config.num_envs
    # per iteration the step's own n transitions, then (from the 6th on, with a full window) its n copies
    items = jax.tree.map(lambda x: np.asarray(x[0, : (40 + 35) * n]), state.buffer.experience)
    assert int(state.buffer.current_index) == 75 * n
    cfg = trainer.env.config
    distance = items.next_obs[:, cfg.n_bins] * trainer.env.arena_diagonal
    reached = (items.reward == 100.0)
    assert reached.sum() > 0  # hindsight goals are reached, where the task's never were in 40 random steps
    np.testing.assert_array_less(distance[reached], cfg.goal_radius)
    assert np.all(items.terminal[reached] == 1)


def test_bad_hindsight_settings_stop_with_one_line():
    with pytest.raises(ConfigError, match="hindsight relabels one-step transitions .* n_step=1"):
        make_config("test", algo="td3", **{"agent.hindsight": 8})
    with pytest.raises(ConfigError, match=r"hindsight must be 0 \(off\) or >= 2"):
        make_config("test", algo="td3", **{"agent.hindsight": 1, "agent.n_step": 1})
