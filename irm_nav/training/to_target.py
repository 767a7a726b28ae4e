"""Time to result: train to a target held-out success, per seed, and test the result.

For each seed, the training loop trains with evaluations every `eval.every_calls` on a
validation set (`VALIDATION_SEED`'s start/goal pairs, `eval.episodes` of them) and
stops at the first evaluation whose success reaches the target. Stopping on the test pairs
themselves would pick the luckiest evaluation; on a separate validation set it does not, so
the policy it stops at is then tested on the usual test set (eval_seed's pairs,
`test_episodes` of them, as `python -m experiments.evaluate` does). Per seed: wall-clock to the
target with and without the startup (env, compiling or loading the programs), env steps
and gradient updates used, and the test's SR / CR / timeouts. The headline is the median
over the seeds. A seed that never reaches the target within its budget counts as not
reached (its time is the whole run's, reported as such).
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path

import jax

from irm_nav import records
from irm_nav.typed_config import replace_checked
from irm_nav.training.config import TrainConfig, config_to_json
from irm_nav.training.loop import run
from irm_nav.training.trainer import make_evaluate, make_test_set, summarize_test

VALIDATION_SEED = 3_000_017  # a third seed: neither training's nor the test pairs'


def measure_seed(config: TrainConfig, out: Path, test_episodes: int, progress: bool = True) -> dict:
    """Trains one seed to `config.eval.target_success` on the validation pairs, tests the
    policy it stopped at on the test pairs; one row."""
    test_seed = config.eval.seed
    result, trainer, state = run(replace_checked(config, **{"eval.seed": VALIDATION_SEED}), out=out, progress=progress)
    trainer = trainer._replace(config=replace_checked(config, eval={"seed": test_seed, "episodes": test_episodes}))
    test_set = make_test_set(trainer)
    test = summarize_test(jax.device_get(make_evaluate(trainer, test_set)(state)), test_set)
    reached = result["time_to_target_s"] is not None
    startup = result["compile"]["startup_s"]
    return {
        "seed": config.seed,
        "reached": reached,
        "time_to_target_s": result["time_to_target_s"] if reached else None,
        "time_to_target_without_startup_s": result["time_to_target_s"] - startup if reached else None,
        "wall_s": result["wall_s"],
        "startup_s": startup,
        "programs_from_cache": result["compile"]["from_cache"],
        "env_steps": result["env_steps"],
        "updates": result["updates"],
        "validation_success": result["eval"]["success_rate"],
        "test": {k: test[k] for k in ("episodes", "success_rate", "collision_rate", "timeouts", "successes", "collisions")},
        "test_detour": {k: test["detour"][k] for k in ("episodes", "success_rate", "timeouts")},
    }


def measure(config: TrainConfig, seeds: int, out: Path, test_episodes: int = 1000, progress: bool = True) -> dict:
    """Every seed's row and the medians; written to out/time_to_result.json as it goes."""
    out = Path(out)
    result = {"config": config_to_json(config), "target": config.eval.target_success, "validation_seed": VALIDATION_SEED,
              "test_seed": config.eval.seed, "test_episodes": test_episodes, "device": records.device(), "versions": records.versions(),
              "seeds": []}
    t0 = time.perf_counter()
    for seed in range(config.seed, config.seed + seeds):
        result["seeds"].append(measure_seed(replace_checked(config, seed=seed), out / "runs", test_episodes, progress))
        result["median"] = medians(result["seeds"])
        result["total_s"] = time.perf_counter() - t0
        records.write_json(out / "time_to_result.json", result)
    return result


def medians(rows: list[dict]) -> dict:
    """Medians over the seeds; a time counts as infinite for a seed that did not reach the target."""
    def median(values):
        return statistics.median(values) if values else None

    times = [r["time_to_target_s"] if r["reached"] else float("inf") for r in rows]
    return {
        "reached": sum(r["reached"] for r in rows),
        "seeds": len(rows),
        "time_to_target_s": median(times),
        "time_to_target_without_startup_s": median([r["time_to_target_without_startup_s"] if r["reached"] else float("inf") for r in rows]),
        "env_steps": median([r["env_steps"] for r in rows]),
        "updates": median([r["updates"] for r in rows if r["updates"] is not None]),
        "test_success_rate": median([r["test"]["success_rate"] for r in rows]),
        "test_collision_rate": median([r["test"]["collision_rate"] for r in rows]),
        "test_timeouts": median([r["test"]["timeouts"] for r in rows]),
    }


def table(result: dict) -> str:
    lines = [f"target held-out success {result['target']:.2f} (validation pairs of seed {result['validation_seed']}); "
             f"test: {result['test_episodes']} pairs of seed {result['test_seed']}; {result['device']}",
             "| seed | reached | time to target (s) | without startup (s) | startup (s) | env steps | updates | test SR | CR | timeouts |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    fmt = lambda x, f: "-" if x is None else format(x, f)
    for r in result["seeds"]:
        t = r["test"]
        lines.append(f"| {r['seed']} | {'yes' if r['reached'] else 'no'} | {fmt(r['time_to_target_s'], '.0f')} | "
                     f"{fmt(r['time_to_target_without_startup_s'], '.0f')} | {r['startup_s']:.0f} | {r['env_steps']:,} | "
                     f"{fmt(r['updates'], ',')} | {100 * t['success_rate']:.1f} % | {100 * t['collision_rate']:.1f} % | {t['timeouts']} |")
    m = result["median"]
    lines.append(f"| median | {m['reached']} of {m['seeds']} | {fmt(m['time_to_target_s'], '.0f')} | {fmt(m['time_to_target_without_startup_s'], '.0f')} | | "
                 f"{fmt(m['env_steps'], ',.0f')} | {fmt(m['updates'], ',.0f')} | {100 * m['test_success_rate']:.1f} % | "
                 f"{100 * m['test_collision_rate']:.1f} % | {m['test_timeouts']:.0f} |")
    return "\n".join(lines)

