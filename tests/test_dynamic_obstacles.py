"""dynamic_obstacles: paths as configured, motion as drawn (checked step by step against the
geometry of each path), the lidar against mj_ray at the moved poses, collisions with an
obstacle that drives into a standing robot at the step geometry predicts."""

import jax
import mujoco
import numpy as np
import pytest
from jax import numpy as jp

from irm_nav import envs
from irm_nav.envs import sensors
from irm_nav.envs.dynamic_obstacles import LOOP, PARKED, STRAIGHT
from irm_nav.envs.nav_env import PARKED_XY
from tests.conftest import row, to_mujoco
from tests.test_sampling import numpy_clearance

STEPS, BATCH = 60, 12  # BATCH: the reset batch test_lidar compiles for every scene
STOP = jp.array([-1.0, 0.0])
GEOMGROUP = np.array(sensors.LIDAR_GEOMGROUP, np.uint8)


@pytest.fixture(scope="module")
def scene(get_env):
    c = get_env("dynamic_obstacles")
    env = c.env

    def roll(states):
        def body(states, _):
            states = jax.vmap(env.step)(states, jp.tile(STOP, (BATCH, 1)))
            return states, (states.pipeline_state.mocap_pos[:, env._mocap, :2], states.info["outcome"])

        return jax.lax.scan(body, states, None, length=STEPS)

    return c, jax.jit(roll)


def parameters(env, states) -> np.ndarray:
    return np.asarray(jax.vmap(env.paths)(states.pipeline_state))  # (envs, obstacles, 7)


def test_paths_are_drawn_as_configured(scene):
    c, _ = scene
    env, cfg = c.env, c.env.config
    states = c.reset_batch(jax.random.split(jax.random.PRNGKey(1), 256))
    paths = parameters(env, states)
    kind, anchor, angle, extent, speed = paths[..., 0], paths[..., 1:3], paths[..., 3], paths[..., 4], paths[..., 5]
    moving = kind != PARKED
    counts = moving.sum(axis=1)
    assert counts.min() == cfg.num_obstacles[0] and counts.max() == cfg.num_obstacles[1]
    assert 0.35 < np.mean(kind[moving] == LOOP) < 0.65  # loop_fraction 0.5
    lo, hi = cfg.obstacle_speed
    assert (np.abs(speed[moving]) >= lo - 1e-6).all() and (np.abs(speed[moving]) <= hi + 1e-6).all() and np.abs(speed).max() <= 0.5
    for which, (lo, hi) in ((STRAIGHT, cfg.path_length), (LOOP, cfg.loop_radius)):
        assert lo - 1e-6 <= extent[kind == which].min() and extent[kind == which].max() <= hi + 1e-6
    # every point of every path: the obstacle's reach from the walls, and box_clearance from start and goal
    start = np.asarray(jax.vmap(lambda d: env.base_pose(d)[0])(states.pipeline_state))
    goal = np.asarray(jax.vmap(env.goal_position)(states.pipeline_state))
    u = np.linspace(0.0, 1.0, 400)
    heading = np.stack([np.cos(angle), np.sin(angle)], -1)
    along = anchor[..., None, :] + (u[:, None] * extent[..., None, None]) * heading[..., None, :]
    turn = 2 * np.pi * u
    around = anchor[..., None, :] + extent[..., None, None] * np.stack([np.cos(turn), np.sin(turn)], -1)
    points = np.where((kind == LOOP)[..., None, None], around, along)[moving]  # (moving, 400, 2)
    reach = np.broadcast_to(np.asarray(env._reach), kind.shape)[moving][:, None]
    inside = (points >= env.arena_lo).all() and (points <= env.arena_hi).all()
    assert inside and (numpy_clearance(env.mj_model, points.reshape(-1, 2)).reshape(points.shape[:2]) >= reach - 1e-4).all()
    for point in (start, goal):
        gap = np.linalg.norm(points - np.broadcast_to(point[:, None], kind.shape + (2,))[moving][:, None], axis=-1).min(axis=1)
        assert gap.min() >= cfg.box_clearance - 0.01  # sampled every <= 1.6 cm along a path
    assert not np.asarray(jax.vmap(env.in_collision)(states.pipeline_state)).any()


