"""The navigation task shared by every scene: a robot (`robot`: the Pioneer 3-DX or the
TurtleBot3 Burger, irm_nav/envs/robot.py) in an MJX scene reaching a goal.

Outline of one control step (`NavEnv.step`):
  action in [-1, 1]^2 -> (v, w) [-> held back one step with action_latency=1] -> moving
  obstacles to their poses at the step's end -> `substeps` physics steps (planar servos or
  wheel servos) -> footprint collision test -> ONE lidar scan -> observation, reward, episode end.

Everything an episode needs lives in `state.pipeline_state` (the `mjx.Data`): the goal is a
mocap body, movable obstacles (and procedural_maze's walls) are mocap bodies, the step count
is `time / control_dt`, and the odometer, the previous command, the servo set-point, the
episode's layout and its drawn friction and mass sit in `userdata` (scenes append their own
slots after `NUSERDATA`). So Brax's own wrappers, which restore only `pipeline_state` and
`obs` on reset, keep episodes consistent.

Scene hooks, overridden by the scene files: `draw_layout` (scenes with several layouts),
`static_clearance` (what stays put during an episode), `place_movable` (mocap obstacles at
reset), `move_obstacles` (mocap obstacles at each step), `edit_spec` (bodies added in code).

The pieces live in their own modules: the model (`model.py`), the observation
(`observation.py`), the reward's named terms (`reward.py`), the robot (`robot.py`), the
footprint collision (`geometry.py`) and the lidar (`sensors.py`, `raycast.py`).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Literal, NamedTuple

import jax
import mujoco
import numpy as np
from brax.envs.base import Env, State
from jax import numpy as jp
from mujoco import mjx

from irm_nav.envs import geometry, observation, reward, robot, sensors
from irm_nav.envs.model import NUSERDATA, SCENES, load_model
from irm_nav.envs.robot import RobotName
from irm_nav.typed_config import ConfigError, require, require_range


# Episode outcomes, as stored in state.info["outcome"].
RUNNING, GOAL, COLLISION, TIMEOUT = 0, 1, 2, 3


class Pair(NamedTuple):
    """A start/goal pair an episode can be told to take (`NavEnv.reset`): start (x, y), goal
    (x, y), the wall layout, and whether to take it (False: the episode's own draw)."""

    start: jax.Array
    goal: jax.Array
    layout: jax.Array
    use: jax.Array


# userdata slots (see module docstring); scenes add theirs from NUSERDATA on.
_ODOMETER, _V_PREV, _W_PREV, _V_SET, _W_SET, _LAYOUT, _FRICTION, _MASS = range(NUSERDATA)
# A contact's friction is the larger of its two geoms' (the caster's priority keeps it
# frictionless), so a drawn wheel-floor friction is written to both sides.
_TRACTION_GEOMS = ("floor", "wheel_left_contact", "wheel_right_contact")
_ROBOT = robot.P3DX.defaults  # the defaults of the fields that follow `robot` (robot.FOLLOWING)
# Where unused mocap obstacles wait: beyond any lidar range and any footprint.
PARKED_XY = (1000.0, 1000.0)
_SAFE_POINTS = 1024  # fallback start / goal points kept per layout


@dataclasses.dataclass(frozen=True)
class NavConfig:
    """Environment configuration. Every field can be overridden by name in `envs.make`.

    The fields marked "the robot's" (robot.FOLLOWING) follow `robot`: their defaults are the
    P3DX's, and a change of `robot` (envs.make, an override, `replace_checked`) gives each
    of them the new robot's value (robot.ROBOTS) unless the same change sets it or it held
    another value than the previous robot's. A P3DX config is the same as without the
    field. NavConfig(robot=...) built directly keeps the P3DX values."""

    mjcf: str = "static_maze"  # the MJCF file: a stem under assets/scenes/, or a path to an .xml file
    robot: RobotName = "p3dx"  # the robot: p3dx (Pioneer 3-DX) or turtlebot3 (TurtleBot3 Burger); its file replaces the scene's p3dx.xml
    dynamics: Literal["planar", "wheeled"] = "planar"  # planar: servoed base, no contacts; wheeled: free base on wheel contacts
    control_dt: float = 0.1  # s per control step (the paper's 10 Hz)
    substeps: int | None = None  # physics steps per control step; None: 5 (planar) or 10 (wheeled)
    v_max: float = _ROBOT["v_max"]  # m/s; v = (a0 + 1) / 2 * v_max, never backwards; the robot's (p3dx 1.0, turtlebot3 0.22)
    w_max: float = _ROBOT["w_max"]  # rad/s; w = a1 * w_max; the robot's (p3dx 1.0, turtlebot3 2.84)
    accel_max: float = _ROBOT["accel_max"]  # m/s^2: the servo set-point ramps toward the commanded v at this rate; the robot's (2.5 both)
    alpha_max: float = _ROBOT["alpha_max"]  # rad/s^2: ... and toward the commanded w at this rate; the robot's (p3dx 10, turtlebot3 3.2)
    lidar_beams: int = _ROBOT["lidar_beams"]  # beams over the fov, centred in equal slices; the robot's (p3dx 180, turtlebot3 360)
    lidar_fov_deg: float = _ROBOT["lidar_fov_deg"]  # centred straight ahead; the robot's (p3dx 180, turtlebot3 360)
    lidar_max_range: float = _ROBOT["lidar_max_range"]  # m; beams that hit nothing read this; the robot's (p3dx 10, turtlebot3 3.5)
    lidar_min_range: float = _ROBOT["lidar_min_range"]  # m; returns nearer than this are lost (read max range); the robot's (p3dx 0, turtlebot3 0.12)
    lidar_yaw_deg: float = 0.0  # the scanner turned by this about z against the body (a misaligned mount): beams rotate, sectors keep their nominal angles
    lidar_obs_range: float | None = None  # m: normalize_obs divides the lidar sectors by this (None: lidar_max_range); a policy played on another lidar keeps its training's
    lidar_noise_std: float = 0.0  # m, Gaussian noise on each beam that hits
    # the ray caster (irm_nav/sensors.py): unrolled (a type's few static geoms cast one by one),
    # broadcast (all of a type's geoms tested together) or mjx (vmapped mjx.ray, the reference)
    lidar_impl: sensors.LidarImpl = "unrolled"
    n_bins: int = 20  # lidar sectors in the observation (min-pooled)
    normalize_obs: bool = False  # scale the observation to about [-1, 1] for networks
    max_steps: int = 300  # control steps before a timeout (a truncation, not a terminal)
    goal_radius: float = 0.3  # m; the goal is reached below this distance
    reward_mode: Literal["dense", "sparse"] = "dense"  # sparse: only goal / collision rewards
    goal_reward: float = 100.0
    collision_reward: float = -100.0
    v_coef: float = 0.5  # dense reward: v_coef * v - w_coef * |w| - obstacle_coef * r3(min range)
    w_coef: float = 0.5
    obstacle_coef: float = 0.5
    obstacle_dist: float = 1.0  # r3(x) = obstacle_dist - x for x < obstacle_dist, else 0
    collision_margin: float = 0.0  # m; the footprint is grown by this before the collision test
    start_clearance: float = _ROBOT["start_clearance"]  # m from the start to the nearest obstacle (> the footprint's reach from the axle); the robot's (p3dx 0.45, turtlebot3 0.25)
    goal_clearance: float = _ROBOT["goal_clearance"]  # m from the goal to the nearest obstacle; the robot's (p3dx 0.45, turtlebot3 0.25)
    goal_dist_min: float = 1.0  # m, start-goal distance range
    goal_dist_max: float = _ROBOT["goal_dist_max"]  # m; the robot's (p3dx 6, turtlebot3 3: what its speed covers in 300 steps with room for detours)
    # (xmin, ymin, xmax, ymax) where starts / goals are drawn (uniformly, with their clearance);
    # (): the whole arena for starts, and goals around the start at goal_dist_min..max
    start_region: tuple[float, ...] = ()
    goal_region: tuple[float, ...] = ()
    sample_candidates: int = 64  # candidates drawn per sample (the first valid one is kept)
    box_clearance: float = 1.5  # m from start and goal to each movable box (scenes with boxes), along its whole path if it moves
    # domain randomisation
    lidar_dropout: float = 0.0  # probability that a beam reads max range (a lost return), per beam and scan
    action_latency: int = 0  # control steps an action waits before the robot executes it: 0, or 1 (the previous action runs)
    friction_range: tuple[float, ...] = ()  # wheeled: (low, high) wheel-floor sliding friction drawn per episode; (): the model's
    mass_range: tuple[float, ...] = ()  # wheeled: (low, high) factor on every robot body's mass and inertia, drawn per episode

    def resolved_substeps(self) -> int:
        if self.substeps is not None:
            return self.substeps
        return 5 if self.dynamics == "planar" else 10

    def follow(self, before: NavConfig, given: set[str]) -> NavConfig:
        """This config after a change from `before` that set the fields `given`: if `robot`
        changed, each field of robot.FOLLOWING that the change did not set and that held the
        previous robot's value takes the new robot's (typed_config.replace_checked calls this)."""
        if self.robot == before.robot or before.robot not in robot.ROBOTS or self.robot not in robot.ROBOTS:
            return self  # an unknown robot is check()'s to report
        old, new = robot.ROBOTS[before.robot].defaults, robot.ROBOTS[self.robot].defaults
        moved = {name: new[name] for name in robot.FOLLOWING if name not in given and getattr(self, name) == old[name]}
        return dataclasses.replace(self, **moved)

    def lidar_scale(self) -> float:
        """The divisor of the lidar sectors in the normalised observation (m)."""
        return self.lidar_max_range if self.lidar_obs_range is None else self.lidar_obs_range

    def check(self) -> None:
        require(self.robot in robot.ROBOTS, f"robot={self.robot!r} is not valid; choose one of: {', '.join(map(repr, robot.ROBOTS))}")
        positive = ("control_dt", "v_max", "w_max", "accel_max", "alpha_max", "lidar_fov_deg", "lidar_max_range", "goal_radius", "goal_dist_max")
        for name in positive:
            require(getattr(self, name) > 0, f"{name} must be > 0, got {getattr(self, name)}")
        for name in ("lidar_beams", "n_bins", "max_steps", "sample_candidates"):
            require(getattr(self, name) >= 1, f"{name} must be >= 1, got {getattr(self, name)}")
        require(self.substeps is None or self.substeps >= 1, f"substeps must be >= 1 or None, got {self.substeps}")
        require(self.lidar_fov_deg <= 360, f"lidar_fov_deg must be <= 360, got {self.lidar_fov_deg}")
        require(0 <= self.lidar_min_range < self.lidar_max_range,
                f"lidar_min_range must be in [0, lidar_max_range ({self.lidar_max_range})), got {self.lidar_min_range}")
        require(-180 <= self.lidar_yaw_deg <= 180, f"lidar_yaw_deg must be in [-180, 180], got {self.lidar_yaw_deg}")
        require(self.lidar_obs_range is None or self.lidar_obs_range > 0, f"lidar_obs_range must be > 0 or None (lidar_max_range), got {self.lidar_obs_range}")
        for name in ("lidar_noise_std", "collision_margin", "start_clearance", "goal_clearance", "goal_dist_min", "box_clearance"):
            require(getattr(self, name) >= 0, f"{name} must be >= 0, got {getattr(self, name)}")
        require(0 <= self.lidar_dropout < 1, f"lidar_dropout must be in [0, 1), got {self.lidar_dropout}")
        require(self.action_latency in (0, 1), f"action_latency must be 0 or 1 (control steps), got {self.action_latency}")
        for name in ("start_region", "goal_region"):
            region = getattr(self, name)
            require(
                region == () or (len(region) == 4 and region[0] < region[2] and region[1] < region[3]),
                f"{name} must be (xmin, ymin, xmax, ymax) with xmin < xmax and ymin < ymax, or empty for the whole arena; got {region}",
            )
        require_range("friction_range", self.friction_range, 0.01, optional=True)
        require_range("mass_range", self.mass_range, 0.01, optional=True)
        require(
            self.dynamics == "wheeled" or not (self.friction_range or self.mass_range),
            f"friction_range and mass_range need dynamics=wheeled (the planar base has no wheel contacts), got dynamics={self.dynamics}",
        )
        require(
            self.goal_dist_min <= self.goal_dist_max,
            f"goal_dist_min ({self.goal_dist_min}) must be <= goal_dist_max ({self.goal_dist_max})",
        )
        require(
            self.goal_dist_max > self.goal_radius,
            f"goal_dist_max ({self.goal_dist_max}) must exceed goal_radius ({self.goal_radius})",
        )
        if self.mjcf.endswith(".xml"):
            require(Path(self.mjcf).is_file(), f"mjcf file {self.mjcf} does not exist")
        else:
            scenes = sorted(p.stem for p in SCENES.glob("*.xml"))
            require(self.mjcf in scenes, f"mjcf {self.mjcf!r} not found in {SCENES}; available: {', '.join(scenes)}")

    def mjcf_path(self) -> Path:
        return Path(self.mjcf) if self.mjcf.endswith(".xml") else SCENES / f"{self.mjcf}.xml"


class NavEnv(Env):
    """A Brax environment (functional reset / step over explicit state) for lidar navigation."""

    num_layouts = 1  # wall layouts an episode can draw (procedural_maze: many)
    has_map = True  # `static_clearance` of an episode's layout holds every obstacle it meets (False for scenes whose obstacles move)

    def __init__(self, config: NavConfig):
        config.check()
        self.config = config
        self.robot = robot.get(config.robot)
        self.mj_model = load_model(config, self.edit_spec)
        self.mjx_model = mjx.put_model(self.mj_model)
        self.obstacles = geometry.find_obstacles(self.mj_model)
        self.lidar = sensors.make_lidar(
            config.lidar_beams, math.radians(config.lidar_fov_deg), config.n_bins, config.lidar_max_range, config.lidar_noise_std,
            config.lidar_dropout, config.lidar_min_range, math.radians(config.lidar_yaw_deg),
        )
        m = self.mj_model
        self._base = m.body("base").id
        self._robot_bodies = np.flatnonzero(m.body_rootid == m.body_rootid[self._base])
        self._traction_geoms = np.array([m.geom(name).id for name in _TRACTION_GEOMS]) if config.friction_range else None
        try:
            # the planar base turns about z only, so its lidar's beams stay exactly horizontal
            horizontal = config.dynamics == "planar"
            self._cast = sensors.make_caster(config.lidar_impl, m, bodyexclude=self._robot_bodies, mjx_model=self.mjx_model, horizontal=horizontal)
        except ValueError as error:
            raise ConfigError(f"scene {config.mjcf!r}: {error}") from error
        self._lidar_site = m.site("lidar").id
        self.lidar_xy = np.array(m.site("lidar").pos[:2])  # the lidar's mount (x, y) in the body frame (m)
        self._goal_mocap = int(m.body_mocapid[m.body("goal").id])
        self._substeps = config.resolved_substeps()
        bounds = m.numeric("arena_bounds").data
        self.arena_lo, self.arena_hi = np.array(bounds[:2], np.float32), np.array(bounds[2:], np.float32)
        self.arena_diagonal = float(np.linalg.norm(self.arena_hi - self.arena_lo))  # the goal distance's unit in the normalised observation
        self.start_lo, self.start_hi = self._region("start_region")
        self.goal_lo, self.goal_hi = self._region("goal_region")
        data = mujoco.MjData(m)
        mujoco.mj_forward(m, data)
        static = ~self.obstacles.movable
        self._static_obstacles = geometry.Obstacles(*(x[static] for x in self.obstacles))
        self._static_frames = geometry.obstacle_frames(self._static_obstacles, data.geom_xpos, data.geom_xmat)
        self._safe_starts, self._safe_goals = self._safe_points(
            (config.start_clearance, self.start_lo, self.start_hi), (config.goal_clearance, self.goal_lo, self.goal_hi)
        )
        self._data0 = mjx.make_data(m)

    # -- Brax Env interface -------------------------------------------------------------

    @property
    def observation_size(self) -> int:
        return self.config.n_bins + 4

    @property
    def action_size(self) -> int:
        return 2

    @property
    def command_slots(self) -> tuple[int, int]:
        """Observation indices of the previous command (v, w): in the next observation, the action itself."""
        return self.config.n_bins + 2, self.config.n_bins + 3

    @property
    def backend(self) -> str:
        return "mjx"

    def reset(self, rng: jax.Array, pair: Pair | None = None) -> State:
        """A new episode drawn with `rng`; where `pair` is given and its `use` is set, the
        episode takes that pair's start, goal and layout instead of its draw (the training
        curriculum's pool, irm_nav/agents/curriculum.py); its heading and the rest stay drawn."""
        k_pose, k_yaw, k_movable, k_obs, k_next = jax.random.split(rng, 5)
        layout, k_pose = self.draw_layout(k_pose)
        start, goal = self.sample_start_goal(k_pose, layout)
        if pair is not None:
            start, goal = jp.where(pair.use, pair.start, start), jp.where(pair.use, pair.goal, goal)
            layout = jp.where(pair.use, pair.layout, layout).astype(jp.int32)
        yaw = jax.random.uniform(k_yaw, (), minval=-jp.pi, maxval=jp.pi)
        return self._begin(start, yaw, goal, layout, k_movable, k_obs, k_next)

    def reset_to(self, start, yaw, goal, rng: jax.Array | None = None, layout=0) -> State:
        """An episode that starts at `start` (x, y) with heading `yaw` (rad) toward `goal`
        (x, y), in wall layout `layout`: the state `reset` would give if it had drawn them.
        `rng` draws what else an episode holds (movable obstacles, lidar noise; default key 0).
        For placing the robot by hand: a port's pairs, a recorded pose, a test."""
        rng = jax.random.PRNGKey(0) if rng is None else rng
        k_movable, k_obs, k_next = jax.random.split(rng, 3)
        f = lambda x: jp.asarray(x, jp.zeros(()).dtype)
        return self._begin(f(start), f(yaw), f(goal), jp.int32(layout), k_movable, k_obs, k_next)

    def _begin(self, start, yaw, goal, layout, k_movable, k_obs, k_next) -> State:
        """The first state of an episode from its start, yaw, goal and layout."""
        cfg = self.config
        userdata = self._data0.userdata.at[_LAYOUT].set(layout)
        if cfg.friction_range or cfg.mass_range:  # split only then: other configs keep their random streams
            k_dynamics, k_next = jax.random.split(k_next)
            userdata = self._draw_dynamics(k_dynamics, userdata)
        mocap_pos = self._data0.mocap_pos.at[self._goal_mocap, :2].set(goal)
        data = self._data0.replace(qpos=self._initial_qpos(start, yaw), mocap_pos=mocap_pos, userdata=userdata)
        data = self.place_movable(k_movable, start, goal, data)
        # poses are all the observation and the collision test read; mjx.step recomputes the
        # rest from qpos / qvel, so the full mjx.forward would be wasted here (AutoReset runs
        # a reset for every environment at every step)
        data = mjx.kinematics(self.mjx_model, data)
        obs, parts = self.observe(data, k_obs)
        zero = jp.zeros(())
        info = {
            "rng": k_next,
            "outcome": jp.int32(RUNNING),
            "truncation": zero,
            "step_count": jp.int32(0),
            "distance_to_goal": parts["distance"],
            "path_length": zero,
            "min_range": jp.min(parts["ranges"]),
        }
        return State(data, obs, zero, zero, self._metrics(zero, zero, zero, zero, {}), info)

    def step(self, state: State, action: jax.Array) -> State:
        cfg = self.config
        v, w = robot.action_to_command(_as_float(jp.asarray(action)), cfg.v_max, cfg.w_max)
        before = state.pipeline_state
        # with latency the robot executes the previous action; the reward still scores this one
        command = before.userdata[jp.array([_V_PREV, _W_PREV])] if cfg.action_latency else jp.stack([v, w])
        data = self._physics(self.move_obstacles(before, before.time + cfg.control_dt), command)
        moved = jp.linalg.norm(data.xpos[self._base, :2] - before.xpos[self._base, :2])
        userdata = data.userdata.at[_ODOMETER].add(moved).at[_V_PREV].set(v).at[_W_PREV].set(w)
        data = data.replace(userdata=userdata)
        rng, k_obs = jax.random.split(state.info["rng"])
        obs, parts = self.observe(data, k_obs)

        collision = self.in_collision(data)
        goal = (parts["distance"] < cfg.goal_radius) & ~collision  # a crash is a crash, even at the goal
        step_count = jp.round(data.time / cfg.control_dt).astype(jp.int32)
        terminal = collision | goal
        timeout = (step_count >= cfg.max_steps) & ~terminal
        min_range = jp.min(parts["ranges"])

        terms = reward.terms(cfg, goal, collision, v, w, min_range)
        total = sum(terms.values())

        outcome = jp.where(goal, GOAL, jp.where(collision, COLLISION, jp.where(timeout, TIMEOUT, RUNNING)))
        info = {
            **state.info,
            "rng": rng,
            "outcome": outcome.astype(jp.int32),
            "truncation": _as_float(timeout),
            "step_count": step_count,
            "distance_to_goal": parts["distance"],
            "path_length": userdata[_ODOMETER],
            "min_range": min_range,
        }
        metrics = self._metrics(_as_float(goal), _as_float(collision), _as_float(timeout), moved, terms)
        done = _as_float(terminal | timeout)
        return state.replace(pipeline_state=data, obs=obs, reward=total, done=done, metrics=metrics, info=info)

    # -- pieces, public so that tests, tools and scene files can use them ----------------

    def base_pose(self, data: mjx.Data) -> tuple[jp.ndarray, jp.ndarray]:
        """(x, y) of the base and its yaw."""
        rot = data.xmat[self._base]
        return data.xpos[self._base, :2], jp.arctan2(rot[1, 0], rot[0, 0])

    def in_collision(self, data: mjx.Data) -> jp.ndarray:
        """The footprint touches an obstacle, anywhere around the robot."""
        centers, rotations = geometry.obstacle_frames(self.obstacles, data.geom_xpos, data.geom_xmat)
        pos, yaw = self.base_pose(data)
        return geometry.footprint_collides(
            pos, yaw, self.robot.footprint_center, self.robot.footprint_half, self.obstacles, centers, rotations, self.config.collision_margin
        )

    def lidar_ranges(self, data: mjx.Data, rng: jax.Array) -> jp.ndarray:
        """Per-beam ranges (lidar_beams,) in metres."""
        return sensors.scan(self.lidar, self._cast, data, self._lidar_site, rng)

    def lidar_origin(self, data: mjx.Data) -> tuple[jp.ndarray, jp.ndarray]:
        """World position of the lidar and its beam directions (lidar_beams, 3)."""
        return sensors.rays(self.lidar, data, self._lidar_site)

    def goal_position(self, data: mjx.Data) -> jp.ndarray:
        return data.mocap_pos[self._goal_mocap, :2]

    def layout(self, data: mjx.Data) -> jp.ndarray:
        """Index of the episode's wall layout (0 in scenes with one)."""
        return data.userdata[_LAYOUT].astype(jp.int32)

    def drawn_dynamics(self, data: mjx.Data) -> tuple[jp.ndarray, jp.ndarray]:
        """The episode's wheel-floor friction and mass factor (0 where not randomised)."""
        return data.userdata[_FRICTION], data.userdata[_MASS]

    def draw_layout(self, rng: jax.Array) -> tuple[jp.ndarray, jax.Array]:
        """(layout of a new episode, the key left for sampling the rest of it)."""
        return jp.int32(0), rng

    def static_clearance(self, points: jp.ndarray, layout=0) -> jp.ndarray:
        """Signed distance (m) from points (..., 2) to the nearest obstacle that stays put
        through an episode of `layout`: here the static walls (procedural_maze adds its layout's)."""
        del layout
        return geometry.point_clearance(points, self._static_obstacles, *self._static_frames)

    def sample_start_goal(self, rng: jax.Array, layout=0) -> tuple[jp.ndarray, jp.ndarray]:
        """A start with `start_clearance` and a goal with `goal_clearance` from the obstacles of
        `layout`, inside the arena (and the start / goal regions where set), goal_dist_min <=
        |goal - start| <= goal_dist_max. Draws `sample_candidates` of each and keeps the first
        valid one; if none is valid (vanishingly rare) it falls back to a precomputed safe grid
        point, which keeps the clearance and the region but not the distance range."""
        cfg = self.config
        k_start, k_start_safe, k_radius, k_angle, k_goal_safe = jax.random.split(rng, 5)
        n = cfg.sample_candidates
        starts = jax.random.uniform(k_start, (n, 2), minval=self.start_lo, maxval=self.start_hi)
        start = _first_valid(
            starts, self.static_clearance(starts, layout) >= cfg.start_clearance, _pick(k_start_safe, self._safe_starts[layout])
        )
        if cfg.goal_region:
            goals = jax.random.uniform(k_radius, (n, 2), minval=self.goal_lo, maxval=self.goal_hi)
            distance = jp.linalg.norm(goals - start, axis=-1)
            inside = (distance >= cfg.goal_dist_min) & (distance <= cfg.goal_dist_max)
        else:
            radius = jax.random.uniform(k_radius, (n,), minval=cfg.goal_dist_min, maxval=cfg.goal_dist_max)
            angle = jax.random.uniform(k_angle, (n,), minval=-jp.pi, maxval=jp.pi)
            goals = start + radius[:, None] * jp.stack([jp.cos(angle), jp.sin(angle)], axis=-1)
            inside = jp.all((goals >= self.arena_lo) & (goals <= self.arena_hi), axis=-1)
        valid = inside & (self.static_clearance(goals, layout) >= cfg.goal_clearance)
        goal = _first_valid(goals, valid, _pick(k_goal_safe, self._safe_goals[layout]))
        return start, goal

    def place_movable(self, rng: jax.Array, start: jp.ndarray, goal: jp.ndarray, data: mjx.Data) -> mjx.Data:
        """`data` of a new episode (robot, goal and layout set) with its mocap obstacles placed
        (scenes with movable obstacles override this)."""
        del rng, start, goal
        return data

    def move_obstacles(self, data: mjx.Data, time: jp.ndarray) -> mjx.Data:
        """`data` with the obstacles that move during an episode at their poses at `time` (s)
        (dynamic_obstacles overrides this)."""
        del time
        return data

    def edit_spec(self, spec: mujoco.MjSpec) -> None:
        """Adds what a scene builds in code to its MJCF spec before it compiles."""

    # -- internals ----------------------------------------------------------------------

    def _initial_qpos(self, start: jp.ndarray, yaw: jp.ndarray) -> jp.ndarray:
        if self.config.dynamics == "planar":
            return jp.array([start[0], start[1], yaw])
        return jp.concatenate([start, jp.zeros(1), yaw_quat(yaw), jp.zeros(self.mj_model.nq - 7)])

    def _draw_dynamics(self, rng: jax.Array, userdata: jp.ndarray) -> jp.ndarray:
        cfg = self.config
        k_friction, k_mass = jax.random.split(rng)
        for slot, bounds, key in ((_FRICTION, cfg.friction_range, k_friction), (_MASS, cfg.mass_range, k_mass)):
            if bounds:
                userdata = userdata.at[slot].set(jax.random.uniform(key, (), minval=bounds[0], maxval=bounds[1]))
        return userdata

    def _dynamics_model(self, data: mjx.Data) -> mjx.Model:
        """The model with the episode's drawn friction and mass. Fields that depend on `data`
        make the model per environment under vmap, as MuJoCo Playground's domain randomisation
        does with a batched model, but drawn at every reset instead of once per environment.
        The constants MuJoCo derives from masses when a model compiles (`*_invweight0`, which
        only scale constraint softness) keep their nominal values."""
        cfg = self.config
        model, fields = self.mjx_model, {}
        if cfg.friction_range:
            fields["geom_friction"] = model.geom_friction.at[self._traction_geoms, 0].set(data.userdata[_FRICTION])
        if cfg.mass_range:
            scale = data.userdata[_MASS]
            fields["body_mass"] = model.body_mass.at[self._robot_bodies].multiply(scale)
            fields["body_inertia"] = model.body_inertia.at[self._robot_bodies].multiply(scale)
        return model.tree_replace(fields) if fields else model

    def _physics(self, data: mjx.Data, command: jp.ndarray) -> mjx.Data:
        """`substeps` physics steps; the servo set-point ramps toward `command` (v, w)."""
        cfg = self.config
        model = self._dynamics_model(data)
        planar = cfg.dynamics == "planar"
        dt = self.mj_model.opt.timestep
        max_step = jp.array([cfg.accel_max * dt, cfg.alpha_max * dt])
        slots = jp.array([_V_SET, _W_SET])

        def substep(data, _):
            setpoint = robot.ramp(data.userdata[slots], command, max_step)
            v, w = setpoint[0], setpoint[1]
            if planar:
                # aim the linear set-point along the heading at mid-step, led by the servo's
                # time constant so the lagging velocity lines up with the heading: no side slip
                heading = data.qpos[2] + w * (0.5 * dt + robot.SERVO_TIME_CONSTANT)
                ctrl = jp.stack([v * jp.cos(heading), v * jp.sin(heading), w])
            else:
                ctrl = robot.wheel_speeds(v, w, self.robot)
            data = data.replace(ctrl=ctrl, userdata=data.userdata.at[slots].set(setpoint))
            return mjx.step(model, data), None

        data, _ = jax.lax.scan(substep, data, None, length=self._substeps)
        # mjx.step leaves poses from before its last integration: refresh them for the lidar
        return mjx.kinematics(model, data)

    def observe(self, data: mjx.Data, rng: jax.Array) -> tuple[jp.ndarray, dict]:
        """The observation at `data` (one lidar scan with `rng`'s noise), and its parts:
        the per-beam ranges and the goal's distance."""
        ranges = self.lidar_ranges(data, rng)
        pos, yaw = self.base_pose(data)
        command = data.userdata[jp.array([_V_PREV, _W_PREV])]
        obs, distance = observation.build(self.config, sensors.pool(self.lidar, ranges), pos, yaw, self.goal_position(data), command,
                                          self.arena_diagonal)
        return obs, {"ranges": ranges, "distance": distance}

    def _metrics(self, goal, collision, timeout, moved, terms) -> dict:
        zero = jp.zeros(())
        return {
            "goal": goal,
            "collision": collision,
            "timeout": timeout,
            "path_length": moved,
            **{f"reward/{n}": terms.get(n, zero) for n in reward.TERMS},
        }

    def _region(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) corners of a start / goal region, the arena where it is not set."""
        region = getattr(self.config, name)
        if not region:
            return self.arena_lo, self.arena_hi
        lo, hi = np.array(region[:2], np.float32), np.array(region[2:], np.float32)
        if np.any(lo < self.arena_lo) or np.any(hi > self.arena_hi):
            raise ConfigError(f"{name} {region} reaches outside the arena {tuple(self.arena_lo) + tuple(self.arena_hi)} of scene {self.config.mjcf!r}")
        return lo, hi

    def _safe_points(self, *specs: tuple[float, np.ndarray, np.ndarray]) -> list[jp.ndarray]:
        """Per (clearance, lo, hi), (num_layouts, _SAFE_POINTS, 2): for each layout, grid points
        (5 cm spacing) inside [lo, hi] with that clearance from every obstacle that stays
        put, spread over all such."""
        xs = np.arange(self.arena_lo[0], self.arena_hi[0], 0.05) + 0.025
        ys = np.arange(self.arena_lo[1], self.arena_hi[1], 0.05) + 0.025
        grid = np.stack(np.meshgrid(xs, ys, indexing="ij"), axis=-1).reshape(-1, 2).astype(np.float32)
        per_layout = jax.jit(lambda layouts: jax.lax.map(lambda layout: self.static_clearance(jp.asarray(grid), layout), layouts))
        distance = np.asarray(per_layout(jp.arange(self.num_layouts)))
        out = []
        for clearance, lo, hi in specs:
            within = np.all((grid >= lo) & (grid <= hi), axis=-1)
            points = []
            for layout, free in enumerate((distance >= clearance) & within):
                if not free.any():
                    raise ConfigError(f"scene {self.config.mjcf!r} (layout {layout}) has no free point with clearance {clearance} m in {tuple(lo) + tuple(hi)}")
                points.append(grid[free][np.linspace(0, free.sum() - 1, _SAFE_POINTS).round().astype(int)])
            out.append(jp.asarray(np.stack(points)))
        return out


def mocap_obstacles(model: mujoco.MjModel, prefix: str) -> tuple[np.ndarray, jp.ndarray]:
    """Mocap ids of the bodies named `prefix`*, and the reach (m) of each one's geom from its
    centre: a box's half footprint diagonal or a disc's radius, so that it stays clear of walls
    at any yaw."""
    bodies = [b for b in range(model.nbody) if model.body(b).name.startswith(prefix) and model.body_mocapid[b] >= 0]
    geoms = [next(g for g in range(model.ngeom) if model.geom_bodyid[g] == b) for b in bodies]
    size = model.geom_size[geoms]
    is_box = model.geom_type[geoms] == mujoco.mjtGeom.mjGEOM_BOX
    reach = np.where(is_box, np.linalg.norm(size[:, :2], axis=-1), size[:, 0])
    return np.array([model.body_mocapid[b] for b in bodies], int), jp.asarray(reach, jp.float32)


def yaw_quat(yaw: jp.ndarray) -> jp.ndarray:
    """Quaternions (..., 4) of rotations by `yaw` about z."""
    zero = jp.zeros_like(yaw)
    return jp.stack([jp.cos(0.5 * yaw), zero, zero, jp.sin(0.5 * yaw)], axis=-1)


def _first_valid(candidates: jp.ndarray, valid: jp.ndarray, fallback: jp.ndarray) -> jp.ndarray:
    return jp.where(jp.any(valid), candidates[jp.argmax(valid)], fallback)


def _pick(rng: jax.Array, points: jp.ndarray) -> jp.ndarray:
    return points[jax.random.randint(rng, (), 0, points.shape[0])]


def _as_float(x: jp.ndarray) -> jp.ndarray:
    return x.astype(jp.zeros(()).dtype)  # float32, or float64 under JAX_ENABLE_X64


