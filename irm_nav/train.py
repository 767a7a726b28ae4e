"""Training: `make_train(config)` builds pure, jittable functions; `run` is the thin impure
loop around them (progress, logs, checkpoints, evaluation).

Outline
  make_train(config) -> Trainer
    init(key, hyper)   -> state                     pure
    chunk(state)       -> (state, metrics)          pure: `iterations_per_call` iterations in lax.scan
    train(key, hyper)  -> (state, metrics per call) pure: init + all chunks in lax.scan, so
                          jax.vmap(train) runs several seeds / hyperparameters in one program
  run(config, ...)     the command line's loop: jit(chunk) again and again, logging every
                       call, checkpointing every `checkpoint_every_s`, evaluating on held-out
                       start/goal pairs every `eval_every_calls` and at the end.

    python -m irm_nav.train ENV=static_maze ALGO=irm_td3 SEED=0 STEPS=... NUM_ENVS=...
        PRESET=gpu|cpu|paper|test OUT=runs [RUN=name] [DEVICES=n] [field=value ...]
        [env.field=value ...] [--resume] [--help]

With DEVICES=n > 1, `make_train` returns the data-parallel trainer of irm_nav.distributed:
the same functions over n devices, environments and replay buffer split among them.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Literal, NamedTuple

import jax
from jax import numpy as jp

from irm_nav import compile_cache, envs, evaluation, multihost, records
from irm_nav.agents import make_agent
from irm_nav.agents.common import Hyper
from irm_nav.checkpoint import Checkpointer, load_config, save_config
from irm_nav.compile_cache import CompileCounter
from irm_nav.config import ConfigError, describe, parse_key_values, replace_checked, require, require_range
from irm_nav.evaluation import TestSet

Algo = Literal["irm_td3", "icm_td3", "td3", "ddpg", "a3c"]


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """Training configuration. Defaults are the `gpu` preset: thousands of environments,
    large batches. `paper` restores the lineage's one environment and batch 40."""

    algo: Algo = "irm_td3"
    env: str = "static_maze"
    env_overrides: tuple[str, ...] = ()  # "field=value" items for the environment (CLI: env.field=value)
    seed: int = 0
    total_env_steps: int = 100_000_000  # all environments together
    num_envs: int = 4096
    # off-policy agents (ddpg, td3, icm_td3, irm_td3)
    batch_size: int = 4096
    updates_per_step: int = 2  # gradient updates per vectorised step (of num_envs transitions)
    buffer_size: int = 2_000_000
    learning_starts: int = 200_000  # env steps of uniform random actions before updates start
    hidden: tuple[int, ...] = (800, 600)  # actor and critic (the lineage's 800-600)
    actor_lr: float = 3e-4
    critic_lr: float = 3e-4
    discount: float = 0.99
    n_step: int = 3  # TD targets over n steps (the paper's TD3 is one-step: the paper preset uses 1)
    tau: float = 0.005
    policy_noise: float = 0.2  # target policy smoothing (TD3)
    noise_clip: float = 0.5
    policy_delay: int | None = None  # critic updates per actor / target update; None: the algorithm's own (TD3 family 2, DDPG 1)
    expl_noise_start: float = 1.0  # Gaussian exploration noise std, decaying linearly ...
    expl_noise_end: float = 0.1
    expl_noise_decay_steps: int = 20_000_000  # ... over this many env steps
    expl_noise_per_env: tuple[float, ...] = ()  # (low, high): each environment's own std, drawn per episode, instead of the decay
    critic_layernorm: bool = False  # LayerNorm in the critic's hidden layers
    critic_atoms: int = 0  # > 0: a distributional (C51) critic with this many atoms on [critic_v_min, critic_v_max]
    critic_v_min: float = -150.0
    critic_v_max: float = 150.0
    # intrinsic reward mechanism (icm_td3, irm_td3; irm_nav/agents/intrinsic.py): the critic
    # learns r_ext + w(t) * bonus, the bonus in units of the external return's running std
    intrinsic_weight: float = 0.1  # w: the bonus's scale as a fraction of the external return's
    intrinsic_scale: Literal["extrinsic", "none"] = "extrinsic"  # none: the bonus is the normalised r_int itself (~1 % of +-100)
    intrinsic_schedule: Literal["constant", "linear"] = "constant"  # linear: w decays to 0 over intrinsic_decay_steps
    intrinsic_decay_steps: int = 0  # env steps (all environments together) of the linear decay
    intrinsic_episodic: bool = True  # False: intrinsic returns run on across episodes (needs intrinsic_value=separate)
    intrinsic_value: Literal["shared", "separate"] = "shared"  # separate: a second critic output learns the bonus
    intrinsic_reward: Literal["stored", "recomputed"] = "stored"  # recomputed: from the current modules at each replay
    intrinsic_inputs: Literal["no_command", "full"] = "no_command"  # no_command: ICM / REM skip the previous-command slots
    intrinsic_lr: float = 3e-4
    icm_beta: float = 0.2  # ICM loss: (1 - beta) * inverse + beta * forward
    icm_eta: float = 0.01  # ICM reward scale (before normalisation)
    intrinsic_gamma: float = 0.99  # discount of the returns whose running stds scale the bonus; of the intrinsic head
    intrinsic_hidden: tuple[int, ...] = (256, 256)
    intrinsic_features: int = 64
    # a3c
    a3c_n_steps: int = 5
    a3c_lr: float = 3e-4
    entropy_coef: float = 0.01
    value_coef: float = 0.5
    a3c_normalize: bool = True  # rewards scaled by the running std of the discounted return, advantages standardised per batch
    a3c_minibatches: int = 1  # gradient steps per rollout, each on one of this many slices of it
    # the loop
    iterations_per_call: int = 50  # iterations per jitted host call (= one log line)
    eval_episodes: int = 1000  # held-out start/goal pairs for evaluation
    eval_seed: int = 2_000_003  # held-out pairs come from this seed, never used in training
    eval_every_calls: int = 25  # 0: evaluate only at the end
    target_success: float = 0.0  # stop once held-out success reaches this (0: train the full budget)
    detour_ratio: float = 1.3  # a test pair needs a detour if its shortest path >= this x the straight line
    eval_pairs: Literal["all", "detour"] = "all"  # detour: test on detour pairs only
    checkpoint_every_s: float = 120.0
    # data-parallel training (irm_nav.distributed): environments, batch and replay buffer
    # split evenly over this many devices, gradients averaged; 1 runs on one device
    devices: int = 1

    def check(self) -> None:
        for name in ("total_env_steps", "num_envs", "batch_size", "updates_per_step", "buffer_size", "iterations_per_call", "eval_episodes", "devices"):
            require(getattr(self, name) >= 1, f"{name} must be >= 1, got {getattr(self, name)}")
        require(self.env in envs.names(), f"unknown environment {self.env!r}; choose one of: {', '.join(envs.names())}")
        require(self.batch_size <= self.buffer_size, f"batch_size ({self.batch_size}) must not exceed buffer_size ({self.buffer_size})")
        require(
            self.num_envs <= self.buffer_size,
            f"num_envs ({self.num_envs}) must not exceed buffer_size ({self.buffer_size}): one step must fit",
        )
        for name in ("num_envs", "batch_size", "buffer_size"):
            value = getattr(self, name)
            require(value % self.devices == 0, f"{name} ({value}) must be a multiple of devices ({self.devices}): each device takes an equal share")
        require(self.learning_starts >= 0, f"learning_starts must be >= 0, got {self.learning_starts}")
        require(len(self.hidden) >= 1 and min(self.hidden) >= 1, f"hidden must list positive layer sizes, got {self.hidden}")
        require(self.policy_delay is None or self.policy_delay >= 1, f"policy_delay must be >= 1 (or None: the algorithm's own), got {self.policy_delay}")
        require(self.a3c_minibatches >= 1, f"a3c_minibatches must be >= 1, got {self.a3c_minibatches}")
        require(
            self.algo != "a3c" or (self.num_envs // self.devices) % self.a3c_minibatches == 0,
            f"a3c_minibatches ({self.a3c_minibatches}) must divide each device's environments ({self.num_envs // self.devices}): a slice is whole environments",
        )
        require(
            self.intrinsic_schedule == "constant" or self.intrinsic_decay_steps >= 1,
            f"intrinsic_schedule=linear needs intrinsic_decay_steps >= 1, got {self.intrinsic_decay_steps}",
        )
        require(
            self.intrinsic_episodic or self.intrinsic_value == "separate",
            "intrinsic_episodic=false needs intrinsic_value=separate: a non-episodic bonus needs its own value head",
        )
        require(
            self.intrinsic_reward == "stored" or self.intrinsic_value == "separate" or self.n_step == 1,
            f"intrinsic_reward=recomputed needs n_step=1 or intrinsic_value=separate (an n-step sum holds stored bonuses), got n_step={self.n_step}",
        )
        require(self.detour_ratio >= 1, f"detour_ratio must be >= 1, got {self.detour_ratio}")
        require_range("expl_noise_per_env", self.expl_noise_per_env, 0.0, optional=True)
        require(self.critic_atoms == 0 or self.critic_atoms >= 2, f"critic_atoms must be 0 (a scalar critic) or >= 2, got {self.critic_atoms}")
        require(self.critic_v_min < self.critic_v_max, f"critic_v_min ({self.critic_v_min}) must be < critic_v_max ({self.critic_v_max})")
        require(
            not (self.critic_atoms and self.intrinsic_value == "separate" and self.algo in ("icm_td3", "irm_td3")),
            "critic_atoms > 0 (a distributional critic) and intrinsic_value=separate do not combine; choose one",
        )
        require(self.n_step >= 1, f"n_step must be >= 1, got {self.n_step}")
        require(self.a3c_n_steps >= 1, f"a3c_n_steps must be >= 1, got {self.a3c_n_steps}")
        for name in ("actor_lr", "critic_lr", "intrinsic_lr", "a3c_lr"):
            require(0 < getattr(self, name) < math.inf, f"{name} must be > 0, got {getattr(self, name)}")
        require(0 < self.discount <= 1, f"discount must be in (0, 1], got {self.discount}")
        require(0 < self.tau <= 1, f"tau must be in (0, 1], got {self.tau}")
        require(0 <= self.icm_beta <= 1, f"icm_beta must be in [0, 1], got {self.icm_beta}")
        require(self.intrinsic_weight >= 0, f"intrinsic_weight must be >= 0, got {self.intrinsic_weight}")
        require(0 <= self.target_success <= 1, f"target_success must be in [0, 1], got {self.target_success}")
        for item in self.env_overrides:
            require("=" in item, f"env override {item!r} must be field=value")
        replace_checked(envs.default_config(self.env), **self.env_kwargs())

    def env_kwargs(self) -> dict:
        """Environment overrides; networks get the normalised observation unless told otherwise."""
        kwargs = {"normalize_obs": True}
        kwargs.update(item.split("=", 1) for item in self.env_overrides)
        return kwargs


PRESETS: dict[str, dict] = {
    # thousands of environments on one GPU (the defaults above)
    "gpu": {},
    # under 10 minutes on a 2-core CPU, compiling included: few environments, small networks,
    # many cheap updates (one per 4 env steps); docs/TRAINING.md has the measurements
    "cpu": dict(
        total_env_steps=480_000, num_envs=16, batch_size=128, updates_per_step=4, buffer_size=200_000,
        learning_starts=10_000, hidden=(64, 64), actor_lr=1e-3, critic_lr=1e-3, intrinsic_lr=1e-3,
        expl_noise_decay_steps=300_000, intrinsic_hidden=(64, 64), iterations_per_call=500,
        eval_episodes=200, eval_every_calls=20,
    ),
    # the lineage's setting: one environment, batch 40, one update per environment step
    "paper": dict(
        total_env_steps=1_000_000, num_envs=1, batch_size=40, updates_per_step=1, buffer_size=1_000_000,
        learning_starts=10_000, hidden=(800, 600), actor_lr=1e-3, critic_lr=1e-3, intrinsic_lr=1e-3, n_step=1,
        expl_noise_decay_steps=500_000, iterations_per_call=1000, eval_every_calls=50,
    ),
    # tiny networks and budgets for tests
    "test": dict(
        total_env_steps=6_400, num_envs=16, batch_size=64, updates_per_step=1, buffer_size=10_000,
        learning_starts=320, hidden=(32, 32), actor_lr=1e-3, critic_lr=1e-3, intrinsic_lr=1e-3,
        expl_noise_decay_steps=3_000, intrinsic_hidden=(32, 32), intrinsic_features=8,
        iterations_per_call=50, eval_episodes=32, eval_every_calls=0, checkpoint_every_s=0.0,
    ),
}


def default_preset() -> str:
    return "gpu" if jax.default_backend() == "gpu" else "cpu"


def make_config(preset: str | None = None, **overrides) -> TrainConfig:
    """A checked config: the preset's values, then `overrides` (strings are parsed)."""
    preset = preset or default_preset()
    if preset not in PRESETS:
        raise ConfigError(f"unknown preset {preset!r}; choose one of: {', '.join(PRESETS)}")
    return replace_checked(replace_checked(TrainConfig(), **PRESETS[preset]), **overrides)


def hyper_from_config(config: TrainConfig) -> Hyper:
    return Hyper(*(jp.float32(getattr(config, name)) for name in Hyper._fields))


class Trainer(NamedTuple):
    config: TrainConfig
    env: envs.NavEnv
    agent: object
    init: callable
    chunk: callable
    train: callable
    num_calls: int


def make_env(config: TrainConfig) -> envs.NavEnv:
    return envs.make(config.env, **config.env_kwargs())


def steps_per_call(config: TrainConfig) -> int:
    """Env steps (all environments together) of one `chunk` call; an a3c iteration steps n times."""
    return config.num_envs * config.iterations_per_call * (config.a3c_n_steps if config.algo == "a3c" else 1)


def make_train(config: TrainConfig, env: envs.NavEnv | None = None, axis_name: str | None = None) -> Trainer:
    """The trainer of `config`; data-parallel over `config.devices` devices when > 1.
    `axis_name` builds one device's share of that (for irm_nav.distributed): functions of
    one device's state whose collectives run over the mesh axis of that name."""
    config.check()
    env = env or make_env(config)
    if config.devices > 1 and axis_name is None:
        from irm_nav import distributed  # it builds on this module

        return distributed.data_parallel(config, env)
    agent = make_agent(config.algo, config, env, axis_name)
    num_calls = max(1, math.ceil(config.total_env_steps / steps_per_call(config)))

    def init(key, hyper=None):
        return agent.init(key, hyper_from_config(config) if hyper is None else hyper)

    def chunk(state):
        state, metrics = jax.lax.scan(lambda s, _: agent.iteration(s), state, None, length=config.iterations_per_call)
        return state, reduce_metrics(metrics)

    def train(key, hyper=None):
        return jax.lax.scan(lambda s, _: chunk(s), init(key, hyper), None, length=num_calls)

    return Trainer(config, env, agent, init, chunk, train, num_calls)


def reduce_metrics(stacked: dict) -> dict:
    """Per-iteration metrics -> one value per call: counts and sums added, update metrics
    averaged over the iterations that updated, the rest averaged."""
    updated = jp.maximum(jp.sum(stacked["count/update_iterations"]), 1.0)
    out = {}
    for key, value in stacked.items():
        if key.startswith(("count/", "sum/")):
            out[key] = jp.sum(value)
        elif key.startswith("update/"):
            out[key] = jp.sum(value) / updated
        else:
            out[key] = jp.mean(value)
    return out


def summarize_call(metrics: dict) -> dict:
    """Host-side scalars of one call: rates and means from the counts."""
    m = {k: float(v) for k, v in metrics.items()}
    episodes = max(m["count/episodes"], 1.0)
    steps = max(m["count/env_steps"], 1.0)
    out = {
        "episodes": m["count/episodes"],
        "train/goals": m["count/goals"],
        "train/success_rate": m["count/goals"] / episodes,
        "train/collision_rate": m["count/collisions"] / episodes,
        "train/timeout_rate": m["count/timeouts"] / episodes,
        "train/episode_return": m["sum/episode_return"] / episodes,
        "train/episode_intrinsic": m["sum/episode_intrinsic"] / episodes,
        "train/episode_length": m["sum/episode_length"] / episodes,
        "reward/external": m["sum/reward_external"] / steps,
        "reward/intrinsic": m["sum/reward_intrinsic"] / steps,
        # the weighted bonus's share of all the reward the critic learns from, by magnitude
        "train/intrinsic_share": m["sum/reward_intrinsic"] / max(m["sum/reward_external_abs"] + m["sum/reward_intrinsic"], 1e-12),
        "updates": m["count/updates"],
    }
    out.update({k.removeprefix("update/"): v for k, v in m.items() if k.startswith("update/")})
    out.update({k: v for k, v in m.items() if not k.startswith(("count/", "sum/", "update/"))})
    return out


# Which module a non-finite loss or parameter belongs to, for the divergence message.
_LOSS_MODULES = {"loss/critic": "critic", "loss/actor": "actor", "loss/icm": "ICM", "loss/rem": "REM", "loss/a3c": "A3C"}


class TrainingDiverged(RuntimeError):
    pass


def find_nan(summary: dict, state) -> str | None:
    """Names the module whose loss or parameters went NaN/inf, or None if all is finite."""
    for key, module in _LOSS_MODULES.items():
        if key in summary and not math.isfinite(summary[key]):
            return f"{module} loss is {summary[key]}"
    for path, leaf in jax.tree_util.tree_leaves_with_path(_params_of(state)):
        if not bool(jp.all(jp.isfinite(leaf))):
            return f"non-finite parameters in {jax.tree_util.keystr(path[:2])}"
    return None


def _params_of(state) -> dict:
    if hasattr(state, "learner"):
        out = {"actor": state.learner.actor, "critic": state.learner.critic}
        if state.intrinsic is not None:
            out.update(ICM=state.intrinsic.icm_params, REM=state.intrinsic.rem_params)
        return out
    return {"A3C": state.params}


def run_name(config: TrainConfig) -> str:
    return f"{config.env}-{config.algo}-s{config.seed}"


def config_to_json(config: TrainConfig) -> dict:
    return dataclasses.asdict(config)


def config_from_json(data: dict) -> TrainConfig:
    fields = {f.name: f for f in dataclasses.fields(TrainConfig)}
    return replace_checked(TrainConfig(), **{k: tuple(v) if isinstance(v, list) else v for k, v in data.items() if k in fields})


def make_test_set(trainer: Trainer, env: envs.NavEnv | None = None) -> TestSet:
    """The held-out test set of the config (eval_seed, eval_episodes, eval_pairs,
    detour_ratio) in `env` (default: the trainer's), with shortest paths and detour pairs."""
    cfg = trainer.config
    return evaluation.make_test_set(env or trainer.env, cfg.eval_seed, cfg.eval_episodes, cfg.eval_pairs, cfg.detour_ratio)


def make_evaluate(trainer: Trainer, test_set: TestSet, trace: int = 0):
    """A jitted (state) -> per-episode arrays: the deterministic policy on the test set's
    episodes (the same pairs at every evaluation); `trace` also records the path of the
    first episodes (`run_episodes`)."""
    return jax.jit(lambda state: evaluation.run_episodes(trainer.env, trainer.agent.policy(state), test_set.keys, trace))


def summarize_test(episodes: dict, test_set: TestSet) -> dict:
    """The test figures, with SPL and the detour pairs' rates."""
    return evaluation.summarize(episodes, test_set.shortest, test_set.detour)


def _specs(tree):
    """Shapes, dtypes, placements and weak types of a state's leaves, for lowering a program
    without touching (possibly donated) buffers."""
    return jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=x.sharding, weak_type=x.aval.weak_type), tree)


