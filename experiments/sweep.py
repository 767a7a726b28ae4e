"""Trains and evaluates a grid: methods x seeds x scenes x reward modes x fields given as lists.

    python -m experiments.sweep [--quick] [--report] [NAME=table1] [METHODS=ddpg,a3c,td3,icm_td3,irm_td3]
        [SEEDS=5] [SCENES=static_maze] [REWARDS=dense,sparse] [OUT=results] [TRACE=3]
        [BOOTSTRAP=10000] [BUDGET_S=0] [STEPS=n] [NUM_ENVS=n] [EPISODES=n]
        [DEVICES=0] [PARALLEL=seeds|envs] [--ray [ADDRESS]] [EVAL_SCENES=procedural_maze:test,dynamic_obstacles]
        [field=value ...] [field='v1|v2' ...] [env.field=value ...] [--help]

Any training field (`python -m irm_nav.train --help`) or environment field (env.<field>) is
set for every run; several values separated by | (quote them in the shell) make it an axis
of the grid. STEPS, NUM_ENVS and EPISODES stand for total_env_steps (per seed), num_envs
(per seed) and eval_episodes; `seed` offsets the seeds (seed, seed + 1, ...).

Cells and programs. A cell is one method x scene x reward mode x list values, with all its
seeds. The seeds of a cell, and cells that differ only in continuous hyperparameters (the
`Hyper` fields: learning rates, discount, tau, noises, intrinsic weights), train in ONE
compiled program: `jax.vmap(trainer.chunk)` called once per logging interval, so progress
and throughput are reported per call. Seed s starts from PRNGKey(s), so it trains what
`python -m irm_nav.train SEED=s` trains (vmapped runs equal separate ones: tests/test_train.py).
Methods, scenes, reward modes and shape-changing fields are separate programs, run one
after another. After training, each program's runs play the test protocol of
`experiments.evaluate` (eval_episodes on the eval_seed pairs, deterministic policy, vmapped
over runs and episodes) and each cell is saved atomically to results/<NAME>/cells/<cell>.json. While one program
trains, the next one compiles on a worker thread, so only the first compile is waited for.

Elsewhere. EVAL_SCENES lists scenes the trained policies are also tested on, with the same
protocol: a registered name, or name:layouts for a pool of layouts (procedural_maze:test is
the held-out mazes). Each keeps the training env's fields that it has (the observation's),
so SCENES=procedural_maze EVAL_SCENES=procedural_maze:test,dynamic_obstacles trains on
training mazes and tests on unseen mazes and among moving obstacles; table1.md gains SR
and CR columns per listed scene.

Resume. A rerun of the same command skips the cells already saved (a program whose cells
are all saved is not compiled) and redoes an unfinished program from its start. BUDGET_S
starts no program once that many seconds have passed since the sweep started, writes the
outputs of the cells done and exits with code 3: for machines that cut a command off after
a time limit, rerun the same command until it exits with 0. `--report` trains nothing: it
writes the outputs from the cells saved so far (cells trained elsewhere, copied into
cells/), names the ones missing and exits with code 3 if any are. A cell saved with other
settings than the command's is an error (choose another NAME).

Devices. DEVICES=n (0, the default: all of this host's) with PARALLEL=seeds (the default)
splits each program's runs over n devices, each device running its share of the vmapped
runs with no communication; per-seed results are those of the one-device run. With
PARALLEL=envs every run's environments and replay buffer are split over the n devices
instead (the training field `devices`: data parallel, see irm_nav/distributed.py, which
also says why seeds is the default). --ray [ADDRESS] sends each program to a Ray cluster
as one task (experiments/ray_sweep.py); the files and the resume are the same.

Outputs in results/<NAME>/ (experiments/sweep_report.py): table1.md, table1.csv,
fig5_steps_hist.png, fig6_timeouts.png, learning_curves.png, trajectories.png and
summary.json, written at the end of every invocation from all the cells saved so far.

Sizing. The default is meant for one H100: the `gpu` preset with 1,024 environments per
seed, batch 1,024 (the preset's 2 replayed samples per new transition), a 1M-transition
buffer and 12M env steps per seed, exploration noise decaying over the first 6M. Why: the
single-seed `gpu` run (4,096 envs) stepped 0.73 M env-steps/s and reached 92.5 % held-out
success after 56M steps and 27k updates. Five seeds of 1,024 envs step 5,120 envs and
sample 5 x 2 batches of 1,024 per iteration, about 1.25 times one 4,096-env iteration.
Measured on one H100: 0.50-0.74 M env-steps/s for the off-policy methods, so 12M steps x 5
seeds train in 82-120 s per cell (a3c: 33-37 s), and the 10 cells of 5 methods x {dense,
sparse} on static_maze take about 18 minutes in one command (only the first of their 36-85 s
compiles is waited for). Each seed gets 23k updates of batch 1,024, as many updates as the
92.5 % run, on 5x fewer env steps.
`--quick` is a smoke run of the whole pipeline in under 10 minutes on a 2-core CPU: the
5 methods on static_maze with the dense reward only, the `test` preset's tiny networks, 2
seeds, 3,200 env steps per seed (a3c: one call of 4,000), 100 test episodes. Compiling
takes most of it (about 40 s per program on an idle 2-core CPU), so REWARDS=dense,sparse
doubles it. Its files say SMOKE RUN: its numbers measure nothing.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import re
import sys
import threading
import time
import typing
from concurrent.futures import ThreadPoolExecutor
from operator import itemgetter
from pathlib import Path
from typing import NamedTuple

import jax
import numpy as np
from jax import numpy as jp

from irm_nav import baselines, compile_cache, distributed, envs, records, train
from irm_nav.agents.common import Hyper
from irm_nav.config import ConfigError, parse_key_values, replace_checked, require
from irm_nav.evaluation import TestSet

METHODS = ("ddpg", "a3c", "td3", "icm_td3", "irm_td3")
Method = typing.Literal[train.Algo, "planner", "dwa", "random"]  # the learners and the reference policies (irm_nav.baselines)
RewardMode = typing.get_type_hints(envs.NavConfig)["reward_mode"]  # the env's choices
# The GPU sweep's runs: see "Sizing" above.
GPU_SIZING = dict(
    num_envs=1024, batch_size=1024, buffer_size=1_000_000, total_env_steps=12_000_000, learning_starts=100_000, expl_noise_decay_steps=6_000_000
)
# --quick: the test preset's networks and 4 calls of 50 iterations of 16 envs.
QUICK_SIZING = dict(total_env_steps=3_200, eval_episodes=100)
QUICK = dict(name="quick", seeds=2, reward_modes=("dense",), bootstrap_reps=2_000)
INCOMPLETE = 3  # exit code while cells are left
# per logging call and run: curve name -> `train.summarize_call` key
CURVES = {
    "success_rate": "train/success_rate",
    "intrinsic_reward": "reward/intrinsic",
    "intrinsic_share": "train/intrinsic_share",
    "episode_return": "train/episode_return",
    "goals": "train/goals",
}


@dataclasses.dataclass(frozen=True)
class SweepConfig:
    name: str = "table1"  # results go to <out>/<name>/
    # in the paper's Table 1 order; planner, dwa, random: reference rows; method:field=value;...
    # is an arm of a method with fields of its own (td3:policy_delay=1)
    methods: tuple[str, ...] = METHODS
    seeds: int = 5  # seeds seed, seed + 1, ... (the `seed` training field, 0 unless set)
    scenes: tuple[str, ...] = ("static_maze",)
    reward_modes: tuple[RewardMode, ...] = ("dense", "sparse")
    out: str = "results"
    trace_episodes: int = 3  # test episodes per method drawn in trajectories.png
    bootstrap_reps: int = 10_000  # stratified bootstrap resamples of the IQM intervals
    budget_s: float = 0.0  # start no program after this many seconds (0: no limit)
    quick: bool = False  # the smoke-run sizing on the test preset
    preset: typing.Literal["gpu", "cpu"] = "gpu"  # gpu: GPU_SIZING on the gpu preset; cpu: the cpu preset as it is
    report_only: bool = False  # write the outputs of the saved cells, train nothing
    devices: int = 0  # devices of this host a program uses (0: all)
    parallel: typing.Literal["seeds", "envs"] = "seeds"  # what is split over them: the runs, or each run's environments
    train_overrides: tuple[str, ...] = ()  # "field=value" or "field=v1|v2"; env fields as "env.field=value"
    eval_scenes: tuple[str, ...] = ()  # scene specs the trained policies are also tested on (name or name:layouts)
    pair_with: str = "td3"  # the reference cell of the paired comparisons: method, or method:field=value,...
    cache: str = ""  # the persistent compilation cache's folder, or off (irm_nav.compile_cache); empty: the default

    def check(self) -> None:
        require(re.fullmatch(r"[\w.-]+", self.name) is not None, f"NAME must be letters, digits, '_', '-' or '.', got {self.name!r}")
        for name in ("methods", "scenes", "reward_modes"):
            values = getattr(self, name)
            require(len(values) >= 1 and len(set(values)) == len(values), f"{name} must list distinct values, got {values}")
        for spec in self.methods:
            parse_method(spec)
        for scene in self.scenes:
            require(scene in envs.names(), f"unknown scene {scene!r}; choose one of: {', '.join(envs.names())}")
        require(len(set(self.eval_scenes)) == len(self.eval_scenes), f"eval_scenes lists a scene twice: {self.eval_scenes}")
        for spec in self.eval_scenes:
            envs.parse_spec(spec)
        require(self.seeds >= 1, f"seeds must be >= 1, got {self.seeds}")
        require(self.trace_episodes >= 0, f"trace_episodes must be >= 0, got {self.trace_episodes}")
        require(self.bootstrap_reps >= 100, f"bootstrap_reps must be >= 100, got {self.bootstrap_reps}")
        require(self.budget_s >= 0, f"budget_s must be >= 0, got {self.budget_s}")
        require(self.devices >= 0, f"devices must be >= 0 (0: all of this host's), got {self.devices}")
        method, _, values = self.pair_with.partition(":")
        require(method in typing.get_args(train.Algo), f"PAIR_WITH={self.pair_with!r}: unknown method {method!r}; choose one of: {', '.join(typing.get_args(train.Algo))}")
        require(all("=" in item for item in values.split(",")) if values else True, f"PAIR_WITH={self.pair_with!r} must be method or method:field=value,...")
        owned = {"algo": "METHODS", "env": "SCENES", "env.reward_mode": "REWARDS", "env_overrides": "env.<field>=value", "devices": "DEVICES and PARALLEL=envs"}
        for item in self.train_overrides:
            field, sep, value = item.partition("=")
            require(bool(sep) and bool(value), f"override {item!r} must be field=value")
            require(field not in owned, f"set {field} with {owned.get(field)}, not {field}=")
            values = value.split("|")
            require(len(set(values)) == len(values), f"{field} lists a value twice: {value}")

    def device_count(self) -> int:
        return self.devices or jax.local_device_count()


def parse_method(spec: str) -> tuple[str, dict[str, str]]:
    """(method, its own fields) of a METHODS entry: `name` or `name:field=value;field=value`."""
    name, _, fields = spec.partition(":")
    choices = typing.get_args(Method)
    require(name in choices, f"methods={name!r} is not valid; choose one of: {', '.join(map(repr, choices))}")
    items = [item for item in fields.split(";") if item] if fields else []
    require(all("=" in item for item in items), f"method {spec!r} must be name or name:field=value;field=value")
    require(not (items and name in baselines.NAMES), f"method {spec!r}: the reference policies take no fields")
    return name, dict(item.split("=", 1) for item in items)


class Cell(NamedTuple):
    id: str  # file stem under cells/
    method: str
    scene: str
    reward_mode: str
    values: tuple[tuple[str, str], ...]  # the list-axis values of this cell, (field, value)
    config: train.TrainConfig


def plan(sweep: SweepConfig) -> list[list[Cell]]:
    """The cells, grouped into programs (cells that differ only in `Hyper` fields). Every
    config is built and checked here, before anything compiles."""
    fixed, axes = {}, {}
    for item in sweep.train_overrides:
        field, _, value = item.partition("=")
        if "|" in value:
            axes[field] = value.split("|")
        else:
            fixed[field] = value
    static_axes = {k: v for k, v in axes.items() if k not in Hyper._fields}
    hyper_axes = {k: v for k, v in axes.items() if k in Hyper._fields}
    programs = []
    for scene, reward_mode, spec in itertools.product(sweep.scenes, sweep.reward_modes, sweep.methods):
        method, own = parse_method(spec)
        if method in baselines.NAMES:  # nothing to train: one cell, tested with the sweep's settings
            config = _train_config(sweep, "td3", scene, reward_mode, fixed)
            programs.append([Cell(f"{scene}-{reward_mode}-{method}", method, scene, reward_mode, (), config)])
            continue
        for static in _combinations(static_axes):
            program = []
            for hyper in _combinations(hyper_axes):
                values = tuple(own.items()) + static + hyper
                config = _train_config(sweep, method, scene, reward_mode, {**fixed, **dict(values)})
                stem = "-".join([scene, reward_mode, method, *(f"{k}={v}" for k, v in values)])
                program.append(Cell(re.sub(r"[^\w.=-]", "_", stem), method, scene, reward_mode, values, config))
            programs.append(program)
    return programs


def _combinations(axes: dict) -> list[tuple[tuple[str, str], ...]]:
    return [tuple(zip(axes, combo)) for combo in itertools.product(*axes.values())]


def _train_config(sweep: SweepConfig, method: str, scene: str, reward_mode: str, fields: dict) -> train.TrainConfig:
    env_items = tuple(f"{k[4:]}={v}" for k, v in fields.items() if k.startswith("env.")) + (f"reward_mode={reward_mode}",)
    train_fields = {k: v for k, v in fields.items() if not k.startswith("env.")}
    sizing = QUICK_SIZING if sweep.quick else GPU_SIZING if sweep.preset == "gpu" else {}
    preset = "test" if sweep.quick else sweep.preset
    split_envs = {"devices": sweep.device_count()} if sweep.parallel == "envs" else {}
    return train.make_config(preset, **{**sizing, **train_fields, **split_envs}, algo=method, env=scene, env_overrides=env_items)


def seeds_of(sweep: SweepConfig, config: train.TrainConfig, method: str | None = None) -> list[int]:
    """The cell's seeds; a deterministic reference policy has one run."""
    return [config.seed] if method in baselines.DETERMINISTIC else [config.seed + i for i in range(sweep.seeds)]


