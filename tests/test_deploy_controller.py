"""The robot-side loop (irm_nav/deploy/controller.py) without ROS: drives on fresh messages
with the exported runner's command, stops on a stale scan or odometry, without a goal, at the
goal, on mismatched frames and on a scan that misses the field of view; carries the previous
command and a recurrent state. And the import boundaries of the ROS node and the runner."""

import ast
import math
from pathlib import Path

import numpy as np
import pytest

from irm_nav.deploy import bag, contract as contracts, export, scan as scans, twist as twists
from irm_nav.deploy.controller import Controller
from irm_nav.deploy.runner import Runner

ROOT = Path(__file__).resolve().parents[1]
CONTRACT = contracts.Contract(n_bins=20, lidar_fov_deg=180.0, lidar_beams=180, lidar_max_range=10.0, lidar_min_range=0.0, lidar_obs_range=None,
                              lidar_noise_std=0.0, lidar_dropout=0.0,
                              lidar_mount=(0.12, 0.0, 0.3), v_max=1.0, w_max=1.0, control_dt=0.1, goal_radius=0.3, arena_diagonal=14.0,
                              normalize_obs=True)


@pytest.fixture(scope="module")
def runner(tmp_path_factory):
    """A 24-16-2 actor with random weights, written and read back as the exporter's .npz."""
    rng = np.random.default_rng(3)
    sizes = (CONTRACT.observation_size, 16, 2)
    layers = [(rng.normal(0, 0.5, (a, b)).astype(np.float32), rng.normal(0, 0.1, b).astype(np.float32)) for a, b in zip(sizes, sizes[1:])]
    path = export.write_npz(tmp_path_factory.mktemp("npz") / "policy.npz", export.ActorGraph(layers, 2, "action"), CONTRACT)
    return Runner(path)


def scan_message(t: float, distance: float = 2.0, beams: int = 181, first_deg: float = -90.0):
    angles = np.radians(first_deg + np.arange(beams) * 180.0 / (beams - 1))
    return bag.scan_msg(int(t * 1e9), angles[0], angles[1] - angles[0], np.full(beams, distance, np.float32), 0.05, 30.0)


def odom_message(t: float, x: float = 0.0, y: float = 0.0, yaw: float = 0.0, frame: str = "odom"):
    return bag.odometry_msg(int(t * 1e9), x, y, yaw, frame=frame)


def goal_message(x: float = 3.0, y: float = 1.0, frame: str = "odom"):
    return bag.goal_msg(0, x, y, frame)


def fed(controller: Controller, t: float, **odom) -> Controller:
    controller.on_scan(scan_message(t), t)
    controller.on_odom(odom_message(t, **odom), t)
    return controller


def test_it_drives_with_the_policys_command_and_holds_it_as_the_previous_one(runner):
    controller = Controller(runner, CONTRACT)
    controller.on_goal(goal_message(), 0.0)
    fed(controller, 0.0, x=0.5, y=-0.2, yaw=0.3)
    first = controller.step(0.05)
    assert first.reason is None
    expected_obs = scans.observation(CONTRACT, scans.from_msg(scan_message(0.0)), (0.5, -0.2, 0.3), (3.0, 1.0), (0.0, 0.0))
    np.testing.assert_allclose(first.observation, expected_obs, atol=1e-6)
    assert first.observation[20] == pytest.approx(math.hypot(2.5, 1.2), abs=1e-5)  # goal distance
    assert first.observation[21] == pytest.approx(math.atan2(1.2, 2.5) - 0.3, abs=1e-5)  # heading error
    action, command, _ = runner(expected_obs)
    assert tuple(first.twist) == pytest.approx(tuple(command), abs=1e-6)
    fed(controller, 0.1, x=0.6, y=-0.2, yaw=0.3)
    second = controller.step(0.15)
    np.testing.assert_allclose(second.observation[22:], tuple(first.twist), atol=1e-6)  # the previous command
    assert tuple(second.twist) == pytest.approx(tuple(runner(second.observation)[1]), abs=1e-6)


