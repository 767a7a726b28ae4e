"""Reward, collision, goal, timeout and observation layout, on hand-placed robots."""

import math

import jax
import numpy as np
import pytest
from jax import numpy as jp

from irm_nav import envs
from irm_nav.envs import robot
from tests.conftest import place

STOP = jp.array([-1.0, 0.0])  # v = 0, w = 0
FORWARD = jp.array([1.0, 0.0])  # v = v_max
TURN = jp.array([-1.0, 1.0])  # turn in place, left


@pytest.fixture(scope="module")
def empty(get_env):
    return get_env("empty")


def start(c, x, y, yaw, goal=(0.0, 0.0), step_count=0):
    return place(c.env, c.reset(jax.random.PRNGKey(0)), x, y, yaw, goal, step_count)


# Inner faces of the empty arena's walls are at +-4.95 m. Footprint: 0.1875 m ahead of the
# axle, 0.2675 m behind it, 0.1905 m to each side.


def test_goal_reached(empty):
    s = empty.step(start(empty, 0.0, 0.0, 0.3, goal=(0.2, 0.1)), STOP)
    assert s.info["outcome"] == envs.GOAL and s.done == 1 and s.info["truncation"] == 0
    assert s.reward == pytest.approx(100.0) and s.metrics["goal"] == 1


def test_no_goal_just_outside_radius(empty):
    s = empty.step(start(empty, 0.0, 0.0, 0.3, goal=(0.31, 0.0)), STOP)
    assert s.info["outcome"] == envs.RUNNING and s.done == 0


def test_collision_front_when_driving_into_a_wall(empty):
    s = start(empty, 4.95 - 0.1875 - 0.15, 0.0, 0.0, goal=(-3.0, 0.0))
    outcomes = []
    for _ in range(5):
        s = empty.step(s, FORWARD)
        outcomes.append(int(s.info["outcome"]))
        if s.done:
            break
    assert outcomes[-1] == envs.COLLISION and outcomes[0] == envs.RUNNING
    assert s.reward == pytest.approx(-100.0) and s.metrics["collision"] == 1 and s.info["truncation"] == 0


@pytest.mark.parametrize(
    "x, y, yaw, hit",
    [
        (0.0, 4.95 - 0.1905 + 0.01, 0.0, True),  # left side 1 cm into the north wall
        (0.0, 4.95 - 0.1905 - 0.02, 0.0, False),  # left side 2 cm clear
        (0.0, -4.95 + 0.1905 - 0.01, 0.0, True),  # right side into the south wall
        (-4.95 + 0.2675 - 0.01, 0.0, 0.0, True),  # back into the west wall
        (-4.95 + 0.2675 + 0.02, 0.0, 0.0, False),  # back 2 cm clear
        (4.95 - 0.1875 + 0.01, 0.0, 0.0, True),  # front into the east wall
    ],
)
def test_collision_anywhere_around_the_footprint(empty, x, y, yaw, hit):
    s = empty.step(start(empty, x, y, yaw, goal=(0.0, 0.0)), STOP)
    assert bool(s.info["outcome"] == envs.COLLISION) == hit


def test_turning_in_place_with_back_to_wall_is_a_collision(empty):
    # back 5 cm from the west wall; the front lidar cannot see it, but the rear corners
    # (0.328 m from the axle) sweep into it as the robot turns
    s = start(empty, -4.95 + 0.2675 + 0.05, 0.0, 0.0, goal=(3.0, 0.0))
    s = empty.step(s, STOP)
    assert s.info["outcome"] == envs.RUNNING and s.info["min_range"] > 3.0
    for _ in range(10):
        s = empty.step(s, TURN)
        if s.done:
            break
    assert s.info["outcome"] == envs.COLLISION


def test_timeout_is_a_truncation(empty):
    max_steps = empty.env.config.max_steps
    s = start(empty, 0.0, 0.0, 0.0, goal=(3.0, 3.0), step_count=max_steps - 2)
    s = empty.step(s, STOP)
    assert s.done == 0 and s.info["step_count"] == max_steps - 1
    s = empty.step(s, STOP)
    assert s.done == 1 and s.info["truncation"] == 1 and s.info["outcome"] == envs.TIMEOUT
    assert s.metrics["timeout"] == 1 and s.metrics["goal"] == 0 and s.metrics["collision"] == 0


