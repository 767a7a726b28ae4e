"""The training loop: the impure part around the pure trainer (progress, logs, checkpoints,
held-out evaluation, the compile cache's counts)."""

from __future__ import annotations

import math
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import NamedTuple

import jax

from irm_nav import records
from irm_nav.training import compile_cache
from irm_nav.evaluation import protocol
from irm_nav.evaluation.geodesic import FreeSpaceGrid
from irm_nav.training import multihost
from irm_nav.training.checkpoint import Checkpointer, load_config, save_config
from irm_nav.training.compile_cache import CompileCounter
from irm_nav.typed_config import ConfigError
from irm_nav.training.config import TrainConfig, config_from_json, config_to_json, run_name
from irm_nav.training.make import make_train
from irm_nav.training.metrics import TrainingDiverged, find_nan, summarize_call
from irm_nav.training.trainer import SETS, Trainer, make_player, make_test_set, summarize_test


def _specs(tree):
    """Shapes, dtypes, placements and weak types of a state's leaves, for lowering a program
    without touching (possibly donated) buffers."""
    return jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=x.sharding, weak_type=x.aval.weak_type), tree)


class Finished(NamedTuple):
    """What `run` returns: the summary (also in summary.json), the trainer and its final state."""

    summary: dict
    trainer: Trainer
    state: object