# -- one program: train all its runs vmapped, then test them ------------------------------


class Program(NamedTuple):
    """One program compiled: its trainer, the AOT-compiled init, chunk and test functions,
    the keys and `Hyper` values of its runs (cell r // seeds, seed r % seeds), its test set,
    and per EVAL_SCENES spec the scene, its test set and its compiled test (state ->
    episodes of every run)."""

    trainer: train.Trainer
    init: typing.Callable
    chunk: typing.Callable
    evaluate: typing.Callable
    keys: jax.Array
    hypers: Hyper
    test_set: TestSet
    elsewhere: tuple[tuple[str, envs.NavEnv, TestSet, typing.Callable], ...]
    compile_s: float


class TestSets:
    """The test set of each scene spec and test settings, drawn once for the whole sweep:
    every run of every program tests the same pairs of a scene. Thread-safe (programs
    compile on a worker thread)."""

    def __init__(self):
        self._sets, self._lock = {}, threading.Lock()

    def get(self, spec: str, trainer: train.Trainer, env: envs.NavEnv) -> TestSet:
        cfg = trainer.config
        key = (spec, json.dumps(records.jsonable(dataclasses.asdict(env.config))), cfg.eval_seed, cfg.eval_episodes, cfg.eval_pairs, cfg.detour_ratio)
        with self._lock:
            if key not in self._sets:
                self._sets[key] = train.make_test_set(trainer, env)
            return self._sets[key]