def run(config: TrainConfig, out: str | Path = "runs", name: str | None = None, resume: bool = False, progress: bool = True) -> dict:
    """Trains with logging and checkpoints; returns the final summary (also in summary.json).

    The programs are compiled ahead of the loop (`lower().compile()`): the initial state's
    and the training call's on the critical path, the evaluation's on a worker thread while
    the first calls train. `compile` in the summary holds what that cost and how many
    programs came from the persistent cache (irm_nav.compile_cache)."""
    from tqdm import tqdm

    from irm_nav.logger import Logger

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
    chunk = jax.jit(trainer.chunk, donate_argnums=0).lower(_specs(state)).compile()
    startup_s = time.perf_counter() - t_start  # the env and agent built, init run, the call compiled

    def prepare_test(specs):  # the test pairs' shortest paths and the test program, while training starts
        test_set = make_test_set(trainer)
        return test_set, make_evaluate(trainer, test_set).lower(specs).compile()

    compiler = ThreadPoolExecutor(max_workers=1)
    evaluate_later = compiler.submit(prepare_test, _specs(state))
    logger = Logger(run_dir, enabled=primary, resume_after=int(state.env_steps) if calls_done else None)
    bar = tqdm(total=trainer.num_calls, initial=calls_done, disable=not (progress and primary), unit="call", dynamic_ncols=True)
    last_save = time.perf_counter()
    reached_target_s = None
    eval_summary, waited_s = {}, 0.0

    def evaluate(state):
        nonlocal waited_s
        t0 = time.perf_counter()
        test_set, program = evaluate_later.result()  # prepared meanwhile; a wait for it counts as startup
        waited_s += time.perf_counter() - t0
        return summarize_test(jax.device_get(program(state)), test_set)

    try:
        for call in range(calls_done, trainer.num_calls):
            t0 = time.perf_counter()
            state, metrics = chunk(state)
            metrics = jax.device_get(metrics)
            dt = time.perf_counter() - t0
            summary = summarize_call(metrics)
            problem = find_nan(summary, state)
            if problem:
                raise TrainingDiverged(f"training diverged at call {call + 1}: {problem}; the last good checkpoint is kept in {checkpointer.dir}")
            env_steps = int(state.env_steps)
            summary.update({"time/wall_s": logger.resumed_wall_s + time.perf_counter() - t_start, "time/env_steps_per_s": metrics["count/env_steps"] / dt, "time/updates_per_s": summary["updates"] / dt})
            last = call + 1 == trainer.num_calls
            evaluate_now = last or (config.eval_every_calls and (call + 1) % config.eval_every_calls == 0)
            eval_summary = evaluate(state) if evaluate_now else {}
            summary.update({f"eval/{k}": float(eval_summary.get(k, math.nan)) for k in ("success_rate", "collision_rate", "timeout_rate", "ass", "spl")})
            summary.update({f"eval/detour_{k}": float(eval_summary.get("detour", {}).get(k, math.nan)) for k in evaluation.DETOUR_FIGURES})
            logger.write(env_steps, summary)
            bar.update(1)
            bar.set_postfix_str(
                f"{summary['time/env_steps_per_s'] / 1e3:,.0f}k steps/s  return {summary['train/episode_return']:.1f}  "
                f"success {summary['train/success_rate']:.2f}  bonus share {summary['train/intrinsic_share']:.3f}"
                + (f"  held-out success {eval_summary['success_rate']:.2f}" if eval_summary else "")
            )
            target_hit = config.target_success and eval_summary and eval_summary["success_rate"] >= config.target_success
            if target_hit and reached_target_s is None:
                reached_target_s = time.perf_counter() - t_start
            if last or target_hit or time.perf_counter() - last_save >= config.checkpoint_every_s:
                checkpointer.save(call + 1, state)
                last_save = time.perf_counter()
            if target_hit:
                break
        if not eval_summary:
            eval_summary = evaluate(state)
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
        "updates": int(state.learner.critic_updates) if hasattr(state, "learner") else None,
        "wall_s": time.perf_counter() - t_start,
        "time_to_target_s": reached_target_s,
        # startup: building the env and agent and compiling (or loading) the programs, as far as training waited for it
        "compile": {**counter.summary(), "startup_s": startup_s + waited_s, "cache": compile_cache.active_folder()},
        "eval": eval_summary,
        "device": records.device(),
    }
    if primary:
        records.write_json(run_dir / "summary.json", result)
    detour = eval_summary["detour"]
    print(f"done: {result['env_steps']:,} env steps in {result['wall_s']:.0f} s (startup {result['compile']['startup_s']:.0f} s, "
          f"{counter.hits} of {counter.requests} programs from the cache); held-out success {eval_summary['success_rate']:.3f} "
          f"collision {eval_summary['collision_rate']:.3f} timeouts {eval_summary['timeouts']} ({eval_summary['episodes']} episodes; "
          f"on the {detour['episodes']} detour pairs: success {detour['success_rate']:.3f}, timeouts {detour['timeouts']}); logs in {run_dir}")
    return result


