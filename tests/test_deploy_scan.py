"""The scan adapter (irm_nav/deploy/scan.py) against the simulator: LaserScans cast with plain
MuJoCo's mj_ray from the env's lidar at poses in static_maze give the env's own observation
there; the reading conventions, the coverage errors and the action -> Twist map."""

import math

import jax
import mujoco
import numpy as np
import pytest
from jax import numpy as jp

from irm_nav.deploy import bag, contract as contracts, scan as scans, twist as twists
from irm_nav.envs import observation, robot, sensors
from tests.conftest import row, to_mujoco

GEOMGROUP = np.array(sensors.LIDAR_GEOMGROUP, dtype=np.uint8)
POSES = 4


def maze_cases(get_env, **overrides):
    """(env, contract, cases): static_maze with training's normalised observation, and POSES
    (state, command) pairs: the state one step after `reset_to` at a drawn start, yaw and
    goal, and the (v, w) of that step's action, the state's previous command."""
    c = get_env("static_maze", normalize_obs=True, **overrides)
    env = c.env
    starts = c.reset_batch(jax.random.split(jax.random.PRNGKey(21), POSES)).pipeline_state
    reset_to = jax.jit(env.reset_to)
    cases = []
    for i in range(POSES):
        data = row(starts, i)
        start, yaw = env.base_pose(data)
        action = np.array([0.2 - 0.3 * i, 0.7 - 0.4 * i], np.float32)
        state = c.step(reset_to(start, yaw, env.goal_position(data)), jp.asarray(action))
        cases.append((state, np.array(robot.action_to_command(action, env.config.v_max, env.config.w_max), np.float64)))
    return env, contracts.from_env(env), cases


@pytest.fixture(scope="module")
def maze(get_env):
    return maze_cases(get_env)


# The TurtleBot3 Burger with its own LDS-01 (360 beams, 0.12-3.5 m), and with the Pioneer's
# 180-degree lidar as a Pioneer policy plays on it (its sectors, its 10 m normalisation).
TURTLEBOT = {"turtlebot3": {"robot": "turtlebot3"},
             "p3dx_policy": {"robot": "turtlebot3", "lidar_beams": 180, "lidar_fov_deg": 180.0, "lidar_obs_range": 10.0}}


@pytest.fixture(scope="module", params=list(TURTLEBOT))
def turtlebot_maze(get_env, request):
    return maze_cases(get_env, **TURTLEBOT[request.param])


def cast(env, state, angles: np.ndarray) -> np.ndarray:
    """The oracle scanner: mj_ray from the env's lidar origin along robot-frame `angles` (rad),
    on a CPU MjData with the state's poses; inf where a ray hits nothing."""
    d = to_mujoco(env, state.pipeline_state)
    origin = np.asarray(env.lidar_origin(state.pipeline_state)[0], np.float64)
    rotation = d.site_xmat[env.mj_model.site("lidar").id].reshape(3, 3)
    geomid = np.zeros(1, np.int32)
    out = []
    for a in angles:
        dist = mujoco.mj_ray(env.mj_model, d, origin, rotation @ np.array([math.cos(a), math.sin(a), 0.0]), GEOMGROUP, 1, -1, geomid)
        out.append(np.inf if dist < 0 else dist)
    return np.array(out)


def laser_scan(angles_deg: np.ndarray, ranges: np.ndarray, decreasing: bool, range_min: float = 0.05, range_max: float = 30.0):
    """A sensor_msgs/LaserScan (rosbags' ROS 2 Humble class, float32 fields) of rays at
    scanner-frame `angles_deg` (increasing), written in increasing or decreasing order."""
    if decreasing:
        angles_deg, ranges = angles_deg[::-1], ranges[::-1]
    inc = math.radians(angles_deg[1] - angles_deg[0])
    return scans.from_msg(bag.scan_msg(0, math.radians(angles_deg[0]), inc, ranges, range_min, range_max))


def pose_goal(env, state):
    data = state.pipeline_state
    pos, yaw = env.base_pose(data)
    return (float(pos[0]), float(pos[1]), float(yaw)), np.asarray(env.goal_position(data), float)


def env_observation(env, state) -> np.ndarray:
    """The env's own observation at the state, with lidar noise 0."""
    return np.asarray(env.observe(state.pipeline_state, jax.random.PRNGKey(0))[0])


# Scanners whose rays sit at the training beams' angles: 1-degree rays centred in 1-degree
# slices (sensors.beam_angles' layout), 270 and 360 degrees, any whole-degree mounting yaw.
CENTRED = [(270, 0.0), (360, 0.0), (360, 90.0), (270, -30.0)]


