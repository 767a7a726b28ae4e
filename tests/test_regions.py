"""Start and goal regions, the trap probe, and test sets of detour pairs, against the
free-space grid's shortest paths and hand-made episodes."""

import jax
import numpy as np
import pytest

from irm_nav import envs
from irm_nav.typed_config import ConfigError
from irm_nav.envs import COLLISION, GOAL, TIMEOUT
from irm_nav.envs.trap_probe import GOAL_REGION, START_REGION
from irm_nav.evaluation.protocol import make_test_set, summarize
from irm_nav.evaluation.geodesic import FreeSpaceGrid


def pairs(env, n, seed=0, reset_batch=None):
    reset_batch = reset_batch or jax.jit(jax.vmap(env.reset))
    data = reset_batch(jax.random.split(jax.random.PRNGKey(seed), n)).pipeline_state
    return np.asarray(jax.vmap(lambda d: env.base_pose(d)[0])(data)), np.asarray(jax.vmap(env.goal_position)(data))


def inside(points, region):
    return np.all((points >= np.array(region[:2])) & (points <= np.array(region[2:])), axis=-1)


@pytest.fixture(scope="module")
def probe(get_env):
    c = get_env("trap_probe")
    start, goal = pairs(c.env, 256, reset_batch=c.reset_batch)
    return c.env, start, goal


def test_probe_pairs_sit_in_their_regions_on_opposite_sides_of_the_trap(probe):
    env, start, goal = probe
    assert inside(start, START_REGION).all() and inside(goal, GOAL_REGION).all()
    clearance = np.asarray(env.static_clearance(np.concatenate([start, goal])))
    assert clearance.min() >= min(env.config.start_clearance, env.config.goal_clearance) - 1e-6
    # the way round the trap: every pair's shortest path is >= 8 m and >= 2x its straight line
    shortest = FreeSpaceGrid(env).shortest_paths(start, goal)
    straight = np.linalg.norm(goal - start, axis=-1)
    assert np.isfinite(shortest).all()
    assert shortest.min() >= 8.0 and (shortest / straight).min() >= 2.0


def test_regions_apply_to_any_scene_and_bad_regions_are_one_line():
    env = envs.make("empty", start_region=(-4.0, -4.0, -2.0, -2.0), goal_region=(2.0, 2.0, 4.0, 4.0), goal_dist_max=12.0)
    start, goal = pairs(env, 200, seed=1)
    assert inside(start, (-4, -4, -2, -2)).all() and inside(goal, (2, 2, 4, 4)).all()
    for overrides, message in [
        ({"start_region": (1.0, 0.0, 0.0, 1.0)}, "start_region must be (xmin, ymin, xmax, ymax) with xmin < xmax"),
        ({"goal_region": (0.0, 0.0, 9.0, 1.0)}, "goal_region (0.0, 0.0, 9.0, 1.0) reaches outside the arena"),
    ]:
        with pytest.raises(ConfigError) as error:
            envs.make("empty", **overrides)
        assert message in str(error.value) and "\n" not in str(error.value)


def test_summary_reports_the_detour_pairs_alone():
    outcome = np.array([GOAL, TIMEOUT, TIMEOUT, COLLISION, GOAL])
    episodes = {"outcome": outcome, "steps": np.array([10, 300, 300, 5, 20]), "path_length": np.ones(5)}
    detour = np.array([False, True, True, True, False])
    s = summarize(episodes, detour=detour)
    assert (s["detour"]["episodes"], s["detour"]["successes"], s["detour"]["timeouts"], s["detour"]["collisions"]) == (3, 0, 2, 1)
    assert s["detour"]["timeout_rate"] == pytest.approx(2 / 3) and s["detour"]["success_rate"] == 0.0
    assert s["timeouts"] == 2 and s["success_rate"] == pytest.approx(0.4)  # the whole test set is unchanged


def test_a_detour_test_set_holds_the_first_detour_pairs_of_the_draw(get_env):
    env = get_env("static_maze").env
    grid = FreeSpaceGrid(env)
    everything = make_test_set(env, 7, 120, grid=grid)
    detours = make_test_set(env, 7, 10, pairs="detour", detour_ratio=1.3, grid=grid)
    assert detours.detour.all() and len(detours.keys) == 10
    # the same pairs as the first ten detour pairs among all the pairs drawn from that seed
    first = np.flatnonzero(everything.detour)[:10]
    assert len(first) == 10
    np.testing.assert_array_equal(np.asarray(detours.keys), np.asarray(everything.keys)[first])
    # and by the definition: shortest path into the goal disc >= 1.3x the straight line there
    straight = np.linalg.norm(detours.goal - detours.start, axis=-1) - env.config.goal_radius
    assert (detours.shortest >= 1.3 * straight).all()
    some = ~everything.detour & np.isfinite(everything.shortest)
    straight_all = np.linalg.norm(everything.goal - everything.start, axis=-1) - env.config.goal_radius
    assert (everything.shortest[some] < 1.3 * straight_all[some]).all()