def test_obstacles_move_as_drawn(scene):
    c, roll = scene
    env, dt = c.env, c.env.config.control_dt
    states = c.reset_batch(jax.random.split(jax.random.PRNGKey(7), BATCH))
    _, (xy, _) = roll(states)
    xy = np.concatenate([np.asarray(states.pipeline_state.mocap_pos[:, env._mocap, :2])[None], np.asarray(xy)])  # (STEPS + 1, envs, obstacles, 2)
    paths = parameters(env, states)
    checked = {STRAIGHT: 0, LOOP: 0}
    for e in range(BATCH):
        for o, (kind, ax, ay, angle, extent, speed, phase) in enumerate(paths[e]):
            track = xy[:, e, o].astype(np.float64)
            anchor = np.array([ax, ay])
            if kind == PARKED:
                np.testing.assert_allclose(track, np.broadcast_to(PARKED_XY, track.shape))
                continue
            checked[int(kind)] += 1
            if kind == STRAIGHT:
                # on the segment, at speed along it, turning back only at its ends
                heading = np.array([np.cos(angle), np.sin(angle)])
                s = (track - anchor) @ heading
                np.testing.assert_allclose(track, anchor + s[:, None] * heading, atol=1e-4)
                assert s.min() >= -1e-4 and s.max() <= extent + 1e-4
                step = np.abs(np.diff(s))
                turning = (np.minimum(s[:-1], s[1:]) < speed * dt) | (np.maximum(s[:-1], s[1:]) > extent - speed * dt)
                np.testing.assert_allclose(step[~turning], speed * dt, atol=1e-4)
                assert (step[turning] <= speed * dt + 1e-4).all()
                unfolded = np.mod(phase + speed * dt * np.arange(STEPS + 1), 2 * extent)
                np.testing.assert_allclose(s, np.where(unfolded <= extent, unfolded, 2 * extent - unfolded), atol=1e-3)
            else:
                # on the circle, turning at speed / radius, the sign giving the sense
                offset = track - anchor
                np.testing.assert_allclose(np.linalg.norm(offset, axis=-1), extent, atol=1e-4)
                turned = np.angle(np.exp(1j * np.diff(np.arctan2(offset[:, 1], offset[:, 0]))))
                np.testing.assert_allclose(turned, speed * dt / extent, atol=1e-4)
                np.testing.assert_allclose(offset[0], extent * np.array([np.cos(angle), np.sin(angle)]), atol=1e-4)
    assert checked[STRAIGHT] >= 10 and checked[LOOP] >= 10


def mj_ray_hits(env, d: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
    """mj_ray from the lidar site, beam by beam: ranges and the geom each beam hits."""
    site = env.mj_model.site("lidar").id
    geomid, ranges, hits = np.zeros(1, np.int32), [], []
    for direction in env.lidar.directions.astype(np.float64) @ d.site_xmat[site].reshape(3, 3).T:
        dist = mujoco.mj_ray(env.mj_model, d, d.site_xpos[site], direction, GEOMGROUP, 1, -1, geomid)
        ranges.append(env.config.lidar_max_range if dist < 0 or dist > env.config.lidar_max_range else dist)
        hits.append(geomid[0] if dist >= 0 else -1)
    return np.array(ranges), np.array(hits)


def test_the_lidar_sees_the_obstacles_where_they_moved(scene):
    c, roll = scene
    env = c.env
    states = c.reset_batch(jax.random.split(jax.random.PRNGKey(7), BATCH))
    final, _ = roll(states)
    obstacle_geoms = {env.mj_model.geom(f"obstacle{i}").id for i in range(8)}
    ranges = jax.vmap(c.lidar, in_axes=(0, None))(final.pipeline_state, jax.random.PRNGKey(0))
    seen = moved = 0
    for e in range(BATCH):
        data = row(final.pipeline_state, e)
        oracle, geoms = mj_ray_hits(env, to_mujoco(env, data))
        np.testing.assert_allclose(np.asarray(ranges[e]), oracle, atol=1e-3)
        seen += np.isin(geoms, list(obstacle_geoms)).sum()
        before = mj_ray_hits(env, to_mujoco(env, row(states.pipeline_state, e)))[0]
        moved += (np.abs(before - oracle) > 0.05).sum()  # the robot stood still: the obstacles changed the scan
    assert seen > 50 and moved > 50


def test_an_obstacle_driving_into_a_standing_robot_is_a_collision(scene):
    c, roll = scene
    env = c.env
    # the robot stands at the origin facing +x; obstacle 4 (a capsule, radius 0.2) or 0 (a
    # box, half 0.2, yaw 0) drives straight down the y axis at it from y0, at 0.5 m/s; all
    # others are parked. Its near side meets the robot's left side (y = 0.1905) at
    # t = (y0 - 0.2 - 0.1905) / 0.5, so the first step at or after that time is a collision.
    states = c.reset_batch(jax.random.split(jax.random.PRNGKey(0), BATCH))
    start_y = 1.5 + 0.1 * np.arange(BATCH)
    paths = np.zeros((BATCH, 8, 7), np.float32)
    paths[..., 0] = PARKED
    which = np.where(np.arange(BATCH) % 2 == 0, 4, 0)
    paths[np.arange(BATCH), which] = np.stack(
        [np.full(BATCH, STRAIGHT), np.zeros(BATCH), start_y, np.full(BATCH, -np.pi / 2), np.full(BATCH, 4.0), np.full(BATCH, 0.5), np.zeros(BATCH)], -1
    )
    data = states.pipeline_state  # poses are recomputed by the first step
    data = data.replace(
        qpos=jp.zeros_like(data.qpos),  # planar base: x, y, yaw
        mocap_pos=data.mocap_pos.at[:, env._goal_mocap, :2].set(-4.0),
        mocap_quat=data.mocap_quat.at[:, env._mocap].set(jp.array([1.0, 0.0, 0.0, 0.0])),
        userdata=data.userdata.at[:, env.path_slots].set(jp.asarray(paths.reshape(BATCH, -1))),
    )
    states = states.replace(pipeline_state=data)
    _, (_, outcome) = roll(states)
    first = np.argmax(np.asarray(outcome) == envs.COLLISION, axis=0) + 1  # steps are 1-based
    gap_closes = (start_y - 0.2 - env.robot.footprint_half[1]) / 0.5
    np.testing.assert_array_equal(first, np.ceil(gap_closes / env.config.control_dt - 1e-4).astype(int))
    assert (np.asarray(outcome)[first - 2, np.arange(BATCH)] == envs.RUNNING).all()
