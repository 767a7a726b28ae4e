"""The exported policy (python -m experiments.export) against the JAX policy it came from, on
10,000 observations of real episodes, for a TD3-family run and a SAC run; and a recorded
episode: a ROS 2 bag of a simulated test episode replayed through the scan adapter, the
controller and the exported policy gives the commands the policy gave in simulation, which
drive the simulator to the goal again."""

import dataclasses
import json

import jax
import numpy as np
import onnx
import pytest
from jax import numpy as jp

from experiments import export as export_command
from experiments import replay as replay_command
from irm_nav import envs
from irm_nav.deploy import bag, contract as contracts, export, policy as policies, record, replay, twist as twists
from irm_nav.envs import GOAL, observation, robot
from irm_nav.envs.wrappers import AutoReset
from irm_nav.training.config import run_name
from irm_nav.training.loop import run
from irm_nav.training.runs import load_policy
from tests.conftest import tiny_run_config

OBSERVATIONS, ENVS = 10_000, 100


@pytest.fixture(scope="module")
def sac_run(tmp_path_factory):
    """A tiny SAC run on `empty`, as tiny_run is the tiny irm_td3 one."""
    config = tiny_run_config(algo="sac")
    out = tmp_path_factory.mktemp("sac_runs")
    run(config, out=out, progress=False)
    return out / run_name(config), config


@pytest.fixture(scope="module")
def runs(tiny_run, sac_run, tmp_path_factory):
    """{name: (run folder, export folder, Policy)}, each run exported in both formats."""
    out = {}
    for name, (folder, _) in (("irm_td3", tiny_run), ("sac", sac_run)):
        target = tmp_path_factory.mktemp(f"export_{name}")
        export.export(folder, target)
        out[name] = (folder, target, load_policy(folder))
    return out


