"""Top-down picture of a scene: walls, boxes, robot footprint, goal, lidar beams and hits,
and where moving obstacles go.

    python -m experiments.show_scene ENV=static_maze [SEED=0] [OUT=docs/images/static_maze.png] [field=value ...]

Fields of the env's config may be set by name (upper or lower case): LAYOUTS=test shows a
held-out procedural maze.
"""

from __future__ import annotations

import sys
from pathlib import Path

import jax
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Circle, Polygon  # noqa: E402

from irm_nav import envs, geometry, robot  # noqa: E402
from irm_nav.config import parse_key_values  # noqa: E402


def draw_scene(ax, env, data, ranges=None, trail_s: float = 0.0) -> None:
    """Draws obstacles, footprint, goal and (if given) the lidar beams of one state on `ax`,
    and the paths moving obstacles take over the next `trail_s` seconds (dotted)."""
    centers, rotations = (np.asarray(x) for x in geometry.obstacle_frames(env.obstacles, data.geom_xpos, data.geom_xmat))
    obstacles = env.obstacles
    groups = env.mj_model.geom_group[obstacles.geom_ids]
    for center, rotation, half, is_box, group in zip(centers, rotations, obstacles.half, obstacles.is_box, groups):
        color = "tab:orange" if group == 1 else "slategray"  # group 1: obstacles that move or are re-placed
        if is_box:
            corners = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]]) * half
            ax.add_patch(Polygon(center + corners @ rotation.T, closed=True, color=color))
        else:
            ax.add_patch(Circle(center, half[0], color=color))
    if trail_s > 0:
        times = data.time + np.linspace(0.0, trail_s, 200)
        trails = np.asarray(jax.vmap(lambda t: env.move_obstacles(data, t).mocap_pos[:, :2])(times))  # (times, mocap, 2)
        moving = np.ptp(trails, axis=0).max(axis=-1) > 1e-6
        for trail in np.swapaxes(trails[:, moving], 0, 1):
            ax.plot(trail[:, 0], trail[:, 1], ":", color="tab:orange", lw=1.0)
    pos, yaw = (np.asarray(x) for x in env.base_pose(data))
    if ranges is not None:
        origin, directions = (np.asarray(x) for x in env.lidar_origin(data))
        ranges = np.asarray(ranges)
        hits = origin[:2] + ranges[:, None] * directions[:, :2]
        for end in hits:
            ax.plot([origin[0], end[0]], [origin[1], end[1]], color="tab:red", alpha=0.15, lw=0.6)
        hit = ranges < env.config.lidar_max_range
        ax.scatter(hits[hit, 0], hits[hit, 1], s=4, color="tab:red", zorder=3)
    corners = np.asarray(geometry.footprint_corners(pos, yaw, robot.FOOTPRINT_CENTER, robot.FOOTPRINT_HALF))
    ax.add_patch(Polygon(corners, closed=True, color="tab:blue", alpha=0.8, zorder=4))
    ax.arrow(pos[0], pos[1], 0.35 * np.cos(yaw), 0.35 * np.sin(yaw), width=0.03, color="white", zorder=5)
    goal = np.asarray(env.goal_position(data))
    ax.add_patch(Circle(goal, env.config.goal_radius, color="tab:green", alpha=0.6, zorder=3))
    lo, hi = env.arena_lo, env.arena_hi
    ax.set_xlim(lo[0] - 0.3, hi[0] + 0.3)
    ax.set_ylim(lo[1] - 0.3, hi[1] + 0.3)
    ax.set_aspect("equal")


def main(argv: list[str]) -> Path:
    args = parse_key_values(argv)
    name = args.pop("ENV", "static_maze")
    seed = int(args.pop("SEED", "0"))
    out = Path(args.pop("OUT", f"docs/images/{name}.png"))
    env = envs.make(name, **{k.lower(): v for k, v in args.items()})
    state = jax.jit(env.reset)(jax.random.PRNGKey(seed))
    ranges = jax.jit(env.lidar_ranges)(state.pipeline_state, jax.random.PRNGKey(0))
    fig, ax = plt.subplots(figsize=(6, 6))
    draw_scene(ax, env, state.pipeline_state, ranges, trail_s=30.0)
    layout = f", {env.config.layouts} layout {int(env.layout(state.pipeline_state))}" if env.num_layouts > 1 else ""
    ax.set_title(f"{name}{layout}: {env.config.lidar_beams} beams, goal {float(state.info['distance_to_goal']):.1f} m away")
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110, bbox_inches="tight")
    print(f"wrote {out}")
    return out


if __name__ == "__main__":
    main(sys.argv[1:])