def compile_program(sweep: SweepConfig, cells: list[Cell], test_sets: TestSets) -> Program:
    t0 = time.perf_counter()
    trainer = train.make_train(cells[0].config)
    runs = [(cell, seed) for cell in cells for seed in seeds_of(sweep, cells[0].config)]
    keys = jp.stack([jax.random.PRNGKey(seed) for _, seed in runs])
    hypers = jax.tree.map(lambda *xs: jp.stack(xs), *(train.hyper_from_config(cell.config) for cell, _ in runs))
    split_runs = sweep.device_count() if sweep.parallel == "seeds" else 1
    test_set = test_sets.get(cells[0].scene, trainer, trainer.env)
    evaluate = train.make_evaluate(trainer, test_set, sweep.trace_episodes)
    init, chunk, evaluate = distributed.compile_runs(trainer, evaluate, keys, hypers, split_runs)
    elsewhere = []
    for spec in sweep.eval_scenes:
        env = envs.make_from_spec(spec, trainer.config.env_kwargs())
        there = test_sets.get(spec, trainer, env)
        test = jax.jit(jax.vmap(train.make_evaluate(trainer._replace(env=env), there))).lower(init.out_info).compile()
        elsewhere.append((spec, env, there, test))
    return Program(trainer, init, chunk, evaluate, keys, hypers, test_set, tuple(elsewhere), time.perf_counter() - t0)


