"""TD3 learner (Fujimoto et al. 2018): twin critics, clipped double-Q, target policy
smoothing, delayed actor and target updates. With one critic head, no smoothing and no
delay the same learner is DDPG (see ddpg.py).

With `atoms` > 0 the critics are distributional (C51, as FastTD3's): each head gives the
logits of a distribution over fixed atoms, learns by cross-entropy to the clipped-double-Q
target distribution projected onto the atoms (losses.c51_target), and the actor ascends
the first head's expectation.

With `intrinsic_head` each critic has a second output, the value of the intrinsic bonus
alone (RND's two value heads, in TD3's terms): it learns one-step targets on the first
step of each replayed transition, r_int + intrinsic_gamma * (1 - terminal_int) *
min_i Q'_i,int, where a non-episodic bonus never cuts (and bootstraps from the next
episode's first observation after an end), and the actor ascends Q_ext + w * Q_int. The
external output learns the external reward alone, with the usual n-step targets.

`update` is a pure (state, batch) -> (state, metrics) function. Built with a mesh axis name
(data-parallel training), it averages its gradients over the devices, so every device
applies the gradient of the whole batch and the parameters stay equal everywhere.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import optax
from flax import struct
from jax import numpy as jp

from irm_nav.agents import collectives
from irm_nav.agents import losses
from irm_nav.agents.common import adam
from irm_nav.agents.networks import Actor, Critic
from irm_nav.agents.replay import Transition


class LearnerSpec(NamedTuple):
    """Static choices that distinguish TD3 from DDPG."""

    heads: int = 2  # critics; min over them in the target
    policy_delay: int = 2  # critic updates per actor / target update
    target_smoothing: bool = True  # noise on the target action
    intrinsic_head: bool = False  # a second critic output for the intrinsic bonus (see above)
    layer_norm: bool = False  # LayerNorm in the critic's hidden layers
    atoms: int = 0  # > 0: a distributional (C51) critic of this many atoms on [v_min, v_max]
    v_min: float = -150.0
    v_max: float = 150.0


class TD3Hyper(NamedTuple):
    """Traced scalars of one update (can be vmapped over)."""

    actor_lr: jp.ndarray
    critic_lr: jp.ndarray
    tau: jp.ndarray
    policy_noise: jp.ndarray
    noise_clip: jp.ndarray
    intrinsic_weight: jp.ndarray  # the bonus's weight now (after its schedule); intrinsic head only
    intrinsic_gamma: jp.ndarray  # discount of the intrinsic head's targets


@struct.dataclass
class LearnerState:
    actor: dict
    critic: dict
    target_actor: dict
    target_critic: dict
    actor_opt: optax.OptState
    critic_opt: optax.OptState
    critic_updates: jp.ndarray  # int32


class TD3:
    def __init__(self, spec: LearnerSpec, hidden: tuple[int, ...], obs_size: int, action_size: int, axis_name: str | None = None):
        self.spec, self.axis_name = spec, axis_name
        self.actor = Actor(hidden, action_size)
        outputs = spec.atoms if spec.atoms else 2 if spec.intrinsic_head else 1
        self.critic = Critic(hidden, spec.heads, outputs=outputs, layer_norm=spec.layer_norm)
        self.support = jp.linspace(spec.v_min, spec.v_max, spec.atoms) if spec.atoms else None
        self.obs_size, self.action_size = obs_size, action_size

    def init(self, key: jax.Array, hyper: TD3Hyper) -> LearnerState:
        k_actor, k_critic = jax.random.split(key)
        obs, action = jp.zeros((1, self.obs_size)), jp.zeros((1, self.action_size))
        actor = self.actor.init(k_actor, obs)
        critic = self.critic.init(k_critic, obs, action)
        return LearnerState(
            actor=actor,
            critic=critic,
            target_actor=actor,
            target_critic=critic,
            actor_opt=adam(hyper.actor_lr).init(actor),
            critic_opt=adam(hyper.critic_lr).init(critic),
            critic_updates=jp.zeros((), jp.int32),
        )

    def act(self, state: LearnerState, obs: jp.ndarray) -> jp.ndarray:
        return self.actor.apply(state.actor, obs)

    def update(self, state: LearnerState, batch: Transition, key: jax.Array, hyper: TD3Hyper):
        """One critic step on `batch`, whose `reward` is what the (external) value learns;
        every `policy_delay`-th call also an actor step and Polyak targets. With the
        intrinsic head, `batch.step_intrinsic`, `step_terminal` and the bootstrap observation
        (`continued_obs`, else `step_obs`) give its one-step targets."""
        smoothing = hyper.policy_noise if self.spec.target_smoothing else jp.zeros_like(hyper.policy_noise)
        k_ext, k_int = jax.random.split(key) if self.spec.intrinsic_head else (key, None)
        target = lambda next_obs, reward, terminal, discount, k, output=None: losses.td3_target(
            self.actor.apply, self.critic.apply, state.target_actor, state.target_critic,
            next_obs, reward, terminal, discount, smoothing, hyper.noise_clip, k, output,
        )  # fmt: skip
        weight = None
        critic_loss_fn = losses.critic_loss
        if self.support is not None:
            y = losses.c51_target(
                self.actor.apply, self.critic.apply, state.target_actor, state.target_critic, batch.next_obs,
                batch.reward, batch.terminal, batch.discount, smoothing, hyper.noise_clip, k_ext, self.support,
            )  # fmt: skip
            critic_loss_fn = losses.c51_critic_loss
        elif self.spec.intrinsic_head:
            int_next = batch.step_obs if batch.continued_obs is None else batch.continued_obs
            int_terminal = batch.step_terminal if batch.continued_obs is None else jp.zeros_like(batch.step_terminal)
            y = jp.stack([
                target(batch.next_obs, batch.reward, batch.terminal, batch.discount, k_ext, 0),
                target(int_next, batch.step_intrinsic, int_terminal, hyper.intrinsic_gamma, k_int, 1),
            ], axis=-1)  # fmt: skip
            weight = hyper.intrinsic_weight
        else:
            y = target(batch.next_obs, batch.reward, batch.terminal, batch.discount, k_ext)
        (critic_loss, q), grads = jax.value_and_grad(critic_loss_fn, has_aux=True)(
            state.critic, self.critic.apply, batch.obs, batch.action, y
        )
        grads = collectives.mean(grads, self.axis_name)
        updates, critic_opt = adam(hyper.critic_lr).update(grads, state.critic_opt)
        critic = optax.apply_updates(state.critic, updates)
        critic_updates = state.critic_updates + 1

        def actor_and_targets(_):
            actor_loss, grads = jax.value_and_grad(losses.actor_loss)(state.actor, self.actor.apply, critic, self.critic.apply, batch.obs, weight, self.support)
            grads = collectives.mean(grads, self.axis_name)
            updates, actor_opt = adam(hyper.actor_lr).update(grads, state.actor_opt)
            actor = optax.apply_updates(state.actor, updates)
            targets = (losses.polyak(state.target_actor, actor, hyper.tau), losses.polyak(state.target_critic, critic, hyper.tau))
            return actor, actor_opt, *targets, actor_loss

        def keep(_):
            return state.actor, state.actor_opt, state.target_actor, state.target_critic, jp.zeros(())

        delayed = critic_updates % self.spec.policy_delay == 0
        actor, actor_opt, target_actor, target_critic, actor_loss = jax.lax.cond(delayed, actor_and_targets, keep, None)
        new_state = LearnerState(actor, critic, target_actor, target_critic, actor_opt, critic_opt, critic_updates)
        external = (lambda x: x[..., 0]) if self.spec.intrinsic_head else (lambda x: x)
        if self.support is not None:  # expectations of the logits' and the target's distributions
            q = jp.sum(jax.nn.softmax(q, axis=-1) * self.support, axis=-1)
            y = jp.sum(y * self.support, axis=-1)
        metrics = {
            "loss/critic": critic_loss,
            "loss/actor": actor_loss,
            "actor_updates": delayed.astype(jp.float32),
            "q/mean": jp.mean(external(q[0])),
            "q/target": jp.mean(external(y)),
        }
        if self.spec.intrinsic_head:
            metrics.update({"q/intrinsic": jp.mean(q[0][..., 1]), "q/intrinsic_target": jp.mean(y[..., 1])})
        return new_state, metrics
