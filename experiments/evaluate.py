"""`python -m experiments.evaluate`: a trained run, or a reference policy, on the paper's test protocol.

    python -m experiments.evaluate RUN=runs/static_maze-irm_td3-s0 [ALGO=irm_td3] [ENV=static_maze]
        [SCENE=<the run's env>] [SET=test|validation] [EPISODES=1000] [EVAL_SEED=<the run's>] [PAIRS=all|detour]
        [DETOUR_RATIO=1.3] [STEP=<latest>] [OUT=<RUN>/eval.json] [EPISODES_OUT=<file>.csv] [env.field=value ...]
    python -m experiments.evaluate POLICY=planner|dwa|random ENV=static_maze [SCENE=...] [EPISODES=1000]
        [EVAL_SEED=2000003] [PAIRS=all|detour] [DETOUR_RATIO=1.3] [SEED=0] [OUT=results/reference/<scene>-<policy>.json]

POLICY tests a reference policy that needs no training (irm_nav.evaluation.baselines: the map-based
planner, the lidar-only DWA, uniform random actions) on ENV's test pairs with the same
protocol and figures; SEED draws the random policy's actions.

RUN is a folder written by `python -m irm_nav.train` (`make train`): config.json and
checkpoints/. The protocol is the paper's: EPISODES test episodes (1000), all vmapped, on
start/goal pairs drawn from EVAL_SEED, by default the run's `eval_seed`, which training
never draws from (SET=validation plays the validation pairs instead, for a choice); each
runs until goal, collision or the env's `max_steps` (300), with the deterministic policy (no
exploration noise). ALGO and ENV, when given, must match the run, a guard against
evaluating the wrong one. SCENE tests the policy in another scene than it trained in: a
registered name, or name:layouts for a pool of layouts (`procedural_maze:test`, the held-out
mazes); it keeps the run's env fields that the scene has (the observation's). env.* fields
change the env the policy plays in (`env.dynamics=wheeled`, `env.lidar_noise_std=0.05`): the
policy is loaded apart from the training state (irm_nav.training.runs.load_policy).
EPISODES_OUT writes one row per episode (its pair's start, yaw, goal and layout, the outcome,
steps and path length), so that another simulator can be compared pair by pair.
eval.json holds every figure of `irm_nav.evaluation.protocol.METRICS` with its 95 % interval, the
counts, the shortest-path grid used for SPL, the config, the checkpoint step, package
versions and timings.
"""

from __future__ import annotations

import dataclasses
import sys
import time
import typing
from pathlib import Path

import jax
import numpy as np

from irm_nav import cli, envs, records
from irm_nav.evaluation import baselines
from irm_nav.training import compile_cache
from irm_nav.evaluation import protocol
from irm_nav.typed_config import ConfigError, coerce
from irm_nav.evaluation.protocol import format_table
from irm_nav.training.runs import load_policy
from irm_nav.training.config import TrainConfig, config_to_json, make_config
from irm_nav.training.trainer import make_env, summarize_test

COMMAND = cli.Command(
    usage="python -m experiments.evaluate RUN=<run folder> | POLICY=planner|dwa|random [ENV=...] [EPISODES=1000] [...]",
    doc=__doc__,
    options={
        "RUN": cli.Option("a run folder of python -m irm_nav.train"),
        "POLICY": cli.Option("a reference policy instead of a run: planner, dwa, random"),
        "ALGO": cli.Option("with RUN: the algorithm the run must have"),
        "ENV": cli.Option("with RUN: the env the run must have been trained on; with POLICY: the scene (default static_maze)"),
        "SCENE": cli.Option("test in this scene spec instead (name or name:layouts, e.g. procedural_maze:test)"),
        "SET": cli.Option("test (default) or validation: the pairs played"),
        "EPISODES": cli.Option("test episodes (default: the run's, or 1000)", "eval.episodes"),
        "EVAL_SEED": cli.Option("the seed of the test pairs (default: the run's, 2000003)", "eval.seed"),
        "PAIRS": cli.Option("all, or detour: test on detour pairs only", "eval.pairs"),
        "DETOUR_RATIO": cli.Option("a pair needs a detour if its shortest path >= this x the straight line (default 1.3)", "eval.detour_ratio"),
        "STEP": cli.Option("with RUN: the checkpoint (default: the latest)"),
        "SEED": cli.Option("with POLICY=random: the seed of its actions"),
        "OUT": cli.Option("the JSON written (default RUN/eval.json, or results/reference/<scene>-<policy>.json)"),
        "EPISODES_OUT": cli.Option("a CSV of every episode: start, yaw, goal, layout, outcome, steps, path length"),
        "CACHE": cli.Option("the persistent compilation cache: a folder, or off"),
    },
    fields=TrainConfig(),
    fields_note="env.* and eval.* fields, set by name (the env the policy plays in, the pairs):",
)


