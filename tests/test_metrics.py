"""Test figures on hand-made episodes: rates, means, intervals, SPL, shortest paths in a maze."""

import math

import numpy as np
import pytest

from irm_nav.envs import COLLISION, GOAL, TIMEOUT
from irm_nav.evaluation.protocol import format_table, spl_terms, summarize
from irm_nav.evaluation.geodesic import FreeSpaceGrid
from irm_nav.evaluation.stats import t_interval, wilson_interval


def episodes(outcome, steps, path=None):
    return {"outcome": np.array(outcome), "steps": np.array(steps), "path_length": np.ones(len(outcome)) if path is None else np.array(path)}


def test_wilson_interval_against_its_closed_form():
    z2 = 1.959963984540054**2
    assert wilson_interval(0, 10) == pytest.approx((0.0, z2 / (10 + z2)))  # 0 successes: [0, z^2 / (n + z^2)]
    assert wilson_interval(10, 10) == pytest.approx((10 / (10 + z2), 1.0))
    lo, hi = wilson_interval(50, 100)
    assert lo == pytest.approx(0.4038, abs=1e-4) and hi == pytest.approx(0.5962, abs=1e-4)
    assert all(math.isnan(x) for x in wilson_interval(0, 0))


def test_t_interval_against_a_hand_computation():
    # mean 2, sample sd 1, t(0.975, 2 dof) = 4.302653
    lo, hi = t_interval([1.0, 2.0, 3.0])
    half = 4.302653 / math.sqrt(3)
    assert (lo, hi) == pytest.approx((2 - half, 2 + half), abs=1e-5)
    assert t_interval([1.0, 2.0, 3.0], bounds=(0.0, 3.0)) == pytest.approx((0.0, 3.0))
    assert all(math.isnan(x) for x in t_interval([5.0]))
    assert all(math.isnan(x) for x in t_interval([np.nan, 5.0]))  # NaNs are left out


def test_summary_of_mixed_outcomes():
    s = summarize(episodes([GOAL, GOAL, COLLISION, TIMEOUT, GOAL], [10, 20, 5, 300, 30], [2.0, 3.0, 1.0, 4.0, 5.0]))
    assert (s["episodes"], s["successes"], s["collisions"], s["timeouts"]) == (5, 3, 1, 1)
    assert (s["success_rate"], s["collision_rate"], s["timeout_rate"]) == (0.6, 0.2, 0.2)
    assert s["success_rate_ci"] == pytest.approx(wilson_interval(3, 5))
    assert (s["ass"], s["cs"], s["path_length"]) == (20.0, 5.0, 3.0)
    assert s["ass_ci"] == pytest.approx(t_interval([10, 20, 30]))
    assert all(math.isnan(x) for x in s["cs_ci"])  # one collision: no interval
    assert "spl" not in s  # only with shortest paths


def test_zero_successes_and_all_timeouts_give_nan_not_a_crash():
    none = summarize(episodes([COLLISION, TIMEOUT, COLLISION], [4, 300, 9]), shortest=np.array([2.0, 3.0, 1.0]))
    assert none["success_rate"] == 0.0 and none["success_rate_ci"][0] == 0.0 and none["success_rate_ci"][1] > 0
    assert math.isnan(none["ass"]) and all(math.isnan(x) for x in none["ass_ci"])
    assert none["spl"] == 0.0 and none["cs"] == 6.5
    stuck = summarize(episodes([TIMEOUT] * 4, [300] * 4))
    assert (stuck["timeouts"], stuck["timeout_rate"], stuck["success_rate"], stuck["collision_rate"]) == (4, 1.0, 0.0, 0.0)
    assert math.isnan(stuck["ass"]) and math.isnan(stuck["cs"])
    assert "nan" in format_table(stuck)  # the table prints undefined figures


def test_spl_against_a_hand_computed_case():
    # success, drove twice the shortest path: 2 / 4; success along the shortest path: 1;
    # a collision: 0; success stopping short of l (inside the goal disc): l / max(p, l) = 1;
    # a pair without a path: left out
    outcome = [GOAL, GOAL, COLLISION, GOAL, GOAL]
    path = np.array([4.0, 3.0, 1.0, 1.5, 2.0])
    shortest = np.array([2.0, 3.0, 5.0, 2.0, np.nan])
    np.testing.assert_allclose(spl_terms(np.array(outcome) == GOAL, path, shortest)[:4], [0.5, 1.0, 0.0, 1.0])
    s = summarize(episodes(outcome, [10] * 5, path), shortest)
    assert s["spl"] == pytest.approx((0.5 + 1.0 + 0.0 + 1.0) / 4) and s["spl_episodes"] == 4
    assert s["spl_ci"] == pytest.approx(t_interval([0.5, 1.0, 0.0, 1.0]))


def test_shortest_path_goes_around_a_wall(get_env):
    grid = FreeSpaceGrid(get_env("static_maze").env)
    # From inside static_maze's U-shaped trap (walls x in [-0.55, 2.05], y from -0.55 up to
    # 0.95, open to the north) to a point just below its bottom wall, 0.7 m away in a straight
    # line. Any path leaves the U over the tip of an arm and comes back round the bottom
    # corner. Through the wall corners themselves (-0.45, 0.95), (-0.55, 0.95), (-0.55, -0.55)
    # it is 1.662 + 0.1 + 1.5 + 1.346 = 4.61 m, a lower bound; through the same corners
    # pushed out by the 0.19 m clearance on both axes it is 1.931 + 0.1 + 1.88 + 1.499 =
    # 5.41 m, a feasible path, so an upper bound (plus the grid's 2.7 % and a cell).
    start, goal = np.array([[0.75, -0.2]]), np.array([[0.75, -0.9]])
    (length,) = grid.shortest_paths(start, goal)
    assert 4.61 < length < 5.41 * 1.027 + 0.05
    # where the straight segment is free, the straight distance, exactly
    (free,) = grid.shortest_paths(np.array([[-4.0, -4.0]]), np.array([[-4.0, -3.0]]))
    assert free == pytest.approx(1.0)


def test_pairs_without_a_path_are_nan(get_env):
    grid = FreeSpaceGrid(get_env("empty").env, clearance=0.1)
    inside_wall = np.array([[grid.lo[0] + 0.01, 0.0]])  # in the outer wall: no free cell
    assert np.isnan(grid.shortest_paths(inside_wall, np.array([[0.0, 0.0]]))).all()
