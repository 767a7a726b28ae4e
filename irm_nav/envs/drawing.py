"""Top-down drawings of a scene's state with matplotlib: obstacles, the robot's footprint,
the goal, lidar beams and hits, and the paths moving obstacles take (for pictures, the
sweep's trajectories and videos without OpenGL)."""

from __future__ import annotations

import jax
import numpy as np
from matplotlib.patches import Circle, Polygon

from irm_nav.envs import geometry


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
    corners = np.asarray(geometry.footprint_corners(pos, yaw, env.robot.footprint_center, env.robot.footprint_half))
    ax.add_patch(Polygon(corners, closed=True, color="tab:blue", alpha=0.8, zorder=4))
    arrow = 1.5 * env.robot.footprint_half[0]  # the heading's arrow, scaled to the robot
    ax.arrow(pos[0], pos[1], arrow * np.cos(yaw), arrow * np.sin(yaw), width=0.13 * arrow, color="white", zorder=5)
    goal = np.asarray(env.goal_position(data))
    ax.add_patch(Circle(goal, env.config.goal_radius, color="tab:green", alpha=0.6, zorder=3))
    lo, hi = env.arena_lo, env.arena_hi
    ax.set_xlim(lo[0] - 0.3, hi[0] + 0.3)
    ax.set_ylim(lo[1] - 0.3, hi[1] + 0.3)
    ax.set_aspect("equal")
