"""Batched ray casting: every beam against every lidar-visible geom, in one fused computation.

Vmapped `mjx.ray` maps each beam into the frame of every geom of the model (robot parts and
floor included) and tests them one by one. Here the geoms a lidar can hit are chosen once,
when the scene is built. Up to UNROLL_MAX geoms of a type are cast one by one, the poses of
static ones (walls) being constants of the program; more (or all, with unroll_max=0: the
"broadcast" lidar) are cast together by broadcasting over (geom, beam). The nearest hit per
beam is kept.

Semantics follow MuJoCo's `mj_ray` (which `mjx.ray` also follows): a geom is visible if its
group is in `geomgroup`, it is not on an excluded body, and its (material) alpha is not 0;
hits at distance >= 0 count, so a ray starting inside a convex geom reports where it
leaves; a plane is hit only from its front (+z) side and within its size (0 = infinite).
"""

from __future__ import annotations

from typing import NamedTuple, Sequence

import mujoco
import numpy as np
from jax import numpy as jp

_PLANE, _SPHERE, _CAPSULE, _ELLIPSOID, _BOX = (
    int(t)
    for t in (
        mujoco.mjtGeom.mjGEOM_PLANE,
        mujoco.mjtGeom.mjGEOM_SPHERE,
        mujoco.mjtGeom.mjGEOM_CAPSULE,
        mujoco.mjtGeom.mjGEOM_ELLIPSOID,
        mujoco.mjtGeom.mjGEOM_BOX,
    )
)
SUPPORTED = {_PLANE: "plane", _SPHERE: "sphere", _CAPSULE: "capsule", _ELLIPSOID: "ellipsoid", _BOX: "box"}


class GeomSet(NamedTuple):
    """Visible geoms of one type, static ones first (numpy, fixed when the scene is built)."""

    kind: int
    ids: np.ndarray  # (K,) geom ids
    size: np.ndarray  # (K, 3) MuJoCo geom_size
    static_pos: np.ndarray  # (S, 3) world poses of the first S geoms, which never move
    static_mat: np.ndarray  # (S, 3, 3)


class RayScene(NamedTuple):
    sets: tuple[GeomSet, ...]


def visible_geoms(model: mujoco.MjModel, geomgroup: Sequence[int], bodyexclude: Sequence[int] = ()) -> np.ndarray:
    """Ids of the geoms `mj_ray` would test with this group mask and excluded bodies."""
    if len(geomgroup) != mujoco.mjNGROUP:
        raise ValueError(f"geomgroup needs one flag per geom group ({mujoco.mjNGROUP}), got {len(geomgroup)}")
    group_ok = np.asarray(geomgroup, bool)[np.clip(model.geom_group, 0, mujoco.mjNGROUP - 1)]
    matid = model.geom_matid
    material_alpha = model.mat_rgba[np.maximum(matid, 0), 3] if model.nmat else np.ones(model.ngeom)
    alpha = np.where(matid >= 0, material_alpha, model.geom_rgba[:, 3])
    keep = group_ok & (alpha != 0) & ~np.isin(model.geom_bodyid, list(bodyexclude))
    return np.flatnonzero(keep)


def make_scene(model: mujoco.MjModel, geomgroup: Sequence[int], bodyexclude: Sequence[int] = ()) -> RayScene:
    """Groups the visible geoms by type and records the poses of those that never move
    (welded to the world, not mocap)."""
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    ids = visible_geoms(model, geomgroup, bodyexclude)
    for g in ids:
        if int(model.geom_type[g]) not in SUPPORTED:
            name = model.geom(g).name or f"geom {g}"
            kind = mujoco.mjtGeom(int(model.geom_type[g])).name.removeprefix("mjGEOM_").lower()
            raise ValueError(
                f"lidar-visible geom {name!r} is a {kind}; the lidar's caster supports {', '.join(SUPPORTED.values())}"
                " (put it in another geom group, or use lidar_impl=mjx)"
            )
    static = model.body_weldid[model.geom_bodyid] == 0
    sets = []
    for kind in SUPPORTED:
        of_kind = ids[model.geom_type[ids] == kind]
        if not len(of_kind):
            continue
        of_kind = np.concatenate([of_kind[static[of_kind]], of_kind[~static[of_kind]]])
        fixed = of_kind[static[of_kind]]
        sets.append(
            GeomSet(
                kind,
                of_kind,
                model.geom_size[of_kind].astype(np.float32),
                data.geom_xpos[fixed].astype(np.float32),
                data.geom_xmat[fixed].reshape(-1, 3, 3).astype(np.float32),
            )
        )
    return RayScene(tuple(sets))