# -- command line -----------------------------------------------------------------------

_ALIASES = {"ENV": "env", "ALGO": "algo", "SEED": "seed", "STEPS": "total_env_steps", "NUM_ENVS": "num_envs", "DEVICES": "devices"}

USAGE = """usage: python -m irm_nav.train [KEY=VALUE ...] [--resume] [--help]

  ENV=static_maze  ALGO=irm_td3  SEED=0  STEPS=<total env steps>  NUM_ENVS=<n>
  PRESET=gpu|cpu|paper|test (default: gpu on a GPU, cpu otherwise)  OUT=runs  RUN=<name>
  CACHE=<folder>|off  the persistent compilation cache (default ~/.cache/irm_nav/jax)
  DEVICES=<n>  split the environments and replay buffer over n devices (data parallel;
             over several hosts, n counts all their devices: see the README, Scaling out)
  any training field by name (below), and environment fields as env.<field>=value
  --resume   continue OUT/RUN from its last checkpoint (with its saved config)

Watch it: tensorboard --logdir OUT  (or read OUT/RUN/metrics.csv)
"""


def config_overrides(args: dict) -> dict:
    """TrainConfig overrides from KEY=VALUE words: the upper-case aliases (ENV, ALGO, ...),
    fields by name, and environment fields as env.<field>."""
    overrides, env_overrides = {}, []
    for key, value in args.items():
        if key.startswith("env."):
            env_overrides.append(f"{key[4:]}={value}")
        else:
            overrides[_ALIASES.get(key, key)] = value
    if env_overrides:
        overrides["env_overrides"] = tuple(env_overrides)
    return overrides


