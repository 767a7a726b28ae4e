"""`random_boxes`: a few interior walls plus boxes re-placed every episode (the world of the public Gazebo TD3 navigation code)."""

import jax
from jax import numpy as jp

from irm_nav.envs.nav_env import NavConfig, NavEnv, mocap_obstacles, yaw_quat


def default_config() -> NavConfig:
    return NavConfig(mjcf="random_boxes")


class RandomBoxes(NavEnv):
    """Every mocap body named box* is placed at a random free spot with a random yaw, at least
    `box_clearance` from the start and the goal and clear of the static walls."""

    has_map = False  # the boxes move between episodes: the walls alone are no map of an episode

    def __init__(self, config: NavConfig):
        super().__init__(config)
        self._box_mocap, self._box_reach = mocap_obstacles(self.mj_model, "box")

    def place_movable(self, rng, start, goal, data):
        cfg = self.config
        n = cfg.sample_candidates
        k_pos, k_yaw = jax.random.split(rng)
        nbox = len(self._box_mocap)
        candidates = jax.random.uniform(k_pos, (nbox, n, 2), minval=self.arena_lo, maxval=self.arena_hi)
        far = jp.minimum(jp.linalg.norm(candidates - start, axis=-1), jp.linalg.norm(candidates - goal, axis=-1))
        clear = self.static_clearance(candidates) >= self._box_reach[:, None]
        score = jp.where(clear, far, -jp.inf)
        # first candidate that satisfies the distance, else the farthest clear one
        valid = score >= cfg.box_clearance
        index = jp.where(jp.any(valid, axis=-1), jp.argmax(valid, axis=-1), jp.argmax(score, axis=-1))
        chosen = jp.take_along_axis(candidates, index[:, None, None], axis=1)[:, 0]
        yaw = jax.random.uniform(k_yaw, (nbox,), minval=-jp.pi, maxval=jp.pi)
        mocap_pos = data.mocap_pos.at[self._box_mocap, :2].set(chosen)
        return data.replace(mocap_pos=mocap_pos, mocap_quat=data.mocap_quat.at[self._box_mocap].set(yaw_quat(yaw)))