def evaluate(policy, config, env, which: str = "test") -> tuple[dict, dict, protocol.TestSet]:
    """(episodes, summary with SPL and the detour pairs' rates, the pairs) of the test protocol:
    `policy` (obs -> action) in `env` on the pairs of `config` (`which`: test or validation)."""
    e = config.eval
    seed, count = (e.seed, e.episodes) if which == "test" else (e.validation_seed, e.validation_episodes)
    test_set = protocol.make_test_set(env, seed, count, e.pairs, e.detour_ratio)
    episodes = jax.device_get(jax.jit(lambda keys: protocol.run_episodes(env, policy, keys))(test_set.keys))
    return episodes, summarize_test(episodes, test_set), test_set


OUTCOMES = {1: "goal", 2: "collision", 3: "timeout"}


def write_episodes(path: Path, episodes: dict, test_set: protocol.TestSet) -> Path:
    """One CSV row per episode: its pair (start x, y, yaw, goal x, y, layout), outcome, steps, path length."""
    rows = ["episode,start_x,start_y,start_yaw,goal_x,goal_y,layout,outcome,steps,path_length_m,shortest_path_m,detour"]
    for i in range(len(test_set.keys)):
        rows.append(",".join(map(str, (i, *np.round(test_set.start[i], 5), round(float(test_set.yaw[i]), 6), *np.round(test_set.goal[i], 5),
                                       int(test_set.layout[i]), OUTCOMES.get(int(episodes["outcome"][i]), "running"), int(episodes["steps"][i]),
                                       round(float(episodes["path_length"][i]), 4), round(float(test_set.shortest[i]), 4), bool(test_set.detour[i])))))
    return records.write_text(path, "\n".join(rows) + "\n")


def run(run_dir: str | Path, out: str | Path | None = None, step: int | None = None, algo: str | None = None, env: str | None = None,
        scene: str | None = None, which: str = "test", episodes_out: str | Path | None = None, **overrides) -> dict:
    """Evaluates (on `scene`, default the run's env), prints the table, writes eval.json
    (default: in the run folder); returns its content."""
    t0 = time.perf_counter()
    policy = load_policy(run_dir, step, algo, env, **overrides)
    step, config = policy.step, policy.config
    play_env = envs.make_from_spec(scene, config.env, config.env_name) if scene is not None else policy.env
    t1 = time.perf_counter()
    episodes, summary, test_set = evaluate(policy.act, config, play_env, which)
    t2 = time.perf_counter()
    result = {
        "run": str(run_dir),
        "algo": config.algo,
        "env": config.env_name,
        "scene": scene or config.env_name,
        "checkpoint_step": step,
        "env_steps": policy.env_steps,
        "protocol": {
            "set": which,
            "episodes": len(test_set.keys),
            "eval_seed": config.eval.seed if which == "test" else config.eval.validation_seed,
            "max_steps": play_env.config.max_steps,
            "policy": "deterministic",
            "pairs": config.eval.pairs,
            "detour_ratio": config.eval.detour_ratio,
        },
        "metrics": summary,
        "shortest_path": {"grid_resolution_m": test_set.grid_resolution, "clearance_m": test_set.grid_clearance,
                          "pairs_without_path": summary["episodes"] - summary["spl_episodes"], "detour_pairs": int(test_set.detour.sum())},
        "config": config_to_json(config),
        "versions": records.versions(),
        "device": records.device(),
        "wall_s": {"load": t1 - t0, "episodes_and_metrics": t2 - t1},
    }
    path = records.write_json(Path(out) if out else Path(run_dir) / "eval.json", result)
    if episodes_out:
        print(f"wrote {write_episodes(Path(episodes_out), episodes, test_set)}")
    p = result["protocol"]
    print(f"{config.algo} on {config.env_name}{f', tested on {scene}' if scene else ''}: checkpoint {step} ({result['env_steps']:,} env steps); "
          f"{p['episodes']} {which} episodes from seed {p['eval_seed']}, at most {p['max_steps']} steps, deterministic policy")
    print(format_table(summary))
    print(f"wrote {path}")
    return result