def run_program(sweep: SweepConfig, cells: list[Cell], compiled: Program, label: str, progress: bool = True) -> list[dict]:
    """Trains and tests the cells of one compiled program; returns one record per cell."""
    from tqdm import tqdm

    trainer, seeds = compiled.trainer, seeds_of(sweep, cells[0].config)
    runs = len(compiled.keys)
    t1 = time.perf_counter()
    state = compiled.init(compiled.keys, compiled.hypers)
    curves = {name: [] for name in ("env_steps", *CURVES)}
    totals = {name: np.zeros(runs) for name in ("updates", "actor_updates")}
    last = []
    bar = tqdm(total=trainer.num_calls, desc=label, unit="call", disable=not progress, dynamic_ncols=True)
    for _ in range(trainer.num_calls):
        t_call = time.perf_counter()
        state, metrics = compiled.chunk(state)
        metrics = jax.device_get(metrics)
        last = [train.summarize_call(jax.tree.map(itemgetter(r), metrics)) for r in range(runs)]
        curves["env_steps"].append(int(state.env_steps[0]))
        for name, key in CURVES.items():
            curves[name].append([s[key] for s in last])
        totals["updates"] += [s["updates"] for s in last]
        totals["actor_updates"] += [s.get("actor_updates", 1.0) * s["updates"] for s in last]
        rate = float(np.sum(metrics["count/env_steps"])) / (time.perf_counter() - t_call)
        bar.update(1)
        bar.set_postfix_str(f"{rate / 1e3:,.0f}k env-steps/s  train success {np.mean(curves['success_rate'][-1]):.2f}")
    bar.close()
    t2 = time.perf_counter()

    episodes = jax.device_get(compiled.evaluate(state))
    problems = [train.find_nan(last[r], jax.tree.map(itemgetter(r), state)) for r in range(runs)]
    per_run = [train.summarize_test(jax.tree.map(itemgetter(r), episodes), compiled.test_set) for r in range(runs)]
    elsewhere = {}
    for spec, env, there, test in compiled.elsewhere:
        played = jax.device_get(test(state))
        elsewhere[spec] = [train.summarize_test(jax.tree.map(itemgetter(r), played), there) for r in range(runs)]
    t3 = time.perf_counter()

    program = {
        "cells": [cell.id for cell in cells],
        "runs": runs,
        "devices": sweep.device_count(),
        "compile_s": compiled.compile_s,  # while the program before it trained, for all but the first
        "train_s": t2 - t1,
        "eval_s": t3 - t2,
        "env_steps_per_s": runs * curves["env_steps"][-1] / (t2 - t1),
    }
    out = []
    for c, cell in enumerate(cells):
        rows = slice(c * len(seeds), (c + 1) * len(seeds))
        out.append({
            "id": cell.id,
            "method": cell.method,
            "scene": cell.scene,
            "reward_mode": cell.reward_mode,
            "values": dict(cell.values),
            "seeds": seeds,
            "smoke_run": sweep.quick,
            "config": train.config_to_json(cell.config),
            "env_steps_per_seed": curves["env_steps"][-1],
            "updates_per_seed": totals["updates"][rows],
            "actor_updates_per_seed": totals["actor_updates"][rows],
            "program": program,
            "per_seed": per_run[rows],
            "elsewhere": {spec: summaries[rows] for spec, summaries in elsewhere.items()},
            "diverged": problems[rows],
            "curves": {"env_steps": curves["env_steps"], **{k: np.asarray(v)[:, rows].T for k, v in curves.items() if k != "env_steps"}},
            "episodes": {
                **{k: np.asarray(episodes[k])[rows] for k in ("outcome", "steps", "path_length")},
                "shortest_path": compiled.test_set.shortest,
                "detour": compiled.test_set.detour,
            },
            "traces": _traces(episodes, c * len(seeds), compiled.test_set),
            "device": records.device(),
            "versions": records.versions(),
        })
    return out


