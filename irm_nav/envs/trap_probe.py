"""`trap_probe`: start inside a U-shaped trap, goal behind its closed side (hard exploration).

The start and goal regions put every pair on opposite sides of the trap's base: driving at
the goal runs into it, and the way round (out of the trap's mouth, round an arm) is
8-11 m against a 1.4-4.8 m straight line. With the sparse reward nothing but the goal
rewards leaving the trap: the probe where an exploration bonus should matter.
"""

from irm_nav.envs.nav_env import NavConfig, NavEnv

START_REGION = (-0.5, -1.3, 0.9, 1.3)  # xmin, ymin, xmax, ymax: inside the trap
GOAL_REGION = (2.3, -1.3, 3.5, 1.3)  # behind its base


def default_config() -> NavConfig:
    return NavConfig(mjcf="trap_probe", start_region=START_REGION, goal_region=GOAL_REGION, goal_dist_max=10.0)


class TrapProbe(NavEnv):
    """Static walls only; the regions do the rest."""
