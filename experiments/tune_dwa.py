"""Tunes the DWA's weights once, on training pairs (never the test pairs), and prints the grid.

    python -m experiments.tune_dwa [ENV=static_maze] [SEED=1] [EPISODES=200]

Every weighting of irm_nav.baselines.dwa.TUNING_GRID drives EPISODES start/goal pairs drawn
from SEED (training draws; the test pairs come from eval_seed 2,000,003); rows best first.
The defaults of DWAConfig are the best row of this command on static_maze (docs/BASELINES.md).
"""

from __future__ import annotations

import sys

from irm_nav import envs, train
from irm_nav.baselines import dwa
from irm_nav.config import ConfigError, coerce, parse_key_values


def main(argv: list[str]) -> list:
    if "--help" in argv:
        print(__doc__)
        return []
    try:
        args = parse_key_values(argv)
        unknown = sorted(set(args) - {"ENV", "SEED", "EPISODES"})
        if unknown:
            raise ConfigError(f"unknown option {unknown[0]}; valid options: ENV, SEED, EPISODES")
        name = args.get("ENV", "static_maze")
        seed, episodes = coerce("SEED", args.get("SEED", "1"), int), coerce("EPISODES", args.get("EPISODES", "200"), int)
        if seed == train.TrainConfig().eval_seed:
            raise ConfigError(f"SEED={seed} draws the test pairs; tune on another seed")
        env = train.make_env(train.make_config("gpu", env=name))
    except ConfigError as error:
        print(f"error: {error}", file=sys.stderr)
        raise SystemExit(2) from None
    rows = dwa.tune(env, seed, episodes)
    print(f"DWA weights on {episodes} training pairs of {name} (seed {seed}), best first:")
    for weights, success in rows:
        print("  " + "  ".join(f"{k}={v:g}" for k, v in weights.items()) + f"   SR {100 * success:.1f} %")
    return rows


if __name__ == "__main__":
    main(sys.argv[1:])
