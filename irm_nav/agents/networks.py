"""Flax networks: MLP torso, deterministic actor, Q critics (twin), Gaussian policy and value,
and the recurrent (GRU) actor and critics.

All are plain `flax.linen` modules; params live in explicit pytrees owned by the agents.
"""

from __future__ import annotations

import math
from typing import Sequence

import flax.linen as nn
import jax
from jax import numpy as jp


def orthogonal(scale: float = 1.0):
    """flax's recurrent-kernel initializer (`jax.nn.initializers.orthogonal`: the Q of a
    Gaussian matrix's QR, R's diagonal made positive, so Haar-random) computed by Gram-Schmidt
    in plain jnp ops instead of LAPACK. jaxlib's CPU QR kernel fans its batch out into the
    intra-op thread pool that runs it and waits; a program with many vmapped QRs (the GRU
    cores' kernels over seeds) can fill that pool with waiting kernels and block forever
    (docs/DETOUR.md). Gram-Schmidt's positive norms are R's positive diagonal, so the two
    agree to rounding on the same key."""

    def init(key, shape, dtype=jp.float32):
        rows, cols = math.prod(shape[:-1]), shape[-1]
        a = jax.random.normal(key, (rows, cols) if rows >= cols else (cols, rows), dtype)
        q = _gram_schmidt(a)
        return scale * (q if rows >= cols else q.T).reshape(shape)

    return init


def _gram_schmidt(a):
    """The orthonormal columns of a tall full-rank `a` in order (classical Gram-Schmidt with
    one re-orthogonalisation, which keeps them orthogonal to rounding in float32)."""
    k = a.shape[1]

    def column(j, q):
        earlier = q * (jp.arange(k) < j)
        v = a[:, j]
        for _ in range(2):
            v = v - earlier @ (earlier.T @ v)
        return q.at[:, j].set(v / jp.linalg.norm(v))

    return jax.lax.fori_loop(0, k, column, jp.zeros_like(a))


class MLP(nn.Module):
    """Dense layers with ReLU between them (none after the last); with `layer_norm`, each
    hidden layer's output is layer-normalised before its ReLU (as FastTD3's critic)."""

    sizes: Sequence[int]
    layer_norm: bool = False

    @nn.compact
    def __call__(self, x):
        for i, size in enumerate(self.sizes):
            x = nn.Dense(size, name=f"dense_{i}")(x)
            if i < len(self.sizes) - 1:
                if self.layer_norm:
                    x = nn.LayerNorm(name=f"norm_{i}")(x)
                x = nn.relu(x)
        return x


class Actor(nn.Module):
    """obs -> action in [-1, 1]^d (tanh output), as in the public Gazebo TD3 navigation code's 24-800-600-2 actor."""

    hidden: Sequence[int]
    action_size: int

    @nn.compact
    def __call__(self, obs):
        return jp.tanh(MLP((*self.hidden, self.action_size))(obs))


class Critic(nn.Module):
    """(obs, action) -> Q values, (heads, ...) or, with `outputs` > 1, (heads, ..., outputs):
    `heads` = 2 for TD3's twin critics; a second output is the value of the intrinsic
    bonus (an agent with its own value head for it), on the same torso; a distributional
    critic's outputs are the logits of its atoms.

    The action enters at the input with the observation, so every layer's weights get a
    gradient (the public Gazebo TD3 code's critic multiplied by `.weight.data`, so two of its layers never
    learned)."""

    hidden: Sequence[int]
    heads: int = 2
    outputs: int = 1
    layer_norm: bool = False

    @nn.compact
    def __call__(self, obs, action):
        x = jp.concatenate([obs, action], axis=-1)
        q = [MLP((*self.hidden, self.outputs), self.layer_norm, name=f"q{i}")(x) for i in range(self.heads)]
        q = jp.stack(q, axis=0)  # (heads, ..., outputs)
        return q[..., 0] if self.outputs == 1 else q


class GaussianPolicy(nn.Module):
    """obs -> (mean, log_std) of a diagonal Gaussian over pre-tanh actions (for A3C)."""

    hidden: Sequence[int]
    action_size: int

    @nn.compact
    def __call__(self, obs):
        mean = MLP((*self.hidden, self.action_size))(obs)
        log_std = self.param("log_std", nn.initializers.constant(-0.5), (self.action_size,))
        return mean, jp.broadcast_to(log_std, mean.shape)


class Value(nn.Module):
    """obs -> V(obs)."""

    hidden: Sequence[int]

    @nn.compact
    def __call__(self, obs):
        return MLP((*self.hidden, 1))(obs)[..., 0]


LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0  # SAC's range of the policy's log std


class SquashedGaussianActor(nn.Module):
    """obs -> (mean, log_std) of a diagonal Gaussian over pre-tanh actions, the log std
    state-dependent and squashed into [LOG_STD_MIN, LOG_STD_MAX] (SAC's actor; the action
    is tanh of a sample, the deterministic action tanh(mean))."""

    hidden: Sequence[int]
    action_size: int

    @nn.compact
    def __call__(self, obs):
        out = MLP((*self.hidden, 2 * self.action_size))(obs)
        mean, raw = jp.split(out, 2, axis=-1)
        log_std = LOG_STD_MIN + 0.5 * (LOG_STD_MAX - LOG_STD_MIN) * (jp.tanh(raw) + 1.0)
        return mean, log_std


class RecurrentActor(nn.Module):
    """A GRU core over (observation, previous action), as LSTM-TD3's memory branch, and a
    head on (hidden state, observation) -> action in [-1, 1]^d.

    `core(h, obs, prev_action)` -> the hidden state after this step's input; `head(h, obs)`
    -> the action."""

    hidden: Sequence[int]
    action_size: int
    gru_size: int

    def setup(self):
        self.gru = nn.GRUCell(self.gru_size, recurrent_kernel_init=orthogonal())
        self.mlp = MLP((*self.hidden, self.action_size))

    def core(self, h, obs, prev_action):
        return self.gru(h, jp.concatenate([obs, prev_action], axis=-1))[0]

    def head(self, h, obs):
        return jp.tanh(self.mlp(jp.concatenate([h, obs], axis=-1)))

    def __call__(self, h, obs, prev_action):
        return self.head(self.core(h, obs, prev_action), obs)


class RecurrentCritic(nn.Module):
    """`heads` Q networks, each with its own GRU core over (observation, previous action)
    and a head on (hidden state, observation, action) -> Q. Hidden
    states are (heads, ..., gru_size); Q values (heads, ...)."""

    hidden: Sequence[int]
    heads: int
    gru_size: int

    def setup(self):
        self.grus = [nn.GRUCell(self.gru_size, recurrent_kernel_init=orthogonal(), name=f"gru{i}") for i in range(self.heads)]
        self.mlps = [MLP((*self.hidden, 1), name=f"q{i}") for i in range(self.heads)]

    def core(self, h, obs, prev_action):
        x = jp.concatenate([obs, prev_action], axis=-1)
        return jp.stack([gru(h[i], x)[0] for i, gru in enumerate(self.grus)])

    def head(self, h, obs, action):
        return jp.stack([mlp(jp.concatenate([h[i], obs, action], axis=-1))[..., 0] for i, mlp in enumerate(self.mlps)])

    def __call__(self, h, obs, prev_action, action):
        return self.head(self.core(h, obs, prev_action), obs, action)
