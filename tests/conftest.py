"""Shared, session-scoped environments and compiled functions: each is built and jitted once."""

from __future__ import annotations

import functools
import tempfile
from typing import NamedTuple

import jax
import mujoco
import numpy as np
import pytest
from jax import numpy as jp
from mujoco import mjx

from irm_nav import envs, train

# Identical programs built by different tests (each training run rebuilds its step) compile once.
jax.config.update("jax_compilation_cache_dir", tempfile.mkdtemp(prefix="irm_nav_jax_cache_"))
jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)


class Compiled(NamedTuple):
    env: envs.NavEnv
    reset: callable  # key -> State
    step: callable  # (State, action) -> State
    reset_batch: callable  # keys (N, 2) -> State with a leading batch axis
    lidar: callable  # (Data, key) -> per-beam ranges


@functools.cache
def compiled(name: str = "static_maze", **overrides) -> Compiled:
    env = envs.make(name, **overrides)
    return Compiled(env, jax.jit(env.reset), jax.jit(env.step), jax.jit(jax.vmap(env.reset)), jax.jit(env.lidar_ranges))


@pytest.fixture(scope="session")
def get_env():
    """`get_env(name, **overrides)` -> Compiled, cached for the whole session."""
    return compiled


def place(env: envs.NavEnv, state, x: float, y: float, yaw: float, goal=None, step_count: int = 0):
    """The state with the robot put at (x, y, yaw), the goal moved, and the step counter set."""
    data = state.pipeline_state
    qpos = env._initial_qpos(jp.array([x, y], jp.float32), jp.float32(yaw))
    mocap = data.mocap_pos if goal is None else data.mocap_pos.at[env._goal_mocap, :2].set(jp.asarray(goal, jp.float32))
    data = data.replace(qpos=qpos, qvel=jp.zeros_like(data.qvel), mocap_pos=mocap, time=jp.float32(step_count * env.config.control_dt))
    return state.replace(pipeline_state=mjx.forward(env.mjx_model, data))


def to_mujoco(env: envs.NavEnv, data) -> mujoco.MjData:
    """A CPU MjData holding the same qpos and mocap poses, with MuJoCo's own kinematics."""
    d = mujoco.MjData(env.mj_model)
    d.qpos[:] = np.asarray(data.qpos)
    d.mocap_pos[:] = np.asarray(data.mocap_pos)
    d.mocap_quat[:] = np.asarray(data.mocap_quat)
    mujoco.mj_forward(env.mj_model, d)
    return d


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory):
    """(run folder, config) of a td3 run of one call on the empty arena, checkpointed as
    `python -m irm_nav.train` leaves it: for the evaluation and render tools."""
    config = train.make_config("test", env="empty", algo="td3", total_env_steps=800, eval_episodes=16, env_overrides=("max_steps=40",))
    out = tmp_path_factory.mktemp("runs")
    train.run(config, out=out, progress=False)
    return out / train.run_name(config), config