@pytest.mark.parametrize("decreasing", [False, True], ids=["increasing", "decreasing"])
@pytest.mark.parametrize("span, mount_deg", CENTRED, ids=[f"{s}deg-mount{m:g}" for s, m in CENTRED])
def test_a_scan_at_the_training_angles_gives_the_env_observation(maze, span, mount_deg, decreasing):
    env, contract, cases = maze
    scanner = sensors.beam_angles(span, math.radians(span))  # scanner frame: -134.5, ..., 134.5 deg for 270
    for state, command in cases:
        ranges = cast(env, state, scanner + math.radians(mount_deg))
        outside = np.abs(scans.wrap(scanner + math.radians(mount_deg))) > 0.5 * contract.fov
        ranges = np.where(outside & (np.arange(span) % 2 == 0), np.nan, ranges)  # rays outside the fov do not count
        scan = laser_scan(np.degrees(scanner), ranges, decreasing)
        pose, goal = pose_goal(env, state)
        raw = scans.observation(contract, scan, pose, goal, command, mount_yaw=math.radians(mount_deg))
        expected = env_observation(env, state)
        np.testing.assert_allclose(scans.normalized(contract, raw), expected, atol=1e-6)
        np.testing.assert_allclose(raw[: contract.n_bins], expected[: contract.n_bins] * contract.lidar_max_range, atol=1e-5)


@pytest.mark.parametrize("decreasing", [False, True], ids=["increasing", "decreasing"])
def test_the_turtlebots_lds01_scan_gives_the_env_observation(turtlebot_maze, decreasing):
    """The LDS-01's scan as its driver writes it (360 rays 1 degree apart, centred in 1-degree
    slices, range_min 0.12 m, range_max 3.5 m: a farther return is out of range) gives the
    env's observation on the TurtleBot, whichever lidar the policy was trained with."""
    env, contract, cases = turtlebot_maze
    assert (env.config.lidar_max_range, contract.lidar_min_range, contract.lidar_mount) == (3.5, 0.12, (-0.032, 0.0, 0.182))
    scanner = sensors.beam_angles(360, 2 * math.pi)
    beyond = 0
    for state, command in cases:
        ranges = cast(env, state, scanner)
        beyond += int((ranges > 3.5).sum())
        scan = laser_scan(np.degrees(scanner), ranges, decreasing, range_min=0.12, range_max=3.5)
        pose, goal = pose_goal(env, state)
        raw = scans.observation(contract, scan, pose, goal, command)
        np.testing.assert_allclose(scans.normalized(contract, raw), env_observation(env, state), atol=1e-6)
    assert beyond > 0  # static_maze's walls: some returns beyond the LDS-01's range, lost on both sides


# ROS drivers' usual layout: a ray at angle_min = -span/2 and every 0.5 degrees on. The rays
# hold every training angle (-89.5, ..., 89.5) and one between each two.
HALF = [(270, 541), (360, 720)]


@pytest.mark.parametrize("decreasing", [False, True], ids=["increasing", "decreasing"])
@pytest.mark.parametrize("span, rays", HALF, ids=[f"{s}deg" for s, _ in HALF])
def test_a_half_degree_scan_reads_within_its_own_ray_step_of_the_env(maze, span, rays, decreasing):
    """The tolerance that follows from the ray layout: a sector's minimum over more rays is
    at most training's (its rays include the training ones), and at least training's less the
    range step from the nearest-reading ray to its neighbour at a training angle in the sector."""
    env, contract, cases = maze
    angles_deg = -span / 2 + 0.5 * np.arange(rays)
    training = np.isclose((angles_deg + 0.5) % 1.0, 0.0)  # x.5 degrees
    sector = scans.sector_of(np.radians(angles_deg), contract.fov, contract.n_bins)
    worst = 0.0
    for state, command in cases:
        ranges = cast(env, state, np.radians(angles_deg))
        scan = laser_scan(angles_deg, ranges, decreasing)
        pose, goal = pose_goal(env, state)
        raw = scans.observation(contract, scan, pose, goal, command)
        expected = env_observation(env, state) * np.asarray(observation.scale(contract, contract.arena_diagonal))
        np.testing.assert_allclose(raw[contract.n_bins:], expected[contract.n_bins:], atol=1e-5)
        reading = np.minimum(ranges, contract.lidar_max_range)
        for j in range(contract.n_bins):
            assert raw[j] <= expected[j] + 1e-5
            k = np.flatnonzero(sector == j)[np.argmin(reading[sector == j])]
            neighbours = [i for i in (k - 1, k, k + 1) if 0 <= i < rays and sector[i] == j and training[i]]
            assert expected[j] <= min(reading[i] for i in neighbours) + 1e-5
            worst = max(worst, expected[j] - raw[j])
    assert 0.0 < worst < 0.5  # static_maze's walls at these poses: the extra rays do see nearer points


def test_sectors_follow_the_training_lidars_assignment():
    for beams, fov, bins in ((180, math.pi, 20), (50, math.pi, 20), (360, 2 * math.pi, 20), (270, 1.5 * math.pi, 12)):
        spec = sensors.make_lidar(beams, fov, bins, 10.0, 0.0)
        sector = scans.sector_of(sensors.beam_angles(beams, fov), fov, bins)
        for j in range(bins):
            np.testing.assert_array_equal(np.flatnonzero(sector == j), spec.sector_beams[j][spec.sector_beams[j] < beams])
    assert scans.sector_of(np.radians([-90.0001, 90.0001, 179.0]), math.pi, 20).tolist() == [-1, -1, -1]


