"""Time to result: train to a target validation success, per seed, and test the result.

For each seed, the training loop (irm_nav.training.loop) evaluates on the validation pairs
every `eval.every_calls` and stops at the first evaluation whose success reaches
`eval.target_success`; the policy it stops at is then played once on the test pairs. The
stop never reads the test pairs: stopping on the pairs it reports would report the luckiest
reading. Per seed: wall-clock to the target with and without the startup (env, compiling or
loading the programs), env steps and gradient updates used, the validation reading that
stopped it and the test's SR / CR / timeouts. The headline is the median over the seeds. A
seed that never reaches the target within its budget counts as not reached (its time is the
whole run's, reported as such).
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path

from irm_nav import records
from irm_nav.typed_config import replace_checked
from irm_nav.training.config import TrainConfig, config_to_json
from irm_nav.training.loop import run


def measure_seed(config: TrainConfig, out: Path, progress: bool = True) -> dict:
    """Trains one seed to `config.eval.target_success` on the validation pairs and tests the
    policy it stopped at on the test pairs; one row."""
    result = run(config, out=out, progress=progress).summary
    test = result["test"]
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
        "validation_success": result["validation"]["success_rate"],
        "test": {k: test[k] for k in ("episodes", "success_rate", "collision_rate", "timeouts", "successes", "collisions")},
        "test_detour": {k: test["detour"][k] for k in ("episodes", "success_rate", "timeouts")},
    }


def measure(config: TrainConfig, seeds: int, out: Path, progress: bool = True) -> dict:
    """Every seed's row and the medians; written to out/time_to_result.json as it goes."""
    out = Path(out)
    e = config.eval
    result = {"config": config_to_json(config), "target": e.target_success, "validation_seed": e.validation_seed,
              "validation_episodes": e.validation_episodes, "test_seed": e.seed, "test_episodes": e.episodes,
              "device": records.device(), "versions": records.versions(), "seeds": []}
    t0 = time.perf_counter()
    for seed in range(config.seed, config.seed + seeds):
        result["seeds"].append(measure_seed(replace_checked(config, seed=seed), out / "runs", progress))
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
    lines = [f"target validation success {result['target']:.2f} ({result['validation_episodes']} pairs of seed {result['validation_seed']}); "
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

