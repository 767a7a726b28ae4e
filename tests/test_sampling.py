"""Start / goal / box sampling, checked against a numpy clearance oracle."""

import jax
import mujoco
import numpy as np
import pytest

from irm_nav import envs
from irm_nav.envs import geometry
from irm_nav.envs import robot

N = 10_000


def robot_overrides(name: str) -> dict:
    """The env overrides of robot `name`: none for the P3DX, so that its envs are the ones the other tests build."""
    return {} if name == "p3dx" else {"robot": name}


def numpy_clearance(model: mujoco.MjModel, points: np.ndarray, movable=False) -> np.ndarray:
    """Distance from points to the nearest static box wall, computed plainly."""
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    best = np.full(len(points), np.inf)
    for g in range(model.ngeom):
        if model.geom_group[g] != 0:
            continue
        rot = data.geom_xmat[g].reshape(3, 3)[:2, :2]
        local = (points - data.geom_xpos[g, :2]) @ rot
        q = np.abs(local) - model.geom_size[g, :2]
        d = np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(axis=1), 0)
        best = np.minimum(best, d)
    return best


@pytest.mark.parametrize("robot_name", robot.ROBOTS)
@pytest.mark.parametrize("name", envs.names())
def test_start_goal_samples(get_env, name, robot_name):
    c = get_env(name, **robot_overrides(robot_name))
    env, cfg = c.env, c.env.config
    starts, goals = (np.asarray(x) for x in jax.jit(jax.vmap(env.sample_start_goal))(jax.random.split(jax.random.PRNGKey(0), N)))
    assert numpy_clearance(env.mj_model, starts).min() >= cfg.start_clearance - 1e-5
    assert numpy_clearance(env.mj_model, goals).min() >= cfg.goal_clearance - 1e-5
    distance = np.linalg.norm(goals - starts, axis=1)
    assert distance.min() >= cfg.goal_dist_min - 1e-4 and distance.max() <= cfg.goal_dist_max + 1e-4
    assert (goals >= env.arena_lo).all() and (goals <= env.arena_hi).all()
    # inside the start / goal regions (the arena where none is set)
    assert (starts >= env.start_lo - 1e-5).all() and (starts <= env.start_hi + 1e-5).all()
    assert (goals >= env.goal_lo - 1e-5).all() and (goals <= env.goal_hi + 1e-5).all()
    # spread over the whole region, not a few favourite spots: at least 60 of its cells
    # (a 1 m grid on the arena, finer where a region is small) are visited
    cell = min(1.0, float(np.sqrt(np.prod(env.start_hi - env.start_lo) / 120)))
    cells = np.unique(np.floor(starts / cell).astype(int), axis=0)
    assert len(cells) >= 60
    # the footprint is clear of every wall at any yaw (start clearance exceeds its reach from the axle)
    (cx, cy), (hx, hy) = env.robot.footprint_center, env.robot.footprint_half
    assert cfg.start_clearance > np.hypot(abs(cx) + hx, abs(cy) + hy)


@pytest.mark.parametrize("robot_name", robot.ROBOTS)
def test_reset_never_starts_in_collision(get_env, robot_name):
    for name in envs.names():
        c = get_env(name, **robot_overrides(robot_name))
        states = c.reset_batch(jax.random.split(jax.random.PRNGKey(1), 256))
        collided = jax.jit(jax.vmap(c.env.in_collision))(states.pipeline_state)
        assert not np.asarray(collided).any()
        assert (np.asarray(states.info["distance_to_goal"]) >= c.env.config.goal_dist_min - 1e-4).all()


def test_boxes_replaced_every_episode_away_from_start_and_goal(get_env):
    c = get_env("random_boxes")
    env = c.env
    states = c.reset_batch(jax.random.split(jax.random.PRNGKey(2), 512))
    data = states.pipeline_state
    boxes = [env.mj_model.body(f"box{i}").mocapid[0] for i in range(4)]
    box_xy = np.asarray(data.mocap_pos)[:, boxes, :2]  # (512, 4, 2)
    start = np.asarray(jax.vmap(lambda d: env.base_pose(d)[0])(data))
    goal = np.asarray(jax.vmap(env.goal_position)(data))
    assert np.linalg.norm(box_xy - start[:, None], axis=-1).min() >= env.config.box_clearance - 1e-4
    assert np.linalg.norm(box_xy - goal[:, None], axis=-1).min() >= env.config.box_clearance - 1e-4
    # boxes clear of the walls, and different in every episode
    half_diagonal = np.hypot(0.25, 0.25)
    assert numpy_clearance(env.mj_model, box_xy.reshape(-1, 2)).min() >= half_diagonal - 1e-4
    assert len(np.unique(box_xy.round(3).reshape(512, -1), axis=0)) == 512


def test_geometry_clearance_matches_oracle(get_env):
    env = get_env("static_maze").env
    points = np.random.default_rng(0).uniform(-5, 5, (2000, 2)).astype(np.float32)
    ours = np.asarray(env.static_clearance(points))
    np.testing.assert_allclose(ours, numpy_clearance(env.mj_model, points), atol=1e-5)
    assert geometry.OBSTACLE_GROUPS == (0, 1)