def small_contract(**changes) -> contracts.Contract:
    fields = dict(n_bins=20, lidar_fov_deg=180.0, lidar_beams=180, lidar_max_range=10.0, lidar_min_range=0.0, lidar_obs_range=None,
                  lidar_noise_std=0.0, lidar_dropout=0.0,
                  lidar_mount=(0.12, 0.0, 0.3), v_max=1.0, w_max=1.0, control_dt=0.1, goal_radius=0.3, arena_diagonal=14.0, normalize_obs=True)
    return contracts.Contract(**{**fields, **changes})


def test_lost_returns_read_max_range_and_too_close_reads_range_min():
    scan = scans.Scan(0.0, 0.6, 0.1, 0.1, 8.0, np.array([np.inf, np.nan, 0.05, 8.5, -np.inf, 2.5, 12.0], np.float32))
    np.testing.assert_allclose(scans.readings(scan, 10.0), [10.0, 10.0, 10.0, 10.0, 0.1, 2.5, 10.0], atol=1e-6)
    long_range = scan._replace(range_max=30.0)
    assert scans.readings(long_range, 10.0)[-1] == 10.0  # a valid reading beyond training's max range is clipped to it
    # a training lidar that lost returns nearer than 0.12 m (the LDS-01): so does the adapter, -inf's range_min included
    np.testing.assert_allclose(scans.readings(scan._replace(ranges=np.array([0.11, 0.12, -np.inf, 2.5])), 3.5, 0.12), [3.5, 0.12, 3.5, 2.5])
    # through the sectors: sector 3's rays all lost read max range, sector 4's one near ray wins
    contract = small_contract()
    angles = sensors.beam_angles(180, math.pi)
    ranges = np.full(180, 3.0)
    ranges[27:36] = [np.nan, np.inf, 0.01, np.inf, np.nan, 40.0, np.inf, np.nan, np.inf]  # sector 3: 27..35 deg from the right
    ranges[36:45] = [np.nan] * 4 + [-np.inf] + [np.nan] * 4
    pooled = scans.sectors(contract, scans.Scan(angles[0], angles[-1], angles[1] - angles[0], 0.02, 30.0, ranges))
    assert pooled[3] == 10.0 and pooled[4] == pytest.approx(0.02) and np.all(np.delete(pooled, [3, 4]) == 3.0)


def one_degree(first_deg: float, last_deg: float, step_deg: float = 1.0) -> scans.Scan:
    angles = np.radians(np.arange(first_deg, last_deg + 1e-9, step_deg))
    return scans.Scan(angles[0], angles[-1], angles[1] - angles[0], 0.05, 30.0, np.full(len(angles), 2.0))


def test_a_scan_that_misses_part_of_the_field_of_view_is_a_one_line_error():
    contract = small_contract()
    with pytest.raises(scans.ScanError, match=r"leaves -90.00..-85.00 deg .* without a ray") as error:
        scans.sectors(contract, one_degree(-85, 85))
    assert "\n" not in str(error.value)
    with pytest.raises(scans.ScanError, match="check mount_yaw"):
        scans.sectors(contract, one_degree(-135, 135), mount_yaw=math.pi)  # a 270-degree scanner facing backwards: blind ahead
    with pytest.raises(scans.ScanError, match="leave sector .* without a ray"):
        scans.sectors(contract, one_degree(-90, 90, 9.5))  # coarser than the 9-degree sectors
    with pytest.raises(scans.ScanError, match="but angle_max is"):
        scans.sectors(contract, one_degree(-90, 90)._replace(angle_max=math.radians(120)))
    with pytest.raises(scans.ScanError, match="angle_increment is 0"):
        scans.sectors(contract, one_degree(-90, 90)._replace(angle_increment=0.0))
    scans.sectors(contract, one_degree(-89, 89))  # one increment short at each edge is covered
    scans.sectors(small_contract(lidar_fov_deg=360.0), one_degree(-180, 179))  # a full turn, no gap across the back


def test_actions_map_to_twists_within_the_limits():
    contract = small_contract(v_max=0.8, w_max=1.2)
    assert twists.from_action(contract, [1.0, 1.0]) == pytest.approx((0.8, 1.2))
    assert twists.from_action(contract, [-1.0, 0.0]) == pytest.approx((0.0, 0.0))
    assert twists.from_action(contract, [3.0, -5.0]) == pytest.approx((0.8, -1.2))  # outside [-1, 1]: clipped as training clips
    assert twists.from_action(contract, [1.0, -1.0], v_limit=0.5, w_limit=0.6) == pytest.approx((0.5, -0.6))
    assert twists.from_action(contract, [1.0, 1.0], v_limit=2.0) == pytest.approx((0.8, 1.2))  # a limit never raises training's
    for action in ([0.3, -0.7], [-0.9, 0.2]):
        np.testing.assert_allclose(twists.to_action(contract, twists.from_action(contract, action)), action, atol=1e-6)
