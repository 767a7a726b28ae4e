"""SAC (Haarnoja et al. 2018, with the learned temperature of the "algorithms and
applications" version): a tanh-squashed Gaussian actor, twin critics with a clipped double-Q
soft target, and a temperature alpha tuned so that the policy's entropy stays near
`agent.target_entropy` (default: minus the number of action dimensions).

Per update (the off-policy agent's replay, n-step folding and intrinsic bonus, as TD3's):
  critic:      y = r_n + gamma^n (1 - terminal) (min_i Q'_i(s', a') - alpha log pi(a'|s')), a' ~ pi(s')
  actor:       every `agent.policy_delay` critic updates, minimise E[alpha log pi(a|s) - min_i Q_i(s, a)]
  temperature: with the actor, minimise -log alpha * E[log pi(a|s) + target entropy] (`agent.autotune`)
  targets:     Polyak (`agent.tau`) every `agent.target_every` critic updates; SAC has no target actor

The n-step target adds the entropy term at the bootstrap only (the intermediate steps'
rewards are the environment's), as n-step SAC implementations do. Exploration samples from
the policy; evaluation takes its mean, tanh(mu(s)). With the intrinsic head
(`intrinsic.value=separate`) each critic has a second output learning the bonus's value with
one-step targets (no entropy term), and the actor ascends Q_ext + w * Q_int.

Anchors: FastSAC and FlashSAC (large-batch SAC in JAX), CleanRL's sac_continuous_action.
"""

from __future__ import annotations

import functools

import jax
import optax
from flax import struct
from jax import numpy as jp

from irm_nav.agents import collectives, losses
from irm_nav.agents.api import Algorithm
from irm_nav.agents.common import adam
from irm_nav.agents.networks import Critic, SquashedGaussianActor
from irm_nav.agents.off_policy import OffPolicyAgent, OffPolicyConfig
from irm_nav.agents.replay import Transition
from irm_nav.typed_config import Traced, group, require


@group
class SACConfig(OffPolicyConfig):
    """SAC's fields (`agent.` on the command line), beside the off-policy ones."""

    heads: int = 2  # critics; the soft target and the actor take the min over them
    policy_delay: int = 1  # critic updates per actor (and temperature) update
    target_every: int = 1  # critic updates per Polyak update of the target critics
    init_alpha: Traced = 0.1  # the temperature at the start
    alpha_lr: Traced = 3e-4  # Adam's step size for log alpha
    autotune: bool = True  # learn alpha toward target_entropy; false: alpha stays init_alpha
    target_entropy: float | None = None  # None: -(action dimensions)

    PRESETS = OffPolicyConfig.PRESETS

    def check(self) -> None:
        super().check()
        for name in ("heads", "policy_delay"):
            require(getattr(self, name) >= 1, f"{name} must be >= 1, got {getattr(self, name)}")
        require(self.init_alpha > 0, f"init_alpha must be > 0, got {self.init_alpha}")
        require(self.alpha_lr > 0, f"alpha_lr must be > 0, got {self.alpha_lr}")
        require(self.recurrent == "none", f"recurrent={self.recurrent} is TD3's and DDPG's (irm_nav/agents/recurrent.py); sac takes recurrent=none")


@struct.dataclass
class SACState:
    actor: dict
    critic: dict
    target_critic: dict
    log_alpha: jp.ndarray
    actor_opt: optax.OptState
    critic_opt: optax.OptState
    alpha_opt: optax.OptState
    critic_updates: jp.ndarray  # int32


