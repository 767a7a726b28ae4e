"""Intrinsic reward mechanism (IRM): ICM, REM, their combination, and the bonus's scale.

- ICM (intrinsic curiosity module): encoder phi, inverse model (phi(s), phi(s')) -> a,
  forward model (phi(s), a) -> phi(s'); reward eta * 0.5 * ||f(phi(s), a) - phi(s')||^2.
- REM (randomness enhanced module, like RND): a fixed random target network and a trained
  predictor on the normalised next observation; reward = their mean squared disagreement.
- Inputs. Observations are normalised by running mean / std and clipped to [-5, 5]; the
  modules read the features the agent lists (`inputs`). The observation ends with the
  previous command, which in s' IS the action a: with it, ICM's inverse model reads a off
  s' and its encoder learns nothing about what the robot controls, and REM's novelty
  becomes novelty of actions. So by default (`intrinsic.inputs=no_command`) both modules
  leave those slots out.
- Normalisation. Each module's raw reward is divided by the running std of its own
  discounted intrinsic return (as in RND), so the two signals share a unit scale; the
  combination is

      r_hat = (r_icm + r_rem + sqrt(r_icm * r_rem)) / 3

  (the geometric mean is large only where BOTH modules find the experience new; the
  average keeps r_hat on one signal's scale, so the weight means the same for `icm_td3`
  and `irm_td3`). The paper does not give its formula in a form we could copy; this is our
  choice, stated here.
- Scale (`intrinsic.scale`). With "extrinsic" (the default) the bonus is
  r_hat * sigma_ext, sigma_ext the running std of the discounted EXTERNAL return (same
  discount, per environment, restarted at episode ends): the bonus's discounted return then
  has about sigma_ext's spread, and `intrinsic.weight` w sets the ratio of the two. The
  critic learns from r_ext + w * bonus, so w = 0.1 means "a tenth of the task reward's
  scale", whatever the reward's units (+-100 terminals, dense or sparse). With "none" the
  bonus is r_hat itself, about 1 % of the +-100 task reward: the literal r_ext + w * r_int.
  The external reward itself is never rescaled, so methods without the bonus train exactly
  as before. The agent gives no bonus before `learning_starts` (off_policy.py): the modules
  are untrained then, and the normalisers' first estimates, from a few steps of returns,
  would inflate the first bonuses many times over.
- Episodic or not (`intrinsic.episodic`). Episodic: the module returns restart at
  every episode end, and the agent's targets cut the bonus at terminals like the external
  reward (the paper's "intrinsic rewards stop accumulating at episode end"). Non-episodic
  (RND's choice): the returns run on across episodes, and the agent learns the bonus with
  its own value head that bootstraps across episode ends (see td3.py).
- Data-parallel training (a mesh axis name): statistics and gradients are averaged over
  the devices, so the normalisers and both modules stay equal on every device.
"""

from __future__ import annotations

import math
from typing import Literal, Sequence

import flax.linen as nn
import jax
import optax
from flax import struct
from jax import numpy as jp

from irm_nav.agents import collectives, losses
from irm_nav.agents.common import RunningMeanStd, adam
from irm_nav.agents.networks import MLP
from irm_nav.typed_config import Traced, group, require