def _traces(episodes: dict, run: int, test_set: TestSet) -> list[dict]:
    """The traced test episodes of one run (its first seed's): path up to each one's end,
    and the reset key the report redraws its start from."""
    if "trace_position" not in episodes:
        return []
    steps, outcome = np.asarray(episodes["steps"][run]), np.asarray(episodes["outcome"][run])
    positions = np.asarray(episodes["trace_position"][run])
    return [{"position": positions[j, : steps[j] + 1], "steps": steps[j], "outcome": outcome[j], "key": np.asarray(test_set.keys[j])}
            for j in range(len(positions))]


def run_reference(sweep: SweepConfig, cell: Cell, test_sets: TestSets) -> dict:
    """The record of a reference policy's cell (irm_nav.baselines): no training; its test on
    the sweep's test set (and EVAL_SCENES), once, or once per seed for the random policy."""
    t0 = time.perf_counter()
    trainer = train.Trainer(cell.config, train.make_env(cell.config), None, None, None, None, 0)
    seeds = seeds_of(sweep, cell.config, cell.method)
    test_set = test_sets.get(cell.scene, trainer, trainer.env)
    play = baselines.player(cell.method, trainer.env, test_set, sweep.trace_episodes)
    runs = [play(seed) for seed in seeds]
    elsewhere = {}
    for spec in sweep.eval_scenes:
        env = envs.make_from_spec(spec, cell.config.env_kwargs())
        there = test_sets.get(spec, trainer, env)
        play_there = baselines.player(cell.method, env, there)
        elsewhere[spec] = [train.summarize_test(play_there(seed), there) for seed in seeds]
    eval_s = time.perf_counter() - t0
    stacked = {k: np.stack([np.asarray(r[k]) for r in runs]) for k in runs[0]}
    return {
        "id": cell.id, "method": cell.method, "scene": cell.scene, "reward_mode": cell.reward_mode, "values": {},
        "seeds": seeds, "smoke_run": sweep.quick, "reference_policy": True, "config": train.config_to_json(cell.config),
        "env_steps_per_seed": 0, "updates_per_seed": [0] * len(seeds), "actor_updates_per_seed": [0] * len(seeds),
        "program": {"cells": [cell.id], "runs": len(seeds), "devices": 1, "compile_s": 0.0, "train_s": 0.0, "eval_s": eval_s, "env_steps_per_s": 0.0},
        "per_seed": [train.summarize_test(r, test_set) for r in runs],
        "elsewhere": elsewhere,
        "diverged": [None] * len(seeds),
        "curves": {"env_steps": []},
        "episodes": {**{k: stacked[k] for k in ("outcome", "steps", "path_length")}, "shortest_path": test_set.shortest, "detour": test_set.detour},
        "traces": _traces(stacked, 0, test_set),
        "device": records.device(),
        "versions": records.versions(),
    }


