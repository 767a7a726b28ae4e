"""The recurrent (GRU) actor and twin critics of TD3 (`agent.recurrent=gru`), after LSTM-TD3
(Meng et al. 2021) and R2D2 (Kapturowski et al. 2019).

Networks (irm_nav/agents/networks.py). The actor and each critic have their own GRU core
over the history of (observation, previous action); the actor's head reads (hidden state,
observation), each critic's head (hidden state, observation, action). A core's hidden state is 0 at an episode's first step, as is the previous action.

Acting. Every step the cores take the step's (observation, previous action): the actor's
hidden state gives the action, the critics' run alongside so that both states can be
stored. Each stored step (replay.Step) holds the hidden states and the previous action the
cores had before it, and whether the episode ended at it; where it did the carry is reset.

Learning. The agent samples sequences of `agent.sequence` = L consecutive steps of one
environment (replay.SequenceBuffer). Each is unrolled from its stored first hidden states
(R2D2's stored state), resetting every core where the step before ended an episode; the
first `agent.burn_in` = B steps only refresh the hidden states (no gradient flows through
them), the next T = L - B - n + 1 steps (n = `agent.n_step`) are trained. For a trained
step t the n-step target folds the rewards of t .. t + n - 1 up to an episode end
(replay.n_step's rule) and bootstraps from the state after the last step taken, k: the
target cores' hidden state at k advanced by one more step on (next_obs_k, action_k). Where
no episode ended, that is exactly the hidden state at step k + 1; where one did, it is the
ended episode's history continued to its final observation (a timeout bootstraps there).

Counting. One gradient update trains `agent.batch_size` steps: batch_size / T sequences
(batch_size must be a multiple of T), so a recurrent arm and a memoryless one at the same
`batch_size`, `updates_per_step` and env steps make the same number of gradient updates
on the same number of trained transitions; the recurrent arm also unrolls the B burn-in
steps of every sequence (and its target networks), which costs compute, not updates.

`RecurrentNetworks` gives TD3's update (td3.py) its `actor_apply` and `critic_apply` over
`SequenceView`s, so the update's critic, delayed actor and Polyak steps are TD3's own.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
from flax import struct
from jax import numpy as jp

from irm_nav.agents.networks import RecurrentActor, RecurrentCritic
from irm_nav.agents.replay import Step, Transition, last_step, step_weights
from irm_nav.evaluation.protocol import MemoryPolicy


@struct.dataclass
class SequenceView:
    """The recurrent networks' input for some steps of sampled sequences: the sequences
    (S, L, ...) and the step each output reads (S, T). `after` reads the state a step
    reached (its next_obs, the hidden state advanced past it) rather than the one it
    started from; `burn_in` steps at each sequence's start pass no gradient."""

    steps: Step
    index: jp.ndarray
    burn_in: int = struct.field(pytree_node=False)
    after: bool = struct.field(pytree_node=False)


class Recalled(NamedTuple):
    """The actor's input when acting: its core's hidden state after this step's input, and the observation."""

    hidden: jp.ndarray
    obs: jp.ndarray


class Carry(NamedTuple):
    """What acting carries from step to step, per environment."""

    actor: jp.ndarray  # (N, gru_size)
    critic: jp.ndarray  # (heads, N, gru_size)
    prev_action: jp.ndarray  # (N, action_size)


def reset(h: jp.ndarray, first: jp.ndarray) -> jp.ndarray:
    """`h` (..., S, g) with 0 where `first` (S,) marks an episode's first step."""
    return jp.where(first[:, None] > 0, 0.0, h)


def starts(done: jp.ndarray) -> jp.ndarray:
    """(S, L) -> (S, L): 1 where a step starts an episode inside the sequence (the step before
    it ended one). The first step's hidden state was stored already reset."""
    return jp.concatenate([jp.zeros_like(done[:, :1]), done[:, :-1]], axis=1)


def fold(steps: Step, discount, n: int, burn_in: int) -> Transition:
    """The trained steps of sequences (S, L, ...) as TD3's update reads them: per trained
    step t in [burn_in, L - n] its n-step reward sum, terminal flag and discount (flat,
    S * T), its action, and `SequenceView`s of where it starts and where its n steps stop."""
    s, length = steps.done.shape
    trained = length - burn_in - n + 1
    t = burn_in + jp.arange(trained)
    windows = t[:, None] + jp.arange(n)  # (T, n)
    per_window = lambda x: jp.moveaxis(x[:, windows], 2, 0)  # (n, S, T)
    done = per_window(steps.done)
    reward = jp.sum(step_weights(done, discount) * per_window(steps.reward), axis=0)
    stop = last_step(done)  # (S, T)
    k = t + stop
    rows = jp.arange(s)[:, None]
    terminal = steps.terminal[rows, k]
    flat = lambda x: x.reshape(s * trained, *x.shape[2:])
    return Transition(
        obs=SequenceView(steps, jp.broadcast_to(t, (s, trained)), burn_in, after=False),
        action=flat(steps.action[:, t]),
        reward=flat(reward),
        intrinsic=jp.zeros(s * trained),
        next_obs=SequenceView(steps, k, burn_in, after=True),
        terminal=flat(terminal),
        discount=flat(discount ** (stop + 1).astype(jp.float32)),
        step_obs=None,
    )


