"""The 2D lidar: beams fanned in front of the robot, cast once per control step, min-pooled.

`cast` is the one entry point that knows how rays meet geoms; everything else (beam
layout, noise, pooling) is independent of it, so a faster caster can replace it alone.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import numpy as np
from jax import numpy as jp
from mujoco import mjx

from irm_nav.geometry import OBSTACLE_GROUPS

# mjx.ray / mj_ray geom-group mask: the lidar sees obstacles only (not floor, robot, markers).
LIDAR_GEOMGROUP = tuple(int(g in OBSTACLE_GROUPS) for g in range(6))


class LidarSpec(NamedTuple):
    """Static lidar layout (numpy), fixed when the environment is built."""

    directions: np.ndarray  # (B, 3) unit beam directions in the lidar site frame
    bins: np.ndarray  # (n_bins, B) bool: beam b belongs to sector j
    max_range: float
    noise_std: float


def beam_angles(n_beams: int, fov: float) -> np.ndarray:
    """Beam angles (rad, 0 = straight ahead, positive to the left), centred in equal slices of the fov."""
    return -0.5 * fov + (np.arange(n_beams) + 0.5) * fov / n_beams


def make_lidar(n_beams: int, fov: float, n_bins: int, max_range: float, noise_std: float) -> LidarSpec:
    angles = beam_angles(n_beams, fov)
    directions = np.stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)], axis=-1)
    sector = np.minimum(((angles + 0.5 * fov) / (fov / n_bins)).astype(int), n_bins - 1)
    bins = sector[None, :] == np.arange(n_bins)[:, None]
    return LidarSpec(directions.astype(np.float32), bins, float(max_range), float(noise_std))


def cast(model: mjx.Model, data: mjx.Data, origin: jp.ndarray, directions: jp.ndarray) -> jp.ndarray:
    """Distance along each world-frame ray (B, 3) from `origin` to the nearest obstacle; inf if none.

    Vmapped `mjx.ray` over the beams (the reference implementation).
    """
    ray = lambda d: mjx.ray(model, data, origin, d, LIDAR_GEOMGROUP)[0]
    dist = jax.vmap(ray)(directions)
    return jp.where(dist < 0.0, jp.inf, dist)


def scan(spec: LidarSpec, model: mjx.Model, data: mjx.Data, site_id: int, rng: jax.Array) -> jp.ndarray:
    """Per-beam ranges (B,) in metres from the lidar site: max_range where nothing is hit,
    Gaussian noise of `noise_std` on hits, clipped to [0, max_range]."""
    rotation = data.site_xmat[site_id].reshape(3, 3)
    dist = cast(model, data, data.site_xpos[site_id], jp.asarray(spec.directions) @ rotation.T)
    hit = dist < spec.max_range
    if spec.noise_std > 0.0:
        dist = dist + spec.noise_std * jax.random.normal(rng, dist.shape)
    return jp.where(hit, jp.clip(dist, 0.0, spec.max_range), spec.max_range)


def pool(spec: LidarSpec, ranges: jp.ndarray) -> jp.ndarray:
    """Min-pools beams into sectors (n_bins,); a sector with no beam reads max_range."""
    return jp.min(jp.where(jp.asarray(spec.bins), ranges[..., None, :], spec.max_range), axis=-1)
