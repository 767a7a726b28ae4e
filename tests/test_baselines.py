"""The reference policies: the planner gets round a U-trap that defeats driving straight,
DWA's choice never runs into what it sees, both repeat exactly, and the random policy's
test is the rollout of its actions."""

import jax
import numpy as np
import pytest
from jax import numpy as jp

from irm_nav import envs
from irm_nav.evaluation import baselines
from irm_nav.envs import robot
from irm_nav.evaluation.baselines import dwa
from irm_nav.envs import GOAL, TIMEOUT
from irm_nav.evaluation.protocol import StatePolicy, make_test_set, run_episodes, summarize


@pytest.fixture(scope="module")
def trap():
    """The U-trap probe (start inside the trap, goal behind its closed side), six test pairs,
    and the planner's and DWA's compiled tests there: key -> episodes."""
    env = envs.make("trap_probe", normalize_obs=True)
    test_set = make_test_set(env, 11, 6)
    planner, fields = baselines.make("planner", env, test_set)
    local = baselines.make("dwa", env, test_set)[0]
    plan = jax.jit(lambda key: run_episodes(env, planner, test_set.keys, context=fields, policy_key=key))
    react = jax.jit(lambda key: run_episodes(env, local, test_set.keys, policy_key=key))
    return env, test_set, lambda key: jax.device_get(plan(jax.random.PRNGKey(key))), lambda key: jax.device_get(react(jax.random.PRNGKey(key)))


def play(env, test_set, policy, context=None, key=0):
    return jax.device_get(jax.jit(lambda c: run_episodes(env, policy, test_set.keys, context=c, policy_key=jax.random.PRNGKey(key)))(context))


@pytest.mark.slow  # whole test episodes
def test_the_planner_gets_round_a_u_trap_where_driving_at_the_goal_fails(trap):
    env, test_set, plan, _ = trap
    planned = plan(0)
    assert (planned["outcome"] == GOAL).all(), planned["outcome"]
    # it drove the way round: at least the shortest path's length, at most 1.5 times it
    shortest = test_set.shortest + env.config.goal_radius
    assert (planned["path_length"] >= shortest - 0.05).all() and (planned["path_length"] <= 1.5 * shortest).all()

    def straight(states, context, key):  # steer at the goal, full speed once facing it
        data = states.pipeline_state
        pos, yaw = jax.vmap(env.base_pose)(data)
        to_goal = jax.vmap(env.goal_position)(data) - pos
        error = jp.arctan2(to_goal[:, 1], to_goal[:, 0]) - yaw
        error = jp.arctan2(jp.sin(error), jp.cos(error))
        return jp.stack([2.0 * jp.maximum(jp.cos(error), 0.0) - 1.0, jp.clip(2.0 * error, -1.0, 1.0)], axis=-1)

    direct = play(env, test_set, StatePolicy(straight))
    assert not (direct["outcome"] == GOAL).any()  # into the trap's base: collisions or timeouts


@pytest.mark.slow  # whole test episodes
def test_both_planners_are_deterministic(trap):
    _, _, plan, react = trap
    for run in (plan, react):  # the policy key changes nothing
        a, b = run(0), run(7)
        np.testing.assert_array_equal(a["path_length"], b["path_length"])
        np.testing.assert_array_equal(a["steps"], b["steps"])


def footprint_hits(points: np.ndarray, pose: np.ndarray, spec: robot.RobotSpec) -> np.ndarray:
    """Whether each point (P, 2) lies in the robot's footprint rectangle at a pose (x, y, yaw), in numpy."""
    c, s = np.cos(pose[2]), np.sin(pose[2])
    rel = points - pose[:2]
    local = np.stack([c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1]], axis=-1) - np.array(spec.footprint_center)
    return np.all(np.abs(local) <= np.array(spec.footprint_half), axis=-1)


NEAR = {"p3dx": (0.4, 3.0), "turtlebot3": (0.15, 1.0)}  # m from the lidar: where the test's obstacles stand


