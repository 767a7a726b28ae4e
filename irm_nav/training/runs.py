"""A run folder of `python -m irm_nav.train`: its config.json and orbax checkpoints, loaded
back into a trainer and a training state (`load_run`: for resuming tools), or into the
trained policy alone, playable in another scene or dynamics mode (`load_policy`: for
evaluation, videos, export)."""

from __future__ import annotations

from pathlib import Path
from typing import Callable, NamedTuple

import jax

from irm_nav.training.checkpoint import Checkpointer, load_config
from irm_nav.typed_config import ConfigError, replace_checked
from irm_nav.training.config import config_from_json
from irm_nav.training.make import make_train
from irm_nav.training.trainer import make_env


def load_run(run_dir: str | Path, step: int | None = None, algo: str | None = None, env: str | None = None, **overrides):
    """(trainer, state, step): the run's config with `overrides` (fields by name or dotted
    path) and its checkpoint `step` (default: the latest). One-line errors for a folder
    that is not a run, an algo / env other than the one asked for, and a checkpoint that
    does not fit."""
    run_dir = Path(run_dir)
    config = config_from_json(load_config(run_dir))
    for field, wanted in (("algo", algo), ("env_name", env)):
        if wanted is not None and getattr(config, field) != wanted:
            option = "ALGO" if field == "algo" else "ENV"
            raise ConfigError(f"{run_dir} holds a run of {config.algo} on {config.env_name}, but {option}={wanted} was asked for")
    config = replace_checked(config, **overrides)
    folder = run_dir / "checkpoints"
    if not folder.is_dir():
        raise FileNotFoundError(f"{folder} not found: the run saved no checkpoint")
    trainer = make_train(config)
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
                f"checkpoint {folder / str(step)} does not fit the {config.algo} run on {config.env_name} that "
                f"{run_dir / 'config.json'} describes ({type(error).__name__}); was it copied from another run?"
            ) from None
    finally:
        checkpointer.close()
    return trainer, state, step


class Policy(NamedTuple):
    """A trained policy, apart from the training state it came from."""

    act: Callable  # observation(s) -> action(s) in [-1, 1]: the deterministic policy, its parameters bound
    params: dict  # the trained parameters by module (`agent.params`)
    config: object  # the run's config with the overrides: the env it plays in
    trained: object  # the config it was trained with (config.json)
    env: object  # the NavEnv of `config`
    step: int  # the checkpoint
    env_steps: int  # env steps trained


def load_policy(run_dir: str | Path, step: int | None = None, algo: str | None = None, env: str | None = None, **overrides) -> Policy:
    """The run's deterministic policy and the env of its config with `overrides` (env.* and
    eval.* fields: another dynamics mode, lidar noise, test pairs). The checkpoint is read
    under the config it was trained with, so overrides that change the training envs' state
    (env.dynamics=wheeled) do not stop it from loading; the observation must keep its size."""
    run_dir = Path(run_dir)
    trained = config_from_json(load_config(run_dir))
    wrong = sorted(k for k in overrides if not k.startswith(("env.", "eval.", "env_name")) and k not in ("env", "eval"))
    if wrong:
        raise ConfigError(f"{wrong[0]}: a trained policy keeps its agent and networks; only env.* and eval.* fields may change")
    trainer, state, step = load_run(run_dir, step, algo, env)
    config = replace_checked(trained, **overrides)
    play_env = trainer.env if config.env == trained.env and config.env_name == trained.env_name else make_env(config)
    if play_env.observation_size != trainer.env.observation_size:
        raise ConfigError(f"the overrides change the observation's size ({trainer.env.observation_size} -> {play_env.observation_size}); "
                          "the policy reads the one it was trained on")
    return Policy(trainer.agent.policy(state), trainer.agent.params(state), config, trained, play_env, step, int(state.env_steps))
