"""The observation contract of a trained policy: the lidar it reads, the observation's layout,
units and scale, and the command's limits. Built from the env it was trained in (`from_env`,
at export) and read back from the exported card (`from_json`, on a robot), so that the robot
side never needs the scene.

Its fields carry NavConfig's names, so `irm_nav.envs.observation.build`, `scale` and
`normalize` take a Contract wherever they take the env config.
"""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np

from irm_nav.envs import sensors


@dataclasses.dataclass(frozen=True)
class Contract:
    n_bins: int  # lidar sectors, sector 0 on the robot's right
    lidar_fov_deg: float  # field of view, centred on the heading
    lidar_beams: int  # beams the training lidar cast over the fov (centred in equal slices)
    lidar_max_range: float  # m: a lost return reads this; readings are clipped to [0, this]
    lidar_min_range: float  # m: training's lidar lost returns nearer than this (they read lidar_max_range)
    lidar_obs_range: float | None  # m: the normalised sectors' divisor where it is not lidar_max_range
    lidar_noise_std: float  # m, Gaussian noise on hits in training
    lidar_dropout: float  # probability a beam read max range in training
    lidar_mount: tuple[float, float, float]  # the training lidar's position in the base frame (m), yaw 0
    v_max: float  # m/s: v = (a0 + 1) / 2 * v_max
    w_max: float  # rad/s: w = a1 * w_max
    control_dt: float  # s between commands
    goal_radius: float  # m: the goal counts as reached inside this distance
    arena_diagonal: float  # m: the goal distance's divisor in the normalised observation
    normalize_obs: bool  # the network reads the observation divided by `scale`

    @property
    def observation_size(self) -> int:
        return self.n_bins + 4

    @property
    def fov(self) -> float:
        return math.radians(self.lidar_fov_deg)

    def lidar_scale(self) -> float:
        """The divisor of the sectors in the normalised observation (NavConfig.lidar_scale's rule)."""
        return self.lidar_max_range if self.lidar_obs_range is None else self.lidar_obs_range

    def raw(self) -> "Contract":
        """The same contract with normalize_obs off: `observation.build` then returns metres and radians."""
        return dataclasses.replace(self, normalize_obs=False)

    def to_json(self) -> dict:
        return dataclasses.asdict(self)


def from_json(fields: dict) -> Contract:
    names = [f.name for f in dataclasses.fields(Contract)]
    missing = [n for n in names if n not in fields]
    if missing:
        raise ValueError(f"the card's contract lacks {', '.join(missing)}; was it written by python -m experiments.export?")
    values = {n: fields[n] for n in names}
    values["lidar_mount"] = tuple(float(x) for x in values["lidar_mount"])
    return Contract(**values)


def from_env(env) -> Contract:
    """The contract of a NavEnv: its config, its arena's diagonal and its lidar's mounting."""
    c = env.config
    return Contract(
        n_bins=c.n_bins, lidar_fov_deg=float(c.lidar_fov_deg), lidar_beams=c.lidar_beams, lidar_max_range=float(c.lidar_max_range),
        lidar_min_range=float(c.lidar_min_range), lidar_obs_range=None if c.lidar_obs_range is None else float(c.lidar_obs_range),
        lidar_noise_std=float(c.lidar_noise_std), lidar_dropout=float(c.lidar_dropout), lidar_mount=lidar_mount(env),
        v_max=float(c.v_max), w_max=float(c.w_max), control_dt=float(c.control_dt), goal_radius=float(c.goal_radius),
        arena_diagonal=float(env.arena_diagonal), normalize_obs=bool(c.normalize_obs),
    )


def lidar_mount(env) -> tuple[float, float, float]:
    """The lidar site's position in the base frame, at the model's zero pose."""
    m = env.mj_model
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    base = m.body("base").id
    offset = d.xmat[base].reshape(3, 3).T @ (d.site_xpos[m.site("lidar").id] - d.xpos[base])
    return tuple(round(float(x), 6) for x in offset)


def layout(contract: Contract) -> list[dict]:
    """Each entry of the raw observation: its name, unit, range and (sectors) the angles it spans."""
    edges = np.degrees(contract.fov) * (np.arange(contract.n_bins + 1) / contract.n_bins - 0.5)
    beams = np.degrees(sensors.beam_angles(contract.lidar_beams, contract.fov))
    out = [{"index": j, "name": f"sector_{j}", "unit": "m", "range": [0.0, contract.lidar_max_range],
            "from_deg": round(float(edges[j]), 6), "to_deg": round(float(edges[j + 1]), 6),
            "training_beams_deg": [round(float(a), 6) for a in beams[(beams >= edges[j]) & (beams < edges[j + 1])]],
            "meaning": "the minimum range over the rays in [from_deg, to_deg) (0 = straight ahead, positive to the left)"}
           for j in range(contract.n_bins)]
    n = contract.n_bins
    out += [
        {"index": n, "name": "goal_distance", "unit": "m", "range": [0.0, None], "meaning": "distance from the base to the goal"},
        {"index": n + 1, "name": "heading_error", "unit": "rad", "range": [-math.pi, math.pi],
         "meaning": "the goal's bearing minus the base's yaw, wrapped into [-pi, pi]; positive: the goal is to the left"},
        {"index": n + 2, "name": "previous_v", "unit": "m/s", "range": [0.0, contract.v_max], "meaning": "the linear velocity commanded at the previous step"},
        {"index": n + 3, "name": "previous_w", "unit": "rad/s", "range": [-contract.w_max, contract.w_max],
         "meaning": "the angular velocity commanded at the previous step"},
    ]
    return out
