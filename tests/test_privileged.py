"""Privileged training (irm_nav/agents/privileged.py): the geodesic table against the straight
line of an empty arena and the fine-grid shortest paths of a maze, the shaping term against
its closed form (it telescopes to k times the start's geodesic distance), an actor's inputs
that carry no map, and the settings that stop with one line."""

import dataclasses

import jax
import numpy as np
import pytest
from jax import numpy as jp

from irm_nav.agents.privileged import GeodesicTable, Shaped
from irm_nav.evaluation.geodesic import FreeSpaceGrid
from irm_nav.training.config import make_config
from irm_nav.training.trainer import device_trainer
from irm_nav.typed_config import ConfigError


def free_pairs(env, n, seed):
    keys = jax.random.split(jax.random.PRNGKey(seed), n)
    starts, goals = jax.jit(jax.vmap(env.sample_start_goal))(keys)
    return np.asarray(starts), np.asarray(goals)


def test_in_an_empty_arena_the_geodesic_is_the_straight_line(get_env):
    env = get_env("empty").env
    table = GeodesicTable(env, 0.25)
    starts, goals = free_pairs(env, 200, 0)
    got = np.asarray(jax.vmap(lambda a, b: table.distance(a, b, 0))(jp.asarray(starts), jp.asarray(goals)))
    straight = np.linalg.norm(goals - starts, axis=-1)
    # the goal stands for its cell's centre (at most half a cell diagonal away) and 16-neighbour moves add at most 2.7 %
    assert np.all(np.abs(got - straight) <= 0.5 * 0.25 * np.sqrt(2) + 0.03 * straight + 1e-3)
    assert np.median(np.abs(got - straight)) < 0.1


def test_in_the_maze_it_matches_the_fine_grid_shortest_paths(get_env):
    env = get_env("static_maze").env
    table = GeodesicTable(env, 0.25)
    starts, goals = free_pairs(env, 300, 1)
    got = np.asarray(jax.vmap(lambda a, b: table.distance(a, b, 0))(jp.asarray(starts), jp.asarray(goals)))
    fine = FreeSpaceGrid(env, 0.05).shortest_paths(starts, goals)
    ok = np.isfinite(fine)
    assert ok.mean() > 0.95
    error = np.abs(got[ok] - fine[ok])
    assert np.median(error) < 0.1 and np.quantile(error, 0.95) < 0.35 and error.max() < 0.5, (np.median(error), np.quantile(error, 0.95), error.max())
    detour = fine[ok] > 1.3 * np.linalg.norm(goals - starts, axis=-1)[ok]
    assert detour.sum() > 20  # the maze's detours are in the check: the table is not the straight line there
    assert np.all(got[ok][detour] > 1.2 * np.linalg.norm(goals - starts, axis=-1)[ok][detour])


def test_the_shaping_term_is_potential_based_and_telescopes(get_env):
    c = get_env("empty")
    env, k = c.env, 2.0
    table = GeodesicTable(env, 0.25)
    shaped = Shaped(env, table, k, 1.0)  # undiscounted: the terms of an episode sum to k * (phi(s_T) - phi(s_0))
    state = jax.jit(env.reset_to)(jp.array([-3.0, -3.0]), jp.float32(np.pi / 4), jp.array([2.0, 2.0]))
    plain_step, step = jax.jit(env.step), jax.jit(shaped.step)
    distance = jax.jit(lambda s: table.distance(s.pipeline_state.qpos[:2], jp.array([2.0, 2.0]), 0))
    d0 = float(distance(state))
    total, plain = 0.0, state
    for _ in range(200):
        nxt, plain_nxt = step(state, jp.array([1.0, 0.0])), plain_step(plain, jp.array([1.0, 0.0]))
        # the actor's inputs carry no map: the observation is the plain env's, bit for bit
        np.testing.assert_array_equal(np.asarray(nxt.obs), np.asarray(plain_nxt.obs))
        phi = lambda s: -float(distance(s))
        expected = k * ((0.0 if float(nxt.done) else phi(nxt)) - phi(state))
        np.testing.assert_allclose(float(nxt.reward) - float(plain_nxt.reward), expected, atol=1e-4)
        np.testing.assert_allclose(float(nxt.metrics["reward/shaping"]), expected, atol=1e-4)
        total += float(nxt.metrics["reward/shaping"])
        state, plain = nxt, plain_nxt
        if float(nxt.done):
            break
    assert float(state.info["outcome"]) == 1  # it drove straight to the goal
    np.testing.assert_allclose(total, k * d0, rtol=1e-4)  # phi(goal state) = 0: the sum is k times the start's distance
    np.testing.assert_allclose(d0, np.hypot(5.0, 5.0), atol=0.25)


@pytest.mark.slow  # a training iteration
def test_the_trained_actor_sees_the_robots_observation_only():
    config = make_config("test", algo="td3", **{"privileged.shaping": 1.0})
    trainer = device_trainer(config)
    plain = device_trainer(make_config("test", algo="td3"))
    shapes = lambda t: jax.tree.map(lambda x: x.shape, jax.eval_shape(t.init, jax.random.PRNGKey(0)).learner)
    assert shapes(trainer) == shapes(plain)  # the same networks: nothing of the map enters them
    assert isinstance(trainer.agent.env.env, Shaped) and not isinstance(plain.agent.env.env, Shaped)


