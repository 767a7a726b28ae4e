"""Time to a target held-out success, per seed, with the test of the result (irm_nav/time_to_result.py).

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

from irm_nav import compile_cache, records, time_to_result, train
from irm_nav.config import ConfigError, coerce, parse_key_values

OPTIONS = ("PRESET", "TARGET", "SEEDS", "ENV", "TEST_EPISODES", "OUT", "CACHE", "STEPS", "ALGO", "NUM_ENVS", "SEED")


def main(argv: list[str]) -> dict:
    if "--help" in argv:
        print(__doc__)
        return {}
    try:
        args = parse_key_values(argv)
        preset = args.pop("PRESET", train.default_preset())
        target = coerce("TARGET", args.pop("TARGET", "0.95"), float)
        seeds = coerce("SEEDS", args.pop("SEEDS", "3"), int)
        test_episodes = coerce("TEST_EPISODES", args.pop("TEST_EPISODES", "1000"), int)
        out = Path(args.pop("OUT", f"results/time_to_result/{preset}"))
        compile_cache.enable(args.pop("CACHE", None))
        unknown = [k for k in args if k.isupper() and k not in OPTIONS]
        if unknown:
            raise ConfigError(f"unknown option {unknown[0]}; valid options: {', '.join(OPTIONS)}, or training / env.<field> fields")
        if not 0 < target <= 1 or seeds < 1 or test_episodes < 1:
            raise ConfigError(f"TARGET must be in (0, 1], SEEDS and TEST_EPISODES >= 1; got {target}, {seeds}, {test_episodes}")
        config = train.make_config(preset, **{"eval_every_calls": 1, **train.config_overrides(args)}, target_success=target)
    except ConfigError as error:
        print(f"error: {error}", file=sys.stderr)
        raise SystemExit(2) from None
    print(f"time to {target:.0%} held-out success: {config.algo} on {config.env}, preset {preset}, {seeds} seeds, device {records.device()}", flush=True)
    result = time_to_result.measure(config, seeds, out, test_episodes)
    text = time_to_result.table(result)
    records.write_text(out / "time_to_result.md", text + "\n")
    print(text)
    return result


if __name__ == "__main__":
    main(sys.argv[1:])