class SACLearner:
    """The learner of SAC (the off-policy agent's `Learner`)."""

    draws_exploration = False  # exploration is the policy's own sampling

    def __init__(self, config, obs_size: int, action_size: int, intrinsic_head: bool = False, axis_name: str | None = None):
        self.c, self.axis_name = config.agent, axis_name
        self.intrinsic_head = intrinsic_head
        self.actor = SquashedGaussianActor(tuple(config.hidden), action_size)
        self.critic = Critic(tuple(config.hidden), self.c.heads, outputs=2 if intrinsic_head else 1, layer_norm=self.c.critic_layernorm)
        self.obs_size, self.action_size = obs_size, action_size
        self.target_entropy = -float(action_size) if self.c.target_entropy is None else self.c.target_entropy

    def init(self, key: jax.Array, hyper) -> SACState:
        h = hyper.agent
        k_actor, k_critic = jax.random.split(key)
        obs, action = jp.zeros((1, self.obs_size)), jp.zeros((1, self.action_size))
        actor = self.actor.init(k_actor, obs)
        critic = self.critic.init(k_critic, obs, action)
        log_alpha = jp.log(h.init_alpha)
        return SACState(
            actor=actor,
            critic=critic,
            target_critic=critic,
            log_alpha=log_alpha,
            actor_opt=adam(h.actor_lr).init(actor),
            critic_opt=adam(h.critic_lr).init(critic),
            alpha_opt=adam(h.alpha_lr).init(log_alpha),
            critic_updates=jp.zeros((), jp.int32),
        )

    def policy(self, state: SACState):
        """obs -> the deterministic action tanh(mean)."""
        params = state.actor
        return lambda obs: jp.tanh(self.actor.apply(params, obs)[0])

    def params(self, state: SACState) -> dict:
        return {"actor": state.actor, "critic": state.critic}

    def updates(self, state: SACState) -> jp.ndarray:
        return state.critic_updates

    def exploration(self, key: jax.Array, num_envs: int) -> jp.ndarray:
        return jp.zeros(num_envs)

    def next_exploration(self, exploration, done, key) -> jp.ndarray:
        return exploration

    def act(self, state: SACState, obs, key, hyper, env_steps, exploration):
        """Actions drawn from the squashed Gaussian policy."""
        action, _ = losses.squashed_sample(*self.actor.apply(state.actor, obs), key)
        return action, {"explore/alpha": jp.exp(state.log_alpha)}

    def update(self, state: SACState, batch: Transition, key: jax.Array, hyper, intrinsic_weight=None):
        """One critic step on `batch` (its `reward` is what the external value learns); every
        `policy_delay`-th call also an actor and a temperature step, every `target_every`-th
        a Polyak step of the target critics."""
        intrinsic_gamma, h = hyper.intrinsic.gamma, hyper.agent
        k_target, k_int, k_actor = jax.random.split(key, 3)
        alpha = jp.exp(state.log_alpha)
        target = functools.partial(losses.sac_target, self.actor.apply, self.critic.apply, state.actor, state.target_critic)
        weight = None
        if self.intrinsic_head:
            int_next = batch.step_obs if batch.continued_obs is None else batch.continued_obs
            int_terminal = batch.step_terminal if batch.continued_obs is None else jp.zeros_like(batch.step_terminal)
            y = jp.stack([
                target(batch.next_obs, batch.reward, batch.terminal, batch.discount, alpha, k_target, 0),
                target(int_next, batch.step_intrinsic, int_terminal, intrinsic_gamma, alpha, k_int, 1, entropy=False),
            ], axis=-1)  # fmt: skip
            weight = intrinsic_weight
        else:
            y = target(batch.next_obs, batch.reward, batch.terminal, batch.discount, alpha, k_target)
        (critic_loss, q), grads = jax.value_and_grad(losses.critic_loss, has_aux=True)(state.critic, self.critic.apply, batch.obs, batch.action, y)
        updates, critic_opt = adam(h.critic_lr).update(collectives.mean(grads, self.axis_name), state.critic_opt)
        critic = optax.apply_updates(state.critic, updates)
        critic_updates = state.critic_updates + 1

        def actor_and_temperature(_):
            (actor_loss, log_prob), grads = jax.value_and_grad(losses.sac_actor_loss, has_aux=True)(
                state.actor, self.actor.apply, critic, self.critic.apply, batch.obs, alpha, k_actor, weight
            )
            updates, actor_opt = adam(h.actor_lr).update(collectives.mean(grads, self.axis_name), state.actor_opt)
            actor = optax.apply_updates(state.actor, updates)
            log_alpha, alpha_opt = state.log_alpha, state.alpha_opt
            if self.c.autotune:
                grad = jax.grad(losses.temperature_loss)(state.log_alpha, log_prob, self.target_entropy)
                step, alpha_opt = adam(h.alpha_lr).update(collectives.mean(grad, self.axis_name), state.alpha_opt)
                log_alpha = optax.apply_updates(state.log_alpha, step)
            entropy = -collectives.mean(jp.mean(log_prob), self.axis_name)
            return actor, actor_opt, log_alpha, alpha_opt, actor_loss, entropy

        def keep(_):
            return state.actor, state.actor_opt, state.log_alpha, state.alpha_opt, jp.zeros(()), jp.zeros(())

        delayed = critic_updates % self.c.policy_delay == 0
        actor, actor_opt, log_alpha, alpha_opt, actor_loss, entropy = jax.lax.cond(delayed, actor_and_temperature, keep, None)
        target_critic = jax.lax.cond(critic_updates % self.c.target_every == 0, lambda _: losses.polyak(state.target_critic, critic, h.tau),
                                     lambda _: state.target_critic, None)
        new_state = SACState(actor, critic, target_critic, log_alpha, actor_opt, critic_opt, alpha_opt, critic_updates)
        external = (lambda x: x[..., 0]) if self.intrinsic_head else (lambda x: x)
        metrics = {
            "loss/critic": critic_loss,
            "loss/actor": actor_loss,
            "actor_updates": delayed.astype(jp.float32),
            "q/mean": jp.mean(external(q[0])),
            "q/target": jp.mean(external(y)),
            "sac/alpha": jp.exp(log_alpha),
            "sac/entropy": entropy,
        }
        if self.intrinsic_head:
            metrics.update({"q/intrinsic": jp.mean(q[0][..., 1]), "q/intrinsic_target": jp.mean(y[..., 1])})
        return new_state, metrics


SAC = Algorithm(functools.partial(OffPolicyAgent, SACLearner), SACConfig,
                "soft actor-critic: a squashed Gaussian actor, twin critics, a learned temperature (Haarnoja et al. 2018)", intrinsic=True)