# Up to this many geoms of one type are cast one by one: elementwise over beams, in one
# fused loop with no reduction over geoms; static poses are literals of the program, so
# rotation entries that are exactly 0 (walls aligned with the axes, upright boxes) drop out.
# On the CPU at 1,024 envs, lidar alone: 3x faster than broadcasting in static_maze (16
# static walls) and 2.5x in procedural_maze (16 moving walls), but 2.5x slower, with a 16x
# longer compile, for 204 static boxes.
UNROLL_MAX = 32


def cast(
    scene: RayScene,
    geom_xpos: jp.ndarray,
    geom_xmat: jp.ndarray,
    origin: jp.ndarray,
    directions: jp.ndarray,
    unroll_max: int = UNROLL_MAX,
    horizontal: bool = False,
) -> jp.ndarray:
    """Distance (B,) along each unit world-frame ray (B, 3) from `origin` (3,) to the nearest
    visible geom; inf where a ray hits nothing. `geom_xpos` / `geom_xmat` are mjx.Data's,
    read only for geoms that move. Types with more than `unroll_max` geoms are broadcast.

    `horizontal=True` promises horizontal rays (a planar robot's lidar: its z direction is exactly
    0) and ignores directions[:, 2]: the 0 is then known when the program is traced, and the
    z slab of an upright static box becomes one test of the origin's height per box, not one
    per beam."""
    nearest = jp.full(directions.shape[:-1], jp.inf, directions.dtype)
    d = (directions[:, 0], directions[:, 1], 0.0 if horizontal else directions[:, 2])
    for s in scene.sets:
        intersect, moving = _INTERSECT[s.kind], s.ids[len(s.static_pos) :]
        if len(s.ids) <= unroll_max:
            poses = [*zip(s.static_pos, s.static_mat), *((geom_xpos[g], geom_xmat[g].reshape(3, 3)) for g in moving)]
            for (pos, mat), size in zip(poses, s.size):
                rel = origin - pos
                pnt = _into_frame(mat, tuple(rel[j] for j in range(3)))
                nearest = jp.minimum(nearest, intersect(tuple(float(h) for h in size), pnt, _into_frame(mat, d)))
        else:
            # numpy while every geom is static, so that zero columns of the rotations (and the
            # z slab of horizontal rays) drop out, as when unrolled
            pos, mat = s.static_pos, s.static_mat
            if len(moving):
                pos = jp.concatenate([pos, geom_xpos[moving]])
                mat = jp.concatenate([mat, geom_xmat[moving].reshape(-1, 3, 3)])
            nearest = jp.minimum(nearest, _broadcast(intersect, s.size, pos, mat, origin, d))
    return nearest


def _known_zero(x) -> bool:
    """Whether x is a constant (not traced) equal to 0 everywhere."""
    return isinstance(x, (int, float, np.number, np.ndarray)) and not np.any(x)


def _into_frame(mat, x: tuple) -> tuple:
    """x_i = sum_j mat[j, i] x_j; products with a known 0 (in x, or in a constant rotation)
    are left out, and a component with none left is the constant 0."""
    return tuple(sum(mat[j, i] * x[j] for j in range(3) if not _known_zero(mat[j, i]) and not _known_zero(x[j])) for i in range(3))


def _broadcast(intersect, size: np.ndarray, pos, mat, origin: jp.ndarray, d: tuple) -> jp.ndarray:
    """Nearest hit (B,) over K geoms of one type with poses pos (K, 3), mat (K, 3, 3)."""
    offset = jp.einsum("kji,kj->ki", jp.asarray(mat), origin - pos)  # (K, 3): K small products
    pnt = tuple(offset[:, i, None] for i in range(3))  # (K, 1) each
    # x_i = sum_j mat[j, i] d_j written out, so that XLA fuses the whole (K, B) computation
    # into the final min and never stores a (K, B, 3) array
    xp = np if isinstance(mat, np.ndarray) else jp
    vec = _into_frame(xp.moveaxis(mat, 0, -1)[..., None], tuple(x if _known_zero(x) else x[None] for x in d))  # (K, B) each
    return jp.min(intersect(tuple(jp.asarray(size[:, i, None]) for i in range(3)), pnt, vec), axis=0)


