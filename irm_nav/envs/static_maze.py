"""`static_maze` (the default): fixed walls forming rooms, corridors, a U-trap and dead ends."""

from irm_nav.envs.nav_env import NavConfig, NavEnv


def default_config() -> NavConfig:
    return NavConfig(mjcf="static_maze")


class StaticMaze(NavEnv):
    """Nothing moves: all obstacles are the scene's static walls."""