@pytest.mark.parametrize("robot_name", robot.ROBOTS)
def test_dwa_never_picks_a_command_whose_arc_hits_what_the_lidar_sees(robot_name):
    env = envs.make("empty", normalize_obs=True, robot=robot_name)
    cfg, config = env.config, dwa.DWAConfig(margin=0.0)
    rng = np.random.default_rng(0)
    choose = jax.jit(lambda o: dwa.choose(o, env, config))
    picked_moving = filtered = 0
    for _ in range(80):
        near = rng.uniform(size=cfg.n_bins) < 0.4  # a few obstacles, some within what the robot's 1 s arcs reach
        sectors = np.where(near, rng.uniform(*NEAR[robot_name], cfg.n_bins), cfg.lidar_max_range)
        sectors = np.minimum(sectors, cfg.lidar_max_range)
        distance, heading = rng.uniform(1.0, 6.0), rng.uniform(-np.pi, np.pi)
        command = np.array([rng.uniform(0.0, cfg.v_max), rng.uniform(-cfg.w_max, cfg.w_max)])
        diagonal = np.linalg.norm(env.arena_hi - env.arena_lo)
        obs = np.concatenate([sectors / cfg.lidar_max_range, [distance / diagonal, heading / np.pi], command / [cfg.v_max, cfg.w_max]])
        decision = jax.device_get(choose(jp.asarray(obs, jp.float32)))
        v, w = decision["chosen"]
        # what it sees, rebuilt independently: each sector's range at its centre angle, from the lidar
        angles = -0.5 * np.radians(cfg.lidar_fov_deg) + (np.arange(cfg.n_bins) + 0.5) * np.radians(cfg.lidar_fov_deg) / cfg.n_bins
        near = sectors < cfg.lidar_max_range - 1e-3
        mount = np.asarray(env.mj_model.site("lidar").pos[:2])  # the lidar's place on the robot, from its MJCF file
        points = np.stack([mount[0] + sectors * np.cos(angles), mount[1] + sectors * np.sin(angles)], axis=-1)[near]
        times = np.linspace(0.0, config.horizon, config.arc_steps + 1)[1:]
        hit = any(footprint_hits(points, robot.unicycle_pose(0.0, 0.0, 0.0, float(v), float(w), t), env.robot).any() for t in times)
        if decision["admissible"].any():
            assert not hit, (sectors, v, w)
            picked_moving += v > 0.05
        filtered += (~decision["admissible"]).any()
    assert picked_moving >= 20 and filtered >= 15  # it moves, and some commands in its window would have hit


@pytest.mark.slow  # whole test episodes
def test_the_random_rows_test_is_the_rollout_of_its_actions(get_env):
    env = envs.make("empty", normalize_obs=True, max_steps=40)
    keys = jax.random.split(jax.random.PRNGKey(5), 16)
    policy = baselines.make("random", env, None)[0]
    run = jax.jit(lambda key: run_episodes(env, policy, keys, policy_key=key))
    played = jax.device_get(run(jax.random.PRNGKey(3)))
    # the direct rollout: reset from the same keys, uniform actions from fold_in(key, step)
    state = jax.jit(jax.vmap(env.reset))(keys)
    step = jax.jit(jax.vmap(env.step))
    outcome, active = np.zeros(16, int), np.ones(16, bool)
    for t in range(40):
        action = jax.random.uniform(jax.random.fold_in(jax.random.PRNGKey(3), t), (16, 2), minval=-1.0, maxval=1.0)
        state = step(state, action)
        ended = active & (np.asarray(state.done) > 0)
        outcome[ended] = np.asarray(state.info["outcome"])[ended]
        active &= ~ended
    outcome[active] = TIMEOUT
    np.testing.assert_array_equal(played["outcome"], outcome)
    assert summarize(played)["success_rate"] == pytest.approx(np.mean(outcome == GOAL))
    # another key, other actions
    assert not np.array_equal(jax.device_get(run(jax.random.PRNGKey(4)))["path_length"], played["path_length"])
