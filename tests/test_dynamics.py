"""Both dynamics modes of both robots against differential-drive kinematics, and against each other."""

import jax
import numpy as np
import pytest
from jax import numpy as jp

from irm_nav.envs import robot

MODES = ("planar", "wheeled")
ROBOTS = tuple(robot.ROBOTS)


@pytest.fixture(scope="module")
def rollouts(get_env):
    """Per (robot, mode): a jitted (key, actions) -> (T, 3) poses rollout from a reset in the empty arena."""
    out = {}
    for name in ROBOTS:
        for mode in MODES:
            env = get_env("empty", dynamics=mode, robot=name).env

            def roll(key, actions, env=env):
                def body(state, action):
                    state = env.step(state, action)
                    pos, yaw = env.base_pose(state.pipeline_state)
                    return state, jp.concatenate([pos, yaw[None]])

                state = env.reset(key)
                pos, yaw = env.base_pose(state.pipeline_state)
                return jp.concatenate([pos, yaw[None]]), jax.lax.scan(body, state, actions)[1]

            out[name, mode] = (env, jax.jit(roll))
    return out


def wrap(a):
    return np.arctan2(np.sin(a), np.cos(a))


# Allowed error after 2 s on the arc. Planar servos track the set-point exactly; the wheeled
# robot rolls on soft contacts (sinking ~1 mm, which shortens the rolling radius by about 1 %
# of the P3DX's and 1.2 % of the TurtleBot's, and creeping sideways under the centripetal
# force): measured 0.85 cm and 1.2 deg on the P3DX at (0.5, 0.7); 0.5 cm and 3.4 deg on the
# TurtleBot, the degrees on its 5 rad turn on the spot at -2.5 rad/s.
ARC_TOLERANCE = {"planar": (0.005, 0.05), "wheeled": (0.02, 2.0)}  # m, deg
ARC_TOLERANCE_TURTLEBOT = {"planar": (0.001, 0.05), "wheeled": (0.01, 4.0)}
# (v, w) held for 3 s, within each robot's limits: straight, an arc, a turn on the spot
COMMANDS = {"p3dx": [(0.8, 0.0), (0.5, 0.7), (0.0, -0.9)], "turtlebot3": [(0.2, 0.0), (0.15, 1.5), (0.0, -2.5)]}


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("name, k", [(name, k) for name in ROBOTS for k in range(3)])
def test_constant_command_follows_the_unicycle_arc(rollouts, name, mode, k):
    # 3 s of a constant command; after the 1 s start (set-point ramp, servo lag) the pose
    # must follow the exact arc of a differential drive from the pose reached at 1 s
    env, roll = rollouts[name, mode]
    v, w = COMMANDS[name][k]
    action = jp.tile(jp.array([2.0 * v / env.config.v_max - 1.0, w / env.config.w_max]), (30, 1))
    _, poses = (np.asarray(x) for x in roll(jax.random.PRNGKey(4), action))
    x0, y0, yaw0 = poses[9]
    position_tol, yaw_tol = (ARC_TOLERANCE if name == "p3dx" else ARC_TOLERANCE_TURTLEBOT)[mode]
    for k in range(10, 30):
        expected = robot.unicycle_pose(x0, y0, yaw0, v, w, (k - 9) * 0.1)
        assert np.linalg.norm(poses[k, :2] - expected[:2]) < position_tol, (k, poses[k], expected)
        assert abs(wrap(poses[k, 2] - expected[2])) < np.radians(yaw_tol)
    assert np.linalg.norm(poses[-1, :2] - poses[9, :2]) == pytest.approx(2.0 * v if w == 0 else abs(2 * v / w * np.sin(w)), rel=0.02, abs=0.005)


# lateral drift per 0.1 s step, against up to 0.1 m (P3DX) and 0.022 m (TurtleBot) forward
SIDE_SLIP = {"p3dx": 0.004, "turtlebot3": 0.001}


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("name", ROBOTS)
def test_no_side_slip(rollouts, name, mode):
    rng = np.random.default_rng(1)
    actions = jp.asarray(rng.uniform(-1, 1, (30, 2)), jp.float32)
    start, poses = (np.asarray(x) for x in rollouts[name, mode][1](jax.random.PRNGKey(2), actions))
    poses = np.concatenate([start[None], poses])
    step = np.diff(poses[:, :2], axis=0)
    mid_yaw = poses[:-1, 2] + 0.5 * wrap(np.diff(poses[:, 2]))
    lateral = -step[:, 0] * np.sin(mid_yaw) + step[:, 1] * np.cos(mid_yaw)
    assert np.abs(lateral).max() < SIDE_SLIP[name]


# (position m, yaw deg, distance the planar robot must have driven m) over 3 s of the same
# actions; measured 2.5 cm and 1.2 deg on the P3DX, 0.7 cm and 0.9 deg on the TurtleBot
AGREEMENT = {"p3dx": (0.05, 3.0, 1.0), "turtlebot3": (0.02, 3.0, 0.25)}


@pytest.mark.parametrize("name", ROBOTS)
def test_planar_and_wheeled_agree(rollouts, name):
    rng = np.random.default_rng(0)
    sequences = [
        np.concatenate([np.tile([0.6, 0.0], (8, 1)), np.tile([0.2, 1.0], (7, 1)), np.tile([1.0, -0.5], (8, 1)), np.tile([-1.0, 0.8], (7, 1))]),
        rng.uniform(-1, 1, (30, 2)),
    ]
    position_tol, yaw_tol, driven = AGREEMENT[name]
    for k, actions in enumerate(sequences):
        actions = jp.asarray(actions, jp.float32)
        _, planar = (np.asarray(x) for x in rollouts[name, "planar"][1](jax.random.PRNGKey(k), actions))
        _, wheeled = (np.asarray(x) for x in rollouts[name, "wheeled"][1](jax.random.PRNGKey(k), actions))
        assert np.linalg.norm(planar[:, :2] - wheeled[:, :2], axis=1).max() < position_tol
        assert np.abs(wrap(planar[:, 2] - wheeled[:, 2])).max() < np.radians(yaw_tol)
        assert np.linalg.norm(planar[-1, :2] - planar[0, :2]) > driven  # it really drove


@pytest.mark.parametrize("name", ROBOTS)
def test_wheel_inverse_kinematics(name):
    spec = robot.ROBOTS[name]
    left, right = np.asarray(robot.wheel_speeds(jp.float32(0.2), jp.float32(1.0), spec))
    r, b = {"p3dx": (0.0975, 0.33), "turtlebot3": (0.033, 0.160)}[name]  # the published figures, by hand
    assert (left + right) * r / 2 == pytest.approx(0.2, rel=1e-6)  # forward speed
    assert (right - left) * r / b == pytest.approx(1.0, rel=1e-6)  # yaw rate


def test_set_point_ramp_limits_acceleration():
    step = jp.array([0.025, 0.1])
    out = np.asarray(robot.ramp(jp.zeros(2), jp.array([1.0, -0.05]), step))
    np.testing.assert_allclose(out, [0.025, -0.05])
