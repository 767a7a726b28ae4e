"""`random_boxes`: a few interior walls plus boxes re-placed every episode (the lineage's world)."""

import jax
import numpy as np
from jax import numpy as jp

from irm_nav.envs.nav_env import NavConfig, NavEnv


def default_config() -> NavConfig:
    return NavConfig(scene="random_boxes")


class RandomBoxes(NavEnv):
    """Every mocap body named box* is placed at a random free spot with a random yaw, at least
    `box_clearance` from the start and the goal and clear of the static walls."""

    def __init__(self, config: NavConfig):
        super().__init__(config)
        m = self.mj_model
        boxes = [b for b in range(m.nbody) if m.body(b).name.startswith("box") and m.body_mocapid[b] >= 0]
        self._box_mocap = np.array([m.body_mocapid[b] for b in boxes])
        # half diagonal of each box's footprint: the box stays clear of walls at any yaw
        geoms = [next(g for g in range(m.ngeom) if m.geom_bodyid[g] == b) for b in boxes]
        self._box_reach = jp.asarray(np.linalg.norm(m.geom_size[geoms, :2], axis=-1), jp.float32)

    def place_movable(self, rng, start, goal):
        cfg = self.config
        mocap_pos, mocap_quat = super().place_movable(rng, start, goal)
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
        quat = jp.stack([jp.cos(0.5 * yaw), jp.zeros(nbox), jp.zeros(nbox), jp.sin(0.5 * yaw)], axis=-1)
        mocap_pos = mocap_pos.at[self._box_mocap, :2].set(chosen)
        mocap_quat = mocap_quat.at[self._box_mocap].set(quat)
        return mocap_pos, mocap_quat
