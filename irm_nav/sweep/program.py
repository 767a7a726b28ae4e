"""One program of the sweep: compile it, train its vmapped runs, test them, and the
records of its cells; and the cells of the reference policies, which train nothing.

Every run of a program starts from PRNGKey(seed), so it trains what `python -m
irm_nav.train SEED=s` trains (vmapped runs equal separate ones: tests/test_train.py), and
is played once after training on each of the sweep's pair sets of its scene (SETS: the
validation pairs, for choices, and the test pairs, for the reported figures; the same
pairs for every run and every program), and on each EVAL_SCENES spec's last set.

A cell's record holds the figures of its last set (test, or validation when the sweep
plays only that) under `per_seed` and `episodes`, the set's name under `pair_set`, and,
when both were played, the validation pairs' under `validation`.
"""

from __future__ import annotations

import dataclasses
import json
import threading
import time
import typing
from operator import itemgetter
from typing import NamedTuple

import jax
import numpy as np
from jax import numpy as jp

from irm_nav import envs, records
from irm_nav.evaluation import baselines
from irm_nav.training import distributed
from irm_nav.evaluation.geodesic import FreeSpaceGrid
from irm_nav.evaluation.protocol import TestSet
from irm_nav.sweep.plan import Cell, SweepConfig, seeds_of
from irm_nav.training.config import config_to_json
from irm_nav.training.make import make_train
from irm_nav.training.metrics import find_nan, summarize_call
from irm_nav.training.trainer import Trainer, make_env, make_evaluate, make_test_set, summarize_test

# per logging call and run: curve name -> `summarize_call` key
CURVES = {
    "success_rate": "train/success_rate",
    "intrinsic_reward": "reward/intrinsic",
    "intrinsic_share": "train/intrinsic_share",
    "reward_magnitude": "reward/magnitude",
    "episode_return": "train/episode_return",
    "goals": "train/goals",
}


class Program(NamedTuple):
    """One program compiled: its trainer, the AOT-compiled init, interval and per pair set
    the test function, the keys and `Hyper` values of its runs (cell r // seeds, seed r %
    seeds), its pair sets, and per EVAL_SCENES spec the scene, its pairs and its compiled
    test (state -> episodes of every run)."""

    trainer: Trainer
    init: typing.Callable
    interval: typing.Callable
    evaluate: dict  # set name -> compiled state -> episodes
    keys: jax.Array
    hypers: object  # TrainConfig.Hyper, stacked over the runs
    sets: dict  # set name ("validation", "test") -> TestSet
    other_scenes: tuple[tuple[str, envs.NavEnv, TestSet, typing.Callable], ...]
    compile_s: float


class TestSets:
    """The test set of each scene spec and test settings, drawn once for the whole sweep:
    every run of every program tests the same pairs of a scene. Thread-safe (programs
    compile on a worker thread)."""

    def __init__(self):
        self._sets, self._grids, self._lock = {}, {}, threading.Lock()

    def get(self, spec: str, trainer: Trainer, env: envs.NavEnv, which: str = "test") -> TestSet:
        cfg = trainer.config
        scene = (spec, json.dumps(records.jsonable(dataclasses.asdict(env.config))))
        key = (*scene, cfg.eval, which)
        with self._lock:
            if key not in self._sets:
                if scene not in self._grids:  # one shortest-path grid serves every set of a scene
                    self._grids[scene] = FreeSpaceGrid(env)
                self._sets[key] = make_test_set(trainer, env, which, self._grids[scene])
            return self._sets[key]