def test_dense_reward_terms(empty):
    s = start(empty, 4.0, 0.0, 0.0, goal=(-3.0, 0.0))  # 0.95 m from the east wall, facing it
    action = jp.array([0.2, -0.4])
    s = empty.step(s, action)
    v, w = 0.6, -0.4
    r3 = max(1.0 - float(s.info["min_range"]), 0.0)
    assert 0.0 < r3 < 0.5
    assert float(s.reward) == pytest.approx(v / 2 - abs(w) / 2 - r3 / 2, abs=1e-5)
    assert float(s.metrics["reward/obstacle"]) == pytest.approx(-r3 / 2, abs=1e-5)


def test_sparse_reward(get_env):
    c = get_env("empty", reward_mode="sparse")
    s = c.step(start(c, 0.0, 0.0, 0.0, goal=(3.0, 0.0)), FORWARD)
    assert s.reward == 0.0 and s.done == 0
    s = c.step(start(c, 0.0, 0.0, 0.0, goal=(0.1, 0.0)), STOP)
    assert s.reward == 100.0


def test_observation_layout_and_heading_wrap(empty):
    n = empty.env.config.n_bins
    # yaw 3.0 rad, goal bearing -3.0 rad: the raw difference -6.0 wraps to 2*pi - 6
    x, y, yaw = 0.0, 0.0, 3.0
    goal = (2.0 * math.cos(-3.0), 2.0 * math.sin(-3.0))
    s = start(empty, x, y, yaw, goal=goal)
    action = jp.array([0.0, 0.5])
    s = empty.step(s, STOP)
    s = empty.step(s, action)
    obs = np.asarray(s.obs)
    pos, yaw_now = (np.asarray(v) for v in empty.env.base_pose(s.pipeline_state))
    to_goal = np.asarray(goal) - pos
    expected_heading = math.atan2(math.sin(math.atan2(to_goal[1], to_goal[0]) - yaw_now), math.cos(math.atan2(to_goal[1], to_goal[0]) - yaw_now))
    assert obs.shape == (n + 4,) == (empty.env.observation_size,)
    assert obs[n] == pytest.approx(np.linalg.norm(to_goal), abs=1e-5)
    assert obs[n + 1] == pytest.approx(expected_heading, abs=1e-5)
    assert abs(obs[n + 1] - (2 * math.pi - 6.0)) < 0.1  # it moved a little, but stayed wrapped
    np.testing.assert_allclose(obs[n + 2 :], [0.5, 0.5], atol=1e-6)  # previous (v, w)
    ranges = np.asarray(empty.lidar(s.pipeline_state, jax.random.PRNGKey(0)))
    np.testing.assert_allclose(obs[:n], ranges.reshape(n, -1).min(axis=1), atol=1e-6)


def test_normalized_observation(get_env):
    raw, scaled = get_env("empty"), get_env("empty", normalize_obs=True)
    key = jax.random.PRNGKey(5)
    a, b = np.asarray(raw.reset(key).obs), np.asarray(scaled.reset(key).obs)
    n = 20
    np.testing.assert_allclose(b[:n], a[:n] / 10.0, rtol=1e-6)
    np.testing.assert_allclose(b[n], a[n] / np.hypot(10, 10), rtol=1e-6)
    np.testing.assert_allclose(b[n + 1], a[n + 1] / np.pi, rtol=1e-6)
    assert np.abs(b).max() <= 1.0


def test_action_mapping():
    v, w = robot.action_to_command(jp.array([[-1.0, -1.0], [0.0, 0.5], [1.0, 1.0], [3.0, -7.0]]), 1.0, 1.0)
    np.testing.assert_allclose(np.asarray(v), [0.0, 0.5, 1.0, 1.0])
    np.testing.assert_allclose(np.asarray(w), [-1.0, 0.5, 1.0, -1.0])
