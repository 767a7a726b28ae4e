"""The robots: each one's table entry against its MJCF file and published figures, the env
fields that follow the robot, the TurtleBot's footprint collision by hand, every scene
stepped with the TurtleBot, and a TurtleBot run through `python -m irm_nav.train`."""

import json

import jax
import mujoco
import numpy as np
import pytest
from jax import numpy as jp

from irm_nav import envs, train
from irm_nav.envs import robot
from irm_nav.envs.model import ASSETS
from irm_nav.training.config import config_from_json, config_to_json, make_config, run_name
from irm_nav.typed_config import ConfigError, replace_checked
from tests.conftest import place

# The published figures (sources in the MJCF files' headers), written out by hand.
PUBLISHED = {
    "p3dx": {"length": 0.455, "width": 0.381, "wheel_radius": 0.0975, "wheel_separation": 0.33, "mass": 9.0},
    "turtlebot3": {"length": 0.138, "width": 0.178, "wheel_radius": 0.033, "wheel_separation": 0.160, "mass": 1.0, "height": 0.192},
}
# The paper's P3DX setting, which every P3DX config keeps.
P3DX_FIELDS = {"v_max": 1.0, "w_max": 1.0, "accel_max": 2.5, "alpha_max": 10.0, "lidar_beams": 180, "lidar_fov_deg": 180.0,
               "lidar_max_range": 10.0, "lidar_min_range": 0.0, "start_clearance": 0.45, "goal_clearance": 0.45, "goal_dist_max": 6.0}
TURTLEBOT_FIELDS = {"v_max": 0.22, "w_max": 2.84, "accel_max": 2.5, "alpha_max": 3.2, "lidar_beams": 360, "lidar_fov_deg": 360.0,
                    "lidar_max_range": 3.5, "lidar_min_range": 0.12, "start_clearance": 0.25, "goal_clearance": 0.25, "goal_dist_max": 3.0}
STOP, TURN = jp.array([-1.0, 0.0]), jp.array([-1.0, 1.0])


@pytest.mark.parametrize("name", robot.ROBOTS)
def test_the_table_is_the_robots_mjcf_file_and_its_published_figures(name):
    spec, published = robot.ROBOTS[name], PUBLISHED[name]
    model = mujoco.MjModel.from_xml_path(str(ASSETS / spec.mjcf))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    footprint = model.site("footprint")
    np.testing.assert_allclose(footprint.pos[:2], spec.footprint_center, atol=1e-12)
    np.testing.assert_allclose(footprint.size[:2], spec.footprint_half, atol=1e-12)
    np.testing.assert_allclose(2 * np.array(spec.footprint_half), [published["length"], published["width"]], atol=1e-9)
    left, right = (model.body(f"wheel_{side}") for side in ("left", "right"))
    assert left.pos[1] - right.pos[1] == pytest.approx(spec.wheel_separation) == pytest.approx(published["wheel_separation"])
    for side in ("left", "right"):
        assert model.geom(f"wheel_{side}_contact").size[0] == pytest.approx(spec.wheel_radius) == pytest.approx(published["wheel_radius"])
        assert model.body(f"wheel_{side}").pos[2] == pytest.approx(spec.wheel_radius)  # the wheel stands on the floor
        assert model.actuator(f"wheel_{side}").trnid[0] == model.joint(f"wheel_{side}").id
    assert model.joint("base_free").type == mujoco.mjtJoint.mjJNT_FREE and model.site("lidar").bodyid == model.body("base").id
    assert model.body_subtreemass[model.body("base").id] == pytest.approx(published["mass"], rel=0.12)
    if "height" in published:
        top = max(data.geom_xpos[g, 2] + (model.geom_size[g, 2] if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX else 0.0)
                  for g in range(model.ngeom))
        assert top == pytest.approx(published["height"], abs=1e-6)
    assert spec.reach == pytest.approx(np.hypot(abs(spec.footprint_center[0]) + spec.footprint_half[0], spec.footprint_half[1]))
    assert spec.defaults["start_clearance"] > spec.reach and spec.defaults["goal_clearance"] > spec.reach