def test_shaping_without_a_map_stops_with_one_line(get_env):
    with pytest.raises(ConfigError, match="privileged.shaping needs a map, but scene 'random_boxes' moves its obstacles"):
        GeodesicTable(get_env("random_boxes").env, 0.25)
    with pytest.raises(ConfigError, match=r"takes \d+ MB > privileged.table_mb=1; choose a coarser privileged.resolution"):
        GeodesicTable(get_env("empty").env, 0.25, table_mb=1)
    with pytest.raises(ConfigError, match="shaping must be >= 0"):
        make_config("test", algo="td3", **{"privileged.shaping": -1})


@pytest.mark.slow  # whole test episodes
def test_the_teacher_drives_the_maze_to_its_goals(get_env):
    from irm_nav.agents.privileged import Teacher
    from irm_nav.evaluation import protocol

    env = get_env("static_maze").env
    teacher = Teacher(env, 0.25, 1024)
    test_set = protocol.make_test_set(env, 3_000_017, 60)  # validation pairs
    policy = protocol.StatePolicy(lambda states, context, key: jax.vmap(teacher.act)(states.pipeline_state))
    outcome = np.asarray(jax.jit(lambda keys: protocol.run_episodes(env, policy, keys))(test_set.keys)["outcome"])
    detour = test_set.shortest > 1.3 * np.linalg.norm(test_set.goal - test_set.start, axis=-1)
    assert np.mean(outcome == 1) >= 0.95 and detour.sum() >= 10 and np.mean(outcome[detour] == 1) >= 0.9, (np.mean(outcome == 1), detour.sum())


def test_the_taught_actor_loss_by_hand():
    from irm_nav.agents import losses

    obs = jp.array([[1.0, 0.0], [0.0, 2.0], [1.0, 1.0]])
    actor = lambda p, o: jp.tanh(o @ p)  # (3, 2) actions
    critic = lambda c, o, a: jp.stack([jp.sum(o * a, axis=-1) * c])  # one head: Q = c * <o, a>
    params, teacher = jp.array([[0.5, -0.2], [0.1, 0.3]]), jp.array([[1.0, 0.0], [0.0, -1.0], [0.5, 0.5]])
    a = np.tanh(np.asarray(obs) @ np.asarray(params))
    q = 2.0 * np.sum(np.asarray(obs) * a, axis=-1)
    loss, imitation = losses.taught_actor_loss(params, actor, 2.0, critic, obs, teacher, 0.7)
    np.testing.assert_allclose(imitation, np.mean(np.sum((a - np.asarray(teacher)) ** 2, axis=-1)), rtol=1e-6)
    np.testing.assert_allclose(loss, -np.mean(q) / np.mean(np.abs(q)) + 0.7 * imitation, rtol=1e-6)
    # at weight 0 the gradient is the plain policy gradient's, scaled by 1 / mean |Q|
    g_taught = jax.grad(lambda p: losses.taught_actor_loss(p, actor, 2.0, critic, obs, teacher, 0.0)[0])(params)
    g_plain = jax.grad(lambda p: losses.actor_loss(p, actor, 2.0, critic, obs))(params)
    np.testing.assert_allclose(g_taught, g_plain / np.mean(np.abs(q)), rtol=1e-5)


@pytest.mark.slow  # a training iteration
def test_the_replay_keeps_the_teachers_label_of_the_state_acted_in():
    from irm_nav.agents.replay import Transition, n_step

    config = make_config("test", algo="td3", **{"privileged.teacher": 1.0, "agent.n_step": 1})
    trainer = device_trainer(config)
    agent = trainer.agent
    state = jax.jit(trainer.init)(jax.random.PRNGKey(0))
    labels = jax.vmap(agent.teacher.act)(state.env_state.pipeline_state)
    after, _ = jax.jit(agent.iteration)(state)
    stored = after.buffer.experience.teacher_action[0, : config.num_envs]
    np.testing.assert_allclose(stored, labels, atol=1e-5)
    assert np.abs(np.asarray(labels)).max() <= 1.0 and np.std(np.asarray(labels)) > 0  # actions, and not all alike
    # an n-step transition keeps the label of its first step
    window = Transition(*(jp.zeros((3, 2)) for _ in range(8)), teacher_action=jp.arange(12.0).reshape(3, 2, 2))
    np.testing.assert_array_equal(n_step(window, jp.zeros((3, 2)), 0.9).teacher_action, np.arange(4.0).reshape(2, 2))


def test_td3_teacher_is_td3_with_the_confirmed_teacher_settings():
    named = make_config("cpu", algo="td3_teacher")
    by_fields = make_config("cpu", algo="td3", **{"privileged.teacher": 1.0, "privileged.teacher_steps": 120_000})
    assert named.privileged.teacher == 1.0 and dataclasses.replace(named, algo="td3") == by_fields


def test_bad_teacher_settings_stop_with_one_line(get_env):
    from irm_nav.agents.privileged import Teacher

    with pytest.raises(ConfigError, match="privileged.teacher takes the memoryless TD3 learner .*not sac"):
        make_config("test", algo="sac", **{"privileged.teacher": 1.0})
    with pytest.raises(ConfigError, match="not td3 with agent.recurrent"):
        make_config("test", algo="td3", **{"privileged.teacher": 1.0, "agent.recurrent": "gru", "agent.batch_size": 64, "agent.sequence": 8,
                                           "agent.burn_in": 2, "agent.n_step": 3})
    with pytest.raises(ConfigError, match="privileged.teacher needs a map, but scene 'dynamic_obstacles'"):
        Teacher(get_env("dynamic_obstacles").env, 0.25, 1024)
