"""The 2D lidar: beams fanned over its field of view (centred straight ahead, up to all
round), cast once per control step, min-pooled.

A caster, `(data, origin, directions) -> distances`, is the one piece that knows how rays
meet geoms; beam layout, noise and pooling are independent of it. Two casters give the
same answer: `unrolled` and `broadcast` (irm_nav.envs.raycast; unrolled, the default, casts a
scene's few static geoms of a type one by one, broadcast tests them all together) and `mjx` (vmapped `mjx.ray`, kept as
the reference and as the oracle of the tests).
"""

from __future__ import annotations

import functools
import operator
from typing import Callable, Literal, NamedTuple, Sequence, get_args

import jax
import mujoco
import numpy as np
from jax import numpy as jp
from mujoco import mjx

from irm_nav.envs import raycast
from irm_nav.envs.geometry import OBSTACLE_GROUPS

# mjx.ray / mj_ray geom-group mask: the lidar sees obstacles only (not floor, robot, markers).
LIDAR_GEOMGROUP = tuple(int(g in OBSTACLE_GROUPS) for g in range(6))


class LidarSpec(NamedTuple):
    """Static lidar layout (numpy), fixed when the environment is built."""

    directions: np.ndarray  # (B, 3) unit beam directions in the lidar site frame (turned by the mount's yaw)
    sector_beams: np.ndarray  # (n_bins, W) int: the beams of sector j, padded with B (a beam reading max_range)
    max_range: float
    noise_std: float
    dropout: float  # probability that a beam reads max_range whatever it hits
    min_range: float = 0.0  # returns nearer than this are lost (read max_range)


def beam_angles(n_beams: int, fov: float) -> np.ndarray:
    """Beam angles (rad, 0 = straight ahead, positive to the left), centred in equal slices of the fov."""
    return -0.5 * fov + (np.arange(n_beams) + 0.5) * fov / n_beams


def make_lidar(n_beams: int, fov: float, n_bins: int, max_range: float, noise_std: float, dropout: float = 0.0, min_range: float = 0.0,
               yaw: float = 0.0) -> LidarSpec:
    """The layout of `n_beams` over `fov` (rad) pooled into `n_bins` sectors. `yaw` (rad) turns
    the scanner against the body: each beam points `yaw` away from its nominal angle, while
    the sectors, which the policy reads as nominal angles, stay as they are."""
    angles = beam_angles(n_beams, fov)
    pointed = angles + yaw if yaw else angles
    directions = np.stack([np.cos(pointed), np.sin(pointed), np.zeros_like(angles)], axis=-1)
    sector = np.minimum(((angles + 0.5 * fov) / (fov / n_bins)).astype(int), n_bins - 1)
    lo, hi = (np.searchsorted(sector, np.arange(n_bins) + k) for k in (0, 1))  # sector is non-decreasing in the beam
    beams = lo[:, None] + np.arange(max(int((hi - lo).max()), 1))
    sector_beams = np.where(beams < hi[:, None], beams, n_beams)
    return LidarSpec(directions.astype(np.float32), sector_beams, float(max_range), float(noise_std), float(dropout), float(min_range))


Caster = Callable[[mjx.Data, jp.ndarray, jp.ndarray], jp.ndarray]
LidarImpl = Literal["unrolled", "broadcast", "mjx"]
LIDAR_IMPLS = get_args(LidarImpl)


def make_caster(
    impl: LidarImpl, model: mujoco.MjModel, bodyexclude: Sequence[int] = (), mjx_model: mjx.Model | None = None, horizontal: bool = False
) -> Caster:
    """A caster of unit world-frame rays (B, 3) from one origin (3,): distance to the nearest
    obstacle in LIDAR_GEOMGROUP, not on an excluded body; inf where a ray hits nothing.
    `mjx_model` (the mjx path's model) is put on the device from `model` if not given.
    `horizontal`: the rays have no z component (see raycast.cast; the mjx caster needs no promise)."""
    if impl in ("unrolled", "broadcast"):
        scene = raycast.make_scene(model, LIDAR_GEOMGROUP, bodyexclude)
        unroll_max = raycast.UNROLL_MAX if impl == "unrolled" else 0
        return lambda data, origin, directions: raycast.cast(scene, data.geom_xpos, data.geom_xmat, origin, directions, unroll_max, horizontal)
    if impl == "mjx":
        mjx_model = mjx.put_model(model) if mjx_model is None else mjx_model

        def cast_mjx(data, origin, directions):
            ray = lambda d: mjx.ray(mjx_model, data, origin, d, LIDAR_GEOMGROUP, bodyexclude=tuple(bodyexclude))[0]
            dist = jax.vmap(ray)(directions)
            return jp.where(dist < 0.0, jp.inf, dist)

        return cast_mjx
    raise ValueError(f"unknown lidar implementation {impl!r}; choose one of {', '.join(LIDAR_IMPLS)}")


def rays(spec: LidarSpec, data: mjx.Data, site_id: int) -> tuple[jp.ndarray, jp.ndarray]:
    """World position (3,) of the lidar site and its beam directions (B, 3)."""
    rotation = data.site_xmat[site_id].reshape(3, 3)
    # world_i = sum_j R[i, j] d_j, written out (the layout's zero columns left out): as a
    # matrix product it becomes a GEMM on the GPU whose output goes through memory, outside
    # the fused cast (docs/PERFORMANCE.md has the measurement). Not
    # raycast._into_frame: that also drops a constant rotation's zeros, and a numpy pose
    # (the show_scene tool) could then leave a component as a scalar 0
    columns = [(j, jp.asarray(spec.directions[:, j])) for j in range(3) if spec.directions[:, j].any()]
    world = [functools.reduce(operator.add, (rotation[i, j] * d for j, d in columns)) for i in range(3)]
    return data.site_xpos[site_id], jp.stack(world, axis=-1)


def scan(spec: LidarSpec, cast: Caster, data: mjx.Data, site_id: int, rng: jax.Array) -> jp.ndarray:
    """Per-beam ranges (B,) in metres from the lidar site: max_range where nothing is hit
    (or the hit is nearer than `min_range`), Gaussian noise of `noise_std` on hits, clipped
    to [0, max_range]; each beam independently drops out (reads max_range, as a lost return
    does) with probability `dropout`."""
    dist = cast(data, *rays(spec, data, site_id))
    hit = dist < spec.max_range
    if spec.min_range > 0.0:
        hit &= dist >= spec.min_range
    # the key is split only when both draws are made, so a config without dropout keeps its noise
    k_noise, k_drop = jax.random.split(rng) if spec.noise_std > 0.0 and spec.dropout > 0.0 else (rng, rng)
    if spec.noise_std > 0.0:
        dist = dist + spec.noise_std * jax.random.normal(k_noise, dist.shape)
    if spec.dropout > 0.0:
        hit &= ~jax.random.bernoulli(k_drop, spec.dropout, dist.shape)
    return jp.where(hit, jp.clip(dist, 0.0, spec.max_range), spec.max_range)


def pool(spec: LidarSpec, ranges: jp.ndarray) -> jp.ndarray:
    """Min-pools beams into sectors (n_bins,); a sector with no beam reads max_range.

    A gather of each sector's beams reads every beam once. A (n_bins, B) mask let XLA fuse
    the whole ray cast into the masked min and repeat it for every sector; 20 slices read
    each beam once but ran 4x slower than this on the CPU."""
    padding = jp.full((*ranges.shape[:-1], 1), spec.max_range, ranges.dtype)
    return jp.min(jp.concatenate([ranges, padding], axis=-1)[..., spec.sector_beams], axis=-1)
