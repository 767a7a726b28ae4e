"""Domain randomisation: lidar dropout, one step of action latency, friction and mass drawn
per episode in the wheeled mode (against plain MuJoCo with the drawn values)."""

import jax
import mujoco
import numpy as np
import pytest
from jax import numpy as jp

from irm_nav import envs
from irm_nav.envs import robot
from irm_nav.envs import sensors
from irm_nav.typed_config import ConfigError
from tests.conftest import row


def test_dropout_reads_max_range_at_the_configured_rate(get_env):
    c = get_env("empty")
    state = c.reset(jax.random.PRNGKey(1))
    clean = sensors.make_lidar(180, np.pi, 20, 10.0, 0.0)
    dropped = sensors.make_lidar(180, np.pi, 20, 10.0, 0.0, dropout=0.1)
    scan = lambda spec, key: sensors.scan(spec, c.env._cast, state.pipeline_state, c.env._lidar_site, key)
    base = np.asarray(scan(clean, jax.random.PRNGKey(0)))
    draws = np.asarray(jax.jit(jax.vmap(lambda k: scan(dropped, k)))(jax.random.split(jax.random.PRNGKey(2), 200)))
    hits = base < 10.0
    lost = draws[:, hits] == 10.0
    n = lost.size
    assert abs(lost.mean() - 0.1) < 4 * np.sqrt(0.1 * 0.9 / n)  # binomial, 4 sigma
    np.testing.assert_array_equal(np.where(lost, base[hits], draws[:, hits]), np.broadcast_to(base[hits], lost.shape))  # the rest untouched
    assert (draws[:, ~hits] == 10.0).all() and hits.mean() > 0.8
    # each beam drops independently: no scan loses (nearly) all of them or none
    assert 0 < lost.sum(axis=1).min() and lost.sum(axis=1).max() < 0.3 * hits.sum()


def test_action_latency_delays_the_command_by_exactly_one_step(get_env):
    now, late = get_env("empty"), get_env("empty", action_latency=1)
    actions = jp.asarray(np.random.default_rng(0).uniform(-1, 1, (12, 2)), jp.float32)
    a, b = now.reset(jax.random.PRNGKey(0)), late.reset(jax.random.PRNGKey(0))  # the same episode
    # the late robot first executes the zero command (v = 0, w = 0: action (-1, 0)), then each action a step late
    a = now.step(a, jp.array([-1.0, 0.0]))
    for k in range(len(actions)):
        b = late.step(b, actions[k])
        np.testing.assert_allclose(np.asarray(b.pipeline_state.qpos), np.asarray(a.pipeline_state.qpos), atol=1e-6)
        np.testing.assert_allclose(np.asarray(b.obs[-2:]), np.asarray(robot.action_to_command(actions[k], 1.0, 1.0)), atol=1e-6)
        assert float(b.reward) == pytest.approx(float(now.step(a, actions[k]).reward), abs=1e-5)  # the reward scores the action given
        a = now.step(a, actions[k])
    start = np.asarray(now.reset(jax.random.PRNGKey(0)).pipeline_state.qpos[:2])
    assert np.linalg.norm(np.asarray(a.pipeline_state.qpos[:2]) - start) > 0.2  # it drove


RANGES = dict(friction_range=(0.2, 1.5), mass_range=(0.5, 2.0))


@pytest.fixture(scope="module")
def randomized(get_env):
    c = get_env("empty", dynamics="wheeled", **RANGES)
    states = c.reset_batch(jax.random.split(jax.random.PRNGKey(0), 64))
    return c, states


def test_friction_and_mass_are_drawn_within_their_ranges(randomized):
    c, states = randomized
    friction, mass = (np.asarray(x) for x in jax.vmap(c.env.drawn_dynamics)(states.pipeline_state))
    for drawn, (low, high) in ((friction, RANGES["friction_range"]), (mass, RANGES["mass_range"])):
        assert low <= drawn.min() and drawn.max() <= high
        assert drawn.min() < low + 0.1 * (high - low) and drawn.max() > high - 0.1 * (high - low)  # spread over the range
        assert len(np.unique(drawn)) == len(drawn)  # one draw per episode
    assert abs(np.corrcoef(friction, mass)[0, 1]) < 0.4  # independent draws


