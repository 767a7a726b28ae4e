"""A run folder of `python -m irm_nav.train`: its config.json and orbax checkpoints, loaded
back into a trainer and a training state (for evaluation, videos, resuming tools)."""

from __future__ import annotations

from pathlib import Path

import jax

from irm_nav.training.checkpoint import Checkpointer, load_config
from irm_nav.typed_config import ConfigError, replace_checked
from irm_nav.training.config import config_from_json
from irm_nav.training.make import make_train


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