@group
class IntrinsicConfig:
    """The intrinsic bonus of an off-policy agent (`intrinsic.` on the command line): the
    critic learns r_ext + w(t) * bonus, the bonus in units of the external return's running std."""

    modules: tuple[Literal["icm", "rem"], ...] = ()  # the modules whose rewards make the bonus (icm_td3: icm; irm_td3: icm,rem); empty: none
    weight: Traced = 0.1  # w: the bonus's scale as a fraction of the external return's
    scale: Literal["extrinsic", "none"] = "extrinsic"  # none: the bonus is the normalised r_int itself (~1 % of +-100)
    schedule: Literal["constant", "linear"] = "constant"  # linear: w decays to 0 over decay_steps
    decay_steps: int = 0  # env steps (all environments together) of the linear decay
    episodic: bool = True  # False: intrinsic returns run on across episodes (needs value=separate)
    value: Literal["shared", "separate"] = "shared"  # separate: a second critic output learns the bonus
    reward: Literal["stored", "recomputed"] = "stored"  # recomputed: from the current modules at each replay
    inputs: Literal["no_command", "full"] = "no_command"  # no_command: ICM / REM skip the previous-command slots
    lr: Traced = 3e-4
    icm_beta: Traced = 0.2  # ICM loss: (1 - beta) * inverse + beta * forward
    icm_eta: Traced = 0.01  # ICM reward scale (before normalisation)
    gamma: Traced = 0.99  # discount of the returns whose running stds scale the bonus; of the intrinsic head
    hidden: tuple[int, ...] = (256, 256)  # ICM and REM networks
    features: int = 64  # ICM's encoding and REM's output

    def check(self) -> None:
        require(len(set(self.modules)) == len(self.modules), f"modules lists a module twice: {self.modules}")
        require(self.weight >= 0, f"weight must be >= 0, got {self.weight}")
        require(0 < self.lr < math.inf, f"lr must be > 0, got {self.lr}")
        require(0 <= self.icm_beta <= 1, f"icm_beta must be in [0, 1], got {self.icm_beta}")
        require(len(self.hidden) >= 1 and min(self.hidden) >= 1, f"hidden must list positive layer sizes, got {self.hidden}")
        require(self.schedule == "constant" or self.decay_steps >= 1, f"schedule=linear needs decay_steps >= 1, got {self.decay_steps}")
        require(self.episodic or self.value == "separate", "episodic=false needs value=separate: a non-episodic bonus needs its own value head")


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
    ext_return_rms: RunningMeanStd  # of the discounted external return: the bonus's scale
    icm_return: jp.ndarray  # (num_envs,) discounted intrinsic return of the running episode
    rem_return: jp.ndarray
    ext_return: jp.ndarray  # (num_envs,) discounted external return of the running episode