# -- the sweep ------------------------------------------------------------------------------


def cell_path(sweep: SweepConfig, cell: Cell) -> Path:
    return Path(sweep.out) / sweep.name / "cells" / f"{cell.id}.json"


def is_done(sweep: SweepConfig, cell: Cell) -> bool:
    """Whether the cell is saved; an error if it was saved with other settings."""
    path = cell_path(sweep, cell)
    if not path.is_file():
        return False
    saved = json.loads(path.read_text())
    wanted = records.jsonable(train.config_to_json(cell.config))
    # a field added to TrainConfig since the cell was saved trained at its default (devices)
    config = {**records.jsonable(train.config_to_json(train.TrainConfig())), **saved["config"]}
    differ = sorted(k for k in wanted if config.get(k) != wanted[k])
    differ += [] if saved["seeds"] == seeds_of(sweep, cell.config, cell.method) else ["seeds"]
    differ += [] if sorted(saved.get("elsewhere", {})) == sorted(sweep.eval_scenes) else ["EVAL_SCENES"]
    if differ:
        raise ConfigError(f"{path} was trained with other settings ({', '.join(differ)}); choose another NAME or remove it")
    return True


def run(sweep: SweepConfig, progress: bool = True) -> dict:
    """Runs the programs whose cells are not saved yet, then writes the outputs. Returns
    the ids of the cells trained now, skipped (saved before) and left (budget)."""
    from experiments import sweep_report

    sweep_report.load_rliable()  # fail before training, not after it
    programs = plan(sweep)
    t_start = time.perf_counter()
    trained, skipped, left = [], [], []
    todo = []
    for i, cells in enumerate(programs):
        label = f"[{i + 1}/{len(programs)}] {', '.join(cell.id for cell in cells)}"
        if all(is_done(sweep, cell) for cell in cells):
            print(f"{label}: done before, skipped")
            skipped += [cell.id for cell in cells]
        else:
            todo.append((label, cells))
    if sweep.report_only:
        left = [cell.id for _, cells in todo for cell in cells]
        todo = []
    test_sets = TestSets()
    # The next program compiles on a worker thread while this one trains (XLA compiles
    # without the GIL; a GPU program takes about a minute), if the budget will let it start:
    # a program is assumed to take as long as the one before it.
    with ThreadPoolExecutor(max_workers=1) as compiler:
        upcoming, last_s = None, 0.0
        for n, (label, cells) in enumerate(todo):
            started = time.perf_counter() - t_start
            if sweep.budget_s and started > sweep.budget_s:
                left += [cell.id for _, program in todo[n:] for cell in program]
                break
            if cells[0].method in baselines.NAMES:
                cell_records = [run_reference(sweep, cells[0], test_sets)]
            else:
                compiled = upcoming.result() if upcoming else compile_program(sweep, cells, test_sets)
                upcoming = None
                following = next((program for _, program in todo[n + 1 :] if program[0].method not in baselines.NAMES), None)
                if following and (not sweep.budget_s or started + last_s < sweep.budget_s):
                    upcoming = compiler.submit(compile_program, sweep, following, test_sets)
                cell_records = run_program(sweep, cells, compiled, label, progress)
            for record in cell_records:
                records.write_json(cell_path(sweep, next(c for c in cells if c.id == record["id"])), record)
                timing = record["program"]
                sr = [s["success_rate"] for s in record["per_seed"]]
                print(f"{record['id']}: compile {timing['compile_s']:.0f} s, train {timing['train_s']:.0f} s "
                      f"({timing['env_steps_per_s'] / 1e3:,.0f}k env-steps/s), test {timing['eval_s']:.0f} s; "
                      f"success {np.mean(sr):.3f} over {len(sr)} seeds")
                for seed, problem in zip(record["seeds"], record["diverged"]):
                    if problem:
                        print(f"warning: {record['id']} seed {seed} diverged: {problem}")
            trained += [cell.id for cell in cells]
            last_s = time.perf_counter() - t_start - started
    if left and sweep.report_only:
        print(f"--report: {len(left)} cells not trained yet: {', '.join(left)}")
    elif left:
        print(f"time budget of {sweep.budget_s:g} s used: {len(left)} cells left; rerun the same command to continue")
    write_outputs(sweep, programs, time.perf_counter() - t_start)
    return {"trained": trained, "skipped": skipped, "left": left}


