"""Intrinsic reward mechanism (IRM): ICM, REM and their combination.

- ICM (intrinsic curiosity module): encoder phi, inverse model (phi(s), phi(s')) -> a,
  forward model (phi(s), a) -> phi(s'); reward eta * 0.5 * ||f(phi(s), a) - phi(s')||^2.
- REM (randomness enhanced module, like RND): a fixed random target network and a trained
  predictor on the normalised next observation; reward = their mean squared disagreement.
- Observations are normalised by running mean / std and clipped to [-5, 5] for both
  modules; each module's reward is divided by a running std of its discounted intrinsic
  return (as in RND), so the two signals live on the same scale.
- IRM, the paper's third signal derived from the first two. We use

      r_irm = (r_icm + r_rem + sqrt(r_icm * r_rem)) / 3

  on the normalised signals: the geometric mean is large only where BOTH modules find the
  experience new (an unpredictable transition in a rarely seen state), which is the region
  an agent stuck in a local optimum of a maze most needs to leave; it has the same units
  as its inputs, so the average keeps r_irm on the scale of one signal and the weight
  `intrinsic_weight` means the same for `icm_td3` and `irm_td3`. The paper does not give
  its formula in a form we could copy; this is our choice, stated here.
- Data-parallel training (a mesh axis name): statistics and gradients are averaged over
  the devices, so the normalisers and both modules stay equal on every device.
- Episodic: the discounted intrinsic return restarts at every episode end, and in the
  agents' targets intrinsic reward is cut at terminals like the external one.
"""

from __future__ import annotations

from typing import NamedTuple, Sequence

import flax.linen as nn
import jax
import optax
from flax import struct
from jax import numpy as jp

from irm_nav import collectives
from irm_nav.agents import losses
from irm_nav.agents.networks import MLP

OBS_CLIP = 5.0


class RunningMeanStd(NamedTuple):
    """Mean and variance over everything seen so far (parallel Welford updates)."""

    mean: jp.ndarray
    var: jp.ndarray
    count: jp.ndarray

    @classmethod
    def create(cls, shape=()) -> "RunningMeanStd":
        return cls(jp.zeros(shape), jp.ones(shape), jp.full((), 1e-4))

    def update(self, batch: jp.ndarray, axis_name: str | None = None) -> "RunningMeanStd":
        """Adds `batch`; with an axis name, the batches of all devices (of equal size)."""
        batch = batch.reshape(-1, *self.mean.shape)
        b_mean = collectives.mean(jp.mean(batch, axis=0), axis_name)
        b_var = collectives.mean(jp.mean(jp.square(batch - b_mean), axis=0), axis_name)
        b_count = collectives.total(batch.shape[0], axis_name)
        total = self.count + b_count
        delta = b_mean - self.mean
        mean = self.mean + delta * b_count / total
        m2 = self.var * self.count + b_var * b_count + jp.square(delta) * self.count * b_count / total
        return RunningMeanStd(mean, m2 / total, total)

    def normalize(self, x: jp.ndarray, clip: float = OBS_CLIP) -> jp.ndarray:
        return jp.clip((x - self.mean) / jp.sqrt(self.var + 1e-8), -clip, clip)


class ICM(nn.Module):
    hidden: Sequence[int]
    features: int
    action_size: int

    def setup(self):
        self.encoder = MLP((*self.hidden, self.features))
        self.forward_model = MLP((*self.hidden, self.features))
        self.inverse_model = MLP((*self.hidden, self.action_size))

    def __call__(self, obs, action, next_obs):
        phi, phi_next = self.encoder(obs), self.encoder(next_obs)
        phi_next_pred = self.forward_model(jp.concatenate([phi, action], axis=-1))
        action_pred = jp.tanh(self.inverse_model(jp.concatenate([phi, phi_next], axis=-1)))
        return phi_next, phi_next_pred, action_pred


class IntrinsicConfig(NamedTuple):
    """Static (shape-fixing) part of the intrinsic module's configuration."""

    use_icm: bool
    use_rem: bool
    hidden: tuple[int, ...] = (256, 256)
    features: int = 64


@struct.dataclass
class IntrinsicState:
    icm_params: dict
    icm_opt: optax.OptState
    rem_params: dict
    rem_target: dict  # fixed at initialisation, never updated
    rem_opt: optax.OptState
    obs_rms: RunningMeanStd
    icm_return_rms: RunningMeanStd
    rem_return_rms: RunningMeanStd
    icm_return: jp.ndarray  # (num_envs,) discounted intrinsic return of the running episode
    rem_return: jp.ndarray


class IntrinsicHyper(NamedTuple):
    """Traced scalars (can be vmapped over)."""

    lr: jp.ndarray
    beta: jp.ndarray  # ICM loss weight of the forward model
    eta: jp.ndarray  # ICM reward scale
    gamma: jp.ndarray  # discount of the intrinsic return used for its running std


