"""The lidar against plain MuJoCo's mj_ray on the CPU model, min-pooling, max range."""

import jax
import mujoco
import numpy as np
import pytest
from jax import numpy as jp

from irm_nav import envs
from irm_nav.envs import sensors
from tests.conftest import forward, row, to_mujoco

GEOMGROUP = np.array(sensors.LIDAR_GEOMGROUP, dtype=np.uint8)


def mj_ray_scan(env, d: mujoco.MjData, max_range: float) -> np.ndarray:
    """The oracle: MuJoCo's C ray caster from the lidar site, beam by beam."""
    site = env.mj_model.site("lidar").id
    origin = d.site_xpos[site].copy()
    rotation = d.site_xmat[site].reshape(3, 3)
    geomid = np.zeros(1, np.int32)
    out = []
    for direction in env.lidar.directions.astype(np.float64) @ rotation.T:
        dist = mujoco.mj_ray(env.mj_model, d, origin, direction, GEOMGROUP, 1, -1, geomid)
        out.append(max_range if dist < 0 or dist > max_range else dist)
    return np.array(out)


@pytest.mark.parametrize("name", envs.names())
def test_lidar_matches_mj_ray_in_every_scene(get_env, name):
    c = get_env(name)
    states = c.reset_batch(jax.random.split(jax.random.PRNGKey(7), 12))
    ranges = jax.vmap(c.lidar, in_axes=(0, None))(states.pipeline_state, jax.random.PRNGKey(0))
    hits = 0
    for i in range(12):
        data = row(states.pipeline_state, i)
        oracle = mj_ray_scan(c.env, to_mujoco(c.env, data), c.env.config.lidar_max_range)
        np.testing.assert_allclose(np.asarray(ranges[i]), oracle, atol=1e-3)
        hits += np.sum(oracle < c.env.config.lidar_max_range)
    assert hits > 0.9 * 12 * c.env.config.lidar_beams  # walls all around: nearly every beam hits


def test_lidar_sees_movable_boxes(get_env):
    c = get_env("random_boxes")
    state = c.reset(jax.random.PRNGKey(3))
    data = state.pipeline_state
    # put box0 straight ahead of the lidar, 1.0 m from it, and check the central beams read it
    origin, directions = c.env.lidar_origin(data)
    ahead = np.asarray(origin[:2] + 1.25 * directions[90, :2])
    box0 = c.env.mj_model.body("box0").mocapid[0]
    data = data.replace(mocap_pos=data.mocap_pos.at[box0, :2].set(jp.asarray(ahead)))
    data = forward(c.env.mjx_model, data)
    ranges = np.asarray(c.lidar(data, jax.random.PRNGKey(0)))
    oracle = mj_ray_scan(c.env, to_mujoco(c.env, data), c.env.config.lidar_max_range)
    np.testing.assert_allclose(ranges, oracle, atol=1e-3)
    assert ranges[89:91].max() <= 1.25 - 0.25 + 1e-3  # the box's near face, 0.25 m before its centre


def test_max_range_and_misses(get_env):
    c = get_env("static_maze")
    state = c.reset(jax.random.PRNGKey(11))
    short = sensors.make_lidar(180, np.pi, 20, max_range=1.5, noise_std=0.0)
    ranges = np.asarray(sensors.scan(short, c.env._cast, state.pipeline_state, c.env._lidar_site, jax.random.PRNGKey(0)))
    oracle = mj_ray_scan(c.env, to_mujoco(c.env, state.pipeline_state), 1.5)
    np.testing.assert_allclose(ranges, oracle, atol=1e-3)
    assert ranges.max() == pytest.approx(1.5) and (ranges == 1.5).any()


def test_noise_is_gaussian_on_hits_and_clipped(get_env):
    c = get_env("empty")
    state = c.reset(jax.random.PRNGKey(1))
    clean = sensors.make_lidar(180, np.pi, 20, 10.0, 0.0)
    noisy = sensors.make_lidar(180, np.pi, 20, 10.0, 0.05)
    args = (c.env._cast, state.pipeline_state, c.env._lidar_site)
    base = np.asarray(sensors.scan(clean, *args, jax.random.PRNGKey(0)))
    draws = np.stack([np.asarray(sensors.scan(noisy, *args, jax.random.PRNGKey(k))) for k in range(20)])
    error = draws - base
    assert abs(error.mean()) < 0.005 and error.std() == pytest.approx(0.05, rel=0.1)
    assert draws.min() >= 0.0 and draws.max() <= 10.0


