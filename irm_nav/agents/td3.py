"""TD3 (Fujimoto et al. 2018) and DDPG (Lillicrap et al. 2016): one learner, two settings.

TD3: twin critics, clipped double-Q, target policy smoothing, the actor updated every second
critic update. DDPG is the same learner with one critic, no smoothing and the actor and
targets updated after every critic update (`DDPG.defaults`). The registry entries ICM_TD3
and IRM_TD3 are TD3 with the intrinsic bonus of ICM, and of ICM and REM (the paper's).

Exploration: the deterministic action plus Gaussian noise whose std decays linearly from
`agent.expl_noise_start` to `expl_noise_end` over `expl_noise_decay_steps`, or, with
`expl_noise_per_env` (FastTD3's), each environment's own std drawn per episode.

Targets move by Polyak averaging (`agent.tau`) every `agent.target_every` critic updates,
whatever the actor's delay (`agent.policy_delay`): the two rates are separate fields so that
a comparison of actor update counts holds the targets fixed.

With `critic_atoms` > 0 the critics are distributional (C51, as FastTD3's): each head gives
the logits of a distribution over fixed atoms, learns by cross-entropy to the clipped-double-Q
target distribution projected onto the atoms (losses.c51_target), and the actor ascends
the first head's expectation.

With an intrinsic head (`intrinsic.value=separate`) each critic has a second output, the
value of the intrinsic bonus alone (RND's two value heads, in TD3's terms): it learns
one-step targets on the first step of each replayed transition, r_int + intrinsic.gamma *
(1 - terminal_int) * min_i Q'_i,int, where a non-episodic bonus never cuts (and bootstraps
from the next episode's first observation after an end), and the actor ascends
Q_ext + w * Q_int. The external output learns the external reward alone, with the usual
n-step targets.

With `agent.recurrent=gru` the actor and critics are recurrent (recurrent.py): the update
below is the same, on inputs that are views of replayed sequences.

`update` is a pure (state, batch) -> (state, metrics) function. Built with a mesh axis name
(data-parallel training), it averages its gradients over the devices, so every device
applies the gradient of the whole batch and the parameters stay equal everywhere.
"""

from __future__ import annotations

import functools

import jax
import optax
from flax import struct
from jax import numpy as jp

from irm_nav.agents import collectives, losses
from irm_nav.agents.api import Algorithm
from irm_nav.agents.common import adam, linear_schedule
from irm_nav.agents.networks import Actor, Critic
from irm_nav.agents.off_policy import OffPolicyAgent, OffPolicyConfig
from irm_nav.agents.recurrent import RecurrentMemory, RecurrentNetworks
from irm_nav.agents.replay import Transition
from irm_nav.typed_config import Traced, group, require, require_range


@group
class TD3Config(OffPolicyConfig):
    """TD3's and DDPG's fields (`agent.` on the command line), beside the off-policy ones."""

    heads: int = 2  # critics; the target takes the min over them
    policy_delay: int = 2  # critic updates per actor update
    target_every: int = 2  # critic updates per Polyak update of the targets
    target_smoothing: bool = True  # noise on the target action
    policy_noise: Traced = 0.2  # target policy smoothing's std
    noise_clip: Traced = 0.5
    expl_noise_start: Traced = 1.0  # Gaussian exploration noise std, decaying linearly ...
    expl_noise_end: Traced = 0.1
    expl_noise_decay_steps: int = 20_000_000  # ... over this many env steps
    expl_noise_per_env: tuple[float, ...] = ()  # (low, high): each environment's own std, drawn per episode, instead of the decay
    critic_atoms: int = 0  # > 0: a distributional (C51) critic with this many atoms on [critic_v_min, critic_v_max]
    critic_v_min: float = -150.0
    critic_v_max: float = 150.0

    PRESETS = {
        "cpu": {**OffPolicyConfig.PRESETS["cpu"], "expl_noise_decay_steps": 300_000},
        "paper": {**OffPolicyConfig.PRESETS["paper"], "expl_noise_decay_steps": 500_000},
        "test": {**OffPolicyConfig.PRESETS["test"], "expl_noise_decay_steps": 3_000},
    }

    def check(self) -> None:
        super().check()
        for name in ("heads", "policy_delay"):
            require(getattr(self, name) >= 1, f"{name} must be >= 1, got {getattr(self, name)}")
        require_range("expl_noise_per_env", self.expl_noise_per_env, 0.0, optional=True)
        require(self.critic_atoms == 0 or self.critic_atoms >= 2, f"critic_atoms must be 0 (a scalar critic) or >= 2, got {self.critic_atoms}")
        require(self.critic_v_min < self.critic_v_max, f"critic_v_min ({self.critic_v_min}) must be < critic_v_max ({self.critic_v_max})")


@struct.dataclass
class LearnerState:
    actor: dict
    critic: dict
    target_actor: dict
    target_critic: dict
    actor_opt: optax.OptState
    critic_opt: optax.OptState
    critic_updates: jp.ndarray  # int32