class Intrinsic:
    """Builds, rewards and trains the ICM and/or REM of one agent."""

    def __init__(self, config: IntrinsicConfig, obs_size: int, action_size: int, axis_name: str | None = None):
        self.config, self.axis_name = config, axis_name
        self.obs_size, self.action_size = obs_size, action_size
        self.icm = ICM(config.hidden, config.features, action_size)
        # predictor and target share one architecture; only their (random) initial params differ
        self.rem = MLP((*config.hidden, config.features))

    def _optimizer(self, lr):
        return optax.inject_hyperparams(optax.adam)(learning_rate=lr)

    def init(self, key: jax.Array, num_envs: int, hyper: IntrinsicHyper) -> IntrinsicState:
        k_icm, k_rem, k_target = jax.random.split(key, 3)
        obs = jp.zeros((1, self.obs_size))
        icm_params = self.icm.init(k_icm, obs, jp.zeros((1, self.action_size)), obs)
        rem_params = self.rem.init(k_rem, obs)
        rem_target = self.rem.init(k_target, obs)
        opt = self._optimizer(hyper.lr)
        return IntrinsicState(
            icm_params=icm_params,
            icm_opt=opt.init(icm_params),
            rem_params=rem_params,
            rem_target=rem_target,
            rem_opt=opt.init(rem_params),
            obs_rms=RunningMeanStd.create((self.obs_size,)),
            icm_return_rms=RunningMeanStd.create(),
            rem_return_rms=RunningMeanStd.create(),
            icm_return=jp.zeros(num_envs),
            rem_return=jp.zeros(num_envs),
        )

    def raw_rewards(self, state: IntrinsicState, obs, action, next_obs, eta) -> tuple[jp.ndarray, jp.ndarray]:
        """Unnormalised (ICM, REM) rewards of transitions; zeros for a module not in use."""
        norm_obs, norm_next = state.obs_rms.normalize(obs), state.obs_rms.normalize(next_obs)
        zero = jp.zeros(obs.shape[:-1])
        icm = rem = zero
        if self.config.use_icm:
            phi_next, phi_next_pred, _ = self.icm.apply(state.icm_params, norm_obs, action, norm_next)
            icm = eta * 0.5 * jp.sum(jp.square(phi_next_pred - phi_next), axis=-1)
        if self.config.use_rem:
            rem = losses.rem_error(state.rem_params, state.rem_target, self.rem.apply, norm_next)
        return icm, rem

    def collect(self, state: IntrinsicState, obs, action, next_obs, done, hyper: IntrinsicHyper):
        """Intrinsic rewards (num_envs,) of the transitions just collected, normalised by the
        running std of each module's episodic intrinsic return; updates the statistics."""
        icm, rem = self.raw_rewards(state, obs, action, next_obs, hyper.eta)
        icm_return = state.icm_return * hyper.gamma + icm
        rem_return = state.rem_return * hyper.gamma + rem
        icm_rms = state.icm_return_rms.update(icm_return, self.axis_name)
        rem_rms = state.rem_return_rms.update(rem_return, self.axis_name)
        icm_hat = icm / jp.sqrt(icm_rms.var + 1e-8)
        rem_hat = rem / jp.sqrt(rem_rms.var + 1e-8)
        reward = self.combine(icm_hat, rem_hat)
        alive = 1.0 - done  # the intrinsic return stops accumulating at the episode's end
        state = state.replace(
            obs_rms=state.obs_rms.update(next_obs, self.axis_name),
            icm_return_rms=icm_rms,
            rem_return_rms=rem_rms,
            icm_return=icm_return * alive,
            rem_return=rem_return * alive,
        )
        return reward, state, {"intrinsic/icm": jp.mean(icm_hat), "intrinsic/rem": jp.mean(rem_hat)}

    def combine(self, icm_hat, rem_hat):
        if self.config.use_icm and self.config.use_rem:
            return (icm_hat + rem_hat + jp.sqrt(jp.maximum(icm_hat * rem_hat, 0.0))) / 3.0
        return icm_hat if self.config.use_icm else rem_hat

    def update(self, state: IntrinsicState, obs, action, next_obs, hyper: IntrinsicHyper):
        """One Adam step of each module in use on a replay batch."""
        norm_obs, norm_next = state.obs_rms.normalize(obs), state.obs_rms.normalize(next_obs)
        opt = self._optimizer(hyper.lr)
        metrics = {}
        if self.config.use_icm:
            (loss, parts), grads = jax.value_and_grad(losses.icm_loss, has_aux=True)(
                state.icm_params, self.icm.apply, norm_obs, action, norm_next, hyper.beta
            )
            updates, icm_opt = opt.update(collectives.mean(grads, self.axis_name), state.icm_opt)
            state = state.replace(icm_params=optax.apply_updates(state.icm_params, updates), icm_opt=icm_opt)
            metrics.update({"loss/icm": loss, **parts})
        if self.config.use_rem:
            loss, grads = jax.value_and_grad(losses.rem_loss)(state.rem_params, state.rem_target, self.rem.apply, norm_next)
            updates, rem_opt = opt.update(collectives.mean(grads, self.axis_name), state.rem_opt)
            state = state.replace(rem_params=optax.apply_updates(state.rem_params, updates), rem_opt=rem_opt)
            metrics["loss/rem"] = loss
        return state, metrics