def test_min_pooling():
    spec = sensors.make_lidar(180, np.pi, 20, 10.0, 0.0)
    assert (spec.sector_beams < 180).sum(axis=1).tolist() == [9] * 20  # equal sectors
    ranges = np.random.default_rng(0).uniform(0.2, 9.0, 180).astype(np.float32)
    pooled = np.asarray(sensors.pool(spec, jp.asarray(ranges)))
    np.testing.assert_array_equal(pooled, ranges.reshape(20, 9).min(axis=1))
    # fewer beams than sectors: sectors without a beam read max range
    sparse = sensors.make_lidar(5, np.pi, 20, 10.0, 0.0)
    pooled = np.asarray(sensors.pool(sparse, jp.full(5, 3.0)))
    assert (pooled == 3.0).sum() == 5 and (pooled == 10.0).sum() == 15
    # unequal sectors (50 beams into 20: 2 or 3 each), batched: against each beam's own sector
    uneven = sensors.make_lidar(50, np.pi, 20, 10.0, 0.0)
    sector = np.floor((sensors.beam_angles(50, np.pi) + np.pi / 2) / (np.pi / 20)).astype(int)
    ranges = np.random.default_rng(1).uniform(0.2, 9.0, (3, 50)).astype(np.float32)
    expected = np.stack([ranges[:, sector == j].min(axis=1) for j in range(20)], axis=1)
    np.testing.assert_array_equal(np.asarray(sensors.pool(uneven, jp.asarray(ranges))), expected)
    assert sorted(set(np.bincount(sector).tolist())) == [2, 3]


def test_beam_layout_is_symmetric_and_front_facing():
    angles = sensors.beam_angles(180, np.pi)
    np.testing.assert_allclose(angles, -angles[::-1], atol=1e-12)
    assert angles.min() > -np.pi / 2 and angles.max() < np.pi / 2


def mj_ray_nominal(env, d: mujoco.MjData, yaw_deg: float = 0.0) -> np.ndarray:
    """An oracle that knows nothing of the env's beam layout: MuJoCo's mj_ray along the
    beams of the config's fov and beam count, each centred in its slice of the fov (by
    hand), turned by `yaw_deg` about the lidar site's z; returns nearer than the min range
    and misses read the max range."""
    cfg = env.config
    site = env.mj_model.site("lidar").id
    origin = d.site_xpos[site].copy()
    rotation = d.site_xmat[site].reshape(3, 3)
    out = []
    for i in range(cfg.lidar_beams):
        angle = np.radians(-0.5 * cfg.lidar_fov_deg + (i + 0.5) * cfg.lidar_fov_deg / cfg.lidar_beams + yaw_deg)
        direction = rotation @ np.array([np.cos(angle), np.sin(angle), 0.0])
        dist = mujoco.mj_ray(env.mj_model, d, origin, direction, GEOMGROUP, 1, -1, np.zeros(1, np.int32))
        out.append(cfg.lidar_max_range if dist < cfg.lidar_min_range or dist > cfg.lidar_max_range else dist)
    return np.array(out)


@pytest.mark.parametrize("name", envs.names())
def test_turtlebot_lidar_matches_mj_ray_in_every_scene(get_env, name):
    # the LDS-01: 360 beams all round from the scan centre 0.032 m behind the axle, 3.5 m
    c = get_env(name, robot="turtlebot3")
    cfg = c.env.config
    assert (cfg.lidar_beams, cfg.lidar_fov_deg, cfg.lidar_max_range, cfg.lidar_min_range) == (360, 360.0, 3.5, 0.12)
    states = c.reset_batch(jax.random.split(jax.random.PRNGKey(7), 8))
    ranges = jax.vmap(c.lidar, in_axes=(0, None))(states.pipeline_state, jax.random.PRNGKey(0))
    hits = 0
    for i in range(8):
        data = row(states.pipeline_state, i)
        d = to_mujoco(c.env, data)
        site = d.site_xpos[c.env.mj_model.site("lidar").id]
        base = d.xpos[c.env.mj_model.body("base").id]
        np.testing.assert_allclose(site - base, [-0.032 * np.cos(float(c.env.base_pose(data)[1])), -0.032 * np.sin(float(c.env.base_pose(data)[1])), 0.182], atol=1e-5)
        oracle = mj_ray_nominal(c.env, d)
        np.testing.assert_allclose(np.asarray(ranges[i]), oracle, atol=1e-3)
        hits += np.sum(oracle < cfg.lidar_max_range)
    assert hits > 0  # walls within 3.5 m are seen


