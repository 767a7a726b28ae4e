"""Several devices: averaged shards equal the whole batch, config errors, multi-host
launch, and (in a process with 4 CPU devices) sharded training against its references."""

import os
import subprocess
import sys
from pathlib import Path

import jax
import numpy as np
import pytest
from jax import numpy as jp

from irm_nav import train
from irm_nav.training import multihost
from irm_nav.agents.intrinsic import Intrinsic, IntrinsicConfig
from irm_nav.agents.td3 import TD3Learner
from irm_nav.sweep.plan import plan
from experiments import sweep
from irm_nav.training.config import make_config
from irm_nav.typed_config import ConfigError
from irm_nav.typed_config import hyper as typed_hyper
from irm_nav.agents.replay import Transition

ROOT = Path(__file__).resolve().parents[1]
SHARDS, BATCH, OBS, ACT = 4, 64, 6, 2
AXIS = "envs"


def random_batch(seed: int) -> Transition:
    rng = np.random.default_rng(seed)
    normal = lambda *shape: jp.asarray(rng.normal(size=shape), jp.float32)
    next_obs = normal(BATCH, OBS)
    terminal = jp.asarray(rng.uniform(size=BATCH) < 0.1, jp.float32)
    action = jp.asarray(rng.uniform(-1, 1, size=(BATCH, ACT)), jp.float32)
    return Transition(normal(BATCH, OBS), action, normal(BATCH), jp.zeros(BATCH), next_obs, terminal, jp.full(BATCH, 0.97), next_obs)


