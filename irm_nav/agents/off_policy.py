"""Off-policy training iteration shared by ddpg, td3, icm_td3 and irm_td3.

One iteration, all inside jit:
  act in all N environments (policy + decaying Gaussian noise; uniform before
  `learner.learning_starts`) -> step them (auto-reset) -> intrinsic bonuses of the N transitions
  -> fold the last `n_step` steps of each environment into one n-step transition and add
  the N of them to the replay buffer -> `updates_per_step` gradient updates of TD3 (and of
  ICM / REM, on single steps) on batches of `batch_size`, sampled at once and scanned.

The bonus in the critic's targets (agents with ICM / REM; `agents/intrinsic.py` defines it):
  weight w(t) = intrinsic.weight, constant or decaying linearly to 0 over
  `intrinsic.decay_steps` env steps (`intrinsic.schedule`), applied when a batch is used;
  intrinsic.value=shared: one critic learns r_ext + w(t) * bonus (n-step sums, episodic);
  intrinsic.value=separate: a second critic output learns the bonus (td3.py);
  intrinsic.reward=stored: the bonus as computed at collection; recomputed: from the
  current modules and statistics for each replayed batch (one-step bonuses only).

Data-parallel (built with a mesh axis name by `irm_nav.training.distributed`): each of
`config.devices` devices steps num_envs / devices environments into its own replay shard
of buffer_size / devices and samples batch_size / devices from it; the learners average
their gradients over the devices, so parameters stay equal everywhere and each update
follows the gradient of a batch of batch_size. Counts and metrics are summed or averaged
over the devices, so every device reports the same, whole-run figures.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
from flax import struct
from jax import numpy as jp

from irm_nav.agents import collectives
from irm_nav.agents.common import Hyper, episode_metrics, filled, linear_schedule
from irm_nav.agents.intrinsic import Intrinsic, IntrinsicSpec, IntrinsicState
from irm_nav.agents.td3 import TD3, LearnerSpec, LearnerState, TD3Hyper
from irm_nav.envs.wrappers import AutoReset
from irm_nav.agents.replay import Transition, example_transition, make_buffer, n_step


class OffPolicySpec(NamedTuple):
    learner: LearnerSpec
    use_icm: bool = False
    use_rem: bool = False


@struct.dataclass
class OffPolicyState:
    env_state: object  # brax State, batched over environments
    learner: LearnerState
    intrinsic: IntrinsicState | None
    buffer: object  # flashbax buffer state
    window: Transition  # the last n_step single-step transitions of each environment (n, N, ...)
    window_done: jp.ndarray  # (n, N) episode ends in the window
    hyper: Hyper
    rng: jax.Array
    env_steps: jp.ndarray  # int32, all environments together
    episode_return: jp.ndarray  # (N,)
    episode_intrinsic: jp.ndarray  # (N,)
    sigma: jp.ndarray  # (N,) each environment's exploration noise std, with expl_noise_per_env (else unused)


def td3_hyper(h: Hyper, intrinsic_weight=None) -> TD3Hyper:
    """One update's scalars; `intrinsic_weight`: the bonus's weight after its schedule."""
    weight = h.intrinsic.weight if intrinsic_weight is None else intrinsic_weight
    l = h.learner
    return TD3Hyper(l.actor_lr, l.critic_lr, l.tau, l.policy_noise, l.noise_clip, weight, h.intrinsic.gamma)


def add_when(buffer, state, items: Transition, valid) -> object:
    """`state` with `items` added if `valid` (the first n - 1 iterations have no full
    window yet). Written always, then the write pointer is put back where `valid` is false:
    the items then sit past the buffer's end, where nothing samples them, until the next add
    overwrites them. A `lax.cond` would do the same, but under `jax.vmap` (several runs in
    one program) its predicate is batched and it turns into a select that copies the whole
    buffer at every iteration."""
    added = buffer.add(state, items)
    return dataclasses.replace(added, current_index=jp.where(valid, added.current_index, state.current_index),
                               is_full=jp.where(valid, added.is_full, state.is_full))


class OffPolicyAgent:
    def __init__(self, spec: OffPolicySpec, config, env, axis_name: str | None = None):
        self.config, self.axis_name = config, axis_name
        lc, ic = self.lc, self.ic = config.learner, config.intrinsic
        self.env = AutoReset(env)
        shards = config.devices if axis_name else 1
        self.num_envs, self.batch_size = config.num_envs // shards, lc.batch_size // shards  # this device's
        self.env_steps_per_iteration = config.num_envs  # all devices' environments, one step each
        obs_size, action_size = env.observation_size, env.action_size
        uses_intrinsic = spec.use_icm or spec.use_rem
        head = uses_intrinsic and ic.value == "separate"
        self.recompute = uses_intrinsic and ic.reward == "recomputed"
        learner = spec.learner._replace(intrinsic_head=head, layer_norm=lc.critic_layernorm, atoms=lc.critic_atoms,
                                        v_min=lc.critic_v_min, v_max=lc.critic_v_max)
        if lc.policy_delay is not None:  # else the algorithm's own: 2 for the TD3 family, 1 for DDPG
            learner = learner._replace(policy_delay=lc.policy_delay)
        self.spec = spec = spec._replace(learner=learner)
        self.learner = TD3(spec.learner, tuple(config.hidden), obs_size, action_size, axis_name)
        self.intrinsic = None
        if uses_intrinsic:
            # the previous command's slots hold, in s', the action itself (intrinsic.py)
            echo = set(getattr(env, "command_slots", ())) if ic.inputs == "no_command" else set()
            inputs = None if not echo else tuple(i for i in range(obs_size) if i not in echo)
            self.intrinsic = Intrinsic(
                IntrinsicSpec(spec.use_icm, spec.use_rem, tuple(ic.hidden), ic.features, inputs, ic.episodic, ic.scale),
                obs_size,
                action_size,
                axis_name,
            )
        sample = lc.updates_per_step * self.batch_size
        self.buffer = make_buffer(lc.buffer_size // shards, sample, min_size=self.batch_size)
        self._example = example_transition(obs_size, action_size, step_fields=head, continued=head and not ic.episodic)

    def intrinsic_weight(self, h: Hyper, env_steps: jp.ndarray) -> jp.ndarray:
        """w(t): `intrinsic.weight`, constant or decaying linearly to 0 (`intrinsic.schedule`)."""
        w = h.intrinsic.weight
        if self.ic.schedule == "linear":
            return linear_schedule(w, jp.zeros_like(w), env_steps, self.ic.decay_steps)
        return w

    def init(self, key: jax.Array, hyper: Hyper) -> OffPolicyState:
        k_env, k_learner, k_intrinsic, k_next = jax.random.split(key, 4)
        sigma = jp.zeros(self.num_envs)
        if self.lc.expl_noise_per_env:
            k_next, k_sigma = jax.random.split(k_next)
            sigma = self._draw_sigma(collectives.own_key(k_sigma, self.axis_name))
        env_state = jax.vmap(self.env.reset)(jax.random.split(collectives.own_key(k_env, self.axis_name), self.num_envs))
        intrinsic = None
        if self.intrinsic is not None:
            intrinsic = self.intrinsic.init(k_intrinsic, self.num_envs, hyper.intrinsic)
            intrinsic = intrinsic.replace(obs_rms=intrinsic.obs_rms.update(env_state.obs, self.axis_name))
        zeros = jp.zeros(self.num_envs)
        window = jax.tree.map(lambda x: jp.zeros((self.lc.n_step, self.num_envs, *x.shape), x.dtype), self._example)
        return OffPolicyState(
            env_state=env_state,
            learner=self.learner.init(k_learner, td3_hyper(hyper)),
            intrinsic=intrinsic,
            buffer=self.buffer.init(self._example),
            window=window,
            window_done=jp.zeros((self.lc.n_step, self.num_envs)),
            hyper=hyper,
            rng=k_next,
            env_steps=jp.zeros((), jp.int32),
            episode_return=zeros,
            episode_intrinsic=zeros,
            sigma=sigma,
        )

    def _draw_sigma(self, key):
        low, high = self.lc.expl_noise_per_env
        return jax.random.uniform(key, (self.num_envs,), minval=low, maxval=high)

    def per_device(self, state: OffPolicyState) -> OffPolicyState:
        """True where each device holds its own leaves in data-parallel training: its
        environments, their episodes and n-step windows, its replay shard."""
        local = filled(state, False).replace(
            env_state=filled(state.env_state, True),
            buffer=filled(state.buffer, True),
            window=filled(state.window, True),
            window_done=True,
            episode_return=True,
            episode_intrinsic=True,
            sigma=True,
        )
        if state.intrinsic is not None:
            local = local.replace(intrinsic=local.intrinsic.replace(icm_return=True, rem_return=True, ext_return=True))
        return local

    def policy(self, state: OffPolicyState):
        """The deterministic policy (no exploration noise), for evaluation: obs -> action."""
        params = state.learner.actor
        return lambda obs: self.learner.actor.apply(params, obs)

    def updates(self, state: OffPolicyState) -> jp.ndarray:
        """Gradient updates (of the critic) so far."""
        return state.learner.critic_updates

    def params(self, state: OffPolicyState) -> dict:
        """The trained parameters by module, for the divergence check."""
        out = {"actor": state.learner.actor, "critic": state.learner.critic}
        if state.intrinsic is not None:
            out.update(ICM=state.intrinsic.icm_params, REM=state.intrinsic.rem_params)
        return out

    def iteration(self, state: OffPolicyState) -> tuple[OffPolicyState, dict]:
        cfg, lc, h = self.config, self.lc, state.hyper
        rng, *keys = jax.random.split(state.rng, 5)
        k_noise, k_random, k_sample, k_update = (collectives.own_key(k, self.axis_name) for k in keys)
        obs = state.env_state.obs
        if lc.expl_noise_per_env:  # FastTD3's: a std per environment, drawn again when its episode ends
            sigma = state.sigma[:, None]
        else:
            sigma = linear_schedule(h.learner.expl_noise_start, h.learner.expl_noise_end, state.env_steps, lc.expl_noise_decay_steps)
        noisy = jp.clip(self.learner.act(state.learner, obs) + sigma * jax.random.normal(k_noise, (self.num_envs, 2)), -1.0, 1.0)
        uniform = jax.random.uniform(k_random, (self.num_envs, 2), minval=-1.0, maxval=1.0)
        action = jp.where(state.env_steps < lc.learning_starts, uniform, noisy)

        env_state = jax.vmap(self.env.step)(state.env_state, action)
        next_obs, done = env_state.info["last_obs"], env_state.done
        terminal = done * (1.0 - env_state.info["truncation"])

        intrinsic, metrics = state.intrinsic, {}
        bonus = weighted = jp.zeros(self.num_envs)
        if self.intrinsic is not None:
            bonus, intrinsic, metrics = self.intrinsic.collect(intrinsic, obs, action, next_obs, done, env_state.reward, h.intrinsic)
            # no bonus before learning starts: the modules are untrained, and the normalisers,
            # whose first estimates come from a few steps of returns, warm up meanwhile
            bonus = jp.where(state.env_steps >= lc.learning_starts, bonus, 0.0)
            weight = self.intrinsic_weight(h, state.env_steps)
            weighted = weight * bonus
            metrics["intrinsic/weight"] = weight
        discount = jp.full(self.num_envs, h.discount)
        extra = {}
        if self._example.step_intrinsic is not None:
            extra = dict(step_intrinsic=bonus, step_terminal=terminal)
            if self._example.continued_obs is not None:
                extra["continued_obs"] = env_state.obs  # after an episode's end, the next one's first
        single = Transition(obs, action, env_state.reward, bonus, next_obs, terminal, discount, next_obs, **extra)
        push = lambda w, x: jp.concatenate([w[1:], x[None]], axis=0)
        window = jax.tree.map(push, state.window, single)
        window_done = push(state.window_done, done)
        env_steps = state.env_steps + cfg.num_envs  # all devices' environments
        buffer = add_when(self.buffer, state.buffer, n_step(window, window_done, h.discount), env_steps >= lc.n_step * cfg.num_envs)

        learner, intrinsic, update_metrics = jax.lax.cond(
            (env_steps >= lc.learning_starts) & collectives.every(self.buffer.can_sample(buffer), self.axis_name),  # holds a batch
            lambda: self._updates(state.learner, intrinsic, buffer, h, env_steps, k_sample, k_update),
            lambda: (state.learner, intrinsic, self._no_update_metrics(state.learner, intrinsic, buffer, h, env_steps)),
        )
        episode_return, episode_intrinsic, episode = episode_metrics(
            env_state, env_state.reward, weighted, state.episode_return, state.episode_intrinsic
        )
        metrics = {
            **collectives.mean(metrics, self.axis_name),
            **collectives.total(episode, self.axis_name),
            **update_metrics,
            "explore/sigma": jp.mean(sigma),
        }
        new_state = state.replace(
            env_state=env_state,
            learner=learner,
            intrinsic=intrinsic,
            buffer=buffer,
            window=window,
            window_done=window_done,
            rng=rng,
            env_steps=env_steps,
            episode_return=episode_return,
            episode_intrinsic=episode_intrinsic,
            sigma=jp.where(done > 0, self._draw_sigma(jax.random.fold_in(k_noise, 1)), state.sigma) if lc.expl_noise_per_env else state.sigma,
        )
        return new_state, metrics

    def _updates(self, learner, intrinsic, buffer, h: Hyper, env_steps, k_sample, k_update):
        """`updates_per_step` updates on batches sampled together and scanned over."""
        updates = self.lc.updates_per_step
        sample = self.buffer.sample(buffer, k_sample).experience
        batches = jax.tree.map(lambda x: x.reshape(updates, self.batch_size, *x.shape[1:]), sample)
        weight = self.intrinsic_weight(h, env_steps)

        def one(carry, inputs):
            learner, intrinsic = carry
            batch, key = inputs
            learner, metrics = self.learner.update(learner, self.critic_batch(batch, intrinsic, h, weight), key, td3_hyper(h, weight))
            if self.intrinsic is not None:
                intrinsic, more = self.intrinsic.update(intrinsic, batch.obs, batch.action, batch.step_obs, h.intrinsic)
                metrics = {**metrics, **more}
            return (learner, intrinsic), metrics

        keys = jax.random.split(k_update, updates)
        (learner, intrinsic), metrics = jax.lax.scan(one, (learner, intrinsic), (batches, keys))
        metrics = collectives.mean({f"update/{k}": jp.mean(v) for k, v in metrics.items()}, self.axis_name)
        metrics["count/updates"] = jp.asarray(updates, jp.float32)
        metrics["count/update_iterations"] = jp.ones(())
        return learner, intrinsic, metrics

    def critic_batch(self, batch: Transition, intrinsic, h: Hyper, weight) -> Transition:
        """The batch as the critic learns from it: the bonus folded into the reward with its
        weight (shared value), or the one-step bonus for the intrinsic head; recomputed from
        the current modules where asked (one step: obs -> step_obs)."""
        if self.intrinsic is None:
            return batch
        if self.recompute:
            now = self.intrinsic.bonus(intrinsic, batch.obs, batch.action, batch.step_obs, h.intrinsic.eta)
            batch = batch._replace(intrinsic=now, step_intrinsic=None if batch.step_intrinsic is None else now)
        if self.spec.learner.intrinsic_head:
            return batch
        return batch._replace(reward=batch.reward + weight * batch.intrinsic)

    def _no_update_metrics(self, learner, intrinsic, buffer, h, env_steps):
        shapes = jax.eval_shape(lambda: self._updates(learner, intrinsic, buffer, h, env_steps, jax.random.PRNGKey(0), jax.random.PRNGKey(0))[2])
        return jax.tree.map(lambda s: jp.zeros(s.shape, s.dtype), shapes)