def run(config: TrainConfig, out: str | Path = "runs", name: str | None = None, resume: bool = False, progress: bool = True) -> Finished:
    """Trains with logging and checkpoints; returns the summary, the trainer and the final state.

    The programs are compiled ahead of the loop (`lower().compile()`): the initial state's
    and the training call's on the critical path, the evaluation's on a worker thread while
    the first calls train. `compile` in the summary holds what that cost and how many
    programs came from the persistent cache (irm_nav.training.compile_cache)."""
    from tqdm import tqdm

    from irm_nav.training.logger import Logger

    run_dir = Path(out) / (name or run_name(config))
    if resume:
        config = config_from_json(load_config(run_dir))
    elif (run_dir / "checkpoints").exists():
        raise ConfigError(f"{run_dir} already holds a run; pass --resume to continue it, or choose another OUT/RUN")
    counter = CompileCounter().__enter__()
    t_start = time.perf_counter()
    trainer = make_train(config)
    primary = multihost.is_primary()  # with several hosts one process writes the logs (orbax coordinates the checkpoints)
    if primary:
        save_config(run_dir, config_to_json(config))
    checkpointer = Checkpointer(run_dir)
    key = jax.random.PRNGKey(config.seed)
    state = jax.jit(trainer.init).lower(key).compile()(key)
    calls_done = 0
    if resume and checkpointer.latest_step() is not None:
        calls_done = checkpointer.latest_step()
        state = checkpointer.restore(state)
        print(f"resumed {run_dir} after call {calls_done} ({int(state.env_steps):,} env steps)")
    interval = jax.jit(trainer.interval, donate_argnums=0).lower(_specs(state)).compile()
    startup_s = time.perf_counter() - t_start  # the env and agent built, init run, the call compiled

    sets = [s for s in SETS if s == "validation" or config.eval.test]

    def prepare_sets(specs):  # the held-out pairs' shortest paths and the program that plays them, while training starts
        grid = FreeSpaceGrid(trainer.env)  # one shortest-path grid serves both sets
        pairs = {which: make_test_set(trainer, which=which, grid=grid) for which in sets}
        player, programs = make_player(trainer), {}
        for which, test_set in pairs.items():
            shape = test_set.keys.shape
            if shape not in programs:  # sets of one size share one program
                programs[shape] = player.lower(specs, jax.ShapeDtypeStruct(shape, test_set.keys.dtype)).compile()
        return {which: (test_set, programs[test_set.keys.shape]) for which, test_set in pairs.items()}

    compiler = ThreadPoolExecutor(max_workers=1)
    sets_later = compiler.submit(prepare_sets, _specs(state))
    logger = Logger(run_dir, enabled=primary, resume_after=int(state.env_steps) if calls_done else None)
    bar = tqdm(total=trainer.num_calls, initial=calls_done, disable=not (progress and primary), unit="call", dynamic_ncols=True)
    last_save = time.perf_counter()
    reached_target_s = None
    validation, waited_s = {}, 0.0

    def evaluate(state, which: str) -> dict:
        nonlocal waited_s
        t0 = time.perf_counter()
        test_set, program = sets_later.result()[which]  # prepared meanwhile; a wait for it counts as startup
        waited_s += time.perf_counter() - t0
        return summarize_test(jax.device_get(program(state, test_set.keys)), test_set)

    try:
        for call in range(calls_done, trainer.num_calls):
            t0 = time.perf_counter()
            state, metrics = interval(state)
            metrics = jax.device_get(metrics)
            dt = time.perf_counter() - t0
            summary = summarize_call(metrics)
            problem = find_nan(summary, trainer.agent.params(state))
            if problem:
                raise TrainingDiverged(f"training diverged at call {call + 1}: {problem}; the last good checkpoint is kept in {checkpointer.dir}")
            env_steps = int(state.env_steps)
            summary.update({"time/wall_s": logger.resumed_wall_s + time.perf_counter() - t_start, "time/env_steps_per_s": metrics["count/env_steps"] / dt, "time/updates_per_s": summary["updates"] / dt})
            last = call + 1 == trainer.num_calls
            evaluate_now = last or (config.eval.every_calls and (call + 1) % config.eval.every_calls == 0)
            validation = evaluate(state, "validation") if evaluate_now else {}
            summary.update({f"val/{k}": float(validation.get(k, math.nan)) for k in ("success_rate", "collision_rate", "timeout_rate", "ass", "spl")})
            summary.update({f"val/detour_{k}": float(validation.get("detour", {}).get(k, math.nan)) for k in protocol.DETOUR_FIGURES})
            logger.write(env_steps, summary)
            bar.update(1)
            bar.set_postfix_str(
                f"{summary['time/env_steps_per_s'] / 1e3:,.0f}k steps/s  return {summary['train/episode_return']:.1f}  "
                f"success {summary['train/success_rate']:.2f}  bonus share {summary['train/intrinsic_share']:.3f}"
                + (f"  validation success {validation['success_rate']:.2f}" if validation else "")
            )
            # the stop reads the validation pairs: stopping on the pairs it reports would pick the luckiest reading
            target_hit = config.eval.target_success and validation and validation["success_rate"] >= config.eval.target_success
            if target_hit and reached_target_s is None:
                reached_target_s = time.perf_counter() - t_start
            if last or target_hit or time.perf_counter() - last_save >= config.checkpoint_every_s:
                checkpointer.save(call + 1, state)
                last_save = time.perf_counter()
            if target_hit:
                break
        if not validation:
            validation = evaluate(state, "validation")
        test = evaluate(state, "test") if config.eval.test else None  # read once, for the reported figure
    finally:
        bar.close()
        logger.close()
        checkpointer.close()
        compiler.shutdown(wait=True)
        counter.__exit__()
    result = {
        "run": str(run_dir),
        "config": config_to_json(config),
        "env_steps": int(state.env_steps),
        "updates": int(trainer.agent.updates(state)),
        "wall_s": time.perf_counter() - t_start,
        "time_to_target_s": reached_target_s,
        # startup: building the env and agent and compiling (or loading) the programs, as far as training waited for it
        "compile": {**counter.summary(), "startup_s": startup_s + waited_s, "cache": compile_cache.active_folder()},
        "validation": validation,  # the last evaluation on the validation pairs (the stop's, with target_success)
        "test": test,  # the test pairs, played once at the end (None with eval.test=false)
        "device": records.device(),
    }
    if primary:
        records.write_json(run_dir / "summary.json", result)
    shown, label = (test, "test") if test is not None else (validation, "validation")
    detour = shown["detour"]
    print(f"done: {result['env_steps']:,} env steps in {result['wall_s']:.0f} s (startup {result['compile']['startup_s']:.0f} s, "
          f"{counter.hits} of {counter.requests} programs from the cache); {label} success {shown['success_rate']:.3f} "
          f"collision {shown['collision_rate']:.3f} timeouts {shown['timeouts']} ({shown['episodes']} {label} episodes; "
          f"on the {detour['episodes']} detour pairs: success {detour['success_rate']:.3f}, timeouts {detour['timeouts']}); logs in {run_dir}")
    return Finished(result, trainer, state)