class RecurrentNetworks:
    """The actor and critics of `agent.recurrent=gru`, and their inputs: `actor_apply(params,
    x)` for a `Recalled` (acting) or a `SequenceView` (learning), `critic_apply(params, view,
    action)`; actions come out flat (S * T, action_size), Q values (heads, S * T)."""

    def __init__(self, config, obs_size: int, action_size: int):
        c = config.agent
        self.gru_size, self.heads = c.gru_size, c.heads
        self.obs_size, self.action_size = obs_size, action_size
        self.actor = RecurrentActor(tuple(config.hidden), action_size, c.gru_size)
        self.critic = RecurrentCritic(tuple(config.hidden), c.heads, c.gru_size)

    def init(self, k_actor: jax.Array, k_critic: jax.Array) -> tuple[dict, dict]:
        obs, action = jp.zeros((1, self.obs_size)), jp.zeros((1, self.action_size))
        actor = self.actor.init(k_actor, jp.zeros((1, self.gru_size)), obs, action)
        critic = self.critic.init(k_critic, jp.zeros((self.heads, 1, self.gru_size)), obs, action, action)
        return actor, critic

    # -- the cores --------------------------------------------------------------------

    def actor_core(self, params, h, obs, prev_action):
        return self.actor.apply(params, h, obs, prev_action, method=RecurrentActor.core)

    def critic_core(self, params, h, obs, prev_action):
        return self.critic.apply(params, h, obs, prev_action, method=RecurrentCritic.core)

    def unroll(self, core, params, h0, steps: Step, burn_in: int) -> jp.ndarray:
        """Hidden states after each step's input, (S, L, g) for h0 (S, g) or (heads, S, L, g)
        for h0 (heads, S, g); the first `burn_in` steps pass no gradient."""
        xs = jax.tree.map(lambda x: jp.swapaxes(x, 0, 1), (steps.obs, steps.prev_action, starts(steps.done)))

        def body(params):
            def one(h, x):
                obs, prev_action, first = x
                h = core(params, reset(h, first), obs, prev_action)
                return h, h

            return one

        burnt = jax.tree.map(lambda x: x[:burn_in], xs)
        rest = jax.tree.map(lambda x: x[burn_in:], xs)
        h, early = jax.lax.scan(body(jax.lax.stop_gradient(params)), h0, burnt)
        _, late = jax.lax.scan(body(params), jax.lax.stop_gradient(h), rest)
        hs = jp.concatenate([jax.lax.stop_gradient(early), late], axis=0)  # (L, ..., S, g)
        return jp.moveaxis(hs, 0, -2)  # (..., S, L, g)

    def _read(self, core, params, h0, view: SequenceView):
        """(hidden states, observations) at the view's steps, (..., S, T, ...)."""
        steps = view.steps
        hs = self.unroll(core, params, h0, steps, view.burn_in)
        rows = jp.arange(view.index.shape[0])[:, None]
        at = lambda x: x[rows, view.index]
        h = hs[..., rows, view.index, :]
        if not view.after:
            return h, at(steps.obs)
        # one step further, on the observation the step reached and the action taken there
        h = core(params, h, at(steps.next_obs), at(steps.action))
        return h, at(steps.next_obs)

    def actor_apply(self, params, x):
        if isinstance(x, Recalled):
            return self.actor.apply(params, x.hidden, x.obs, method=RecurrentActor.head)
        h, obs = self._read(self.actor_core, params, x.steps.actor_hidden[:, 0], x)
        out = self.actor.apply(params, h, obs, method=RecurrentActor.head)
        return out.reshape(-1, self.action_size)

    def critic_apply(self, params, view: SequenceView, action):
        h0 = jp.swapaxes(view.steps.critic_hidden[:, 0], 0, 1)  # (heads, S, g)
        h, obs = self._read(self.critic_core, params, h0, view)
        q = self.critic.apply(params, h, obs, action.reshape(*obs.shape[:-1], self.action_size), method=RecurrentCritic.head)
        return q.reshape(self.heads, -1)


class RecurrentMemory:
    """The carry of acting with recurrent networks (the off-policy agent's memory): the cores'
    hidden states and the previous action, per environment, reset where an episode ends."""

    def __init__(self, nets: RecurrentNetworks):
        self.nets = nets

    def init(self, n: int) -> Carry:
        g = self.nets.gru_size
        return Carry(jp.zeros((n, g)), jp.zeros((self.nets.heads, n, g)), jp.zeros((n, self.nets.action_size)))

    def observe(self, learner_state, carry: Carry, obs) -> tuple[Carry, Recalled]:
        """The carry after this step's observation, and the actor's input."""
        actor = self.nets.actor_core(learner_state.actor, carry.actor, obs, carry.prev_action)
        critic = self.nets.critic_core(learner_state.critic, carry.critic, obs, carry.prev_action)
        return carry._replace(actor=actor, critic=critic), Recalled(actor, obs)

    def next_input(self, carry: Carry, next_obs):
        return next_obs

    def record(self, before: Carry) -> dict:
        """What a stored step holds of the carry it started from."""
        return dict(prev_action=before.prev_action, actor_hidden=before.actor, critic_hidden=jp.swapaxes(before.critic, 0, 1))

    def after_step(self, carry: Carry, action, done) -> Carry:
        """The carry for the next step: the action taken as its previous action; all zeros where the episode ended."""
        carry = carry._replace(prev_action=action)
        return jax.tree.map(lambda x: reset(x, done), carry)

    def policy(self, learner, learner_state) -> MemoryPolicy:
        """The deterministic policy with its actor core's hidden state carried (evaluation)."""
        nets, params = self.nets, learner_state.actor

        def init_carry(n):
            return jp.zeros((n, nets.gru_size)), jp.zeros((n, nets.action_size))

        def apply(obs, carry):
            h, prev_action = carry
            h = nets.actor_core(params, h, obs, prev_action)
            action = nets.actor_apply(params, Recalled(h, obs))
            return action, (h, action)

        return MemoryPolicy(init_carry, apply)