# Each takes the geom's size, the ray origin and the ray directions in the geom's frame as
# (x, y, z) component tuples and returns the distances, inf for a miss: shapes (K, 1), (K, 1)
# and (K, B) -> (K, B) when broadcast over K geoms, scalars and (B,) -> (B,) for one geom.


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


# Added to a slab's far face offset (subtracted from the near one): it turns an offset of
# exactly 0, a ray origin on the face, into one of the right sign, and leaves any other
# float32 offset as it is.
_FACE_NUDGE = 1e-30


def _box(size, pnt, vec):
    # slabs. An axis the ray runs parallel to (1 / v = +-inf) either holds the whole ray or
    # none of it: the offsets to its faces are then both of one sign (outside: an empty
    # interval) or of opposite signs, never 0 (inside, faces included: (-inf, inf)), so no
    # 0 * inf arises and no per-beam test for parallel rays is needed. Where v is known to
    # be 0 that test is made once, on the origin alone.
    near, far, inside = -jp.inf, jp.inf, True
    for h, p, v in zip(size, pnt, vec):
        if _known_zero(v):
            inside = inside & (p >= -h) & (p <= h)
            continue
        inv = 1.0 / v
        t1, t2 = (-h - p - _FACE_NUDGE) * inv, (h - p + _FACE_NUDGE) * inv
        near = jp.maximum(near, jp.minimum(t1, t2))
        far = jp.minimum(far, jp.maximum(t1, t2))
    t = jp.where(near >= 0.0, near, far)
    return jp.where(inside & (near <= far) & (t >= 0.0), t, jp.inf)


def _unit_sphere(pnt, vec):
    """Both roots (t0 <= t1) of |pnt + t vec| = 1, inf where the line misses. Solved about the
    point of closest approach, which keeps float32 accurate for far, small targets."""
    a = _dot(vec, vec)
    safe_a = jp.where(a > 0.0, a, 1.0)
    t_mid = -_dot(pnt, vec) / safe_a
    closest = tuple(p + t_mid * v for p, v in zip(pnt, vec))
    h2 = (1.0 - _dot(closest, closest)) / safe_a
    miss = (h2 < 0.0) | (a <= 0.0)
    half = jp.sqrt(jp.maximum(h2, 0.0))
    return jp.where(miss, jp.inf, t_mid - half), jp.where(miss, jp.inf, t_mid + half)


def _first_ahead(t0, t1):
    return jp.where(t0 >= 0.0, t0, jp.where(t1 >= 0.0, t1, jp.inf))


def _scaled(x, scale):
    return tuple(c / s for c, s in zip(x, scale))


def _ellipsoid(size, pnt, vec):
    return _first_ahead(*_unit_sphere(_scaled(pnt, size), _scaled(vec, size)))


def _sphere(size, pnt, vec):
    r = (size[0],) * 3
    return _first_ahead(*_unit_sphere(_scaled(pnt, r), _scaled(vec, r)))


def _capsule(size, pnt, vec):
    radius, half_length = size[0], size[1]
    r = (radius,) * 3
    flat = lambda x: (x[0], x[1], jp.zeros_like(x[2]))
    z = lambda t: pnt[2] + t * vec[2]
    best = jp.inf
    for t in _unit_sphere(_scaled(flat(pnt), r), _scaled(flat(vec), r)):  # the infinite cylinder
        best = jp.minimum(best, jp.where((t >= 0.0) & (jp.abs(z(t)) <= half_length), t, jp.inf))
    for sign in (1.0, -1.0):  # hemispherical caps at z = +-half_length
        centred = (pnt[0], pnt[1], pnt[2] - sign * half_length)
        for t in _unit_sphere(_scaled(centred, r), _scaled(vec, r)):
            best = jp.where((t >= 0.0) & (sign * z(t) >= half_length) & (t < best), t, best)
    return best


def _plane(size, pnt, vec):
    facing = vec[2] < 0.0  # only the front (+z) face is seen
    t = -pnt[2] / jp.where(facing, vec[2], -1.0)
    inside = facing & (t >= 0.0)
    for h, p, v in zip(size[:2], pnt[:2], vec[:2]):
        inside &= (h <= 0.0) | (jp.abs(p + t * v) <= h)
    return jp.where(inside, t, jp.inf)


_INTERSECT = {_PLANE: _plane, _SPHERE: _sphere, _CAPSULE: _capsule, _ELLIPSOID: _ellipsoid, _BOX: _box}
