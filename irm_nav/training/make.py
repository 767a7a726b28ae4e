"""The one place that chooses between one device and data-parallel devices."""

from __future__ import annotations

from irm_nav import envs
from irm_nav.training import distributed
from irm_nav.training.config import TrainConfig
from irm_nav.training.trainer import Trainer, device_trainer


def make_train(config: TrainConfig, env: envs.NavEnv | None = None) -> Trainer:
    """The trainer of `config`: on one device, or data-parallel over `config.devices`
    (environments and replay buffer split, gradients averaged: irm_nav.training.distributed)."""
    if config.devices > 1:
        return distributed.data_parallel(config, env)
    return device_trainer(config, env)
