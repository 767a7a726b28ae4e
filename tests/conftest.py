"""Shared, session-scoped environments and compiled functions: each is built and jitted once."""

from __future__ import annotations

import functools
import json
import os
import tempfile
import time
from pathlib import Path
from typing import NamedTuple

import jax
import mujoco
import numpy as np
import pytest
from jax import numpy as jp
from mujoco import mjx

from irm_nav import envs, records
from experiments import sweep
from irm_nav.training.config import TrainConfig, make_config, run_name
from irm_nav.training.loop import run

# Identical programs built by different tests (each training run rebuilds its step) compile
# once. One cache for the whole run: the pytest-xdist workers of `make test`, the 4-device
# subprocess of tests/test_distributed.py and the Ray workers inherit the variable.
if "JAX_COMPILATION_CACHE_DIR" not in os.environ:
    os.environ["JAX_COMPILATION_CACHE_DIR"] = tempfile.mkdtemp(prefix="irm_nav_jax_cache_")
os.environ.setdefault("IRM_NAV_CACHE", os.environ["JAX_COMPILATION_CACHE_DIR"])  # the tools' own cache: the same folder
# Every program is cached, however quick to compile, as the tools cache them
# (irm_nav/training/compile_cache.py): the many small ones cost more to compile than to load.
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")
jax.config.update("jax_compilation_cache_dir", os.environ["JAX_COMPILATION_CACHE_DIR"])
jax.config.update("jax_persistent_cache_min_compile_time_secs", float(os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"]))

# `make test` runs the suite in two pytest-xdist workers (XLA compiles on one core; CI has
# two) with --dist loadgroup, each group in one worker: a module's tests, so that its module
# fixtures are built once; every test of a shared run below, whatever its module; the modules
# that sweep the scenes (SCENE_MODULES); and each test function of tests/test_train.py on its
# own (they share no fixture), which evens out the workers. The workers take the groups in
# collection order (--no-loadscope-reorder), so the collection puts the long groups first
# (the shared runs, then the groups holding a slow test) and the many short ones after,
# where they fill whichever worker frees first.
SHARED_RUNS = ("small_sweep", "tiny_run")
# The modules that test every scene with each robot: one group, so that one worker builds each
# scene's env and its reset program once for all of them (`compiled`, RESET_BATCH).
SCENE_MODULES = ("tests.test_lidar", "tests.test_raycast", "tests.test_robots", "tests.test_sampling")


def pytest_configure(config):
    config.addinivalue_line("markers", "slow: a training run, a sweep, a subprocess or a policy played through whole test episodes; `make test-fast` leaves these out")
    if os.environ.get("IRM_NAV_TEST_PHASES"):
        config.pluginmanager.register(JaxPhases(Path(os.environ["IRM_NAV_TEST_PHASES"])), "irm_nav_jax_phases")


class JaxPhases:
    """IRM_NAV_TEST_PHASES=<folder>: where each test's time goes, from JAX's own monitoring
    events (tracing, lowering to MLIR, compiling, which holds loading from the cache; the
    rest is running and Python), and which functions were traced how often; one JSON per
    worker, summed up by `python -m tests.phases <folder>`."""

    EVENTS = {"/jax/core/compile/jaxpr_trace_duration": "trace", "/jax/core/compile/jaxpr_to_mlir_module_duration": "lower",
              "/jax/core/compile/backend_compile_duration": "compile", "/jax/compilation_cache/cache_retrieval_time_sec": "cache_load"}

    def __init__(self, folder: Path):
        self.folder, self.tests, self.now, self.traced = folder, {}, {}, {}
        jax.monitoring.register_event_duration_secs_listener(self._event)

    def _event(self, event, duration, **kwargs):
        phase = self.EVENTS.get(event)
        if phase:
            self.now[phase] = self.now.get(phase, 0.0) + duration
            if phase == "trace":
                name = kwargs.get("fun_name", "?")
                seconds, count = self.traced.get(name, (0.0, 0))
                self.traced[name] = (seconds + duration, count + 1)

    @pytest.hookimpl(hookwrapper=True)
    def pytest_runtest_protocol(self, item, nextitem):
        self.now, start = {}, time.perf_counter()
        yield
        self.tests[item.nodeid] = {"total": time.perf_counter() - start, **self.now}

    def pytest_sessionfinish(self, session):
        worker = os.environ.get("PYTEST_XDIST_WORKER", "main")
        if self.tests:
            traced = {name: {"seconds": s, "traces": n} for name, (s, n) in sorted(self.traced.items(), key=lambda kv: -kv[1][0])}
            records.write_json(self.folder / f"{worker}.json", {"tests": self.tests, "traced": traced})


@pytest.hookimpl(tryfirst=True)  # before pytest-xdist reads the groups
def pytest_collection_modifyitems(items):
    groups = {}
    for item in items:
        shared = [name for name in SHARED_RUNS if name in item.fixturenames]
        module = item.module.__name__
        group = (shared[0] if shared else f"{module}::{item.originalname}" if module == "tests.test_train"
                 else "scenes" if module in SCENE_MODULES else module)
        item.add_marker(pytest.mark.xdist_group(group))
        if shared:  # a test of a shared training run or sweep is slow whatever its module
            item.add_marker(pytest.mark.slow)
        groups[item] = group
    rank = {}
    for item, group in groups.items():
        length = 0 if group in SHARED_RUNS else 1 if item.get_closest_marker("slow") else 2
        rank[group] = min(rank.get(group, 2), length)
    items.sort(key=lambda item: rank[groups[item]])  # stable: each group keeps its order


class Compiled(NamedTuple):
    env: envs.NavEnv
    reset: callable  # key -> State
    step: callable  # (State, action) -> State
    reset_batch: callable  # keys (N, 2) -> State with a leading batch axis
    lidar: callable  # (Data, key) -> per-beam ranges


# Every batched reset of an env runs RESET_BATCH environments at a time, whatever the number
# of keys: one reset program per env and worker, shared by all the tests that draw from it
# (tracing and lowering a reset costs seconds; running it, milliseconds).
RESET_BATCH = 16


def _in_chunks(reset: callable) -> callable:
    """keys (N, 2) -> the states of `reset` (a jitted vmapped reset), RESET_BATCH keys a call."""

    def reset_batch(keys):
        keys = np.asarray(keys)
        n = len(keys)
        padded = np.concatenate([keys, np.repeat(keys[-1:], -n % RESET_BATCH, axis=0)])
        parts = [reset(chunk) for chunk in padded.reshape(-1, RESET_BATCH, *keys.shape[1:])]
        return jax.tree.map(lambda *leaves: jp.asarray(np.concatenate([np.asarray(x) for x in leaves])[:n]), *parts)

    return reset_batch


@functools.cache
def compiled(name: str = "static_maze", **overrides) -> Compiled:
    env = envs.make(name, **overrides)
    return Compiled(env, jax.jit(env.reset), jax.jit(env.step), _in_chunks(jax.jit(jax.vmap(env.reset))), jax.jit(env.lidar_ranges))


@pytest.fixture(scope="session")
def get_env():
    """`get_env(name, **overrides)` -> Compiled, cached for the whole session."""
    return compiled


# The tests' own JAX work is jitted: run eagerly, each operation is a program of its own,
# traced, lowered and compiled (or loaded from the cache) for each new shape, which for
# mjx.forward's hundreds of operations costs more than one compiled program.
forward = jax.jit(mjx.forward)  # (Model, Data) -> Data, one program per model shape


def row(tree, i: int):
    """Element `i` of a batched pytree, sliced on the host (numpy: no program per leaf shape)."""
    return jax.tree.map(lambda x: np.asarray(x)[i], tree)


@functools.cache
def _placer(env: envs.NavEnv):
    def placed(state, xy, yaw, goal, time):
        data = state.pipeline_state
        mocap = data.mocap_pos.at[env._goal_mocap, :2].set(goal)
        data = data.replace(qpos=env._initial_qpos(xy, yaw), qvel=jp.zeros_like(data.qvel), mocap_pos=mocap, time=time)
        return state.replace(pipeline_state=mjx.forward(env.mjx_model, data))

    return jax.jit(placed)


def place(env: envs.NavEnv, state, x: float, y: float, yaw: float, goal=None, step_count: int = 0):
    """The state with the robot put at (x, y, yaw), the goal moved, and the step counter set."""
    goal = np.asarray(state.pipeline_state.mocap_pos)[env._goal_mocap, :2] if goal is None else goal
    f32 = lambda v: np.asarray(v, np.float32)
    return _placer(env)(state, f32([x, y]), f32(yaw), f32(goal), f32(step_count * env.config.control_dt))


def to_mujoco(env: envs.NavEnv, data) -> mujoco.MjData:
    """A CPU MjData holding the same qpos and mocap poses, with MuJoCo's own kinematics."""
    d = mujoco.MjData(env.mj_model)
    d.qpos[:] = np.asarray(data.qpos)
    d.mocap_pos[:] = np.asarray(data.mocap_pos)
    d.mocap_quat[:] = np.asarray(data.mocap_quat)
    mujoco.mj_forward(env.mj_model, d)
    return d


# The training tests' runs: the empty arena, 1,600 env steps (two calls of the test preset).
TINY = {"env_name": "empty", "total_env_steps": 1_600, "env.max_steps": 60}
# TINY irm_td3, a checkpoint after each call, updates from the second call on (learning_starts
# is one step past the first); as the command's words, `python -m irm_nav.train TINY_RUN_WORDS`
TINY_RUN = {**TINY, "checkpoint_every_s": 0.0, "eval.every_calls": 0, "agent.learning_starts": 801}
TINY_RUN_WORDS = ["PRESET=test", *(f"{field}={value}" for field, value in TINY_RUN.items())]


def tiny_run_config(**overrides) -> TrainConfig:
    """The config of TINY_RUN with `overrides`."""
    return make_config("test", **{**TINY_RUN, **overrides})


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory):
    """(run folder, config) of `tiny_run_config()` as `python -m irm_nav.train` leaves it: for
    the evaluation and render tools, the uninterrupted run that tests/test_train.py compares
    a killed and resumed one with, and the first of its two identical runs."""
    config = tiny_run_config()
    out = tmp_path_factory.mktemp("runs")
    run(config, out=out, progress=False)
    return out / run_name(config), config


# The small sweep of tests/test_sweep.py, which tests/test_ray_sweep.py runs again on Ray
# and compares cell by cell: one program, td3 with two actor learning rates x 2 seeds,
# vmapped together, also tested on held-out mazes.
SMALL_SWEEP = ["--quick", "NAME=ci", "METHODS=td3", "SCENES=empty", "agent.actor_lr=0.001|0.003", "env.max_steps=30",
               "STEPS=800", "EPISODES=12", "TRACE=2", "BOOTSTRAP=100", "EVAL_SCENES=procedural_maze:test"]
SMALL_SWEEP_CELLS = ["empty-dense-td3-agent.actor_lr=0.001", "empty-dense-td3-agent.actor_lr=0.003"]


class SweepRun(NamedTuple):
    args: list[str]  # SMALL_SWEEP with its OUT=
    folder: Path  # OUT/NAME
    result: dict  # what sweep.main returned
    cells: dict  # cell id -> its record as the run wrote it (tests may change the folder later)


@pytest.fixture(scope="session")
def small_sweep(tmp_path_factory) -> SweepRun:
    out = tmp_path_factory.mktemp("sweep")
    args = [*SMALL_SWEEP, f"OUT={out}"]
    result = sweep.main(args)
    folder = out / "ci"
    cells = {i: json.loads((folder / "cells" / f"{i}.json").read_text()) for i in SMALL_SWEEP_CELLS}
    return SweepRun(args, folder, result, cells)