def as_shards(tree):
    return jax.tree.map(lambda x: x.reshape(SHARDS, x.shape[0] // SHARDS, *x.shape[1:]), tree)


def on_shards(fn, in_axes):
    """`fn` on each of SHARDS rows as on a device of its own: vmap binds the axis name as
    shard_map does, and out_axes=None refuses a result that is not the same on every row."""
    return jax.jit(jax.vmap(fn, in_axes=in_axes, out_axes=None, axis_name=AXIS))


def assert_trees_close(a, b):
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=2e-5, atol=1e-6)


def test_td3_updates_on_shards_equal_the_updates_on_their_whole_batch():
    # two updates: the critic, then (policy_delay 2) the actor and the Polyak targets; no
    # target smoothing noise, so the devices' own keys play no part
    config = make_config("test", algo="td3", hidden=(16, 16), agent={"policy_noise": 0.0, "tau": 0.005})
    hyper = config.hyper()
    whole, sharded = TD3Learner(config, OBS, ACT), TD3Learner(config, OBS, ACT, axis_name=AXIS)
    state = jax.jit(whole.init)(jax.random.PRNGKey(0), hyper)
    batches = [random_batch(i) for i in (1, 2)]
    key = jax.random.PRNGKey(3)
    update = jax.jit(lambda s, b: whole.update(s, b, key, hyper)[0])
    update_shards = on_shards(lambda s, b: sharded.update(s, b, key, hyper)[0], (None, 0))
    expected, got = state, state
    for batch in batches:
        expected, got = update(expected, batch), update_shards(got, as_shards(batch))
    assert int(got.critic_updates) == 2
    assert not np.allclose(np.asarray(jax.tree.leaves(got.actor)[0]), np.asarray(jax.tree.leaves(state.actor)[0]))  # the actor moved
    assert_trees_close(got, expected)


def test_icm_rem_and_their_normalisers_on_shards_equal_the_whole_batch():
    # one step of collecting (intrinsic rewards, normalised by running statistics of all the
    # environments' returns and observations) and one update of both modules
    config = IntrinsicConfig(modules=("icm", "rem"), hidden=(16, 16), features=8, weight=1.0, lr=1e-3, icm_beta=0.2, gamma=0.99)
    hyper = typed_hyper(config)
    whole, sharded = Intrinsic(config, OBS, ACT), Intrinsic(config, OBS, ACT, axis_name=AXIS)
    batch = random_batch(4)
    data = (batch.obs, batch.action, batch.next_obs, batch.terminal, batch.reward)  # one environment per transition

    def step(module):
        def collect_and_update(state, obs, action, next_obs, done, reward_ext):
            reward, state, _ = module.collect(state, obs, action, next_obs, done, reward_ext, hyper, jp.bool_(True))
            return reward, module.update(state, obs, action, next_obs, hyper)[0]

        return collect_and_update

    state = jax.jit(whole.init, static_argnums=1)(jax.random.PRNGKey(5), BATCH, hyper)
    reward, expected = jax.jit(step(whole))(state, *data)
    per_env = lambda tree, local: tree.replace(icm_return=local, rem_return=local, ext_return=local)  # each device's environments
    axes = per_env(jax.tree.map(lambda _: None, state), 0)  # the returns split, the rest the same on every device
    on_devices = jax.vmap(step(sharded), in_axes=(axes, 0, 0, 0, 0, 0), out_axes=(0, axes), axis_name=AXIS)
    shard_reward, got = jax.jit(on_devices)(per_env(state, jp.zeros((SHARDS, BATCH // SHARDS))), *as_shards(data))
    flat = lambda x: x.reshape(-1)
    np.testing.assert_allclose(flat(shard_reward), reward, rtol=2e-5, atol=1e-6)
    assert_trees_close(per_env(got, None), per_env(expected, None))  # normalisers and both modules, the same on every device
    assert_trees_close((flat(got.icm_return), flat(got.rem_return), flat(got.ext_return)), (expected.icm_return, expected.rem_return, expected.ext_return))


@pytest.mark.parametrize(
    "overrides, message",
    [
        ({"devices": 3}, "num_envs (16) must be a multiple of devices (3): each device takes an equal share"),
        ({"devices": 4, "agent.batch_size": 66}, "agent.batch_size (66) must be a multiple of devices (4)"),
        ({"devices": 0}, "devices must be >= 1, got 0"),
    ],
)
def test_bad_device_counts_are_one_clear_line(overrides, message):
    with pytest.raises(ConfigError) as error:
        make_config("test", **overrides)
    assert message in str(error.value) and "\n" not in str(error.value)


def test_more_devices_than_jax_sees_stop_before_compiling(capsys):
    with pytest.raises(SystemExit) as exit_info:
        train.main(["PRESET=test", "ENV=empty", "DEVICES=2"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip()
    assert "devices=2 but JAX sees 1 device(s) (cpu)" in err and "\n" not in err


@pytest.mark.parametrize(
    "argv, message",
    [
        (["devices=2"], "set devices with DEVICES and PARALLEL=envs, not devices="),
        (["PARALLEL=hosts"], "parallel='hosts' is not valid; choose one of: 'seeds', 'envs'"),
        (["DEVICES=-1"], "devices must be >= 0 (0: all of this host's), got -1"),
        (["DEVICES=3", "PARALLEL=envs"], "num_envs (16) must be a multiple of devices (3)"),
    ],
)
def test_bad_sweep_device_options_are_one_clear_line(argv, message, capsys):
    with pytest.raises(SystemExit) as exit_info:
        sweep.main(["--quick", *argv])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err


def test_the_sweep_splits_runs_over_all_devices_by_default_and_envs_when_asked():
    default = sweep.parse_args(["--quick"])[0]
    assert (default.devices, default.parallel, default.device_count()) == (0, "seeds", jax.local_device_count())
    assert plan(default)[0][0].config.devices == 1  # runs split: each run is a one-device run
    envs = sweep.parse_args(["--quick", "DEVICES=4", "PARALLEL=envs"])[0]
    assert plan(envs)[0][0].config.devices == 4


def test_multi_host_launch_reads_the_usual_variables():
    assert multihost.launch_arguments({}) is None
    assert multihost.launch_arguments({"SLURM_JOB_ID": "7", "SLURM_NTASKS": "1"}) is None  # one task: alone
    assert multihost.launch_arguments({"SLURM_JOB_ID": "7", "SLURM_NTASKS": "2"}) == {}  # JAX reads Slurm's variables
    two_hosts = {"JAX_COORDINATOR_ADDRESS": "10.0.0.1:1234", "JAX_NUM_PROCESSES": "2", "JAX_PROCESS_ID": "1"}
    assert multihost.launch_arguments(two_hosts) == {"coordinator_address": "10.0.0.1:1234", "num_processes": 2, "process_id": 1}
    for bad, message in [
        ({**two_hosts, "JAX_PROCESS_ID": "2"}, "JAX_PROCESS_ID must be in 0 .. JAX_NUM_PROCESSES - 1, got 2 of 2"),
        ({**two_hosts, "JAX_NUM_PROCESSES": "two"}, "JAX_COORDINATOR_ADDRESS is set, so JAX_NUM_PROCESSES must be a non-negative integer, got 'two'"),
        ({"JAX_COORDINATOR_ADDRESS": "10.0.0.1:1234"}, "JAX_COORDINATOR_ADDRESS is set, so JAX_NUM_PROCESSES must be a non-negative integer, got None"),
    ]:
        with pytest.raises(ConfigError) as error:
            multihost.launch_arguments(bad)
        assert str(error.value) == message


def test_initialize_starts_the_distributed_runtime_only_for_a_multi_host_launch(monkeypatch):
    calls = []
    monkeypatch.setattr(jax.distributed, "initialize", lambda **kwargs: calls.append(kwargs))
    assert multihost.initialize({}) is False and calls == []
    assert multihost.initialize({"JAX_COORDINATOR_ADDRESS": "h:1", "JAX_NUM_PROCESSES": "2", "JAX_PROCESS_ID": "0"}) is True
    assert calls == [{"coordinator_address": "h:1", "num_processes": 2, "process_id": 0}]
    assert multihost.is_primary()


@pytest.mark.slow
def test_on_four_host_devices():
    """tests/multidevice_cases.py in a process with 4 CPU devices: a data-parallel run equals
    its shards simulated on one device (irm_td3, a3c), environments split and parameters
    replicated, checkpoints restore split, runs split over devices equal the vmapped runs."""
    env = {**os.environ, "XLA_FLAGS": f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count=4".strip(), "JAX_PLATFORMS": "cpu"}
    command = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "tests/multidevice_cases.py"]
    done = subprocess.run(command, cwd=ROOT, env=env, capture_output=True, text=True)
    assert done.returncode == 0, done.stdout[-6000:] + done.stderr[-3000:]
    assert " passed" in done.stdout and "failed" not in done.stdout and "skipped" not in done.stdout