def test_turtlebot_lidar_loses_returns_nearer_than_its_min_range(get_env):
    # 0.10 m from the east wall's inner face (x = 4.95) to the scan centre, facing it: the
    # beams straight ahead meet the wall below 0.12 m and read the max range; those that
    # meet it farther (at angles beyond acos(0.10 / 0.12) = 33.6 deg) read the distance
    from tests.conftest import place

    c = get_env("empty", robot="turtlebot3")
    x = 4.95 - 0.10 + 0.032  # the axle, so that the scan centre is 0.10 m from the wall
    state = place(c.env, c.reset(jax.random.PRNGKey(0)), x, 0.0, 0.0, goal=(0.0, 0.0))
    ranges = np.asarray(c.lidar(state.pipeline_state, jax.random.PRNGKey(0)))
    angles = sensors.beam_angles(360, 2 * np.pi)
    facing = np.abs(angles) < np.radians(90)
    to_wall = 0.10 / np.cos(angles[facing])
    expected = np.where((to_wall >= 0.12) & (to_wall <= 3.5), to_wall, 3.5)
    np.testing.assert_allclose(ranges[facing][np.abs(angles[facing]) < np.radians(60)], expected[np.abs(angles[facing]) < np.radians(60)], atol=1e-4)
    assert (ranges[np.abs(angles) < np.radians(33)] == 3.5).all() and (ranges[(np.abs(angles) > np.radians(34)) & (np.abs(angles) < np.radians(60))] < 0.2).all()


@pytest.mark.parametrize("yaw_deg", [7.0, -30.0])
def test_a_turned_scanner_matches_mj_ray_at_the_turned_directions(get_env, yaw_deg):
    c = get_env("static_maze", lidar_yaw_deg=yaw_deg)
    states = c.reset_batch(jax.random.split(jax.random.PRNGKey(5), 4))
    ranges = jax.vmap(c.lidar, in_axes=(0, None))(states.pipeline_state, jax.random.PRNGKey(0))
    straight = get_env("static_maze")
    for i in range(4):
        data = row(states.pipeline_state, i)
        d = to_mujoco(c.env, data)
        np.testing.assert_allclose(np.asarray(ranges[i]), mj_ray_nominal(c.env, d, yaw_deg), atol=1e-3)
        assert np.abs(np.asarray(ranges[i]) - mj_ray_nominal(c.env, d)).max() > 0.05  # the turn changed what it sees
    # the sectors keep their nominal angles: the pooled scan of a turned scanner is the pool of its beams
    assert np.array_equal(c.env.lidar.sector_beams, straight.env.lidar.sector_beams)


def test_lidar_obs_range_rescales_the_normalised_sectors(get_env):
    # a policy trained on a 10 m lidar reads a 3.5 m one in its own units: metres over 10
    own, kept = get_env("empty", robot="turtlebot3", normalize_obs=True), get_env("empty", robot="turtlebot3", normalize_obs=True, lidar_obs_range=10.0)
    raw = get_env("empty", robot="turtlebot3")
    key = jax.random.PRNGKey(2)
    a, b, r = (np.asarray(x.reset(key).obs) for x in (own, kept, raw))
    np.testing.assert_allclose(a[:20], r[:20] / 3.5, rtol=1e-6)
    np.testing.assert_allclose(b[:20], r[:20] / 10.0, rtol=1e-6)
    np.testing.assert_array_equal(a[20:], b[20:])
