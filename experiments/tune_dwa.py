"""`python -m experiments.tune_dwa`: tunes the DWA's weights once, on the validation pairs
(never the test pairs), and prints the grid.

    python -m experiments.tune_dwa [ENV=static_maze] [SEED=<the validation seed>] [EPISODES=200]

Every weighting of irm_nav.evaluation.baselines.dwa.TUNING_GRID drives EPISODES start/goal
pairs drawn from SEED, by default the validation pairs' (eval.validation_seed, 3,000,017;
the test pairs' seed is refused); rows best first. DWAConfig's defaults are this command's
best row at its own defaults (docs/EVALUATION.md).
"""

from __future__ import annotations

import sys

from irm_nav import cli
from irm_nav.evaluation.baselines import dwa
from irm_nav.typed_config import ConfigError, coerce
from irm_nav.training.config import EvalConfig, make_config
from irm_nav.training.trainer import make_env

COMMAND = cli.Command(
    usage="python -m experiments.tune_dwa [ENV=static_maze] [SEED=<validation seed>] [EPISODES=200]",
    doc=__doc__,
    options={"ENV": cli.Option("the scene (default static_maze)"), "SEED": cli.Option("the seed of the pairs (default: the validation pairs')"),
             "EPISODES": cli.Option("pairs per weighting (default 200)")},
)


def main(argv: list[str]) -> list:
    def tune(parsed: cli.Parsed) -> list:
        o = parsed.options
        name = o.get("ENV", "static_maze")
        seed, episodes = coerce("SEED", o.get("SEED", str(EvalConfig().validation_seed)), int), coerce("EPISODES", o.get("EPISODES", "200"), int)
        if seed == EvalConfig().seed:
            raise ConfigError(f"SEED={seed} draws the test pairs; tune on the validation pairs (the default) or another seed")
        env = make_env(make_config("gpu", env_name=name))
        rows = dwa.tune(env, seed, episodes)
        print(f"DWA weights on {episodes} pairs of {name} (seed {seed}{', the validation pairs' if seed == EvalConfig().validation_seed else ''}), best first:")
        for weights, success in rows:
            print("  " + "  ".join(f"{k}={v:g}" for k, v in weights.items()) + f"   SR {100 * success:.1f} %")
        return rows

    return cli.run(COMMAND, argv, tune) or []


if __name__ == "__main__":
    main(sys.argv[1:])