def mujoco_oracle(env, data, friction: float, mass: float, action: np.ndarray, steps: int) -> np.ndarray:
    """Plain MuJoCo from the same state with the episode's friction and mass written into the
    model, driven by the servo set-points the environment would send; base (x, y) at the end."""
    model = env.mj_model.__copy__()
    if friction:
        model.geom_friction[[model.geom(n).id for n in ("floor", "wheel_left_contact", "wheel_right_contact")], 0] = friction
    if mass:
        robot_bodies = np.flatnonzero(model.body_rootid == model.body_rootid[model.body("base").id])
        model.body_mass[robot_bodies] *= mass
        model.body_inertia[robot_bodies] *= mass
    d = mujoco.MjData(model)
    for field in ("qpos", "qvel", "mocap_pos", "mocap_quat"):
        getattr(d, field)[:] = np.asarray(getattr(data, field))
    mujoco.mj_forward(model, d)
    cfg = env.config
    max_step = np.array([cfg.accel_max, cfg.alpha_max]) * model.opt.timestep
    command, setpoint = np.asarray(robot.action_to_command(action, cfg.v_max, cfg.w_max)), np.zeros(2)
    for _ in range(steps * cfg.resolved_substeps()):
        setpoint = np.asarray(robot.ramp(setpoint, command, max_step))
        d.ctrl[:] = np.asarray(robot.wheel_speeds(*setpoint, env.robot))
        mujoco.mj_step(model, d)
    return d.qpos[:2].copy()


def test_the_physics_uses_the_drawn_friction_and_mass(randomized):
    c, states = randomized
    action, steps = np.array([1.0, 0.6], np.float32), 5
    step = jax.jit(jax.vmap(c.env.step))
    moved = states
    for _ in range(steps):
        moved = step(moved, jp.tile(jp.asarray(action), (64, 1)))
    friction, mass = (np.asarray(x) for x in jax.vmap(c.env.drawn_dynamics)(states.pipeline_state))
    for i in (int(np.argmin(friction)), int(np.argmax(friction)), int(np.argmin(mass)), int(np.argmax(mass))):
        data = row(states.pipeline_state, i)
        got = np.asarray(moved.pipeline_state.qpos[i, :2])
        drawn = mujoco_oracle(c.env, data, friction[i], mass[i], action, steps)
        nominal = mujoco_oracle(c.env, data, 0.0, 0.0, action, steps)
        assert np.linalg.norm(got - drawn) < 3e-3, (friction[i], mass[i])
        if friction[i] < 0.5 or mass[i] > 1.8:  # slipping wheels, a sluggish robot: far from the nominal model
            assert np.linalg.norm(got - nominal) > 10 * np.linalg.norm(got - drawn)


@pytest.mark.parametrize(
    "overrides, message",
    [
        ({"friction_range": (0.5, 1.0)}, "friction_range and mass_range need dynamics=wheeled (the planar base has no wheel contacts), got dynamics=planar"),
        ({"dynamics": "wheeled", "mass_range": (1.5, 0.5)}, "mass_range must satisfy 0.01 <= low <= high, got (1.5, 0.5)"),
        ({"dynamics": "wheeled", "friction_range": (0.5,)}, "friction_range must be two numbers (low, high), or empty for off, got (0.5,)"),
        ({"lidar_dropout": 1.0}, "lidar_dropout must be in [0, 1), got 1.0"),
        ({"action_latency": 2}, "action_latency must be 0 or 1 (control steps), got 2"),
    ],
)
def test_bad_randomisation_settings_are_one_line_errors(overrides, message):
    with pytest.raises(ConfigError) as error:
        envs.make("empty", **overrides)
    assert message in str(error.value) and "\n" not in str(error.value)