def test_the_fields_that_follow_the_robot():
    p3dx = envs.default_config("static_maze")
    turtlebot = replace_checked(p3dx, robot="turtlebot3")
    assert {f: getattr(p3dx, f) for f in robot.FOLLOWING} == P3DX_FIELDS
    assert {f: getattr(turtlebot, f) for f in robot.FOLLOWING} == TURTLEBOT_FIELDS
    # a field the same change sets is kept, as is one changed before; the others follow
    mine = replace_checked(p3dx, robot="turtlebot3", v_max=0.1)
    assert (mine.v_max, mine.w_max) == (0.1, 2.84)
    custom = replace_checked(replace_checked(p3dx, lidar_max_range=5.0), robot="turtlebot3")
    assert (custom.lidar_max_range, custom.lidar_beams) == (5.0, 360)
    assert replace_checked(envs.default_config("trap_probe"), robot="turtlebot3").goal_dist_max == 10.0  # the scene's own, for its regions
    assert replace_checked(turtlebot, robot="p3dx") == p3dx  # and back
    # the training config: the robot from the command line, its run's name, its config.json
    config = make_config("test", env_name="empty", **{"env.robot": "turtlebot3"})
    assert (config.env.v_max, config.env.lidar_beams, config.env.normalize_obs) == (0.22, 360, True)
    assert run_name(config) == "empty-irm_td3-turtlebot3-s0" and run_name(make_config("test", env_name="empty")) == "empty-irm_td3-s0"
    assert config_from_json(json.loads(json.dumps(config_to_json(config)))) == config
    # a run tested in another scene keeps its robot
    assert envs.make_from_spec("random_boxes", config.env, "empty").config.robot == "turtlebot3"


@pytest.mark.parametrize(
    "overrides, message",
    [
        ({"robot": "roomba"}, "robot='roomba' is not valid; choose one of: 'p3dx', 'turtlebot3'"),
        ({"robot": "turtlebot3", "lidar_min_range": 4.0}, "lidar_min_range must be in [0, lidar_max_range (3.5)), got 4.0"),
        ({"lidar_yaw_deg": 200.0}, "lidar_yaw_deg must be in [-180, 180], got 200.0"),
        ({"lidar_obs_range": 0.0}, "lidar_obs_range must be > 0 or None (lidar_max_range), got 0.0"),
    ],
)
def test_bad_robot_settings_are_one_line(overrides, message):
    with pytest.raises(ConfigError) as error:
        envs.make("empty", **overrides)
    assert message in str(error.value) and "\n" not in str(error.value)


def test_a_scene_without_the_robot_include_cannot_take_another_robot(tmp_path):
    scene = tmp_path / "no_robot.xml"
    scene.write_text('<mujoco><include file="arena.xml"/><worldbody><body name="base"/></worldbody></mujoco>')
    with pytest.raises(ConfigError) as error:
        envs.make("empty", mjcf=str(scene), robot="turtlebot3")
    assert "includes no p3dx.xml, which the robot's file turtlebot3_burger.xml would replace" in str(error.value) and "\n" not in str(error.value)