class TD3Learner:
    """The learner of TD3 and DDPG (the off-policy agent's `Learner`)."""

    def __init__(self, config, obs_size: int, action_size: int, intrinsic_head: bool = False, axis_name: str | None = None):
        self.c, self.axis_name = config.agent, axis_name
        self.intrinsic_head = intrinsic_head
        self.draws_exploration = bool(self.c.expl_noise_per_env)
        self.support = jp.linspace(self.c.critic_v_min, self.c.critic_v_max, self.c.critic_atoms) if self.c.critic_atoms else None
        self.obs_size, self.action_size = obs_size, action_size
        self.memory = None  # a recurrent learner's carry while acting (off_policy.py reads it)
        if self.c.recurrent == "gru":
            self.nets = RecurrentNetworks(config, obs_size, action_size)
            self.actor_apply, self.critic_apply = self.nets.actor_apply, self.nets.critic_apply
            self.memory = RecurrentMemory(self.nets)
            return
        self.actor = Actor(tuple(config.hidden), action_size)
        outputs = self.c.critic_atoms if self.c.critic_atoms else 2 if intrinsic_head else 1
        self.critic = Critic(tuple(config.hidden), self.c.heads, outputs=outputs, layer_norm=self.c.critic_layernorm)
        self.actor_apply, self.critic_apply = self.actor.apply, self.critic.apply

    def init(self, key: jax.Array, hyper) -> LearnerState:
        hyper = hyper.agent
        k_actor, k_critic = jax.random.split(key)
        if self.memory is not None:
            actor, critic = self.nets.init(k_actor, k_critic)
        else:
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

    def policy(self, state: LearnerState):
        """obs -> the deterministic action; with recurrent networks, a `MemoryPolicy` carrying the actor's hidden state."""
        if self.memory is not None:
            return self.memory.policy(self, state)
        params = state.actor
        return lambda obs: self.actor.apply(params, obs)

    def params(self, state: LearnerState) -> dict:
        return {"actor": state.actor, "critic": state.critic}

    def updates(self, state: LearnerState) -> jp.ndarray:
        return state.critic_updates

    def exploration(self, key: jax.Array, num_envs: int) -> jp.ndarray:
        """Each environment's noise std, drawn from `expl_noise_per_env`."""
        low, high = self.c.expl_noise_per_env
        return jax.random.uniform(key, (num_envs,), minval=low, maxval=high)

    def next_exploration(self, exploration, done, key) -> jp.ndarray:
        """A new std where an episode ended (with `expl_noise_per_env`; else unchanged)."""
        if not self.draws_exploration:
            return exploration
        return jp.where(done > 0, self.exploration(key, exploration.shape[0]), exploration)

    def act(self, state: LearnerState, obs, key, hyper, env_steps, exploration):
        """The deterministic action plus Gaussian noise, clipped to [-1, 1]."""
        h = hyper.agent
        if self.draws_exploration:
            sigma = exploration[:, None]
        else:
            sigma = linear_schedule(h.expl_noise_start, h.expl_noise_end, env_steps, self.c.expl_noise_decay_steps)
        action = self.actor_apply(state.actor, obs)
        noisy = jp.clip(action + sigma * jax.random.normal(key, action.shape), -1.0, 1.0)
        return noisy, {"explore/sigma": jp.mean(sigma)}

    def update(self, state: LearnerState, batch: Transition, key: jax.Array, hyper, intrinsic_weight=None, teacher_weight=None):
        """One critic step on `batch`, whose `reward` is what the (external) value learns;
        every `policy_delay`-th call also an actor step, every `target_every`-th call a
        Polyak step of the targets. With the intrinsic head, `batch.step_intrinsic`,
        `step_terminal` and the bootstrap observation (`continued_obs`, else `step_obs`)
        give its one-step targets, discounted by `intrinsic.gamma`. With `teacher_weight` (and
        `batch.teacher_action`) the actor's loss is TD3+BC's toward the teacher's actions
        (losses.taught_actor_loss)."""
        intrinsic_gamma = hyper.intrinsic.gamma
        hyper = hyper.agent
        smoothing = hyper.policy_noise if self.c.target_smoothing else jp.zeros_like(hyper.policy_noise)
        k_ext, k_int = jax.random.split(key) if self.intrinsic_head else (key, None)
        target = lambda next_obs, reward, terminal, discount, k, output=None: losses.td3_target(
            self.actor_apply, self.critic_apply, state.target_actor, state.target_critic,
            next_obs, reward, terminal, discount, smoothing, hyper.noise_clip, k, output,
        )  # fmt: skip
        weight = None
        critic_loss_fn = losses.critic_loss
        if self.support is not None:
            y = losses.c51_target(
                self.actor_apply, self.critic_apply, state.target_actor, state.target_critic, batch.next_obs,
                batch.reward, batch.terminal, batch.discount, smoothing, hyper.noise_clip, k_ext, self.support,
            )  # fmt: skip
            critic_loss_fn = losses.c51_critic_loss
        elif self.intrinsic_head:
            int_next = batch.step_obs if batch.continued_obs is None else batch.continued_obs
            int_terminal = batch.step_terminal if batch.continued_obs is None else jp.zeros_like(batch.step_terminal)
            y = jp.stack([
                target(batch.next_obs, batch.reward, batch.terminal, batch.discount, k_ext, 0),
                target(int_next, batch.step_intrinsic, int_terminal, intrinsic_gamma, k_int, 1),
            ], axis=-1)  # fmt: skip
            weight = intrinsic_weight
        else:
            y = target(batch.next_obs, batch.reward, batch.terminal, batch.discount, k_ext)
        (critic_loss, q), grads = jax.value_and_grad(critic_loss_fn, has_aux=True)(
            state.critic, self.critic_apply, batch.obs, batch.action, y
        )
        grads = collectives.mean(grads, self.axis_name)
        updates, critic_opt = adam(hyper.critic_lr).update(grads, state.critic_opt)
        critic = optax.apply_updates(state.critic, updates)
        critic_updates = state.critic_updates + 1

        def actor_step(_):
            if teacher_weight is None:
                actor_loss, grads = jax.value_and_grad(losses.actor_loss)(state.actor, self.actor_apply, critic, self.critic_apply, batch.obs, weight, self.support)
                imitation = jp.zeros(())
            else:
                (actor_loss, imitation), grads = jax.value_and_grad(losses.taught_actor_loss, has_aux=True)(
                    state.actor, self.actor_apply, critic, self.critic_apply, batch.obs, batch.teacher_action, teacher_weight, weight, self.support)
            grads = collectives.mean(grads, self.axis_name)
            updates, actor_opt = adam(hyper.actor_lr).update(grads, state.actor_opt)
            return optax.apply_updates(state.actor, updates), actor_opt, actor_loss, imitation

        delayed = critic_updates % self.c.policy_delay == 0
        actor, actor_opt, actor_loss, imitation = jax.lax.cond(delayed, actor_step, lambda _: (state.actor, state.actor_opt, jp.zeros(()), jp.zeros(())), None)
        target_actor, target_critic = jax.lax.cond(
            critic_updates % self.c.target_every == 0,
            lambda _: (losses.polyak(state.target_actor, actor, hyper.tau), losses.polyak(state.target_critic, critic, hyper.tau)),
            lambda _: (state.target_actor, state.target_critic),
            None,
        )
        new_state = LearnerState(actor, critic, target_actor, target_critic, actor_opt, critic_opt, critic_updates)
        external = (lambda x: x[..., 0]) if self.intrinsic_head else (lambda x: x)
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
        if self.intrinsic_head:
            metrics.update({"q/intrinsic": jp.mean(q[0][..., 1]), "q/intrinsic_target": jp.mean(y[..., 1])})
        if teacher_weight is not None:
            # one update in policy_delay steps the actor: scaled so that the mean over a call's updates is the actor steps' mean
            metrics.update({"teacher/imitation": imitation * self.c.policy_delay, "teacher/weight": teacher_weight})
        return new_state, metrics


