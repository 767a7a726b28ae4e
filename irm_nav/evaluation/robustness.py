"""Robustness before a robot sees a policy: the test protocol played under what real sensing
and timing add, one perturbation at a time (`python -m experiments.robustness`).

Each axis of `AXES` is an env field and the values it takes: lidar noise (m, on every beam
that hits), dropout (the share of beams whose return is lost), action latency (control
steps) and a yaw offset of the scanner against the body (degrees: the beams turn, the
policy still reads them at their nominal angles). A point sets its axis to one value and
every other axis off, so that a policy trained with domain randomisation is also measured
without it; the first point has every axis off. Every point plays the same test pairs.
"""

from __future__ import annotations

from typing import Callable, NamedTuple, Sequence

import jax
import numpy as np

from irm_nav import envs
from irm_nav.evaluation import protocol
from irm_nav.typed_config import ConfigError, replace_checked


class Axis(NamedTuple):
    name: str  # the axis as the command names it
    field: str  # the NavConfig field it sets
    values: tuple  # the values tried, off (0) first
    label: str  # the plot's axis label


AXES = (
    Axis("noise", "lidar_noise_std", (0.0, 0.02, 0.05, 0.1, 0.2), "lidar noise std (m)"),
    Axis("dropout", "lidar_dropout", (0.0, 0.05, 0.1, 0.2, 0.4), "lidar dropout (share of beams lost)"),
    Axis("latency", "action_latency", (0, 1), "action latency (control steps)"),
    Axis("yaw", "lidar_yaw_deg", (0.0, 2.0, 5.0, 10.0, 20.0), "scanner yaw offset (deg)"),
)
AXIS_NAMES = tuple(axis.name for axis in AXES)
OFF = {axis.field: axis.values[0] for axis in AXES}  # every perturbation off


def axes(names: Sequence[str]) -> tuple[Axis, ...]:
    """The axes of `names`, in AXES's order; a one-line ConfigError for an unknown one."""
    unknown = [name for name in names if name not in AXIS_NAMES]
    if unknown or not names:
        raise ConfigError(f"unknown axis {unknown[0]!r}; choose from: {', '.join(AXIS_NAMES)}" if unknown else
                          f"no axis chosen; choose from: {', '.join(AXIS_NAMES)}")
    return tuple(axis for axis in AXES if axis.name in names)


def points(chosen: Sequence[Axis]) -> list[tuple[str, str | None, object]]:
    """(axis name, field, value) of every point: ("none", None, None) with every axis off,
    then each chosen axis's values past its first."""
    return [("none", None, None)] + [(axis.name, axis.field, value) for axis in chosen for value in axis.values[1:]]


def perturbed_config(env_config: envs.NavConfig, field: str | None = None, value=None) -> envs.NavConfig:
    """`env_config` with every axis off, and `field` at `value` (the point's perturbation)."""
    return replace_checked(env_config, **{**OFF, **({field: value} if field else {})})


def sweep(act: Callable, env_name: str, env_config: envs.NavConfig, test_set: protocol.TestSet, chosen: Sequence[Axis] = AXES,
          report: Callable[[str], None] = lambda line: None) -> list[dict]:
    """Every point's figures (`protocol.summarize`) of the deterministic policy `act` on the
    pairs of `test_set`: [{"axis", "field", "value", "metrics"}], the point with every axis
    off first. Each point's episodes are checked to start from the test set's pairs."""
    out = []
    for name, field, value in points(chosen):
        env = envs.build(env_name, perturbed_config(env_config, field, value))
        episodes = jax.device_get(jax.jit(lambda keys, env=env: protocol.run_episodes(env, act, keys))(test_set.keys))
        if not (np.allclose(episodes["start"], test_set.start, atol=1e-5) and np.allclose(episodes["goal"], test_set.goal, atol=1e-5)):
            raise ValueError(f"the point {field}={value} drew other start/goal pairs than the test set's")  # a perturbation must not move the pairs
        metrics = protocol.summarize(episodes, test_set.shortest, test_set.detour)
        out.append({"axis": name, "field": field, "value": value, "metrics": metrics})
        report(f"  {name + (f' {field}={value}' if field else ' (every axis off)'):<40} SR {100 * metrics['success_rate']:5.1f} % "
               f"[{100 * metrics['success_rate_ci'][0]:.1f}, {100 * metrics['success_rate_ci'][1]:.1f}]  "
               f"CR {100 * metrics['collision_rate']:5.1f} %  timeouts {100 * metrics['timeout_rate']:5.1f} %")
    return out