def write_outputs(sweep: SweepConfig, programs: list[list[Cell]], wall_s: float) -> None:
    """The report files of all the cells saved so far."""
    from experiments import sweep_report

    cells = [json.loads(cell_path(sweep, cell).read_text()) for program in programs for cell in program if cell_path(sweep, cell).is_file()]
    if cells:
        written = sweep_report.write(Path(sweep.out) / sweep.name, sweep, cells, wall_s=wall_s)
        print(f"wrote {', '.join(p.name for p in written)} in {Path(sweep.out) / sweep.name}")


# -- command line ---------------------------------------------------------------------------

_OPTIONS = {
    "NAME": "name", "METHODS": "methods", "SEEDS": "seeds", "SCENES": "scenes", "REWARDS": "reward_modes", "OUT": "out",
    "TRACE": "trace_episodes", "BOOTSTRAP": "bootstrap_reps", "BUDGET_S": "budget_s", "DEVICES": "devices", "PARALLEL": "parallel", "EVAL_SCENES": "eval_scenes",
    "PAIR_WITH": "pair_with", "PRESET": "preset", "CACHE": "cache",
}
_TRAIN_ALIASES = {"STEPS": "total_env_steps", "NUM_ENVS": "num_envs", "EPISODES": "eval_episodes", "PAIRS": "eval_pairs"}


