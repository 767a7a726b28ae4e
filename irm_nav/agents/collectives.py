"""Cross-device steps of data-parallel training, which vanish on one device.

The agents take an optional mesh axis name (`irm_nav.training.distributed` builds them with one).
With None every function here returns its input, so single-device code is unchanged;
with a name, gradients and statistics are averaged over the devices and each device draws
its own random numbers. `jax.shard_map` and `jax.vmap(..., axis_name=...)` both bind the
name, so the same agent runs sharded over devices or simulated on one.
"""

from __future__ import annotations

import jax
from jax import numpy as jp


def mean(tree, axis_name: str | None):
    """The mean over devices: equal shards make it the mean over all of their data."""
    return tree if axis_name is None else jax.lax.pmean(tree, axis_name)


def total(tree, axis_name: str | None):
    """The sum over devices (counts and sums of each device's environments)."""
    return tree if axis_name is None else jax.lax.psum(tree, axis_name)


def every(flag: jax.Array, axis_name: str | None) -> jax.Array:
    """Whether `flag` holds on every device: a branch taken on all devices or none, so the
    collectives inside it run everywhere (the flag is the same on all devices already)."""
    return flag if axis_name is None else jax.lax.pmin(flag.astype(jp.int32), axis_name) > 0


def own_key(key: jax.Array, axis_name: str | None) -> jax.Array:
    """This device's key: the shared `key` folded with the device's index, so devices draw
    different environments and noise while parameters (from the shared key) stay equal."""
    return key if axis_name is None else jax.random.fold_in(key, jax.lax.axis_index(axis_name))