def run_policy(policy: str, env: str = "static_maze", out: str | Path | None = None, scene: str | None = None, seed: int = 0, **overrides) -> dict:
    """Tests reference policy `policy` on `scene` (default `env`) with the protocol of a run
    of `env` (its eval fields from `overrides`), prints the table, writes the JSON."""
    t0 = time.perf_counter()
    config = make_config("gpu", env_name=env, **overrides)  # the protocol's defaults: 1,000 pairs of eval_seed
    play_env = envs.make_from_spec(scene, config.env, config.env_name) if scene else make_env(config)
    e = config.eval
    test_set = protocol.make_test_set(play_env, e.seed, e.episodes, e.pairs, e.detour_ratio)
    episodes = baselines.player(policy, play_env, test_set)(seed)
    summary = protocol.summarize(episodes, test_set.shortest, test_set.detour)
    result = {
        "policy": policy,
        "env": env,
        "scene": scene or env,
        "seed": seed,
        "protocol": {"episodes": e.episodes, "eval_seed": e.seed, "max_steps": play_env.config.max_steps, "pairs": e.pairs, "detour_ratio": e.detour_ratio},
        "metrics": summary,
        "shortest_path": {"grid_resolution_m": test_set.grid_resolution, "clearance_m": test_set.grid_clearance,
                          "pairs_without_path": summary["episodes"] - summary["spl_episodes"], "detour_pairs": int(test_set.detour.sum())},
        "env_config": dataclasses.asdict(play_env.config),
        "versions": records.versions(),
        "device": records.device(),
        "wall_s": time.perf_counter() - t0,
    }
    path = records.write_json(Path(out) if out else Path("results") / "reference" / f"{(scene or env).replace(':', '_')}-{policy}.json", result)
    print(f"{policy} on {scene or env}: {e.episodes} episodes from eval_seed {e.seed}, at most {play_env.config.max_steps} steps")
    print(format_table(summary))
    print(f"wrote {path}")
    return result


def main(argv: list[str]) -> dict:
    def evaluate_main(parsed: cli.Parsed) -> dict:
        o = parsed.options
        compile_cache.enable(o.get("CACHE"))
        if ("RUN" in o) == ("POLICY" in o):
            raise ConfigError("give RUN=<run folder> (a trained policy) or POLICY=<reference policy>, one of them")
        if "POLICY" in o:
            if o["POLICY"] not in baselines.NAMES:
                raise ConfigError(f"unknown policy {o['POLICY']!r}; choose one of: {', '.join(baselines.NAMES)}")
            wrong = sorted(set(o) & {"ALGO", "STEP"})
            if wrong:
                raise ConfigError(f"{wrong[0]} applies to RUN=, not to POLICY=")
            return run_policy(o["POLICY"], o.get("ENV", "static_maze"), o.get("OUT"), o.get("SCENE"), coerce("SEED", o.get("SEED", "0"), int), **parsed.fields)
        if "SEED" in o:
            raise ConfigError("SEED applies to POLICY=random, not to RUN=")
        step = coerce("STEP", o["STEP"], int) if "STEP" in o else None
        which = coerce("SET", o.get("SET", "test"), typing.Literal["test", "validation"])
        return run(o["RUN"], o.get("OUT"), step, o.get("ALGO"), o.get("ENV"), o.get("SCENE"), which, o.get("EPISODES_OUT"), **parsed.fields)

    return cli.run(COMMAND, argv, evaluate_main) or {}


if __name__ == "__main__":
    main(sys.argv[1:])
