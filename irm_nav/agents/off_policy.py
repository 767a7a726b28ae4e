"""The off-policy agent around a learner (TD3 and DDPG in td3.py, SAC in sac.py): acting,
the environments, the n-step replay, the intrinsic bonus, the scanned gradient updates.

One iteration, all inside jit:
  act in all N environments (the learner's exploration; uniform actions before
  `agent.learning_starts`) -> step them (auto-reset) -> intrinsic bonuses of the N transitions
  -> fold the last `n_step` steps of each environment into one n-step transition and add
  the N of them to the replay buffer -> `updates_per_step` gradient updates of the learner
  (and of ICM / REM, on single steps) on batches of `batch_size`, sampled at once and scanned.

The bonus in the critic's targets (with `intrinsic.modules`; `agents/intrinsic.py` defines it):
  weight w(t) = intrinsic.weight, constant or decaying linearly to 0 over
  `intrinsic.decay_steps` env steps (`intrinsic.schedule`), applied when a batch is used;
  intrinsic.value=shared: the critic learns r_ext + w(t) * bonus (n-step sums, episodic);
  intrinsic.value=separate: a second critic output learns the bonus (the learner's own);
  intrinsic.reward=stored: the bonus as computed at collection; recomputed: from the
  current modules and statistics for each replayed batch (one-step bonuses only).

A learner (the `Learner` protocol below) owns its networks, its exploration and its update;
this agent owns everything the off-policy algorithms share.

Memory (agents/memory.py). With `agent.history=k` the learner's input is the last k
observations (reset at episode starts); with `agent.recurrent=gru` the learner's recurrent
cores carry hidden states while acting, and the replay keeps each environment's steps in
time order (replay.SequenceBuffer): an update samples batch_size / T sequences of
`agent.sequence` steps, T of each trained after its burn-in (recurrent.py), instead of
batch_size n-step transitions. Either way the evaluation policy carries the memory
(protocol.MemoryPolicy).

Data-parallel (built with a mesh axis name by `irm_nav.training.distributed`): each of
`config.devices` devices steps num_envs / devices environments into its own replay shard
of buffer_size / devices and samples batch_size / devices from it; the learners average
their gradients over the devices, so parameters stay equal everywhere and each update
follows the gradient of a batch of batch_size. Counts and metrics are summed or averaged
over the devices, so every device reports the same, whole-run figures.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable, Literal, Protocol

import jax
from flax import struct
from jax import numpy as jp

from irm_nav.agents import collectives, privileged
from irm_nav.agents.api import AgentConfig
from irm_nav.agents.common import episode_metrics, filled, linear_schedule
from irm_nav.agents.curriculum import Curriculum
from irm_nav.agents.hindsight import Hindsight, Record
from irm_nav.agents.intrinsic import Intrinsic, IntrinsicState
from irm_nav.agents.memory import History, NoMemory
from irm_nav.agents.recurrent import fold
from irm_nav.agents.replay import SequenceBuffer, Step, Transition, example_transition, make_buffer, n_step
from irm_nav.envs.wrappers import AutoReset
from irm_nav.typed_config import Traced, group, require


@group
class OffPolicyConfig(AgentConfig):
    """What every off-policy algorithm shares: replay, update cadence, learning rates, targets."""

    batch_size: int = 4096  # transitions per gradient update
    updates_per_step: int = 2  # gradient updates per vectorised step (of num_envs transitions)
    buffer_size: int = 2_000_000  # replay capacity (transitions)
    learning_starts: int = 200_000  # env steps of uniform random actions before updates start
    actor_lr: Traced = 3e-4
    critic_lr: Traced = 3e-4
    n_step: int = 3  # TD targets over n steps (the paper's TD3 is one-step: the paper preset uses 1)
    tau: Traced = 0.005  # Polyak rate of the target networks
    target_every: int = 1  # critic updates per Polyak update of the target networks
    critic_layernorm: bool = False  # LayerNorm in the critic's hidden layers
    # memory (irm_nav/agents/memory.py, recurrent.py); docs/TRAINING.md
    history: int = 1  # the networks' input: the last this many observations, oldest first (1: the observation alone)
    recurrent: Literal["none", "gru"] = "none"  # gru: a GRU actor and twin critics learning from replayed sequences (td3, ddpg)
    sequence: int = 24  # recurrent: steps per replayed sequence
    burn_in: int = 6  # recurrent: first steps of each sequence that only refresh the stored hidden states
    gru_size: int = 64  # recurrent: hidden units of each GRU core
    hindsight: int = 0  # H > 0: each step also stores a copy of the step H - 1 back relabelled with a goal reached later (HER; agents/hindsight.py)

    PRESETS = {
        # under 10 minutes on a 2-core CPU: many cheap updates (one per 4 env steps); docs/TRAINING.md
        "cpu": dict(batch_size=128, updates_per_step=4, buffer_size=200_000, learning_starts=10_000, actor_lr=1e-3, critic_lr=1e-3),
        # the Gazebo TD3 code's setting: batch 40, one update per environment step, one-step targets
        "paper": dict(batch_size=40, updates_per_step=1, buffer_size=1_000_000, learning_starts=10_000, actor_lr=1e-3, critic_lr=1e-3, n_step=1),
        "test": dict(batch_size=64, updates_per_step=1, buffer_size=10_000, learning_starts=320, actor_lr=1e-3, critic_lr=1e-3),
    }

    def check(self) -> None:
        for name in ("batch_size", "updates_per_step", "buffer_size", "n_step", "target_every"):
            require(getattr(self, name) >= 1, f"{name} must be >= 1, got {getattr(self, name)}")
        require(self.batch_size <= self.buffer_size, f"batch_size ({self.batch_size}) must not exceed buffer_size ({self.buffer_size})")
        require(self.learning_starts >= 0, f"learning_starts must be >= 0, got {self.learning_starts}")
        for name in ("actor_lr", "critic_lr"):
            require(0 < getattr(self, name) < math.inf, f"{name} must be > 0, got {getattr(self, name)}")
        require(0 < self.tau <= 1, f"tau must be in (0, 1], got {self.tau}")
        require(self.history >= 1, f"history must be >= 1 (1: the observation alone), got {self.history}")
        if self.hindsight:
            require(self.hindsight >= 2, f"hindsight must be 0 (off) or >= 2 (the window of steps a later goal comes from), got {self.hindsight}")
            require(self.n_step == 1 and self.history == 1 and self.recurrent == "none",
                    f"hindsight relabels one-step transitions of the plain observation: it needs n_step=1, history=1 and recurrent=none "
                    f"(got n_step={self.n_step}, history={self.history}, recurrent={self.recurrent})")
        if self.recurrent != "none":
            require(self.history == 1, f"history ({self.history}) and recurrent={self.recurrent} are two memories; choose one (history=1 or recurrent=none)")
            require(self.gru_size >= 1, f"gru_size must be >= 1, got {self.gru_size}")
            require(0 <= self.burn_in < self.sequence, f"burn_in ({self.burn_in}) must be >= 0 and shorter than sequence ({self.sequence})")
            trained = self.trained_steps()
            require(trained >= 1, f"sequence - burn_in ({self.sequence - self.burn_in}) must be >= n_step ({self.n_step}): each sequence trains sequence - burn_in - n_step + 1 steps")
            require(self.batch_size % trained == 0,
                    f"batch_size ({self.batch_size}) must be a multiple of the steps each sequence trains, sequence - burn_in - n_step + 1 = {trained}")

    def trained_steps(self) -> int:
        """Recurrent: the steps of each replayed sequence that a gradient update trains on."""
        return self.sequence - self.burn_in - self.n_step + 1


class Learner(Protocol):
    """What the off-policy agent needs of a learner (TD3Learner, SACLearner)."""

    def __init__(self, config, obs_size: int, action_size: int, intrinsic_head: bool, axis_name: str | None): ...

    def init(self, key: jax.Array, hyper) -> Any: ...

    def exploration(self, key: jax.Array, num_envs: int) -> jp.ndarray:
        """Per-environment exploration parameters (TD3: each one's noise std), (num_envs,)."""

    def act(self, state, obs, key, hyper, env_steps, exploration) -> tuple[jp.ndarray, dict]:
        """Exploratory actions for `obs` (num_envs, obs_size), and metrics."""

    def next_exploration(self, exploration, done, key) -> jp.ndarray:
        """`exploration` after the step, where environments ended their episode (`done`)."""

    def policy(self, state) -> Callable: ...

    def update(self, state, batch: Transition, key, hyper, intrinsic_weight) -> tuple[Any, dict]: ...

    def params(self, state) -> dict: ...

    def updates(self, state) -> jp.ndarray: ...


@struct.dataclass
class OffPolicyState:
    env_state: object  # brax State, batched over environments
    learner: Any
    intrinsic: IntrinsicState | None
    buffer: object  # flashbax buffer state
    window: Transition  # the last n_step single-step transitions of each environment (n, N, ...)
    window_done: jp.ndarray  # (n, N) episode ends in the window
    hyper: Any  # TrainConfig.Hyper
    rng: jax.Array
    env_steps: jp.ndarray  # int32, all environments together
    episode_return: jp.ndarray  # (N,)
    episode_intrinsic: jp.ndarray  # (N,)
    exploration: jp.ndarray  # (N,) each environment's exploration parameter (the learner's)
    memory: Any = None  # what acting carries between steps (agents/memory.py): None, the observation history, the recurrent cores' states
    curriculum: Any = None  # the pool of training pairs (agents/curriculum.py), None without one
    hindsight: Any = None  # the last agent.hindsight steps of each environment, for relabelling (agents/hindsight.py)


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
    """The `Agent` of an off-policy algorithm: `OffPolicyAgent(LearnerClass, config, env)`."""

    def __init__(self, learner_class, config, env, axis_name: str | None = None):
        self.config, self.axis_name = config, axis_name
        ac, ic = self.ac, self.ic = config.agent, config.intrinsic
        self.env = AutoReset(privileged.training_env(env, config), config.pair_draws)
        shards = config.devices if axis_name else 1
        self.num_envs, self.batch_size = config.num_envs // shards, ac.batch_size // shards  # this device's
        self.env_steps_per_iteration = ac.env_steps_per_iteration(config.num_envs)  # all devices' environments, one step each
        self.curriculum = Curriculum(config.curriculum, env, self.num_envs) if config.curriculum.pool else None
        self.teacher = privileged.teacher(env, config)
        self.hindsight = Hindsight(ac.hindsight, env, self.num_envs) if ac.hindsight else None
        obs_size, action_size = env.observation_size, env.action_size
        uses_intrinsic = bool(ic.modules)
        head = uses_intrinsic and ic.value == "separate"
        self.recompute = uses_intrinsic and ic.reward == "recomputed"
        self.intrinsic_head = head
        history = History(ac.history, obs_size) if ac.history > 1 else None
        # the learner's input: with a history, the last k observations; the intrinsic modules read the newest one
        self.single = history.newest if history else (lambda x: x)
        self.learner = learner_class(config, obs_size * ac.history, action_size, head, axis_name)
        self.memory = getattr(self.learner, "memory", None) or history or NoMemory()
        self.intrinsic = None
        if uses_intrinsic:
            # the previous command's slots hold, in s', the action itself (intrinsic.py)
            self.intrinsic = Intrinsic(ic, obs_size, action_size, tuple(getattr(env, "command_slots", ())), axis_name)
        sample = ac.updates_per_step * self.batch_size
        # replay: n-step transitions (flashbax), or each environment's steps in time order
        # (sequences of the recurrent learner)
        self.sequences = None
        if ac.recurrent != "none":
            self.replay_length, self.sequences_per_batch = ac.sequence, self.batch_size // ac.trained_steps()
            self.sequences = SequenceBuffer(ac.buffer_size // config.num_envs, self.num_envs)
            self._example_step = self._step_example(obs_size, action_size)
        else:
            self.buffer = make_buffer(ac.buffer_size // shards, sample, min_size=self.batch_size)
        self._example = example_transition(obs_size * ac.history, action_size, step_fields=head, continued=head and not ic.episodic,
                                           teacher=self.teacher is not None)

    def _step_example(self, obs_size: int, action_size: int) -> Step:
        """A zero step of the time-ordered buffer, with what the memory records."""
        zero, obs = jp.zeros(()), jp.zeros(obs_size)
        carry = jax.tree.map(lambda x: x[0], self.memory.record(self.memory.init(1)))
        return Step(obs, jp.zeros(action_size), zero, zero, obs, zero, zero, **carry)

    def intrinsic_weight(self, h, env_steps: jp.ndarray, intrinsic: IntrinsicState) -> jp.ndarray:
        """w(t): `intrinsic.weight`, or the weight that holds `intrinsic.share`, constant or
        decaying linearly to 0 (`intrinsic.schedule`)."""
        w = self.intrinsic.weight(intrinsic, h.intrinsic)
        if self.ic.schedule == "linear":
            return w * linear_schedule(jp.ones_like(w), jp.zeros_like(w), env_steps, self.ic.decay_steps)
        return w

    def init(self, key: jax.Array, hyper) -> OffPolicyState:
        k_env, k_learner, k_intrinsic, k_next = jax.random.split(key, 4)
        k_next, exploration = self._first_exploration(k_next)
        env_state = jax.vmap(self.env.reset)(jax.random.split(collectives.own_key(k_env, self.axis_name), self.num_envs))
        intrinsic = None
        if self.intrinsic is not None:
            intrinsic = self.intrinsic.init(k_intrinsic, self.num_envs, hyper.intrinsic)
            intrinsic = intrinsic.replace(obs_rms=intrinsic.obs_rms.update(env_state.obs, self.axis_name))
        zeros = jp.zeros(self.num_envs)
        if self.sequences is not None:
            buffer, window, window_done = self.sequences.init(self._example_step), None, None
        else:
            buffer = self.buffer.init(self._example)
            window = jax.tree.map(lambda x: jp.zeros((self.ac.n_step, self.num_envs, *x.shape), x.dtype), self._example)
            window_done = jp.zeros((self.ac.n_step, self.num_envs))
        return OffPolicyState(
            env_state=env_state,
            learner=self.learner.init(k_learner, hyper),
            intrinsic=intrinsic,
            buffer=buffer,
            window=window,
            window_done=window_done,
            hyper=hyper,
            rng=k_next,
            env_steps=jp.zeros((), jp.int32),
            episode_return=zeros,
            episode_intrinsic=zeros,
            exploration=exploration,
            memory=self.memory.init(self.num_envs),
            curriculum=self.curriculum.init(env_state) if self.curriculum else None,
            hindsight=self._hindsight_window() if self.hindsight else None,
        )

    def _hindsight_window(self):
        zeros = lambda *shape: jp.zeros((self.num_envs, *shape))
        example = jax.tree.map(lambda x: jp.zeros((self.num_envs, *x.shape), x.dtype), self._example)
        return self.hindsight.init(Record(example, zeros(2), zeros(), zeros(2), zeros(), zeros(), zeros(), zeros(), zeros()))

    def _first_exploration(self, key):
        """(the key left, the first exploration parameters): a key is split off only for a
        learner whose exploration is drawn, so that others keep their random streams."""
        if not getattr(self.learner, "draws_exploration", False):
            return key, jp.zeros(self.num_envs)
        key, k_draw = jax.random.split(key)
        return key, self.learner.exploration(collectives.own_key(k_draw, self.axis_name), self.num_envs)

    def per_device(self, state: OffPolicyState) -> OffPolicyState:
        """True where each device holds its own leaves in data-parallel training: its
        environments, their episodes and n-step windows, its replay shard."""
        local = filled(state, False).replace(
            env_state=filled(state.env_state, True),
            buffer=filled(state.buffer, True),
            window=filled(state.window, True),
            window_done=filled(state.window_done, True),
            episode_return=True,
            episode_intrinsic=True,
            exploration=True,
            memory=filled(state.memory, True),
            curriculum=filled(state.curriculum, True),
            hindsight=filled(state.hindsight, True),
        )
        if state.intrinsic is not None:
            local = local.replace(intrinsic=local.intrinsic.replace(icm_return=True, rem_return=True, ext_return=True))
        return local

    def policy(self, state: OffPolicyState):
        """The deterministic policy (no exploration), for evaluation: obs -> action, or with a
        memory a `MemoryPolicy` (irm_nav.evaluation.protocol) that carries it."""
        return self.memory.policy(self.learner, state.learner)

    def updates(self, state: OffPolicyState) -> jp.ndarray:
        """Gradient updates (of the critic) so far."""
        return self.learner.updates(state.learner)

    def params(self, state: OffPolicyState) -> dict:
        """The trained parameters by module, for the divergence check."""
        out = self.learner.params(state.learner)
        if state.intrinsic is not None:
            out.update(ICM=state.intrinsic.icm_params, REM=state.intrinsic.rem_params)
        return out

    def iteration(self, state: OffPolicyState) -> tuple[OffPolicyState, dict]:
        cfg, ac, h = self.config, self.ac, state.hyper
        rng, *keys = jax.random.split(state.rng, 5)
        k_noise, k_random, k_sample, k_update = (collectives.own_key(k, self.axis_name) for k in keys)
        obs = state.env_state.obs
        memory, actor_obs = self.memory.observe(state.learner, state.memory, obs)
        explored, act_metrics = self.learner.act(state.learner, actor_obs, k_noise, h, state.env_steps, state.exploration)
        uniform = jax.random.uniform(k_random, (self.num_envs, 2), minval=-1.0, maxval=1.0)
        action = jp.where(state.env_steps < ac.learning_starts, uniform, explored)

        curriculum, metrics, pool, hindsight = state.curriculum, {}, {}, state.hindsight
        if self.curriculum is not None:
            pair, index = self.curriculum.propose(curriculum, jax.random.fold_in(k_random, 1))
            env_state = jax.vmap(self.env.step)(state.env_state, action, pair)
            curriculum, pool = self.curriculum.update(curriculum, pair, index, env_state)
            counts = {k: v for k, v in pool.items() if k.startswith("count/")}
            metrics = {k: v for k, v in pool.items() if k not in counts}
            pool = counts
        else:
            env_state = jax.vmap(self.env.step)(state.env_state, action)
        next_obs, done = env_state.info["last_obs"], env_state.done
        terminal = done * (1.0 - env_state.info["truncation"])

        intrinsic = state.intrinsic
        bonus = weighted = jp.zeros(self.num_envs)
        if self.intrinsic is not None:
            learning = state.env_steps >= ac.learning_starts
            bonus, intrinsic, more = self.intrinsic.collect(intrinsic, obs, action, next_obs, done, env_state.reward, h.intrinsic, learning)
            # no bonus before learning starts: the modules are untrained, and the normalisers
            # start with learning (intrinsic.py)
            bonus = jp.where(learning, bonus, 0.0)
            metrics = {**metrics, **more}
            weight = self.intrinsic_weight(h, state.env_steps, intrinsic)
            weighted = weight * bonus
            metrics["intrinsic/weight"] = weight
        env_steps = state.env_steps + cfg.num_envs  # all devices' environments
        window, window_done = state.window, state.window_done
        if self.sequences is not None:
            step = Step(obs, action, env_state.reward, bonus, next_obs, terminal, done, **self.memory.record(state.memory))
            buffer = self.sequences.add(state.buffer, step)
            can_sample = self.sequences.can_sample(buffer, self.replay_length)
        else:
            discount = jp.full(self.num_envs, h.discount)
            extra = {}
            if self._example.step_intrinsic is not None:
                extra = dict(step_intrinsic=bonus, step_terminal=terminal)
                if self._example.continued_obs is not None:
                    # after an episode's end, the next one's first input (with a history, its first observation in every slot)
                    extra["continued_obs"] = self.memory.observe(state.learner, self.memory.after_step(memory, action, done), env_state.obs)[1]
            next_input = self.memory.next_input(memory, next_obs)
            if self.teacher is not None:  # the teacher's label of the state the agent acted in (DAgger: the learner's own states)
                extra["teacher_action"] = jax.vmap(self.teacher.act)(state.env_state.pipeline_state)
            single = Transition(actor_obs, action, env_state.reward, bonus, next_input, terminal, discount, next_input, **extra)
            push = lambda w, x: jp.concatenate([w[1:], x[None]], axis=0)
            window = jax.tree.map(push, state.window, single)
            window_done = push(state.window_done, done)
            buffer = add_when(self.buffer, state.buffer, n_step(window, window_done, h.discount), env_steps >= ac.n_step * cfg.num_envs)
            if self.hindsight is not None:  # and the relabelled copy of the step agent.hindsight - 1 back (full windows only)
                hindsight = self.hindsight.push(state.hindsight, self.hindsight.record(state.env_state, env_state, single))
                relabelled = self.hindsight.relabel(hindsight, jax.random.fold_in(k_random, 2))
                buffer = add_when(self.buffer, buffer, relabelled, env_steps >= ac.hindsight * cfg.num_envs)
            can_sample = self.buffer.can_sample(buffer)

        learner, intrinsic, update_metrics = jax.lax.cond(
            (env_steps >= ac.learning_starts) & collectives.every(can_sample, self.axis_name),  # holds a batch
            lambda: self._updates(state.learner, intrinsic, buffer, h, env_steps, k_sample, k_update),
            lambda: (state.learner, intrinsic, self._no_update_metrics(state.learner, intrinsic, buffer, h, env_steps)),
        )
        episode_return, episode_intrinsic, episode = episode_metrics(
            env_state, env_state.reward, weighted, state.episode_return, state.episode_intrinsic
        )
        metrics = {
            **collectives.mean(metrics, self.axis_name),
            **collectives.total({**episode, **pool}, self.axis_name),
            **update_metrics,
            **act_metrics,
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
            exploration=self.learner.next_exploration(state.exploration, done, jax.random.fold_in(k_noise, 1)),
            memory=self.memory.after_step(memory, action, done),
            curriculum=curriculum,
            hindsight=hindsight,
        )
        return new_state, metrics

    def _updates(self, learner, intrinsic, buffer, h, env_steps, k_sample, k_update):
        """`updates_per_step` updates on batches sampled together and scanned over."""
        updates = self.ac.updates_per_step
        if self.sequences is not None:
            sample = self.sequences.sample(buffer, k_sample, updates * self.sequences_per_batch, self.replay_length)[0]
            batches = jax.tree.map(lambda x: x.reshape(updates, self.sequences_per_batch, *x.shape[1:]), sample)
        else:
            sample = self.buffer.sample(buffer, k_sample).experience
            batches = jax.tree.map(lambda x: x.reshape(updates, self.batch_size, *x.shape[1:]), sample)
        weight = self.intrinsic_weight(h, env_steps, intrinsic) if self.intrinsic is not None else h.intrinsic.weight

        def one(carry, inputs):
            learner, intrinsic = carry
            batch, key = inputs
            if self.sequences is not None:
                batch = self.sequence_batch(batch, intrinsic, h, weight)
                learner, metrics = self.learner.update(learner, fold(batch, h.discount, self.ac.n_step, self.ac.burn_in), key, h, weight)
                modules = jax.tree.map(lambda x: x.reshape(-1, *x.shape[2:]), (batch.obs, batch.action, batch.next_obs))
            else:
                taught = {} if self.teacher is None else {"teacher_weight": self.teacher_weight(env_steps)}
                learner, metrics = self.learner.update(learner, self.critic_batch(batch, intrinsic, h, weight), key, h, weight, **taught)
                modules = (self.single(batch.obs), batch.action, self.single(batch.step_obs))
            if self.intrinsic is not None:
                intrinsic, more = self.intrinsic.update(intrinsic, *modules, h.intrinsic)
                metrics = {**metrics, **more}
            return (learner, intrinsic), metrics

        keys = jax.random.split(k_update, updates)
        (learner, intrinsic), metrics = jax.lax.scan(one, (learner, intrinsic), (batches, keys))
        metrics = collectives.mean({f"update/{k}": jp.mean(v) for k, v in metrics.items()}, self.axis_name)
        metrics["count/updates"] = jp.asarray(updates, jp.float32)
        metrics["count/update_iterations"] = jp.ones(())
        return learner, intrinsic, metrics

    def teacher_weight(self, env_steps: jp.ndarray) -> jp.ndarray:
        """The teacher term's weight: privileged.teacher, decaying linearly to 0 over privileged.teacher_steps env steps."""
        p = self.config.privileged
        return linear_schedule(jp.float32(p.teacher), jp.float32(0.0), env_steps, p.teacher_steps)

    def critic_batch(self, batch: Transition, intrinsic, h, weight) -> Transition:
        """The batch as the critic learns from it: the bonus folded into the reward with its
        weight (shared value), or the one-step bonus for the intrinsic head; recomputed from
        the current modules where asked (one step: obs -> step_obs)."""
        if self.intrinsic is None:
            return batch
        if self.recompute:
            now = self.intrinsic.bonus(intrinsic, self.single(batch.obs), batch.action, self.single(batch.step_obs))
            batch = batch._replace(intrinsic=now, step_intrinsic=None if batch.step_intrinsic is None else now)
        if self.intrinsic_head:
            return batch
        return batch._replace(reward=batch.reward + weight * batch.intrinsic)

    def sequence_batch(self, steps: Step, intrinsic, h, weight) -> Step:
        """Sampled sequences with the bonus folded into each step's reward with its weight
        (recomputed from the current modules where asked)."""
        if self.intrinsic is None:
            return steps
        bonus = self.intrinsic.bonus(intrinsic, steps.obs, steps.action, steps.next_obs) if self.recompute else steps.intrinsic
        return steps._replace(reward=steps.reward + weight * bonus)

    def _no_update_metrics(self, learner, intrinsic, buffer, h, env_steps):  # the metrics' shapes, zeros
        shapes = jax.eval_shape(lambda: self._updates(learner, intrinsic, buffer, h, env_steps, jax.random.PRNGKey(0), jax.random.PRNGKey(0))[2])
        return jax.tree.map(lambda s: jp.zeros(s.shape, s.dtype), shapes)