def parse_args(argv: list[str]) -> tuple[TrainConfig, dict]:
    flags = [a for a in argv if a.startswith("--")]
    unknown = [f for f in flags if f not in ("--resume", "--help", "-h")]
    if unknown:
        raise ConfigError(f"unknown flag {unknown[0]}; valid flags: --resume, --help")
    args = parse_key_values([a for a in argv if not a.startswith("--")])
    preset = args.pop("PRESET", None)
    options = {"out": args.pop("OUT", "runs"), "name": args.pop("RUN", None), "resume": "--resume" in flags, "cache": args.pop("CACHE", None)}
    return make_config(preset, **config_overrides(args)), options


def main(argv: list[str]) -> None:
    if "--help" in argv or "-h" in argv:
        print(USAGE)
        print("training fields (defaults of the gpu preset; see PRESETS in irm_nav/train.py):")
        print(describe(TrainConfig()))
        return
    try:
        multihost.initialize()  # before anything touches a device; only for a launch of several processes
        config, options = parse_args(argv)
        compile_cache.enable(options.pop("cache"))
        print(f"{config.algo} on {config.env}: {config.num_envs} envs, {config.total_env_steps:,} env steps, "
              f"device {jax.devices()[0].platform}", flush=True)
        run(config, **options)
        if jax.default_backend() == "cpu":
            print("to go further: a longer run here (STEPS=1000000 reaches about 90 % in twice the time), or on a GPU "
                  "the same `make train ENV=static_maze`, which there trains the gpu preset (4,096 environments; docs/TRAINING.md)")
    except (ConfigError, TrainingDiverged, FileNotFoundError) as error:
        print(f"error: {error}", file=sys.stderr)
        raise SystemExit(2) from None


if __name__ == "__main__":
    main(sys.argv[1:])
