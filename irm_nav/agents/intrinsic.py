"""Intrinsic reward mechanism (IRM): ICM, REM, their combination, and the bonus's size.

- ICM (intrinsic curiosity module): encoder phi, inverse model (phi(s), phi(s')) -> a,
  forward model (phi(s), a) -> phi(s'); raw reward 0.5 * ||f(phi(s), a) - phi(s')||^2 (a
  constant factor, the original's eta, would cancel in the normalisation below).
- REM (randomness enhanced module, like RND): a fixed random target network and a trained
  predictor on the next observation; raw reward = their mean squared disagreement.
- Inputs (`intrinsic.inputs`). Observations are normalised by running mean / std and
  clipped to [-5, 5]. The observation ends with the previous command, which in s' IS the
  action a: read there, ICM's inverse model reads a off s' (its encoder then learns nothing
  about what the robot controls) and REM's novelty becomes novelty of actions. In s the
  same slots hold the command before a, the only proxy for the robot's velocity (which
  lags the command). So by default (`no_echo`) the modules read s whole and s' with its
  command slots holding s's: the echo of a is gone from s' while the velocity proxy stays
  in s. `no_command` leaves the slots out of both (the forward model then cannot know the
  velocity: an irreducible error, a noisy-TV term); `full` keeps the echo.
- Normalisation. Each module's raw reward is divided by the running std of its own
  discounted intrinsic return (as in RND), so the two signals share a unit scale. The
  statistics start at `learning_starts` (the untrained modules' rewards never enter them)
  and forget: each holds about the last `intrinsic.norm_window` samples (0: all since the
  start), so the normalised reward stays on its scale as the modules learn. The combination is

      r_hat = (r_icm + r_rem + sqrt(r_icm * r_rem)) / 3

  (the geometric mean is large only where BOTH modules find the experience new; the
  average keeps r_hat on one signal's scale). The paper gives no formula we could copy;
  this is our choice, stated here.
- Unit (`intrinsic.unit`). With "extrinsic" (the default) the bonus is b = r_hat * sigma_ext,
  sigma_ext the running std of the discounted EXTERNAL return (same discount and window, per
  environment, restarted at episode ends), so b is on the task reward's scale whatever its
  units (+-100 terminals, dense or sparse). With "raw" b = r_hat, about 1 % of the +-100 task
  reward: the literal r_ext + w * r_int. The external reward itself is never rescaled.
- Size. The critic learns from r_ext + w * b. With `intrinsic.share` s > 0 the weight w is
  set at every step so that the weighted bonus is the share s of the reward's magnitude,
  mean|w b| / (mean|r_ext| + mean|w b|) = s over the same window: w = s / (1 - s) *
  mean|r_ext| / mean|b|. That is what makes ICM+TD3 and IRM+TD3 comparable: at one fixed w
  their bonuses differ in size. With s = 0, w = `intrinsic.weight`. Either way w can decay
  linearly to 0 (`intrinsic.schedule=linear`). The agent gives no bonus before
  `learning_starts` (off_policy.py).
- The goal is not a loss (`intrinsic.episodic`, `intrinsic.centred`). A positive bonus that
  stops at episode ends makes reaching the goal forfeit the bonus stream the episode would
  have collected (about w * b / (1 - gamma) per step of it). Two fixes: non-episodic (RND's):
  the module returns run on across episodes and the agent learns the bonus with its own
  value head that bootstraps across episode ends (`episodic=false value=separate`, td3.py);
  centred: b less its running mean, so that the stream an episode gives up is worth zero in
  expectation (`centred=true`). The episodic, uncentred form is the paper's ("intrinsic
  rewards stop accumulating at episode end").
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
    critic learns r_ext + w(t) * b, b the bonus in units of the external return's std."""

    modules: tuple[Literal["icm", "rem"], ...] = ()  # the modules whose rewards make the bonus (icm_td3: icm; irm_td3: icm,rem); none: no bonus
    share: Traced = 0.0  # s > 0: w is set so that |w b| is this share of the reward's magnitude; 0: w = weight
    weight: Traced = 0.1  # w, when share is 0: the bonus's size as a fraction of the external return's std
    unit: Literal["extrinsic", "raw"] = "extrinsic"  # raw: b is the normalised r_int itself (~1 % of +-100)
    schedule: Literal["constant", "linear"] = "constant"  # linear: w decays to 0 over decay_steps
    decay_steps: int = 0  # env steps (all environments together) of the linear decay
    episodic: bool = True  # False: intrinsic returns run on across episodes (needs value=separate)
    centred: bool = False  # b less its running mean: ending an episode gives up no bonus in expectation
    value: Literal["shared", "separate"] = "shared"  # separate: a second critic output learns the bonus
    reward: Literal["stored", "recomputed"] = "stored"  # recomputed: from the current modules at each replay
    inputs: Literal["no_echo", "no_command", "full"] = "no_echo"  # no_echo: s' carries s's command slots; no_command: neither has them
    norm_window: int = 10_000  # samples (env steps) the running statistics hold, about; 0: all since learning started
    lr: Traced = 3e-4
    icm_beta: Traced = 0.2  # ICM loss: (1 - beta) * inverse + beta * forward
    gamma: Traced = 0.99  # discount of the returns whose running stds normalise the rewards; of the intrinsic head
    hidden: tuple[int, ...] = (256, 256)  # ICM and REM networks
    features: int = 64  # ICM's encoding and REM's output

    def check(self) -> None:
        require(len(set(self.modules)) == len(self.modules), f"modules lists a module twice: {self.modules}")
        require(0 <= self.share < 1, f"share must be in [0, 1), got {self.share}")
        require(self.weight >= 0, f"weight must be >= 0, got {self.weight}")
        require(0 < self.lr < math.inf, f"lr must be > 0, got {self.lr}")
        require(0 <= self.icm_beta <= 1, f"icm_beta must be in [0, 1], got {self.icm_beta}")
        require(self.norm_window >= 0, f"norm_window must be >= 0, got {self.norm_window}")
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
    ext_return_rms: RunningMeanStd  # of the discounted external return: the bonus's unit
    bonus_rms: RunningMeanStd  # of the uncentred bonus b (its mean centres it)
    bonus_abs_rms: RunningMeanStd  # of |b| as given (the share's denominator)
    ext_abs_rms: RunningMeanStd  # of |r_ext| per step (the share's numerator)
    icm_return: jp.ndarray  # (num_envs,) discounted intrinsic return of the running episode
    rem_return: jp.ndarray
    ext_return: jp.ndarray  # (num_envs,) discounted external return of the running episode