# The TurtleBot's footprint, by hand from its published figures: 0.138 x 0.178 m centred
# 0.032 m behind the axle, so 0.037 m ahead of the axle, 0.101 m behind it, 0.089 m to each
# side. Inner faces of the empty arena's walls are at +-4.95 m.
@pytest.mark.parametrize(
    "x, y, yaw, hit",
    [
        (0.0, 4.95 - 0.089 + 0.005, 0.0, True),  # left side 5 mm into the north wall
        (0.0, 4.95 - 0.089 - 0.01, 0.0, False),  # 1 cm clear
        (0.0, -4.95 + 0.089 - 0.005, 0.0, True),  # right side into the south wall
        (-4.95 + 0.101 - 0.005, 0.0, 0.0, True),  # back into the west wall
        (-4.95 + 0.101 + 0.01, 0.0, 0.0, False),
        (4.95 - 0.037 + 0.005, 0.0, 0.0, True),  # front into the east wall
        (4.95 - 0.037 - 0.01, 0.0, 0.0, False),
        (0.0, 4.95 - 0.037 + 0.005, np.pi / 2, True),  # facing north, front into the north wall
        (0.0, 4.95 - 0.101 - 0.01, -np.pi / 2, False),  # facing south, back 1 cm clear of the north wall
        (4.95 + 0.005 - np.hypot(0.037, 0.089) * np.cos(np.pi / 4 - np.arctan2(0.089, 0.037)), 0.0, np.pi / 4, True),  # a front corner, turned 45 deg
    ],
)
def test_turtlebot_collision_anywhere_around_its_footprint(get_env, x, y, yaw, hit):
    c = get_env("empty", robot="turtlebot3")
    s = c.step(place(c.env, c.reset(jax.random.PRNGKey(0)), x, y, yaw, goal=(0.0, 0.0)), STOP)
    assert bool(s.info["outcome"] == envs.COLLISION) == hit


def test_turtlebot_turning_in_place_with_its_back_to_a_wall_is_a_collision(get_env):
    # back 2 cm from the west wall; its rear corners (0.135 m from the axle) sweep into it
    c = get_env("empty", robot="turtlebot3")
    s = place(c.env, c.reset(jax.random.PRNGKey(0)), -4.95 + 0.101 + 0.02, 0.0, 0.0, goal=(2.0, 0.0))
    s = c.step(s, STOP)
    assert s.info["outcome"] == envs.RUNNING
    for _ in range(10):
        s = c.step(s, TURN)
        if s.done:
            break
    assert s.info["outcome"] == envs.COLLISION


@pytest.mark.parametrize("name", envs.names())
def test_every_scene_steps_with_the_turtlebot(get_env, name):
    c = get_env(name, robot="turtlebot3")
    env, cfg = c.env, c.env.config
    states = c.reset_batch(jax.random.split(jax.random.PRNGKey(3), 16))
    assert not np.asarray(jax.jit(jax.vmap(env.in_collision))(states.pipeline_state)).any()
    step = jax.jit(jax.vmap(env.step))
    position = jax.jit(jax.vmap(lambda d: env.base_pose(d)[0]))
    actions = jax.random.uniform(jax.random.PRNGKey(4), (30, 16, 2), minval=-1.0, maxval=1.0)
    active = np.ones(16, bool)
    for action in actions:
        before = np.asarray(position(states.pipeline_state))
        states = step(states, action)
        after = np.asarray(position(states.pipeline_state))
        obs = np.asarray(states.obs)
        assert np.isfinite(obs).all() and obs.shape == (16, env.observation_size) and (obs[:, : cfg.n_bins] <= cfg.lidar_max_range).all()
        moved = np.linalg.norm(after - before, axis=-1)[active]
        assert (moved <= cfg.v_max * cfg.control_dt + 1e-4).all()  # never faster than its top speed
        active &= np.asarray(states.done) == 0
    assert np.isin(np.asarray(states.info["outcome"]), [envs.RUNNING, envs.GOAL, envs.COLLISION, envs.TIMEOUT]).all()


@pytest.mark.slow
def test_a_turtlebot_run_trains(tmp_path):
    # python -m irm_nav.train ENV=empty PRESET=test STEPS=1600 env.robot=turtlebot3
    summary = train.main(["ENV=empty", "PRESET=test", "STEPS=1600", "env.robot=turtlebot3", f"OUT={tmp_path}"])
    run_dir = tmp_path / "empty-irm_td3-turtlebot3-s0"
    saved = json.loads((run_dir / "config.json").read_text())["env"]
    assert saved["robot"] == "turtlebot3" and {f: saved[f] for f in robot.FOLLOWING} == TURTLEBOT_FIELDS
    assert summary["env_steps"] == 1600 and (run_dir / "checkpoints").is_dir()
