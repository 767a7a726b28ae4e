"""Training on 4 devices: run by tests/test_distributed.py with pytest in a process that has
4 CPU devices (XLA_FLAGS=--xla_force_host_platform_device_count=4 must be set before JAX
starts, so not in the suite's own process). The agents train on tests/point_env.py: what
is tested is the placement and the collectives, which do not depend on the physics, and
the MJX scene would take most of the time compiling (its sharded run was checked by hand).
"""

import jax
import numpy as np
import pytest
from jax import numpy as jp
from jax.sharding import PartitionSpec as P

from irm_nav.training import distributed
from irm_nav.training.checkpoint import Checkpointer
from irm_nav.training.config import TrainConfig, make_config
from irm_nav.training.make import make_train
from irm_nav.training.trainer import env_steps_per_call
from tests.point_env import PointGoal

DEVICES = 4
# 16 environments (4 per device), batches of 32 (8 per device) from iteration 4 on, 2 calls
SMALL = {"num_envs": 16, "agent.batch_size": 32, "agent.learning_starts": 64, "iterations_per_call": 10, "devices": DEVICES}


def config(algo: str) -> TrainConfig:
    steps = SMALL["num_envs"] * SMALL["iterations_per_call"] * (5 if algo == "a3c" else 1) * 2
    own = {k: v for k, v in SMALL.items() if algo != "a3c" or not k.startswith("agent.")}  # a3c has no replay
    return make_config("test", algo=algo, total_env_steps=steps, **own)


def assert_trees_close(a, b):
    for (path, x), y in zip(jax.tree_util.tree_leaves_with_path(a), jax.tree.leaves(b)):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-5, atol=1e-6, err_msg=jax.tree_util.keystr(path))


@pytest.fixture(scope="module", params=["irm_td3", "a3c"])
def sharded_and_simulated(request):
    """(trainer, final state and metrics on 4 devices, the same 4 shards vmapped on one device)."""
    cfg = config(request.param)
    trainer = make_train(cfg, PointGoal())
    simulated = distributed.data_parallel(cfg, trainer.env, simulate=True)
    key = jax.random.PRNGKey(7)
    return trainer, jax.jit(trainer.train)(key), jax.jit(simulated.train)(key)


def test_four_host_devices():
    assert jax.device_count() == DEVICES


def test_a_run_on_four_devices_equals_its_four_shards_simulated_on_one(sharded_and_simulated):
    trainer, (state, metrics), (reference, reference_metrics) = sharded_and_simulated
    assert_trees_close(state, reference)  # parameters, optimiser states, environments, replay shards
    assert_trees_close(metrics, reference_metrics)
    assert int(state.env_steps) == trainer.num_calls * env_steps_per_call(trainer.config)
    assert float(jp.sum(metrics["count/updates"])) > 0
    assert np.all(np.asarray(metrics["count/env_steps"]) == env_steps_per_call(trainer.config))  # all devices' steps counted
    assert {d for x in jax.tree.leaves(reference) for d in x.devices()} == {jax.devices()[0]}  # the reference ran on one device


def test_environments_are_split_over_the_devices_and_parameters_replicated(sharded_and_simulated):
    trainer, (state, _), _ = sharded_and_simulated
    obs = state.env_state.obs  # (devices, num_envs / devices, obs)
    assert obs.shape[:2] == (DEVICES, trainer.config.num_envs // DEVICES)
    assert obs.sharding.spec == P(distributed.ENVS) and len(obs.sharding.device_set) == DEVICES
    assert len({np.asarray(obs[d]).tobytes() for d in range(DEVICES)}) == DEVICES  # four different sets of environments
    for leaf in jax.tree.leaves(trainer.agent.params(state)):
        assert leaf.sharding.is_fully_replicated and len(leaf.sharding.device_set) == DEVICES
    if hasattr(state, "buffer"):
        shards = state.buffer.experience.obs.shape  # (devices, ..., capacity of a shard, obs)
        assert shards[0] == DEVICES and np.prod(shards[1:-1]) == trainer.config.agent.buffer_size // DEVICES  # one replay shard per device


def test_a_checkpoint_of_a_sharded_state_restores_split_as_it_was(sharded_and_simulated, tmp_path):
    _, (state, _), _ = sharded_and_simulated
    checkpointer = Checkpointer(tmp_path)
    checkpointer.save(1, state)
    restored = checkpointer.restore(state)
    checkpointer.close()
    assert_trees_close(restored, state)
    assert all(a.sharding == b.sharding for a, b in zip(jax.tree.leaves(restored), jax.tree.leaves(state)))


def test_runs_split_over_devices_equal_the_vmapped_runs_on_one():
    # three runs (seeds 0 and 1, and seed 0 at ten times the actor learning rate) padded to
    # four, one per device, against the same three vmapped on one device
    trainer = make_train(make_config("test", algo="td3", total_env_steps=320, **{**SMALL, "devices": 1}), PointGoal())
    hypers = jax.tree.map(lambda x: jp.stack([x, x, x]), trainer.config.hyper())
    hypers = hypers._replace(agent=hypers.agent._replace(actor_lr=jp.array([1e-3, 1e-3, 1e-2])))
    keys = jp.stack([jax.random.PRNGKey(0), jax.random.PRNGKey(1), jax.random.PRNGKey(0)])
    evaluate = lambda state: state.learner.actor
    results = {}
    for devices in (DEVICES, 1):
        runs = distributed.compile_runs(trainer, {"test": evaluate}, keys, hypers, devices)
        state = runs.init(keys, hypers)
        curves = []
        for _ in range(trainer.num_calls):
            state, metrics = runs.interval(state)
            curves.append(jax.device_get(metrics))
        results[devices] = (state, curves, jax.device_get(runs.evaluate["test"](state)))
    (split, split_curves, split_actor), (alone, curves, actor) = results[DEVICES], results[1]
    assert split.env_steps.shape == (DEVICES,) and split.env_steps.sharding.spec == P(distributed.RUNS)  # padded to 4, one run per device
    assert alone.env_steps.shape == (3,)
    assert_trees_close(split_curves, curves)  # per-run metrics of every call
    assert_trees_close(split_actor, actor)  # per-run trained actors
    assert not np.allclose(jax.tree.leaves(actor)[0][0], jax.tree.leaves(actor)[0][1])  # the runs differ
