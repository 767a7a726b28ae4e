"""2D geometry of the obstacles: signed clearance of points and footprint collision.

Every obstacle is an upright prism, so the floor plan is exact: boxes are oriented
rectangles, spheres and upright capsules are discs. Poses are read from `mjx.Data`
(`geom_xpos`, `geom_xmat`), so movable (mocap) obstacles are handled like walls.
"""

from __future__ import annotations

from typing import NamedTuple

import mujoco
import numpy as np
from jax import numpy as jp

OBSTACLE_GROUPS = (0, 1)  # static, movable (see assets/p3dx.xml)
_BOX, _SPHERE, _CAPSULE = (int(t) for t in (mujoco.mjtGeom.mjGEOM_BOX, mujoco.mjtGeom.mjGEOM_SPHERE, mujoco.mjtGeom.mjGEOM_CAPSULE))


class Obstacles(NamedTuple):
    """The scene's obstacle geoms, fixed when the scene is built (numpy, static under jit)."""

    geom_ids: np.ndarray  # (K,) int
    is_box: np.ndarray  # (K,) bool; else a disc
    half: np.ndarray  # (K, 2) half extents (boxes) or (radius, radius) (discs)
    movable: np.ndarray  # (K,) bool: on a mocap body


def find_obstacles(model: mujoco.MjModel) -> Obstacles:
    """Collects the lidar-visible geoms of the scene and checks they are upright prisms."""
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    ids, is_box, half, movable = [], [], [], []
    for g in range(model.ngeom):
        if model.geom_group[g] not in OBSTACLE_GROUPS:
            continue
        kind = int(model.geom_type[g])
        name = model.geom(g).name or f"geom {g}"
        z_axis = data.geom_xmat[g].reshape(3, 3)[:, 2]
        if kind not in (_BOX, _SPHERE, _CAPSULE):
            raise ValueError(f"obstacle {name!r}: geom type {mujoco.mjtGeom(kind).name} is not supported; use box, sphere or capsule")
        if kind != _SPHERE and abs(abs(z_axis[2]) - 1.0) > 1e-6:
            raise ValueError(f"obstacle {name!r} is not upright: its z axis must be vertical")
        ids.append(g)
        is_box.append(kind == _BOX)
        size = model.geom_size[g]
        half.append(size[:2] if kind == _BOX else (size[0], size[0]))
        movable.append(bool(model.body_mocapid[model.geom_bodyid[g]] >= 0))
    if not ids:
        raise ValueError("the scene has no obstacles in geom groups 0 or 1 (it needs at least its walls)")
    return Obstacles(np.array(ids), np.array(is_box), np.array(half, dtype=np.float32), np.array(movable))


def obstacle_frames(obstacles: Obstacles, geom_xpos: jp.ndarray, geom_xmat: jp.ndarray) -> tuple[jp.ndarray, jp.ndarray]:
    """Centres (K, 2) and 2D rotations (K, 2, 2; columns are the local axes) of the obstacles."""
    centers = geom_xpos[obstacles.geom_ids, :2]
    rotations = geom_xmat[obstacles.geom_ids].reshape(-1, 3, 3)[:, :2, :2]
    return centers, rotations


def point_clearance(points: jp.ndarray, obstacles: Obstacles, centers: jp.ndarray, rotations: jp.ndarray) -> jp.ndarray:
    """Signed distance (m) from each point (..., 2) to the nearest obstacle; negative inside."""
    # x and y written out as (..., K) arrays, not an einsum with norms over a last axis of 2:
    # XLA then fuses it all into the one min over obstacles (5x faster on the CPU, same bits)
    dx, dy = points[..., 0, None] - centers[:, 0], points[..., 1, None] - centers[:, 1]
    lx = rotations[:, 0, 0] * dx + rotations[:, 1, 0] * dy  # in each obstacle's frame
    ly = rotations[:, 0, 1] * dx + rotations[:, 1, 1] * dy
    qx, qy = jp.abs(lx) - obstacles.half[:, 0], jp.abs(ly) - obstacles.half[:, 1]
    box = jp.sqrt(jp.maximum(qx, 0.0) ** 2 + jp.maximum(qy, 0.0) ** 2) + jp.minimum(jp.maximum(qx, qy), 0.0)
    disc = jp.sqrt(lx * lx + ly * ly) - obstacles.half[:, 0]
    return jp.min(jp.where(obstacles.is_box, box, disc), axis=-1)


def footprint_corners(center: jp.ndarray, yaw: jp.ndarray, offset, half) -> jp.ndarray:
    """The four corners (4, 2) of a rectangular footprint at a base pose (for drawing)."""
    rot = _rotation(yaw)
    signs = jp.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], dtype=jp.float32)
    return center + (jp.asarray(offset) + signs * jp.asarray(half)) @ rot.T


def footprint_collides(
    center: jp.ndarray,
    yaw: jp.ndarray,
    offset,
    half,
    obstacles: Obstacles,
    centers: jp.ndarray,
    rotations: jp.ndarray,
    margin: float = 0.0,
) -> jp.ndarray:
    """Whether the robot's rectangular footprint, grown by `margin`, touches any obstacle.

    Boxes: separating-axis test over the four edge normals of the two rectangles.
    Discs: distance from the disc centre to the rectangle.
    """
    rot = _rotation(yaw)
    half = jp.asarray(half, dtype=jp.float32)
    fp_center = center + rot @ jp.asarray(offset, dtype=jp.float32)
    delta = centers - fp_center  # (K, 2)
    axes = jp.concatenate([jp.broadcast_to(rot.T, rotations.shape), jp.swapaxes(rotations, 1, 2)], axis=1)  # (K, 4, 2)
    reach_fp = jp.abs(axes @ rot) @ half  # (K, 4)
    reach_ob = jp.einsum("kaj,kj->ka", jp.abs(axes @ rotations), obstacles.half)
    gap = jp.abs(jp.einsum("kaj,kj->ka", axes, delta)) - reach_fp - reach_ob
    box_hit = jp.all(gap < margin, axis=-1)
    local = jp.abs(delta @ rot) - half
    disc_gap = jp.linalg.norm(jp.maximum(local, 0.0), axis=-1) + jp.minimum(jp.max(local, axis=-1), 0.0) - obstacles.half[:, 0]
    disc_hit = disc_gap < margin
    return jp.any(jp.where(obstacles.is_box, box_hit, disc_hit))


def _rotation(yaw: jp.ndarray) -> jp.ndarray:
    c, s = jp.cos(yaw), jp.sin(yaw)
    return jp.array([[c, -s], [s, c]])