def parse_args(argv: list[str]) -> SweepConfig:
    flags = [a for a in argv if a.startswith("--")]
    unknown = [f for f in flags if f not in ("--quick", "--report", "--help")]
    if unknown:
        raise ConfigError(f"unknown flag {unknown[0]}; valid flags: --quick, --report, --help, --ray [ADDRESS]")
    options, overrides = {}, []
    for key, value in parse_key_values([a for a in argv if not a.startswith("--")]).items():
        if key in _OPTIONS:
            options[_OPTIONS[key]] = value
        elif key.isupper() and key not in _TRAIN_ALIASES:
            raise ConfigError(f"unknown option {key}; valid options: {', '.join([*_OPTIONS, *_TRAIN_ALIASES])}, or training / env.<field> fields")
        else:
            overrides.append(f"{_TRAIN_ALIASES.get(key, key)}={value}")
    quick = "--quick" in flags
    return replace_checked(SweepConfig(), **{**(QUICK if quick else {}), **options}, quick=quick, report_only="--report" in flags, train_overrides=tuple(overrides))


def split_ray_flag(argv: list[str]) -> tuple[list[str], bool, str | None]:
    """(argv without `--ray [ADDRESS]`, whether --ray was given, ADDRESS or None)."""
    if "--ray" not in argv:
        return argv, False, None
    i = argv.index("--ray")
    given = i + 1 < len(argv) and "=" not in argv[i + 1] and not argv[i + 1].startswith("--")
    return argv[:i] + argv[i + 1 + given :], True, argv[i + 1] if given else None


def main(argv: list[str]) -> dict:
    if "--help" in argv:
        print(__doc__)
        return {}
    try:
        argv, use_ray, address = split_ray_flag(argv)
        sweep = parse_args(argv)
        compile_cache.enable(sweep.cache or None)
        programs = plan(sweep)
        print(f"sweep {sweep.name}{' (SMOKE RUN: --quick)' if sweep.quick else ''}: {sum(map(len, programs))} cells in "
              f"{len(programs)} programs, {sweep.seeds} seeds each, device {records.device()}", flush=True)
        if use_ray:
            from experiments import ray_sweep

            result = ray_sweep.run(sweep, address)
        else:
            result = run(sweep)
    except (ConfigError, ImportError) as error:
        print(f"error: {error}", file=sys.stderr)
        raise SystemExit(2) from None
    if result["left"]:
        raise SystemExit(INCOMPLETE)
    return result


if __name__ == "__main__":
    main(sys.argv[1:])