def compile_program(sweep: SweepConfig, cells: list[Cell], test_sets: TestSets) -> Program:
    t0 = time.perf_counter()
    trainer = make_train(cells[0].config)
    runs = [(cell, seed) for cell in cells for seed in seeds_of(sweep, cells[0].config)]
    keys = jp.stack([jax.random.PRNGKey(seed) for _, seed in runs])
    hypers = jax.tree.map(lambda *xs: jp.stack(xs), *(cell.config.hyper() for cell, _ in runs))
    split_runs = sweep.device_count() if sweep.parallel == "seeds" else 1
    sets = {which: test_sets.get(cells[0].scene, trainer, trainer.env, which) for which in sweep.sets}
    plays = {which: make_evaluate(trainer, pairs, sweep.trace_episodes if which == sweep.sets[-1] else 0) for which, pairs in sets.items()}
    init, interval, evaluate = distributed.compile_runs(trainer, plays, keys, hypers, split_runs)
    other_scenes = []
    for spec in sweep.eval_scenes:
        env = envs.make_from_spec(spec, trainer.config.env, trainer.config.env_name)
        there = test_sets.get(spec, trainer, env, sweep.sets[-1])
        test = jax.jit(jax.vmap(make_evaluate(trainer._replace(env=env), there))).lower(init.out_info).compile()
        other_scenes.append((spec, env, there, test))
    return Program(trainer, init, interval, evaluate, keys, hypers, sets, tuple(other_scenes), time.perf_counter() - t0)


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
        state, metrics = compiled.interval(state)
        metrics = jax.device_get(metrics)
        last = [summarize_call(jax.tree.map(itemgetter(r), metrics)) for r in range(runs)]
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

    played = {which: jax.device_get(program(state)) for which, program in compiled.evaluate.items()}
    problems = [find_nan(last[r], trainer.agent.params(jax.tree.map(itemgetter(r), state))) for r in range(runs)]
    per_set = {which: [summarize_test(jax.tree.map(itemgetter(r), eps), compiled.sets[which]) for r in range(runs)] for which, eps in played.items()}
    shown = sweep.sets[-1]  # the test pairs where played, else the validation pairs
    episodes, test_set, per_run = played[shown], compiled.sets[shown], per_set[shown]
    other_scenes = {}
    for spec, env, there, test in compiled.other_scenes:
        elsewhere = jax.device_get(test(state))
        other_scenes[spec] = [summarize_test(jax.tree.map(itemgetter(r), elsewhere), there) for r in range(runs)]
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
            "config": config_to_json(cell.config),
            "env_steps_per_seed": curves["env_steps"][-1],
            "updates_per_seed": totals["updates"][rows],
            "actor_updates_per_seed": totals["actor_updates"][rows],
            "program": program,
            "pair_set": shown,
            "per_seed": per_run[rows],
            **({"validation": _set_record(played["validation"], per_set["validation"], rows, compiled.sets["validation"])}
               if shown != "validation" else {}),
            "other_scenes": {spec: summaries[rows] for spec, summaries in other_scenes.items()},
            "diverged": problems[rows],
            "curves": {"env_steps": curves["env_steps"], **{k: np.asarray(v)[:, rows].T for k, v in curves.items() if k != "env_steps"}},
            "episodes": _episodes(episodes, rows, test_set),
            "traces": _traces(episodes, c * len(seeds), test_set),
            "device": records.device(),
            "versions": records.versions(),
        })
    return out


def _episodes(episodes: dict, rows, test_set: TestSet) -> dict:
    """The per-episode record of some runs on a set: outcome, steps, path length (runs x
    episodes) and the set's shortest paths and detour pairs."""
    return {**{k: np.asarray(episodes[k])[rows] for k in ("outcome", "steps", "path_length")},
            "shortest_path": test_set.shortest, "detour": test_set.detour}


def _set_record(episodes: dict, per_run: list, rows, test_set: TestSet) -> dict:
    return {"per_seed": per_run[rows], "episodes": _episodes(episodes, rows, test_set)}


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
    """The record of a reference policy's cell (irm_nav.evaluation.baselines): no training; its test on
    the sweep's last pair set (the test pairs where played; and EVAL_SCENES), once, or once
    per seed for the random policy."""
    t0 = time.perf_counter()
    trainer = Trainer(cell.config, make_env(cell.config), None, None, None, None, 0)
    seeds = seeds_of(sweep, cell.config, cell.method)
    shown = sweep.sets[-1]
    test_set = test_sets.get(cell.scene, trainer, trainer.env, shown)
    play = baselines.player(cell.method, trainer.env, test_set, sweep.trace_episodes)
    runs = [play(seed) for seed in seeds]
    other_scenes = {}
    for spec in sweep.eval_scenes:
        env = envs.make_from_spec(spec, cell.config.env, cell.config.env_name)
        there = test_sets.get(spec, trainer, env, shown)
        play_there = baselines.player(cell.method, env, there)
        other_scenes[spec] = [summarize_test(play_there(seed), there) for seed in seeds]
    eval_s = time.perf_counter() - t0
    stacked = {k: np.stack([np.asarray(r[k]) for r in runs]) for k in runs[0]}
    return {
        "id": cell.id, "method": cell.method, "scene": cell.scene, "reward_mode": cell.reward_mode, "values": {},
        "seeds": seeds, "smoke_run": sweep.quick, "reference_policy": True, "config": config_to_json(cell.config),
        "env_steps_per_seed": 0, "updates_per_seed": [0] * len(seeds), "actor_updates_per_seed": [0] * len(seeds),
        "program": {"cells": [cell.id], "runs": len(seeds), "devices": 1, "compile_s": 0.0, "train_s": 0.0, "eval_s": eval_s, "env_steps_per_s": 0.0},
        "pair_set": shown,
        "per_seed": [summarize_test(r, test_set) for r in runs],
        "other_scenes": other_scenes,
        "diverged": [None] * len(seeds),
        "curves": {"env_steps": []},
        "episodes": {**{k: stacked[k] for k in ("outcome", "steps", "path_length")}, "shortest_path": test_set.shortest, "detour": test_set.detour},
        "traces": _traces(stacked, 0, test_set),
        "device": records.device(),
        "versions": records.versions(),
    }