def episode_observations(policy) -> tuple[np.ndarray, np.ndarray]:
    """(raw observations (OBSERVATIONS, obs), the JAX policy's actions on them) of the policy
    playing ENVS environments of its env, each episode followed by a fresh one (AutoReset);
    the env's raw observation, normalised as training's env normalises it, is what it reads."""
    contract = contracts.from_env(policy.env)
    raw_env = AutoReset(envs.build(policy.config.env_name, dataclasses.replace(policy.config.env, normalize_obs=False)))
    act = lambda raw: policy.act(observation.normalize(contract, raw, contract.arena_diagonal))

    def body(state, _):
        action = act(state.obs)
        return jax.vmap(raw_env.step)(state, action), (state.obs, action)

    @jax.jit
    def play(keys):
        return jax.lax.scan(body, jax.vmap(raw_env.reset)(keys), None, length=OBSERVATIONS // ENVS)[1]

    obs, actions = play(jax.random.split(jax.random.PRNGKey(5), ENVS))
    return np.asarray(obs).reshape(OBSERVATIONS, -1), np.asarray(actions).reshape(OBSERVATIONS, -1)


@pytest.mark.parametrize("name", ["irm_td3", "sac"])
def test_the_exported_files_act_as_the_jax_policy_on_real_episodes(runs, name):
    folder, target, policy = runs[name]
    raw, reference = episode_observations(policy)
    contract = contracts.from_env(policy.env)
    assert len(np.unique(raw.round(4), axis=0)) > 0.9 * OBSERVATIONS  # distinct states, not one stuck pose
    keys = jax.random.split(jax.random.PRNGKey(5), 8)
    trained_obs = jax.vmap(policy.env.reset)(keys).obs  # training's env, normalising inside
    np.testing.assert_allclose(np.asarray(observation.normalize(contract, jp.asarray(raw[:8]), contract.arena_diagonal)), trained_obs, atol=1e-6)
    v, w = (np.asarray(x) for x in robot.action_to_command(reference, contract.v_max, contract.w_max))
    for backend in policies.BACKENDS:
        exported = policies.load(target, backend)
        action, command, state = exported.act(raw)
        assert state is None and exported.contract == contract
        assert np.abs(action - reference).max() <= 1e-5, f"{name} {backend}: {np.abs(action - reference).max():.2e}"
        assert np.abs(command - np.stack([v, w], axis=-1)).max() <= 1e-5
    one = policies.load(target, "onnx").act(raw[0])[0]  # one observation, no batch axis
    assert one.shape == (2,) and np.abs(one - reference[0]).max() <= 1e-5


def test_the_card_holds_the_contract_config_and_held_out_figures(runs):
    for name, (folder, target, policy) in runs.items():
        card = json.loads((target / "card.json").read_text())
        summary = json.loads((folder / "summary.json").read_text())
        assert card["algo"] == name and card["training_config"] == json.loads((folder / "config.json").read_text())
        assert card["held_out"] == {"test": summary["test"], "validation": summary["validation"]}
        c = policy.env.config
        assert (card["lidar"]["fov_deg"], card["lidar"]["beams"], card["lidar"]["sectors"], card["lidar"]["max_range_m"]) == (
            c.lidar_fov_deg, c.lidar_beams, c.n_bins, c.lidar_max_range)
        assert (card["lidar"]["noise_std_m"], card["lidar"]["dropout"], card["lidar"]["mount_in_base_m"]) == (c.lidar_noise_std, c.lidar_dropout, [0.12, 0.0, 0.3])
        layout = card["observation"]["layout"]
        assert [e["unit"] for e in layout] == ["m"] * c.n_bins + ["m", "rad", "m/s", "rad/s"]
        assert layout[0]["from_deg"] == -90 and layout[-5]["to_deg"] == 90 and len(layout[0]["training_beams_deg"]) == 9
        np.testing.assert_allclose(card["observation"]["normalization"]["obs_scale"],
                                   np.asarray(observation.scale(c, policy.env.arena_diagonal)), rtol=1e-6)
        assert card["export_check"]["max_abs_action_diff_onnx"] <= 1e-5 and card["actor"]["state"] == [] and card["actor"]["memory"] == "none"
        assert card["actor"]["head"] == ("mean" if name == "sac" else "action")
        ops = {node.op_type for node in onnx.load(target / "policy.onnx").graph.node}
        assert ops <= {"Div", "MatMul", "Add", "Relu", "Slice", "Tanh", "Mul"}


def test_export_errors_are_one_line(tiny_run, tmp_path, capsys):
    folder, _ = tiny_run
    for argv, message in (([f"RUN={tmp_path}"], "config.json not found"), ([f"RUN={folder}", "FORMAT=tflite"], "FORMAT='tflite' is not valid"),
                          (["FORMAT=onnx"], "give RUN=")):
        with pytest.raises(SystemExit) as exit_:
            export_command.main(argv)
        err = capsys.readouterr().err
        assert exit_.value.code == 2 and message in err and err.count("\n") == 1
    card = export_command.main([f"RUN={folder}", "FORMAT=npz", f"OUT={tmp_path / 'npz_only'}"])
    assert card["files"] == {"npz": "policy.npz"} and sorted(p.name for p in (tmp_path / "npz_only").iterdir()) == ["card.json", "policy.npz"]


# The recorded episodes start in the arena's south-west quarter: from there the beams toward
# the north-east corner (about 45 degrees) reach no wall within the lidar's 10 m.
START = (-2.5, -2.5)


def solved_pair(policy):
    """(start, yaw, goal) of the pair the policy solves in the most steps, among goals 0.6 to
    2 m from START in 24 directions between -30 and 120 degrees, the robot facing +x or the
    goal: a tiny run solves few pairs, so the test picks one."""
    env = policy.env
    angles = np.radians(np.linspace(-30.0, 120.0, 24))  # toward the arena's middle; the first scan sees past the corner
    cases = [((START[0] + r * np.cos(a), START[1] + r * np.sin(a)), yaw) for r in (0.6, 1.0, 1.5, 2.0) for a in angles for yaw in (0.0, a)]
    goals = np.array([g for g, _ in cases], np.float32)
    yaws = np.array([yaw for _, yaw in cases], np.float32)
    starts = np.broadcast_to(np.asarray(START, np.float32), goals.shape)

    @jax.jit
    def play(starts, yaws, goals):
        states = jax.vmap(env.reset_to)(starts, yaws, goals)

        def body(carry, _):
            state, outcome, steps = carry
            state = jax.vmap(env.step)(state, policy.act(state.obs))
            ended = (outcome == 0) & (state.done > 0)
            return (state, jp.where(ended, state.info["outcome"], outcome), jp.where(ended, state.info["step_count"], steps)), None

        zeros = jp.zeros(len(goals), jp.int32)
        return jax.lax.scan(body, (states, zeros, zeros), None, length=env.config.max_steps)[0][1:]

    outcome, steps = (np.asarray(x) for x in play(starts, yaws, goals))
    solved = np.flatnonzero(outcome == GOAL)
    assert len(solved), f"the tiny policy solves none of the {len(goals)} candidate pairs (outcomes {np.unique(outcome).tolist()})"
    best = solved[np.argmax(steps[solved])]
    return starts[best], float(yaws[best]), goals[best]


@pytest.fixture(scope="module")
def recorded(runs, tmp_path_factory):
    folder, target, policy = runs["irm_td3"]
    start, yaw, goal = solved_pair(policy)
    recording = record.record_episode(policy.env, policy.act, start, yaw, goal, tmp_path_factory.mktemp("bags") / "episode")
    return recording, (start, yaw, goal)


def test_a_recorded_episode_replays_to_the_same_commands_which_reach_the_goal(runs, recorded):
    recording, (start, yaw, goal) = recorded
    _, target, policy = runs["irm_td3"]
    assert recording.outcome == GOAL and recording.steps >= 5
    messages = bag.read(recording.path)
    scans = [m.msg for m in messages if m.topic == "/scan"]
    assert {m.topic for m in messages} == set(bag.TOPICS) and all(type(s).__msgtype__ == "sensor_msgs/msg/LaserScan" for s in scans)
    assert any(np.isinf(np.asarray(s.ranges)).any() for s in scans)  # lost returns toward the far corner, written as a driver writes them
    for backend in policies.BACKENDS:
        result = replay.replay(recording.path, policies.load(target, backend))
        assert result.reasons == [None] * recording.steps
        assert np.abs(result.recorded - recording.commands).max() <= 1e-6  # the bag holds what the simulator commanded
        assert np.abs(result.replayed - recording.commands).max() <= 1e-5, f"{backend}: {np.abs(result.replayed - recording.commands).max():.2e}"
    # the replayed commands, driven open loop in the simulator from the recorded start, reach the goal at the same step
    env, contract = policy.env, contracts.from_env(policy.env)
    step = jax.jit(env.step)
    state = jax.jit(env.reset_to)(start, yaw, goal)
    odometry = [m.msg.pose.pose.position for m in messages if m.topic == "/odom"]
    for k, command in enumerate(result.replayed):
        assert float(state.done) == 0.0
        state = step(state, jp.asarray(twists.to_action(contract, twists.Twist(*command))))
        position = np.asarray(env.base_pose(state.pipeline_state)[0])
        np.testing.assert_allclose(position, (odometry[k + 1].x, odometry[k + 1].y), atol=1e-4)
    assert int(state.info["outcome"]) == GOAL and int(state.info["step_count"]) == recording.steps


def test_the_replay_command_and_its_one_line_errors(runs, recorded, tmp_path, capsys):
    recording, _ = recorded
    folder, target, _ = runs["irm_td3"]
    result = replay_command.main([f"BAG={recording.path}", f"RUN={folder}", f"EXPORT={target}", "BACKEND=npz", f"OUT={tmp_path / 'cmds.csv'}"])
    assert result["commands"] == recording.steps and result["max_abs_v"] <= 1e-5 and result["max_abs_w"] <= 1e-5 and result["stops"] == 0
    assert len((tmp_path / "cmds.csv").read_text().splitlines()) == recording.steps + 1
    messages = bag.read(recording.path)
    no_odom = bag.write(tmp_path / "no_odom", [m for m in messages if m.topic != "/odom"])
    twist_scan = bag.write(tmp_path / "twist_scan", [m if m.topic != "/scan" else bag.Message("/scan", m.time_ns, bag.twist_msg(0, 0))
                                                   for m in messages], types={"/scan": "geometry_msgs/msg/Twist"})
    cases = (
        ([f"BAG={no_odom}", f"RUN={folder}"], "has no topic /odom (nav_msgs/msg/Odometry); it holds /cmd_vel, /goal_pose, /scan"),
        ([f"BAG={twist_scan}", f"RUN={folder}"], "topic /scan in"),
        ([f"BAG={recording.path}", f"RUN={tmp_path}"], "config.json not found"),
        ([f"BAG={tmp_path}", f"RUN={folder}"], "is not a ROS 2 bag folder"),
        ([f"BAG={recording.path}", f"RUN={folder}", "BACKEND=tensorrt"], "BACKEND='tensorrt' is not valid"),
    )
    for argv, message in cases:
        with pytest.raises(SystemExit) as exit_:
            replay_command.main(argv)
        err = capsys.readouterr().err
        assert exit_.value.code == 2 and message in err and err.count("\n") == 1, err
    assert "carries geometry_msgs/msg/Twist; the policy needs sensor_msgs/msg/LaserScan there" in str(pytest.raises(bag.BagError, bag.read, twist_scan).value)
