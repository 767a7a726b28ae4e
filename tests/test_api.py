"""The environment API: registry, errors, Brax compatibility, determinism, batched rollouts."""

from pathlib import Path

import jax
import mujoco
import numpy as np
import pytest
from brax import envs as brax_envs
from brax.envs.wrappers import training as brax_training
from jax import numpy as jp

from irm_nav import envs
from irm_nav.typed_config import ConfigError
from irm_nav.envs.wrappers import AutoReset


def test_names_and_defaults():
    assert envs.names()[0] == "static_maze"
    assert set(envs.names()) == {"static_maze", "random_boxes", "empty", "dynamic_obstacles", "procedural_maze", "trap_probe"}
    cfg = envs.default_config("static_maze")
    assert (cfg.lidar_beams, cfg.n_bins, cfg.lidar_max_range, cfg.max_steps, cfg.dynamics) == (180, 20, 10.0, 300, "planar")


@pytest.mark.parametrize(
    "name, overrides, message",
    [
        ("maze", {}, "unknown environment 'maze'; choose one of: static_maze, random_boxes, empty, dynamic_obstacles, procedural_maze"),
        ("static_maze", {"maze_cells": 4}, "unknown field 'maze_cells' for NavConfig; valid fields: "),
        ("procedural_maze", {"layouts": "val"}, "layouts='val' is not valid; choose one of: 'train', 'test'"),
        ("procedural_maze", {"maze_cells": 10}, "maze_cells=10 leaves 0.90 m corridors; start and goal clearances need 1.00 m"),
        ("dynamic_obstacles", {"num_obstacles": (2, 9)}, "num_obstacles (2, 9) asks for more than the 8 obstacles of scene 'dynamic_obstacles'"),
        ("dynamic_obstacles", {"obstacle_speed": "0.5,0.1"}, "obstacle_speed must satisfy 0.0 <= low <= high, got (0.5, 0.1)"),
        ("dynamic_obstacles", {"mjcf": "static_maze", "num_obstacles": (0, 0)}, "scene 'static_maze' has walls inside the arena; dynamic_obstacles keeps"),
        ("static_maze", {"beams": 10}, "unknown field 'beams' for NavConfig; valid fields: "),
        ("static_maze", {"v_max": "fast"}, "v_max must be a number, got 'fast'"),
        ("static_maze", {"max_steps": 2.5}, "max_steps must be an integer, got 2.5"),
        ("static_maze", {"dynamics": "flying"}, "dynamics='flying' is not valid; choose one of: 'planar', 'wheeled'"),
        ("static_maze", {"max_steps": 0}, "max_steps must be >= 1, got 0"),
        ("static_maze", {"goal_dist_min": 5.0, "goal_dist_max": 2.0}, "goal_dist_min (5.0) must be <= goal_dist_max (2.0)"),
        ("static_maze", {"mjcf": "nowhere"}, "mjcf 'nowhere' not found in"),
        ("static_maze", {"normalize_obs": "perhaps"}, "normalize_obs must be a bool (true/false), got 'perhaps'"),
    ],
)
def test_make_errors_are_one_clear_line(name, overrides, message):
    with pytest.raises(ConfigError) as error:
        envs.make(name, **overrides)
    text = str(error.value)
    assert message in text and "\n" not in text


def test_malformed_scene_file_names_file_and_mujoco_message(tmp_path):
    bad = tmp_path / "broken.xml"
    bad.write_text("<mujoco><worldbody><geom type='box' size='1 1'/></worldbody>")
    with pytest.raises(ConfigError) as error:
        envs.make("static_maze", mjcf=str(bad))
    assert str(bad) in str(error.value) and "XML" in str(error.value)


def test_custom_scene_written_anywhere_includes_the_package_assets(tmp_path):
    # docs/examples/one_wall.xml includes arena.xml and p3dx.xml by name; copied elsewhere,
    # it still loads, with the arena's outer walls and its own wall where the file puts it
    scene = tmp_path / "elsewhere" / "one_wall.xml"
    scene.parent.mkdir()
    scene.write_text((Path(__file__).parents[1] / "docs" / "examples" / "one_wall.xml").read_text())
    env = envs.make("empty", mjcf=str(scene))
    assert len(env.obstacles.geom_ids) == len(envs.make("empty").obstacles.geom_ids) + 1
    data = mujoco.MjData(env.mj_model)
    mujoco.mj_forward(env.mj_model, data)
    geom = np.zeros(1, np.int32)
    # a horizontal ray from the origin at wall height, robot excluded: the wall's west face
    distance = mujoco.mj_ray(env.mj_model, data, np.array([0, 0, 0.25]), np.array([1.0, 0, 0]), np.array([1, 0, 0, 0, 0, 0], np.uint8),
                             1, env.mj_model.body("base").id, geom)
    assert abs(distance - 1.95) < 1e-6 and env.mj_model.geom(geom[0]).name == "wall"
    state = jax.jit(env.reset)(jax.random.PRNGKey(0))
    assert np.isfinite(np.asarray(state.obs)).all()


