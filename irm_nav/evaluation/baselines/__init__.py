"""Reference policies that need no training, for Table 1's reference rows.

    planner  the shortest path on the map, tracked (sees the map: an upper reference)
    dwa      the dynamic window approach on the lidar sectors and the goal (what the learned policies see)
    random   uniform actions (the floor)

`make(name, env, test_set)` -> (policy, context) for `irm_nav.evaluation.protocol.run_episodes`;
`player(...)` compiles a baseline's test once: seed -> episodes. `DETERMINISTIC` names those
whose test needs one run (the random policy gets one per seed).
"""

from __future__ import annotations

import jax

from irm_nav.evaluation.baselines.dwa import make_dwa
from irm_nav.evaluation.baselines.planner import make_planner
from irm_nav.evaluation.baselines.random_actions import make_random
from irm_nav.typed_config import ConfigError
from irm_nav.evaluation.protocol import run_episodes

NAMES = ("planner", "dwa", "random")
DETERMINISTIC = ("planner", "dwa")


def make(name: str, env, test_set):
    """(policy, context) of baseline `name` on the test set's episodes in `env`."""
    if name == "planner":
        return make_planner(env, test_set)
    if name == "dwa":
        return make_dwa(env), None
    if name == "random":
        return make_random(env), None
    raise ConfigError(f"unknown policy {name!r}; choose one of: {', '.join(NAMES)}")


def player(name: str, env, test_set, trace: int = 0):
    """seed -> the test set's episodes (host arrays) played by baseline `name`, compiled once;
    the seed draws the random policy's actions and changes nothing for the others."""
    policy, context = make(name, env, test_set)
    run = jax.jit(lambda c, key: run_episodes(env, policy, test_set.keys, trace, c, key))
    return lambda seed: jax.device_get(run(context, jax.random.PRNGKey(seed)))
