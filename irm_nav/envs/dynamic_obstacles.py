"""`dynamic_obstacles`: the arena with boxes and capsules that move while the robot drives.

Each episode draws how many obstacles move (`num_obstacles`; the others are parked out of the
world) and, for each, a path: straight back and forth over `path_length`, or a circular loop
of `loop_radius` (share `loop_fraction`), at a speed from `obstacle_speed`, with a random
starting point on it. The obstacles are mocap bodies; at every control step `move_obstacles`
writes their poses at the step's end time to `mocap_pos`, so the lidar (which reads moving
geoms from `mjx.Data`) sees them and the footprint test counts touching them as a collision,
also when an obstacle drives into a robot that stands still.

Motion is analytic in the episode's time t, so each obstacle needs only its path parameters,
drawn at reset and kept in `userdata` (7 per obstacle, `PATH_FIELDS`):
  straight: anchor + d(t) * (cos angle, sin angle), d(t) = L - |L - (phase + speed t) mod 2L|
  loop:     anchor + r * (cos(angle + speed t / r), sin(angle + speed t / r)), speed signed

Start and goal come first (clear of the walls, as in every scene); then every path keeps
`box_clearance` (1.5 m) from both along its whole length, and its obstacle's reach inside
the arena (an obstacle none of whose `path_candidates` paths can is parked: none in 12,000
draws at the defaults). Why the whole path and not just the obstacles' first positions:
the robot cannot reverse, so an obstacle whose path crosses the start could drive into its
back before it can move off, and one crossing the goal would sometimes stand on it. Between
start and goal the paths cross freely, so the robot has to get past them. Obstacles ignore
each other and may overlap. Paths are kept clear of walls by the arena's bounds alone,
exactly and cheaply (AutoReset runs a reset at every step), so a scene file for this
environment may have no walls inside the arena.
"""

from __future__ import annotations

import dataclasses

import jax
import mujoco
import numpy as np
from jax import numpy as jp

from irm_nav.typed_config import ConfigError, require, require_range
from irm_nav.envs.nav_env import NUSERDATA, PARKED_XY, NavConfig, NavEnv, mocap_obstacles, yaw_quat

STRAIGHT, LOOP, PARKED = 0, 1, 2
PATH_FIELDS = ("kind", "anchor_x", "anchor_y", "angle", "extent", "speed", "phase")  # extent: L or r


@dataclasses.dataclass(frozen=True)
class DynamicObstaclesConfig(NavConfig):
    mjcf: str = "dynamic_obstacles"
    num_obstacles: tuple[int, ...] = (4, 8)  # (min, max) obstacles moving in an episode, uniform; the scene has 8
    obstacle_speed: tuple[float, ...] = (0.1, 0.5)  # m/s, (min, max), uniform per obstacle
    loop_fraction: float = 0.5  # chance that a path is a circular loop, else straight back and forth
    path_length: tuple[float, ...] = (1.0, 4.0)  # m, (min, max) of straight paths
    loop_radius: tuple[float, ...] = (0.5, 1.5)  # m, (min, max) of loops
    path_candidates: int = 32  # paths drawn per obstacle at reset; the first valid one is kept (16: 0.1 % of obstacles found none)

    def check(self) -> None:
        super().check()
        require_range("num_obstacles", self.num_obstacles, 0)
        require_range("obstacle_speed", self.obstacle_speed, 0.0)
        require_range("path_length", self.path_length, 0.01)
        require_range("loop_radius", self.loop_radius, 0.01)
        require(0 <= self.loop_fraction <= 1, f"loop_fraction must be in [0, 1], got {self.loop_fraction}")
        require(self.path_candidates >= 1, f"path_candidates must be >= 1, got {self.path_candidates}")


def default_config() -> DynamicObstaclesConfig:
    return DynamicObstaclesConfig()


def path_xy(paths: jp.ndarray, time: jp.ndarray) -> jp.ndarray:
    """Centres (n, 2) of obstacles on `paths` (n, 7) at `time` (s)."""
    kind, ax, ay, angle, extent, speed, phase = (paths[..., i] for i in range(len(PATH_FIELDS)))
    anchor = jp.stack([ax, ay], axis=-1)
    along = extent - jp.abs(extent - jp.mod(phase + speed * time, 2.0 * extent))
    straight = anchor + along[..., None] * jp.stack([jp.cos(angle), jp.sin(angle)], axis=-1)
    turned = angle + speed * time / extent
    loop = anchor + extent[..., None] * jp.stack([jp.cos(turned), jp.sin(turned)], axis=-1)
    moving = jp.where((kind == LOOP)[..., None], loop, straight)
    return jp.where((kind == PARKED)[..., None], jp.asarray(PARKED_XY, moving.dtype), moving)


