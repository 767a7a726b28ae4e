"""Training on several devices with jax.sharding: environments split over the devices of a
mesh (data parallel), or independent runs split over them (seeds across devices).

Environments across devices (`TrainConfig.devices` = n > 1, which
`irm_nav.training.make.make_train` hands to `data_parallel`). Each device steps num_envs / n environments into its own
replay shard of buffer_size / n, samples batch_size / n from it, and the agents average
their gradients and statistics over the mesh axis ENVS (`irm_nav.agents.collectives`), so the
parameters start from the same key and stay equal on every device, and each update
follows the gradient of a batch of batch_size. Every function of the trainer is a
`jax.shard_map` of one device's function. In the global view, the leaves each device
holds its own of (`agent.per_device`: environments, episodes, n-step windows, replay
shards) are stacked on a leading axis of size n split over the mesh, P(ENVS); the rest
(parameters, optimiser states, normalisers, counters, keys) are replicated, P(), so
`state.learner`, `state.env_steps` and `agent.policy(state)` read as on one device, and
the training loop, evaluation and checkpoints work unchanged.

What equals what. A run on n devices is not the one-device run of num_envs environments:
its replay is n shards, each sampled on its own device (one buffer sampled across devices
would send every batch over the interconnect), and each device draws its own random
numbers. The gradient of each update is the one of the whole batch (the tests check the
average over shards against the update on the concatenated batch), and a run on n devices
equals, to float tolerance, the same n shards simulated on one device by `jax.vmap` with
the axis name (`simulate=True`), which runs the same collectives in another way.

Runs across devices (`compile_runs`, the sweep's default): R vmapped runs (seeds and
hyperparameters of one program) with their leading axis split over the devices; runs
share nothing, so XLA partitions the program without any communication, and each run's
result is the one of the unsplit vmapped run.

Which gives more env-steps/s is not measured on GPUs (docs/SWEEP.md, Scaling out). The
reasoning: runs across devices never communicate and each
device runs the one-GPU program on R / n runs, so it should scale with the devices as long
as R >= n; data parallelism adds an all-reduce of every gradient (a few MB for the 800-600
networks, twice per iteration) and runs each device's update at 1/n of the batch, which
helps wall-clock per run more than throughput. Hence the sweep splits runs by default and
a single run splits its environments only when asked (DEVICES=n).
"""

from __future__ import annotations

from typing import Callable, NamedTuple

import jax
import numpy as np
from jax import numpy as jp
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from irm_nav.typed_config import ConfigError
from irm_nav.training.config import TrainConfig
from irm_nav.training.trainer import Trainer, device_trainer

ENVS = "envs"  # the mesh axis of data-parallel training
RUNS = "runs"  # the mesh axis of runs across devices


def mesh(devices: list, axis: str) -> Mesh:
    """A 1-D mesh; its axis is Auto, so jit places what shard_map and shardings leave open."""
    return Mesh(np.array(devices), (axis,))


def data_parallel(config: TrainConfig, env, simulate: bool = False) -> Trainer:
    """The trainer of `config` over `config.devices` devices (environments and replay split).
    `simulate`: the same shards as a vmap on one device, no mesh (the tests' reference)."""
    n = config.devices
    if not simulate and n > jax.device_count():
        raise ConfigError(f"devices={n} but JAX sees {jax.device_count()} device(s) ({jax.devices()[0].platform}); set devices to at most that")
    local = device_trainer(config, env, axis_name=ENVS)
    hyper = config.hyper()
    shapes = jax.eval_shape(jax.vmap(local.init, in_axes=None, axis_size=n, axis_name=ENVS), jax.random.PRNGKey(0), hyper)
    split = local.agent.per_device(shapes)  # True: one block per device; False: replicated
    over_devices = _simulated(n) if simulate else _sharded(mesh(jax.devices()[:n], ENVS))
    init = over_devices(local.init, (False, False), split)
    interval = over_devices(local.interval, (split,), (split, False))
    whole = over_devices(local.train, (False, False), (split, False))
    return local._replace(
        init=lambda key, hyper=None: init(key, config.hyper() if hyper is None else hyper),
        interval=interval,
        train=lambda key, hyper=None: whole(key, config.hyper() if hyper is None else hyper),
    )