_agent = functools.partial(OffPolicyAgent, TD3Learner)
TD3 = Algorithm(_agent, TD3Config, "twin critics, clipped double-Q, target smoothing, the actor every second critic update (Fujimoto et al. 2018)", intrinsic=True)
DDPG = Algorithm(_agent, TD3Config, "one critic, no target smoothing, the actor and targets after every critic update (Lillicrap et al. 2016)",
                 defaults={"agent.heads": 1, "agent.policy_delay": 1, "agent.target_every": 1, "agent.target_smoothing": False}, intrinsic=True)
# The bonus methods hold their bonus at the share of the reward's magnitude the study's E1
# chose on the validation pairs (`intrinsic.share`; docs/RESULTS.md, "E1"): a fixed weight
# drifts off its scale, and a small one leaves TD3 in effect.
SHARE = 0.03
ICM_TD3 = Algorithm(_agent, TD3Config, "TD3 with the ICM bonus", defaults={"intrinsic.modules": ("icm",), "intrinsic.share": SHARE}, intrinsic=True)
IRM_TD3 = Algorithm(_agent, TD3Config, "TD3 with the IRM bonus (ICM and REM): the paper's method",
                    defaults={"intrinsic.modules": ("icm", "rem"), "intrinsic.share": SHARE}, intrinsic=True)
# The detour levers' confirmed pick (docs/results/levers.md): TD3 with the planner as its
# teacher over the first 120k env steps, half the study's 240k budget, RL alone after.
TD3_TEACHER = Algorithm(_agent, TD3Config, "TD3 with the map's planner as a teacher over its first 120k env steps (training only; the actor sees the lidar)",
                        defaults={"privileged.teacher": 1.0, "privileged.teacher_steps": 120_000}, intrinsic=True)