class Intrinsic:
    """Builds, rewards and trains the ICM and/or REM of one agent."""

    def __init__(self, config: IntrinsicConfig, obs_size: int, action_size: int, command_slots: tuple[int, ...] = (),
                 axis_name: str | None = None):
        """`command_slots`: the observation's previous-command slots (the env's `command_slots`)."""
        self.config, self.axis_name = config, axis_name
        self.use_icm, self.use_rem = "icm" in config.modules, "rem" in config.modules
        self.obs_size, self.action_size = obs_size, action_size
        self.command = jp.asarray(command_slots, jp.int32)
        kept = [i for i in range(obs_size) if i not in command_slots] if config.inputs == "no_command" else list(range(obs_size))
        self.kept = jp.asarray(kept, jp.int32)
        self.input_size = len(kept)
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
            bonus_rms=RunningMeanStd.create(),
            bonus_abs_rms=RunningMeanStd.create(),
            ext_abs_rms=RunningMeanStd.create(),
            icm_return=zeros,
            rem_return=zeros,
            ext_return=zeros,
        )

    def inputs(self, state: IntrinsicState, obs: jp.ndarray, next_obs: jp.ndarray) -> tuple[jp.ndarray, jp.ndarray]:
        """What the modules read of (s, s'): normalised, clipped; with `no_echo` s' holds s's
        command slots, with `no_command` neither has them."""
        x, x_next = state.obs_rms.normalize(obs), state.obs_rms.normalize(next_obs)
        if self.config.inputs == "no_echo" and self.command.size:
            x_next = x_next.at[..., self.command].set(x[..., self.command])
        return x[..., self.kept], x_next[..., self.kept]

    def raw_rewards(self, state: IntrinsicState, obs, action, next_obs) -> tuple[jp.ndarray, jp.ndarray]:
        """Unnormalised (ICM, REM) rewards of transitions; zeros for a module not in use."""
        x, x_next = self.inputs(state, obs, next_obs)
        zero = jp.zeros(obs.shape[:-1])
        icm = rem = zero
        if self.use_icm:
            phi_next, phi_next_pred, _ = self.icm.apply(state.icm_params, x, action, x_next)
            icm = 0.5 * jp.sum(jp.square(phi_next_pred - phi_next), axis=-1)
        if self.use_rem:
            rem = losses.rem_error(state.rem_params, state.rem_target, self.rem.apply, x_next)
        return icm, rem

    def unit(self, state: IntrinsicState) -> jp.ndarray:
        """What one unit of r_hat is worth in the bonus: the external return's running std, or 1."""
        return jp.sqrt(state.ext_return_rms.var + 1e-8) if self.config.unit == "extrinsic" else jp.ones(())

    def _bonus(self, state: IntrinsicState, icm, rem) -> tuple[jp.ndarray, jp.ndarray]:
        """(the bonus as given, the uncentred bonus) of raw rewards under `state`'s statistics."""
        icm_hat, rem_hat = icm / jp.sqrt(state.icm_return_rms.var + 1e-8), rem / jp.sqrt(state.rem_return_rms.var + 1e-8)
        uncentred = self.unit(state) * self.combine(icm_hat, rem_hat)
        return (uncentred - state.bonus_rms.mean if self.config.centred else uncentred), uncentred

    def bonus(self, state: IntrinsicState, obs, action, next_obs) -> jp.ndarray:
        """The bonus of transitions under the current modules and statistics (no update):
        what `collect` would give them now. For rewards recomputed when a batch is replayed."""
        return self._bonus(state, *self.raw_rewards(state, obs, action, next_obs))[0]

    def weight(self, state: IntrinsicState, hyper) -> jp.ndarray:
        """w before its schedule: `intrinsic.weight`, or with `intrinsic.share` s > 0 the w
        that makes mean|w b| the share s of mean|r_ext| + mean|w b| (over the statistics' window)."""
        ratio = state.ext_abs_rms.mean / jp.maximum(state.bonus_abs_rms.mean, 1e-8)
        held = hyper.share / jp.maximum(1.0 - hyper.share, 1e-6) * ratio
        return jp.where(hyper.share > 0, held, hyper.weight)

    def collect(self, state: IntrinsicState, obs, action, next_obs, done, reward_ext, hyper, active):
        """Bonuses (num_envs,) of the transitions just collected (unweighted: the agent applies
        w); updates the running statistics with them where `active` (learning has started)."""
        icm, rem = self.raw_rewards(state, obs, action, next_obs)
        icm_return = state.icm_return * hyper.gamma + icm
        rem_return = state.rem_return * hyper.gamma + rem
        ext_return = state.ext_return * hyper.gamma + reward_ext
        window = self.config.norm_window

        def updated(rms: RunningMeanStd, batch) -> RunningMeanStd:
            new = rms.update(batch, self.axis_name, window)
            return jax.tree.map(lambda n, o: jp.where(active, n, o), new, rms)

        stats = state.replace(
            icm_return_rms=updated(state.icm_return_rms, icm_return),
            rem_return_rms=updated(state.rem_return_rms, rem_return),
            ext_return_rms=updated(state.ext_return_rms, ext_return),
        )
        bonus, uncentred = self._bonus(stats, icm, rem)
        alive = 1.0 - done
        intrinsic_alive = alive if self.config.episodic else jp.ones_like(alive)
        state = stats.replace(
            obs_rms=state.obs_rms.update(next_obs, self.axis_name),
            bonus_rms=updated(state.bonus_rms, uncentred),
            bonus_abs_rms=updated(state.bonus_abs_rms, jp.abs(bonus)),
            ext_abs_rms=updated(state.ext_abs_rms, jp.abs(reward_ext)),
            icm_return=icm_return * intrinsic_alive,
            rem_return=rem_return * intrinsic_alive,
            ext_return=ext_return * alive,  # the task's return is episodic whatever the bonus's is
        )
        metrics = {
            "intrinsic/icm_raw": jp.mean(icm),
            "intrinsic/rem_raw": jp.mean(rem),
            "intrinsic/icm": jp.mean(icm / jp.sqrt(stats.icm_return_rms.var + 1e-8)),
            "intrinsic/rem": jp.mean(rem / jp.sqrt(stats.rem_return_rms.var + 1e-8)),
            "intrinsic/unit": self.unit(stats),
        }
        return bonus, state, metrics

    def combine(self, icm_hat, rem_hat):
        if self.use_icm and self.use_rem:
            return (icm_hat + rem_hat + jp.sqrt(jp.maximum(icm_hat * rem_hat, 0.0))) / 3.0
        return icm_hat if self.use_icm else rem_hat

    def update(self, state: IntrinsicState, obs, action, next_obs, hyper):
        """One Adam step of each module in use on a replay batch."""
        x, x_next = self.inputs(state, obs, next_obs)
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
