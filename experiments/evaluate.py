"""Evaluates a trained run with the paper's test protocol and writes eval.json.

    python -m experiments.evaluate RUN=runs/static_maze-irm_td3-s0 [ALGO=irm_td3] [ENV=static_maze]
        [SCENE=<the run's env>] [EPISODES=1000] [EVAL_SEED=<the run's>] [STEP=<latest>] [OUT=<RUN>/eval.json]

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

import sys
import time
from pathlib import Path

import jax

from irm_nav import envs, records, train
from irm_nav.checkpoint import Checkpointer, load_config
from irm_nav.config import ConfigError, coerce, parse_key_values, replace_checked
from irm_nav.evaluation import format_table, shortest_success_paths, summarize
from irm_nav.geodesic import FreeSpaceGrid

OPTIONS = ("RUN", "ALGO", "ENV", "SCENE", "EPISODES", "EVAL_SEED", "STEP", "OUT")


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


def evaluate(trainer: train.Trainer, state) -> tuple[dict, dict, FreeSpaceGrid]:
    """(episodes, summary with SPL, the shortest-path grid) of the test protocol."""
    episodes = jax.device_get(train.make_evaluate(trainer)(state))
    grid = FreeSpaceGrid(trainer.env)
    return episodes, summarize(episodes, shortest_success_paths(trainer.env, episodes, grid)), grid


def run(run_dir: str | Path, out: str | Path | None = None, step: int | None = None, algo: str | None = None, env: str | None = None,
        scene: str | None = None, **overrides) -> dict:
    """Evaluates (on `scene`, default the run's env), prints the table, writes eval.json
    (default: in the run folder); returns its content."""
    t0 = time.perf_counter()
    trainer, state, step = load_run(run_dir, step, algo, env, **overrides)
    if scene is not None:
        trainer = trainer._replace(env=envs.make_from_spec(scene, trainer.config.env_kwargs()))
    t1 = time.perf_counter()
    episodes, summary, grid = evaluate(trainer, state)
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
        },
        "metrics": summary,
        "shortest_path": {"grid_resolution_m": grid.resolution, "clearance_m": grid.clearance, "pairs_without_path": summary["episodes"] - summary["spl_episodes"]},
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


def parse_args(argv: list[str]) -> dict:
    args = parse_key_values(argv)
    unknown = sorted(set(args) - set(OPTIONS))
    if unknown:
        raise ConfigError(f"unknown option {unknown[0]}; valid options: {', '.join(OPTIONS)}")
    if "RUN" not in args:
        raise ConfigError("RUN=<run folder> is required (a folder written by python -m irm_nav.train)")
    options = {"run_dir": args["RUN"], "out": args.get("OUT"), "algo": args.get("ALGO"), "env": args.get("ENV"), "scene": args.get("SCENE")}
    if "STEP" in args:
        options["step"] = coerce("STEP", args["STEP"], int)
    for option, field in (("EPISODES", "eval_episodes"), ("EVAL_SEED", "eval_seed")):
        if option in args:
            options[field] = args[option]
    return options


def main(argv: list[str]) -> dict:
    if "--help" in argv or "-h" in argv:
        print(__doc__)
        return {}
    try:
        return run(**parse_args(argv))
    except (ConfigError, FileNotFoundError) as error:
        print(f"error: {error}", file=sys.stderr)
        raise SystemExit(2) from None


if __name__ == "__main__":
    main(sys.argv[1:])
