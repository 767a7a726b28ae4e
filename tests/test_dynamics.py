"""Both dynamics modes against differential-drive kinematics, and against each other."""

import jax
import numpy as np
import pytest
from jax import numpy as jp

from irm_nav.envs import robot

MODES = ("planar", "wheeled")


@pytest.fixture(scope="module")
def rollouts(get_env):
    """Per mode: a jitted (key, actions) -> (T, 3) poses rollout from a reset in the empty arena."""
    out = {}
    for mode in MODES:
        env = get_env("empty", dynamics=mode).env

        def roll(key, actions, env=env):
            def body(state, action):
                state = env.step(state, action)
                pos, yaw = env.base_pose(state.pipeline_state)
                return state, jp.concatenate([pos, yaw[None]])

            state = env.reset(key)
            pos, yaw = env.base_pose(state.pipeline_state)
            return jp.concatenate([pos, yaw[None]]), jax.lax.scan(body, state, actions)[1]

        out[mode] = jax.jit(roll)
    return out


def wrap(a):
    return np.arctan2(np.sin(a), np.cos(a))


# Allowed error after 2 s (about 1 m) on the arc. Planar servos track the set-point exactly;
# the wheeled robot rolls on soft contacts (sinking ~1 mm, creeping sideways under the
# centripetal force): measured 0.85 cm and 1.2 deg at (0.5, 0.7).
ARC_TOLERANCE = {"planar": (0.005, 0.05), "wheeled": (0.02, 2.0)}  # m, deg


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("v, w", [(0.8, 0.0), (0.5, 0.7), (0.0, -0.9)])
def test_constant_command_follows_the_unicycle_arc(rollouts, mode, v, w):
    # 3 s of a constant command; after the 1 s start (set-point ramp, servo lag) the pose
    # must follow the exact arc of a differential drive from the pose reached at 1 s
    action = jp.tile(jp.array([2.0 * v - 1.0, w]), (30, 1))
    _, poses = (np.asarray(x) for x in rollouts[mode](jax.random.PRNGKey(4), action))
    x0, y0, yaw0 = poses[9]
    position_tol, yaw_tol = ARC_TOLERANCE[mode]
    for k in range(10, 30):
        expected = robot.unicycle_pose(x0, y0, yaw0, v, w, (k - 9) * 0.1)
        assert np.linalg.norm(poses[k, :2] - expected[:2]) < position_tol, (k, poses[k], expected)
        assert abs(wrap(poses[k, 2] - expected[2])) < np.radians(yaw_tol)
    assert np.linalg.norm(poses[-1, :2] - poses[9, :2]) == pytest.approx(2.0 * v if w == 0 else abs(2 * v / w * np.sin(w)), rel=0.02, abs=0.005)


@pytest.mark.parametrize("mode", MODES)
def test_no_side_slip(rollouts, mode):
    rng = np.random.default_rng(1)
    actions = jp.asarray(rng.uniform(-1, 1, (30, 2)), jp.float32)
    start, poses = (np.asarray(x) for x in rollouts[mode](jax.random.PRNGKey(2), actions))
    poses = np.concatenate([start[None], poses])
    step = np.diff(poses[:, :2], axis=0)
    mid_yaw = poses[:-1, 2] + 0.5 * wrap(np.diff(poses[:, 2]))
    lateral = -step[:, 0] * np.sin(mid_yaw) + step[:, 1] * np.cos(mid_yaw)
    assert np.abs(lateral).max() < 0.004  # m per 0.1 s step, against up to 0.1 m forward


def test_planar_and_wheeled_agree(rollouts):
    rng = np.random.default_rng(0)
    sequences = [
        np.concatenate([np.tile([0.6, 0.0], (8, 1)), np.tile([0.2, 1.0], (7, 1)), np.tile([1.0, -0.5], (8, 1)), np.tile([-1.0, 0.8], (7, 1))]),
        rng.uniform(-1, 1, (30, 2)),
    ]
    for k, actions in enumerate(sequences):
        actions = jp.asarray(actions, jp.float32)
        _, planar = (np.asarray(x) for x in rollouts["planar"](jax.random.PRNGKey(k), actions))
        _, wheeled = (np.asarray(x) for x in rollouts["wheeled"](jax.random.PRNGKey(k), actions))
        assert np.linalg.norm(planar[:, :2] - wheeled[:, :2], axis=1).max() < 0.05
        assert np.abs(wrap(planar[:, 2] - wheeled[:, 2])).max() < np.radians(3.0)
        assert np.linalg.norm(planar[-1, :2] - planar[0, :2]) > 1.0  # it really drove


def test_wheel_inverse_kinematics():
    left, right = np.asarray(robot.wheel_speeds(jp.float32(0.5), jp.float32(1.0)))
    r, b = robot.WHEEL_RADIUS, robot.WHEEL_SEPARATION
    assert (left + right) * r / 2 == pytest.approx(0.5, rel=1e-6)  # forward speed
    assert (right - left) * r / b == pytest.approx(1.0, rel=1e-6)  # yaw rate


def test_set_point_ramp_limits_acceleration():
    step = jp.array([0.025, 0.1])
    out = np.asarray(robot.ramp(jp.zeros(2), jp.array([1.0, -0.05]), step))
    np.testing.assert_allclose(out, [0.025, -0.05])