def test_a_stale_scan_or_odometry_stops_the_robot_until_fresh_ones_come(runner):
    controller = Controller(runner, CONTRACT, scan_timeout=0.25, odom_timeout=0.4)
    controller.on_goal(goal_message(), 0.0)
    fed(controller, 0.0)
    assert controller.step(0.2).reason is None
    controller.on_odom(odom_message(0.3), 0.3)  # odometry keeps coming, the scan does not
    stopped = controller.step(0.3)
    assert stopped.twist == twists.Twist.stop() and stopped.reason.startswith("scan stale: 0.300 s old > 0.25 s")
    controller.on_scan(scan_message(0.35), 0.35)
    resumed = controller.step(0.4)
    assert resumed.reason is None and tuple(resumed.observation[22:]) == (0.0, 0.0)  # the stop was the previous command
    controller.on_scan(scan_message(0.75), 0.75)
    stale_odom = controller.step(0.75)
    assert stale_odom.twist == twists.Twist.stop() and stale_odom.reason.startswith("odometry stale: 0.450 s old > 0.4 s")


def test_it_stops_without_a_goal_or_data_at_the_goal_on_other_frames_and_on_a_scan_it_cannot_read(runner):
    controller = Controller(runner, CONTRACT)
    assert controller.step(0.0).reason == "no goal yet"
    controller.on_goal(goal_message(), 0.0)
    assert controller.step(0.0).reason == "no scan yet"
    controller.on_scan(scan_message(0.0), 0.0)
    assert controller.step(0.0).reason == "no odometry yet"
    controller.on_odom(odom_message(0.0, x=2.9, y=1.1), 0.0)
    assert controller.step(0.05).reason == "goal reached"
    controller.on_odom(odom_message(0.1, frame="map"), 0.1)
    assert "frame 'odom' but odometry in 'map'" in controller.step(0.1).reason
    controller.on_odom(odom_message(0.2), 0.2)
    controller.on_scan(scan_message(0.2, beams=171, first_deg=-85.0), 0.2)  # a scan 10 degrees short of the fov
    decision = controller.step(0.2)
    assert decision.twist == twists.Twist.stop() and "without a ray" in decision.reason


def test_the_robots_limits_bound_the_command(runner):
    free, limited = Controller(runner, CONTRACT), Controller(runner, CONTRACT, v_limit=0.05, w_limit=0.02)
    for controller in (free, limited):
        controller.on_goal(goal_message(), 0.0)
        fed(controller, 0.0)
    v, w = free.step(0.0).twist
    assert v > 0.05 and abs(w) > 0.02  # the random actor's command here, so that the limits bite
    assert tuple(limited.step(0.0).twist) == pytest.approx((0.05, math.copysign(0.02, w)))


def test_a_recurrent_policys_state_is_carried_and_starts_over_with_a_new_goal():
    seen = []

    def act(obs, state=None):
        seen.append(state)
        return np.zeros(2, np.float32), np.zeros(2, np.float32), (0 if state is None else state) + 1

    controller = Controller(act, CONTRACT)
    controller.on_goal(goal_message(), 0.0)
    for k in range(3):
        fed(controller, 0.1 * k)
        controller.step(0.1 * k)
    controller.on_goal(goal_message(-2.0, 0.0), 0.3)
    fed(controller, 0.3)
    controller.step(0.3)
    assert seen == [None, 1, 2, None]


def python_files(folder: str):
    return sorted((ROOT / folder).rglob("*.py"))


def imported(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            names.add(node.module.split(".")[0])
    return names


def test_only_the_node_imports_rclpy_and_the_runner_needs_numpy_alone():
    importers = [p.relative_to(ROOT).as_posix() for top in ("irm_nav", "experiments", "tests") for p in python_files(top)
                 if imported(p) & {"rclpy", "geometry_msgs", "sensor_msgs", "nav_msgs"}]
    assert importers == ["irm_nav/deploy/ros2_node.py"]
    assert imported(ROOT / "irm_nav/deploy/runner.py") == {"numpy"}
    assert len((ROOT / "irm_nav/deploy/runner.py").read_text().splitlines()) <= 60  # short enough to read whole: the layers, the two memories, the reset


def test_the_launch_file_passes_every_parameter_the_node_declares():
    node = ast.parse((ROOT / "irm_nav/deploy/ros2_node.py").read_text())
    declared = next(n for n in ast.walk(node) if isinstance(n, ast.Tuple) and len(n.elts) > 5 and all(isinstance(e, ast.Tuple) for e in n.elts))
    parameters = {e.elts[0].value for e in declared.elts}
    launch = ast.parse((ROOT / "irm_nav/deploy/launch/irm_nav.launch.py").read_text())
    arguments = next(n for n in ast.walk(launch) if isinstance(n, ast.Assign) and n.targets[0].id == "ARGUMENTS").value
    assert {k.value for k in arguments.keys} - {"python"} == parameters