def _sharded(device_mesh: Mesh):
    def over_devices(fn, split_in, split_out):
        def one_device(*args):  # shard_map hands each device a (1, ...) block of a split leaf
            out = fn(*_blocks(args, split_in, lambda x: x[0]))
            return _blocks(out, split_out, lambda x: x[None])

        # check_vma=False: with it on, autodiff would already sum the gradients of replicated
        # parameters over devices (the transpose of their implicit broadcast); off, each
        # device differentiates its own loss, as under vmap and on one device, and the
        # agents average explicitly. That the P() outputs are replicated is checked by the
        # tests against vmap with out_axes=None, which refuses an output that varies.
        return jax.shard_map(one_device, mesh=device_mesh, in_specs=_specs(split_in), out_specs=_specs(split_out), check_vma=False)

    return over_devices


def _simulated(n: int):
    def over_devices(fn, split_in, split_out):
        axes = lambda split: jax.tree.map(lambda s: 0 if s else None, split)
        return jax.vmap(fn, in_axes=axes(split_in), out_axes=axes(split_out), axis_size=n, axis_name=ENVS)

    return over_devices


def _blocks(tree, split, fn):
    """`fn` applied to the leaves of `tree` under a True of `split` (a tree prefix of it)."""
    return jax.tree.map(lambda s, sub: jax.tree.map(fn, sub) if s else sub, split, tree)


def _specs(split):
    return jax.tree.map(lambda s: P(ENVS) if s else P(), split)


class Runs(NamedTuple):
    """The sweep's programs over R runs, compiled."""

    init: Callable  # (keys, hypers) -> the state of every run
    interval: Callable  # state -> (state, metrics of the R runs): one logging interval
    evaluate: dict[str, Callable]  # per pair set: state -> its episodes of the R runs


def compile_runs(trainer: Trainer, evaluate: dict[str, Callable], keys: jax.Array, hypers, devices: int = 1) -> Runs:
    """`trainer.init`, `trainer.interval` and each of `evaluate` (per pair set: state ->
    episodes) vmapped over the runs of `keys` and `hypers` (leading axis R) and compiled
    ahead. With devices > 1 the
    runs are split over that many local devices (seeds across devices); they are padded to
    a multiple of `devices` with copies of the first run, whose results are dropped, so
    every device runs as many."""
    count = len(keys)
    padded = -(-count // devices) * devices
    if devices > len(jax.local_devices()):
        raise ConfigError(f"devices={devices} but this host has {len(jax.local_devices())} JAX device(s); set DEVICES to at most that")
    split_runs = {"out_shardings": NamedSharding(mesh(jax.local_devices()[:devices], RUNS), P(RUNS))} if devices > 1 else {}
    first = lambda tree: jax.tree.map(lambda x: x[:count], tree)

    def init(keys, hypers):
        if padded > count:
            keys, hypers = jax.tree.map(lambda x: jp.concatenate([x, jp.repeat(x[:1], padded - count, axis=0)]), (keys, hypers))
        return jax.vmap(trainer.init)(keys, hypers)

    def interval(state):
        state, metrics = jax.vmap(trainer.interval)(state)
        return state, first(metrics)

    init = jax.jit(init, **split_runs).lower(keys, hypers).compile()
    # the other programs take the state as init leaves it and interval gives it back the same
    # way: placement is pinned, not left to propagation, for every leaf (mjx.Data's
    # zero-size ones too), whether the runs are split or a data-parallel trainer splits
    # the environments
    state = init.out_info  # shapes with their shardings
    return Runs(
        init,
        jax.jit(interval, donate_argnums=0, out_shardings=(init.output_shardings, None)).lower(state).compile(),
        {which: jax.jit(lambda state, play=play: first(jax.vmap(play)(state))).lower(state).compile() for which, play in evaluate.items()},
    )
