"""`python -m experiments.time_to_result`: time to a target held-out success, per seed, with
the test of the result (irm_nav/training/to_target.py).

    python -m experiments.time_to_result [PRESET=cpu|gpu] [TARGET=0.95] [SEEDS=3] [ENV=static_maze]
        [TEST_EPISODES=1000] [OUT=results/time_to_result/<preset>] [CACHE=<folder>|off] [field=value ...]

Each seed trains with the preset (and the training fields given) until its held-out
success on the validation pairs reaches TARGET, or its budget (STEPS=, total_env_steps)
ends; the policy it stopped at is tested on TEST_EPISODES test pairs. Prints one row per
seed and the medians; writes OUT/time_to_result.json and OUT/time_to_result.md. The
persistent compilation cache is on unless CACHE=off: the first seed pays the compiling,
later seeds load the programs (both times are reported).
"""

from __future__ import annotations

import sys
from pathlib import Path

from irm_nav import cli, records
from irm_nav.training import compile_cache
from irm_nav.training import to_target
from irm_nav.typed_config import ConfigError, coerce
from irm_nav.training.config import TrainConfig, default_preset, make_config

COMMAND = cli.Command(
    usage="python -m experiments.time_to_result [PRESET=cpu|gpu] [TARGET=0.95] [SEEDS=3] [ENV=static_maze] [field=value ...]",
    doc=__doc__,
    options={
        "PRESET": cli.Option("the training preset (default: gpu on a GPU, cpu otherwise)"),
        "TARGET": cli.Option("the held-out success to reach (default 0.95)"),
        "SEEDS": cli.Option("seeds, from SEED on (default 3)"),
        "TEST_EPISODES": cli.Option("test pairs of the policy each seed stops at (default 1000)"),
        "OUT": cli.Option("default results/time_to_result/<preset>"),
        "CACHE": cli.Option("the persistent compilation cache: a folder, or off"),
        "ENV": cli.Option("the scene", "env_name"), "ALGO": cli.Option("the algorithm", "algo"), "SEED": cli.Option("the first seed", "seed"),
        "STEPS": cli.Option("the budget per seed (env steps)", "total_env_steps"), "NUM_ENVS": cli.Option("environments", "num_envs"),
    },
    fields=TrainConfig(),
)


def main(argv: list[str]) -> dict:
    def measure(parsed: cli.Parsed) -> dict:
        o = parsed.options
        preset = o.get("PRESET", default_preset())
        target = coerce("TARGET", o.get("TARGET", "0.95"), float)
        seeds = coerce("SEEDS", o.get("SEEDS", "3"), int)
        test_episodes = coerce("TEST_EPISODES", o.get("TEST_EPISODES", "1000"), int)
        if not 0 < target <= 1 or seeds < 1 or test_episodes < 1:
            raise ConfigError(f"TARGET must be in (0, 1], SEEDS and TEST_EPISODES >= 1; got {target}, {seeds}, {test_episodes}")
        out = Path(o.get("OUT", f"results/time_to_result/{preset}"))
        config = make_config(preset, **{"eval.every_calls": 1, "eval.episodes": test_episodes, **parsed.fields, "eval.target_success": target})
        compile_cache.enable(o.get("CACHE"))
        print(f"time to {target:.0%} validation success: {config.algo} on {config.env_name}, preset {preset}, {seeds} seeds, "
              f"device {records.device()}", flush=True)
        result = to_target.measure(config, seeds, out)
        text = to_target.table(result)
        records.write_text(out / "time_to_result.md", text + "\n")
        print(text)
        return result

    return cli.run(COMMAND, argv, measure) or {}


if __name__ == "__main__":
    main(sys.argv[1:])