class DynamicObstacles(NavEnv):
    """Mocap bodies named obstacle* move on paths drawn at every reset."""

    has_map = False  # the obstacles move during episodes

    def __init__(self, config: DynamicObstaclesConfig):
        super().__init__(config)
        self._mocap, self._reach = mocap_obstacles(self.mj_model, "obstacle")
        if config.num_obstacles[1] > len(self._mocap):
            raise ConfigError(f"num_obstacles {config.num_obstacles} asks for more than the {len(self._mocap)} obstacles of scene {config.mjcf!r}")
        self.path_slots = slice(NUSERDATA, NUSERDATA + len(PATH_FIELDS) * len(self._mocap))  # in userdata
        # paths are kept inside the arena by its bounds alone (exact, and cheap in the reset
        # that AutoReset runs at every step), so no static wall may stand inside it
        centres = np.asarray(self._static_frames[0])
        if np.any(np.all((centres > self.arena_lo + 0.2) & (centres < self.arena_hi - 0.2), axis=-1)):
            raise ConfigError(f"scene {config.mjcf!r} has walls inside the arena; dynamic_obstacles keeps paths clear of the outer walls only")
        # how far the outer walls reach in from the bounds (half their thickness): the deepest
        # point of the bounds' outline inside a wall
        t = np.linspace(0.0, 1.0, 101)[:, None]
        corners = np.array([self.arena_lo, [self.arena_hi[0], self.arena_lo[1]], self.arena_hi, [self.arena_lo[0], self.arena_hi[1]]])
        outline = np.concatenate([a + t * (b - a) for a, b in zip(corners, np.roll(corners, -1, axis=0))])
        self._margin = jp.float32(max(0.0, -float(np.min(np.asarray(self.static_clearance(jp.asarray(outline, jp.float32)))))))

    def edit_spec(self, spec: mujoco.MjSpec) -> None:
        spec.nuserdata += len(PATH_FIELDS) * sum(b.name.startswith("obstacle") for b in spec.bodies)

    def paths(self, data) -> jp.ndarray:
        """The episode's path parameters (n, 7), `PATH_FIELDS` per obstacle."""
        return data.userdata[self.path_slots].reshape(len(self._mocap), len(PATH_FIELDS))

    def move_obstacles(self, data, time):
        return data.replace(mocap_pos=data.mocap_pos.at[self._mocap, :2].set(path_xy(self.paths(data), time)))

    def place_movable(self, rng, start, goal, data):
        k_paths, k_yaw = jax.random.split(rng)
        paths = self._draw_paths(k_paths, start, goal)
        yaw = jax.random.uniform(k_yaw, (len(self._mocap),), minval=-jp.pi, maxval=jp.pi)
        data = data.replace(userdata=data.userdata.at[self.path_slots].set(paths.ravel()), mocap_quat=data.mocap_quat.at[self._mocap].set(yaw_quat(yaw)))
        return self.move_obstacles(data, jp.zeros(()))

    def _draw_paths(self, rng, start, goal) -> jp.ndarray:
        cfg = self.config
        n, c = len(self._mocap), cfg.path_candidates
        keys = jax.random.split(rng, 10)
        shape = (n, c)
        loop = jax.random.bernoulli(keys[0], cfg.loop_fraction, shape)
        anchor = jax.random.uniform(keys[1], (*shape, 2), minval=self.arena_lo, maxval=self.arena_hi)
        angle = jax.random.uniform(keys[2], shape, minval=-jp.pi, maxval=jp.pi)
        extent = jp.where(loop, _uniform(keys[3], shape, cfg.loop_radius), _uniform(keys[4], shape, cfg.path_length))
        direction = jp.where(loop & jax.random.bernoulli(keys[5], 0.5, shape), -1.0, 1.0)
        speed = direction * _uniform(keys[6], shape, cfg.obstacle_speed)
        phase = jp.where(loop, 0.0, jax.random.uniform(keys[7], shape) * 2.0 * extent)

        # inside the outer walls by the obstacle's reach (exact: a segment's ends, a circle's
        # bounding box; the scene has no other walls), box_clearance from start and goal everywhere
        reach = self._reach[:, None, None] + self._margin
        heading = jp.stack([jp.cos(angle), jp.sin(angle)], axis=-1)
        far_end = jp.where(loop[..., None], anchor + extent[..., None], anchor + extent[..., None] * heading)
        near_end = jp.where(loop[..., None], anchor - extent[..., None], anchor)
        inside = jp.all((jp.minimum(near_end, far_end) >= self.arena_lo + reach) & (jp.maximum(near_end, far_end) <= self.arena_hi - reach), axis=-1)
        away = jp.minimum(_distance_to_path(start, loop, anchor, angle, extent), _distance_to_path(goal, loop, anchor, angle, extent))
        valid = inside & (away >= cfg.box_clearance)
        index = jp.argmax(valid, axis=-1)  # the first valid candidate
        take = lambda x: jp.take_along_axis(x, index[:, None], axis=1)[:, 0]
        count = jax.random.randint(keys[8], (), cfg.num_obstacles[0], cfg.num_obstacles[1] + 1)
        order = jax.random.permutation(keys[9], n)  # a random subset of `count` moves
        moving = (order < count) & jp.any(valid, axis=-1)  # an obstacle none of whose paths is valid is parked
        kind = jp.where(moving, jp.where(take(loop), LOOP, STRAIGHT), PARKED).astype(jp.float32)
        chosen = take(anchor[..., 0]), take(anchor[..., 1]), take(angle), take(extent), take(speed), take(phase)
        return jp.stack([kind, *chosen], axis=-1)


def _uniform(key, shape, bounds):
    return jax.random.uniform(key, shape, minval=bounds[0], maxval=bounds[1])


def _distance_to_path(point, loop, anchor, angle, extent):
    """Distance from a point (2,) to each candidate path: a circle or a segment."""
    offset = point - anchor
    to_circle = jp.abs(jp.linalg.norm(offset, axis=-1) - extent)
    heading = jp.stack([jp.cos(angle), jp.sin(angle)], axis=-1)
    along = jp.clip(jp.sum(offset * heading, axis=-1), 0.0, extent)
    to_segment = jp.linalg.norm(offset - along[..., None] * heading, axis=-1)
    return jp.where(loop, to_circle, to_segment)

