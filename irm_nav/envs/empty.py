"""`empty`: the arena's outer walls only, for sanity checks."""

from irm_nav.envs.nav_env import NavConfig, NavEnv


def default_config() -> NavConfig:
    return NavConfig(mjcf="empty")


class Empty(NavEnv):
    """Outer walls only."""