def test_unknown_include_is_one_line(tmp_path):
    scene = tmp_path / "bad_include.xml"
    scene.write_text('<mujoco><include file="arena.xml"/><include file="nowhere.xml"/></mujoco>')
    with pytest.raises(ConfigError) as error:
        envs.make("empty", mjcf=str(scene))
    assert "nowhere.xml" in str(error.value) and "arena.xml, p3dx.xml" in str(error.value) and "\n" not in str(error.value)


def test_string_overrides_are_parsed():
    cfg = envs.make("empty", lidar_beams="40", n_bins="10", normalize_obs="true", v_max="0.5").config
    assert (cfg.lidar_beams, cfg.n_bins, cfg.normalize_obs, cfg.v_max) == (40, 10, True, 0.5)


def test_brax_registry_and_interface(get_env):
    env = brax_envs.get_environment("static_maze", max_steps=10)
    assert isinstance(env, envs.NavEnv) and isinstance(env, brax_envs.Env)
    assert env.config.max_steps == 10 and env.observation_size == 24 and env.action_size == 2
    c = get_env("static_maze")
    assert c.env.mj_model.nq == 3 and c.env.mj_model.nu == 3  # planar base: x, y, yaw servos
    assert get_env("empty", dynamics="wheeled").env.mj_model.nq == 9  # free base + two wheels


def rollout(env, key, steps, num_envs):
    """(final state, per-step done and outcome) of a random-action rollout with auto-reset."""
    k_reset, k_act = jax.random.split(key)
    state = jax.vmap(env.reset)(jax.random.split(k_reset, num_envs))

    def body(state, k):
        action = jax.random.uniform(k, (num_envs, 2), minval=-1.0, maxval=1.0).at[:, 0].set(0.8)
        state = jax.vmap(env.step)(state, action)
        return state, (state.done, state.info["outcome"], state.info["step_count"], state.obs)

    return jax.lax.scan(body, state, jax.random.split(k_act, steps))


@pytest.fixture(scope="module")
def auto_rollout(get_env):
    env = AutoReset(get_env("static_maze").env)
    return jax.jit(lambda key: rollout(env, key, 60, 64))


def test_vmapped_rollout_with_auto_reset(auto_rollout):
    final, (done, outcome, steps, obs) = auto_rollout(jax.random.PRNGKey(0))
    done, outcome, steps = np.asarray(done), np.asarray(outcome), np.asarray(steps)
    assert done.shape == (60, 64) and np.isfinite(np.asarray(obs)).all()
    assert done.sum() >= 10  # driving forward at random in a maze: many crashes and some goals
    assert set(np.unique(outcome[done > 0])) <= {envs.GOAL, envs.COLLISION, envs.TIMEOUT}
    # the step after an episode ends is step 1 of a new episode
    t, i = np.nonzero(done[:-1] > 0)
    assert (steps[t + 1, i] == 1).all()
    # each environment's episodes start somewhere new (fresh start/goal, not a replay)
    start_distance = np.asarray(obs)[t + 1, i, 20]
    for env_index in np.unique(i):
        distances = start_distance[i == env_index]
        assert len(np.unique(distances)) == len(distances)


def test_same_key_same_trajectory_bit_for_bit(auto_rollout):
    a = jax.tree.map(np.asarray, auto_rollout(jax.random.PRNGKey(3)))
    b = jax.tree.map(np.asarray, auto_rollout(jax.random.PRNGKey(3)))
    c = jax.tree.map(np.asarray, auto_rollout(jax.random.PRNGKey(4)))
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        np.testing.assert_array_equal(x, y)
    assert not np.array_equal(a[1][3], c[1][3])


def test_brax_training_wrappers_accept_the_env(get_env):
    env = brax_training.wrap(get_env("empty").env, episode_length=20)
    state = jax.jit(env.reset)(jax.random.split(jax.random.PRNGKey(0), 4))
    step = jax.jit(env.step)
    for _ in range(25):
        state = step(state, jp.tile(jp.array([-1.0, 0.3]), (4, 1)))  # turn in place: no crash, no goal
    # Brax counted its own episodes of 20 steps and restarted them; our step counter restarted too
    assert np.asarray(state.info["steps"]).tolist() == [5.0] * 4
    assert np.asarray(state.info["step_count"]).tolist() == [5] * 4
    assert np.asarray(state.info["episode_metrics"]["length"]).tolist() == [5.0] * 4
