"""Evaluates a trained run, or a reference policy, with the paper's test protocol and writes eval.json.

    python -m experiments.evaluate RUN=runs/static_maze-irm_td3-s0 [ALGO=irm_td3] [ENV=static_maze]
        [SCENE=<the run's env>] [EPISODES=1000] [EVAL_SEED=<the run's>] [PAIRS=all|detour]
        [DETOUR_RATIO=1.3] [STEP=<latest>] [OUT=<RUN>/eval.json]
    python -m experiments.evaluate POLICY=planner|dwa|random ENV=static_maze [SCENE=...] [EPISODES=1000]
        [EVAL_SEED=2000003] [PAIRS=all|detour] [DETOUR_RATIO=1.3] [SEED=0] [OUT=results/reference/<scene>-<policy>.json]

POLICY tests a reference policy that needs no training (irm_nav.baselines: the map-based
planner, the lidar-only DWA, uniform random actions) on ENV's test pairs with the same
protocol and figures; SEED draws the random policy's actions.

RUN is a folder written by `python -m irm_nav.train` (`make train`): config.json and
checkpoints/. The protocol is the paper's: EPISODES test episodes (1000), all vmapped, on
start/goal pairs drawn from EVAL_SEED, by default the run's `eval_seed`, which training
never draws from; each runs until goal, collision or the env's `max_steps` (300), with the
deterministic policy (no exploration noise). ALGO and ENV, when given, must match the run,
a guard against evaluating the wrong one. SCENE tests the policy in another scene than it
trained in: a registered name, or name:layouts for a pool of layouts (`procedural_maze:test`,
the held-out mazes); it keeps the run's env fields that the scene has (the observation's).
eval.json holds every figure of `irm_nav.evaluation.METRICS` with its 95 % interval, the
counts, the shortest-path grid used for SPL, the config, the checkpoint step, package
versions and timings.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from pathlib import Path

import jax

from irm_nav import baselines, compile_cache, envs, evaluation, records, train
from irm_nav.checkpoint import Checkpointer, load_config
from irm_nav.config import ConfigError, coerce, parse_key_values, replace_checked
from irm_nav.evaluation import format_table

OPTIONS = ("RUN", "ALGO", "ENV", "SCENE", "EPISODES", "EVAL_SEED", "PAIRS", "DETOUR_RATIO", "STEP", "OUT", "CACHE")
POLICY_OPTIONS = ("POLICY", "ENV", "SCENE", "EPISODES", "EVAL_SEED", "PAIRS", "DETOUR_RATIO", "SEED", "OUT", "CACHE")


def load_run(run_dir: str | Path, step: int | None = None, algo: str | None = None, env: str | None = None, **overrides):
    """(trainer, state, step): the run's config with `overrides` (TrainConfig fields) and
    its checkpoint `step` (default: the latest). One-line errors for a folder that is not a
    run, an algo / env other than the one asked for, and a checkpoint that does not fit."""
    run_dir = Path(run_dir)
    config = train.config_from_json(load_config(run_dir))
    for field, wanted in (("algo", algo), ("env", env)):
        if wanted is not None and getattr(config, field) != wanted:
            raise ConfigError(f"{run_dir} holds a run of {config.algo} on {config.env}, but {field.upper()}={wanted} was asked for")
    config = replace_checked(config, **overrides)
    folder = run_dir / "checkpoints"
    if not folder.is_dir():
        raise FileNotFoundError(f"{folder} not found: the run saved no checkpoint")
    trainer = train.make_train(config)
    checkpointer = Checkpointer(run_dir)
    try:
        saved = sorted(checkpointer.manager.all_steps())
        if not saved:
            raise FileNotFoundError(f"no checkpoint in {folder}")
        step = saved[-1] if step is None else step
        if step not in saved:
            raise ConfigError(f"no checkpoint {step} in {folder}; saved: {', '.join(map(str, saved))}")
        template = jax.eval_shape(trainer.init, jax.random.PRNGKey(config.seed))
        try:
            state = checkpointer.restore(template, step)
        except (ValueError, KeyError, TypeError) as error:  # orbax explains a mismatch in a page of tree dumps
            raise ConfigError(
                f"checkpoint {folder / str(step)} does not fit the {config.algo} run on {config.env} that "
                f"{run_dir / 'config.json'} describes ({type(error).__name__}); was it copied from another run?"
            ) from None
    finally:
        checkpointer.close()
    return trainer, state, step


def evaluate(trainer: train.Trainer, state) -> tuple[dict, dict, evaluation.TestSet]:
    """(episodes, summary with SPL and the detour pairs' rates, the test set) of the test protocol."""
    test_set = train.make_test_set(trainer)
    episodes = jax.device_get(train.make_evaluate(trainer, test_set)(state))
    return episodes, train.summarize_test(episodes, test_set), test_set


def run(run_dir: str | Path, out: str | Path | None = None, step: int | None = None, algo: str | None = None, env: str | None = None,
        scene: str | None = None, **overrides) -> dict:
    """Evaluates (on `scene`, default the run's env), prints the table, writes eval.json
    (default: in the run folder); returns its content."""
    t0 = time.perf_counter()
    trainer, state, step = load_run(run_dir, step, algo, env, **overrides)
    if scene is not None:
        trainer = trainer._replace(env=envs.make_from_spec(scene, trainer.config.env_kwargs()))
    t1 = time.perf_counter()
    episodes, summary, test_set = evaluate(trainer, state)
    t2 = time.perf_counter()
    config = trainer.config
    result = {
        "run": str(run_dir),
        "algo": config.algo,
        "env": config.env,
        "scene": scene or config.env,
        "checkpoint_step": step,
        "env_steps": int(state.env_steps),
        "protocol": {
            "episodes": config.eval_episodes,
            "eval_seed": config.eval_seed,
            "max_steps": trainer.env.config.max_steps,
            "policy": "deterministic",
            "pairs": config.eval_pairs,
            "detour_ratio": config.detour_ratio,
        },
        "metrics": summary,
        "shortest_path": {"grid_resolution_m": test_set.grid_resolution, "clearance_m": test_set.grid_clearance,
                          "pairs_without_path": summary["episodes"] - summary["spl_episodes"], "detour_pairs": int(test_set.detour.sum())},
        "config": train.config_to_json(config),
        "versions": records.versions(),
        "device": records.device(),
        "wall_s": {"load": t1 - t0, "episodes_and_metrics": t2 - t1},
    }
    path = records.write_json(Path(out) if out else Path(run_dir) / "eval.json", result)
    print(f"{config.algo} on {config.env}{f', tested on {scene}' if scene else ''}: checkpoint {step} ({result['env_steps']:,} env steps); {config.eval_episodes} episodes "
          f"from eval_seed {config.eval_seed}, at most {trainer.env.config.max_steps} steps, deterministic policy")
    print(format_table(summary))
    print(f"wrote {path}")
    return result


def run_policy(policy: str, env: str = "static_maze", out: str | Path | None = None, scene: str | None = None, seed: int = 0, **overrides) -> dict:
    """Tests reference policy `policy` on `scene` (default `env`) with the protocol of a run
    of `env` (its eval fields from `overrides`), prints the table, writes the JSON."""
    t0 = time.perf_counter()
    config = replace_checked(train.TrainConfig(), env=env, **overrides)
    play_env = envs.make_from_spec(scene, config.env_kwargs()) if scene else train.make_env(config)
    test_set = evaluation.make_test_set(play_env, config.eval_seed, config.eval_episodes, config.eval_pairs, config.detour_ratio)
    episodes = baselines.player(policy, play_env, test_set)(seed)
    summary = evaluation.summarize(episodes, test_set.shortest, test_set.detour)
    result = {
        "policy": policy,
        "env": env,
        "scene": scene or env,
        "seed": seed,
        "protocol": {"episodes": config.eval_episodes, "eval_seed": config.eval_seed, "max_steps": play_env.config.max_steps,
                     "pairs": config.eval_pairs, "detour_ratio": config.detour_ratio},
        "metrics": summary,
        "shortest_path": {"grid_resolution_m": test_set.grid_resolution, "clearance_m": test_set.grid_clearance,
                          "pairs_without_path": summary["episodes"] - summary["spl_episodes"], "detour_pairs": int(test_set.detour.sum())},
        "env_config": dataclasses.asdict(play_env.config),
        "versions": records.versions(),
        "device": records.device(),
        "wall_s": time.perf_counter() - t0,
    }
    path = records.write_json(Path(out) if out else Path("results") / "reference" / f"{(scene or env).replace(':', '_')}-{policy}.json", result)
    print(f"{policy} on {scene or env}: {config.eval_episodes} episodes from eval_seed {config.eval_seed}, at most {play_env.config.max_steps} steps")
    print(format_table(summary))
    print(f"wrote {path}")
    return result


def parse_policy_args(args: dict) -> dict:
    unknown = sorted(set(args) - set(POLICY_OPTIONS))
    if unknown:
        raise ConfigError(f"unknown option {unknown[0]} with POLICY; valid options: {', '.join(POLICY_OPTIONS)}")
    if args["POLICY"] not in baselines.NAMES:
        raise ConfigError(f"unknown policy {args['POLICY']!r}; choose one of: {', '.join(baselines.NAMES)}")
    options = {"policy": args["POLICY"], "env": args.get("ENV", "static_maze"), "out": args.get("OUT"), "scene": args.get("SCENE"),
               "seed": coerce("SEED", args.get("SEED", "0"), int)}
    for option, field in (("EPISODES", "eval_episodes"), ("EVAL_SEED", "eval_seed"), ("PAIRS", "eval_pairs"), ("DETOUR_RATIO", "detour_ratio")):
        if option in args:
            options[field] = args[option]
    return options


def parse_args(argv: list[str]) -> dict:
    args = parse_key_values(argv)
    if "POLICY" in args:
        if "RUN" in args:
            raise ConfigError("give RUN=<run folder> (a trained policy) or POLICY=<reference policy>, not both")
        return parse_policy_args(args)
    unknown = sorted(set(args) - set(OPTIONS))
    if unknown:
        raise ConfigError(f"unknown option {unknown[0]}; valid options: {', '.join(OPTIONS)}")
    if "RUN" not in args:
        raise ConfigError("RUN=<run folder> is required (a folder written by python -m irm_nav.train)")
    options = {"run_dir": args["RUN"], "out": args.get("OUT"), "algo": args.get("ALGO"), "env": args.get("ENV"), "scene": args.get("SCENE")}
    if "STEP" in args:
        options["step"] = coerce("STEP", args["STEP"], int)
    for option, field in (("EPISODES", "eval_episodes"), ("EVAL_SEED", "eval_seed"), ("PAIRS", "eval_pairs"), ("DETOUR_RATIO", "detour_ratio")):
        if option in args:
            options[field] = args[option]
    return options


def main(argv: list[str]) -> dict:
    if "--help" in argv or "-h" in argv:
        print(__doc__)
        return {}
    try:
        compile_cache.enable(parse_key_values([a for a in argv if "=" in a]).get("CACHE"))
        options = parse_args(argv)
        return run_policy(**options) if "policy" in options else run(**options)
    except (ConfigError, FileNotFoundError) as error:
        print(f"error: {error}", file=sys.stderr)
        raise SystemExit(2) from None


if __name__ == "__main__":
    main(sys.argv[1:])