class Intrinsic:
    """Builds, rewards and trains the ICM and/or REM of one agent."""

    def __init__(self, config: IntrinsicConfig, obs_size: int, action_size: int, inputs: tuple[int, ...] | None = None,
                 axis_name: str | None = None):
        """`inputs`: the observation features the modules read (None: all)."""
        self.config, self.axis_name = config, axis_name
        self.use_icm, self.use_rem = "icm" in config.modules, "rem" in config.modules
        self.obs_size, self.action_size = obs_size, action_size
        self.inputs = None if inputs is None else jp.asarray(inputs, jp.int32)
        self.input_size = obs_size if inputs is None else len(inputs)
        self.icm = ICM(tuple(config.hidden), config.features, action_size)
        # predictor and target share one architecture; only their (random) initial params differ
        self.rem = MLP((*config.hidden, config.features))

    def init(self, key: jax.Array, num_envs: int, hyper) -> IntrinsicState:
        k_icm, k_rem, k_target = jax.random.split(key, 3)
        x = jp.zeros((1, self.input_size))
        icm_params = self.icm.init(k_icm, x, jp.zeros((1, self.action_size)), x)
        rem_params = self.rem.init(k_rem, x)
        rem_target = self.rem.init(k_target, x)
        opt = adam(hyper.lr)
        zeros = jp.zeros(num_envs)
        return IntrinsicState(
            icm_params=icm_params,
            icm_opt=opt.init(icm_params),
            rem_params=rem_params,
            rem_target=rem_target,
            rem_opt=opt.init(rem_params),
            obs_rms=RunningMeanStd.create((self.obs_size,)),
            icm_return_rms=RunningMeanStd.create(),
            rem_return_rms=RunningMeanStd.create(),
            ext_return_rms=RunningMeanStd.create(),
            icm_return=zeros,
            rem_return=zeros,
            ext_return=zeros,
        )

    def _inputs(self, state: IntrinsicState, obs: jp.ndarray) -> jp.ndarray:
        """What the modules read of observations: normalised, clipped, the `inputs` features."""
        x = state.obs_rms.normalize(obs)
        return x if self.inputs is None else x[..., self.inputs]

    def raw_rewards(self, state: IntrinsicState, obs, action, next_obs, eta) -> tuple[jp.ndarray, jp.ndarray]:
        """Unnormalised (ICM, REM) rewards of transitions; zeros for a module not in use."""
        x, x_next = self._inputs(state, obs), self._inputs(state, next_obs)
        zero = jp.zeros(obs.shape[:-1])
        icm = rem = zero
        if self.use_icm:
            phi_next, phi_next_pred, _ = self.icm.apply(state.icm_params, x, action, x_next)
            icm = eta * 0.5 * jp.sum(jp.square(phi_next_pred - phi_next), axis=-1)
        if self.use_rem:
            rem = losses.rem_error(state.rem_params, state.rem_target, self.rem.apply, x_next)
        return icm, rem

    def scale(self, state: IntrinsicState) -> jp.ndarray:
        """What one unit of r_hat is worth in the bonus: the external return's running std, or 1."""
        return jp.sqrt(state.ext_return_rms.var + 1e-8) if self.config.scale == "extrinsic" else jp.ones(())

    def bonus(self, state: IntrinsicState, obs, action, next_obs, eta) -> jp.ndarray:
        """The bonus of transitions under the current modules and statistics (no update):
        what `collect` would give them now. For rewards recomputed when a batch is replayed."""
        icm, rem = self.raw_rewards(state, obs, action, next_obs, eta)
        icm_hat, rem_hat = icm / jp.sqrt(state.icm_return_rms.var + 1e-8), rem / jp.sqrt(state.rem_return_rms.var + 1e-8)
        return self.scale(state) * self.combine(icm_hat, rem_hat)

    def collect(self, state: IntrinsicState, obs, action, next_obs, done, reward_ext, hyper):
        """Bonuses (num_envs,) of the transitions just collected (unweighted: the agent applies
        `intrinsic.weight`); updates the running statistics with them."""
        icm, rem = self.raw_rewards(state, obs, action, next_obs, hyper.icm_eta)
        icm_return = state.icm_return * hyper.gamma + icm
        rem_return = state.rem_return * hyper.gamma + rem
        ext_return = state.ext_return * hyper.gamma + reward_ext
        icm_rms = state.icm_return_rms.update(icm_return, self.axis_name)
        rem_rms = state.rem_return_rms.update(rem_return, self.axis_name)
        ext_rms = state.ext_return_rms.update(ext_return, self.axis_name)
        icm_hat = icm / jp.sqrt(icm_rms.var + 1e-8)
        rem_hat = rem / jp.sqrt(rem_rms.var + 1e-8)
        alive = 1.0 - done
        intrinsic_alive = alive if self.config.episodic else jp.ones_like(alive)
        state = state.replace(
            obs_rms=state.obs_rms.update(next_obs, self.axis_name),
            icm_return_rms=icm_rms,
            rem_return_rms=rem_rms,
            ext_return_rms=ext_rms,
            icm_return=icm_return * intrinsic_alive,
            rem_return=rem_return * intrinsic_alive,
            ext_return=ext_return * alive,  # the task's return is episodic whatever the bonus's is
        )
        scale = self.scale(state)
        metrics = {
            "intrinsic/icm_raw": jp.mean(icm),
            "intrinsic/rem_raw": jp.mean(rem),
            "intrinsic/icm": jp.mean(icm_hat),
            "intrinsic/rem": jp.mean(rem_hat),
            "intrinsic/scale": scale,
        }
        return scale * self.combine(icm_hat, rem_hat), state, metrics

    def combine(self, icm_hat, rem_hat):
        if self.use_icm and self.use_rem:
            return (icm_hat + rem_hat + jp.sqrt(jp.maximum(icm_hat * rem_hat, 0.0))) / 3.0
        return icm_hat if self.use_icm else rem_hat

    def update(self, state: IntrinsicState, obs, action, next_obs, hyper):
        """One Adam step of each module in use on a replay batch."""
        x, x_next = self._inputs(state, obs), self._inputs(state, next_obs)
        opt = adam(hyper.lr)
        metrics = {}
        if self.use_icm:
            (loss, parts), grads = jax.value_and_grad(losses.icm_loss, has_aux=True)(
                state.icm_params, self.icm.apply, x, action, x_next, hyper.icm_beta
            )
            updates, icm_opt = opt.update(collectives.mean(grads, self.axis_name), state.icm_opt)
            state = state.replace(icm_params=optax.apply_updates(state.icm_params, updates), icm_opt=icm_opt)
            metrics.update({"loss/icm": loss, **parts})
        if self.use_rem:
            loss, grads = jax.value_and_grad(losses.rem_loss)(state.rem_params, state.rem_target, self.rem.apply, x_next)
            updates, rem_opt = opt.update(collectives.mean(grads, self.axis_name), state.rem_opt)
            state = state.replace(rem_params=optax.apply_updates(state.rem_params, updates), rem_opt=rem_opt)
            metrics["loss/rem"] = loss
        return state, metrics
