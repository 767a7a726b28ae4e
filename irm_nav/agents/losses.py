"""Loss functions and TD targets, written once and shared by the agents.

Each takes params first so that `jax.grad` / `jax.value_and_grad` apply directly.
"""

from __future__ import annotations

from typing import Callable

import jax
from jax import numpy as jp

from irm_nav.agents import collectives

Apply = Callable  # a flax `module.apply`


def td3_target(
    actor_apply: Apply,
    critic_apply: Apply,
    target_actor,
    target_critic,
    next_obs: jp.ndarray,
    reward: jp.ndarray,
    terminal: jp.ndarray,
    discount: jp.ndarray,
    policy_noise: jp.ndarray,
    noise_clip: jp.ndarray,
    key: jax.Array,
    output: int | None = None,
) -> jp.ndarray:
    """Clipped double-Q target with target-policy smoothing:
    y = r + discount * (1 - terminal) * min_i Q'_i(s', clip(pi'(s') + clip(eps, -c, c), -1, 1)).

    `terminal` is 1 only for true episode ends (goal, collision): timeouts bootstrap.
    `discount` may be per sample (discount**n for n-step transitions). With one critic head
    and zero noise this is DDPG's target. `output` picks one output of a critic with several
    (the external or the intrinsic value); the min over heads is taken per output."""
    next_action = actor_apply(target_actor, next_obs)
    eps = jp.clip(policy_noise * jax.random.normal(key, next_action.shape), -noise_clip, noise_clip)
    next_action = jp.clip(next_action + eps, -1.0, 1.0)
    q_next = jp.min(critic_apply(target_critic, next_obs, next_action), axis=0)
    if output is not None:
        q_next = q_next[..., output]
    return reward + discount * (1.0 - terminal) * q_next


def critic_loss(critic_params, critic_apply: Apply, obs, action, target) -> tuple[jp.ndarray, jp.ndarray]:
    """Sum over critic heads (and outputs) of the mean squared TD error; also returns the Q
    values. `target` is (B,) or, for a critic with several outputs, (B, outputs)."""
    q = critic_apply(critic_params, obs, action)  # (heads, B) or (heads, B, outputs)
    return jp.sum(jp.mean(jp.square(q - jax.lax.stop_gradient(target)), axis=1)), q


def actor_loss(actor_params, actor_apply: Apply, critic_params, critic_apply: Apply, obs, intrinsic_weight=None, support=None) -> jp.ndarray:
    """Deterministic policy gradient through the first critic head: -mean Q_1(s, pi(s)); with
    an intrinsic value output, -mean (Q_1,ext + intrinsic_weight * Q_1,int); with a
    distributional critic (`support`), Q_1 is the expectation of its atoms."""
    return -jp.mean(_policy_value(actor_params, actor_apply, critic_params, critic_apply, obs, actor_apply(actor_params, obs), intrinsic_weight, support))


def _policy_value(actor_params, actor_apply, critic_params, critic_apply, obs, action, intrinsic_weight, support) -> jp.ndarray:
    q = critic_apply(critic_params, obs, action)[0]
    if support is not None:
        return jp.sum(jax.nn.softmax(q, axis=-1) * support, axis=-1)
    if intrinsic_weight is not None:
        return q[..., 0] + intrinsic_weight * q[..., 1]
    return q


def taught_actor_loss(actor_params, actor_apply: Apply, critic_params, critic_apply: Apply, obs, teacher_action, teacher_weight,
                      intrinsic_weight=None, support=None) -> tuple[jp.ndarray, jp.ndarray]:
    """TD3+BC's actor loss (Fujimoto and Gu 2021) with a teacher's actions as the behaviour:
    -mean Q / mean |Q| (the scale without gradient) + teacher_weight * mean ||pi(s) - a_teacher||^2,
    and the imitation error. The first term is the deterministic policy gradient up to a
    positive scale, so at teacher_weight 0 the actor follows the critic alone."""
    action = actor_apply(actor_params, obs)
    q = _policy_value(actor_params, actor_apply, critic_params, critic_apply, obs, action, intrinsic_weight, support)
    imitation = jp.mean(jp.sum(jp.square(action - teacher_action), axis=-1))
    return -jp.mean(q) / jax.lax.stop_gradient(jp.maximum(jp.mean(jp.abs(q)), 1e-6)) + teacher_weight * imitation, imitation


def c51_target(
    actor_apply: Apply,
    critic_apply: Apply,
    target_actor,
    target_critic,
    next_obs: jp.ndarray,
    reward: jp.ndarray,
    terminal: jp.ndarray,
    discount: jp.ndarray,
    policy_noise: jp.ndarray,
    noise_clip: jp.ndarray,
    key: jax.Array,
    support: jp.ndarray,
) -> jp.ndarray:
    """The distributional (C51, Bellemare et al. 2017) counterpart of `td3_target`: the
    target critic head with the smaller expected value at the smoothed next action (clipped
    double Q, as FastTD3 does), its distribution shifted to r + discount * (1 - terminal) * z
    and projected back onto the fixed `support` z (atoms). Returns (B, atoms) probabilities."""
    next_action = actor_apply(target_actor, next_obs)
    eps = jp.clip(policy_noise * jax.random.normal(key, next_action.shape), -noise_clip, noise_clip)
    next_action = jp.clip(next_action + eps, -1.0, 1.0)
    probs = jax.nn.softmax(critic_apply(target_critic, next_obs, next_action), axis=-1)  # (heads, B, atoms)
    chosen = jp.argmin(jp.sum(probs * support, axis=-1), axis=0)  # (B,)
    p = jp.take_along_axis(probs, chosen[None, :, None], axis=0)[0]
    shifted = reward[:, None] + (discount * (1.0 - terminal))[:, None] * support[None, :]
    return c51_project(shifted, p, support)


def c51_project(values: jp.ndarray, probs: jp.ndarray, support: jp.ndarray) -> jp.ndarray:
    """Probabilities `probs` at `values` (B, atoms), clipped to the support's range and split
    between the two atoms around each value in proportion to its distance to them."""
    v_min, v_max = support[0], support[-1]
    delta = (v_max - v_min) / (support.shape[0] - 1)
    b = (jp.clip(values, v_min, v_max) - v_min) / delta
    lower, upper = jp.floor(b), jp.ceil(b)
    same = upper == lower  # a value on an atom goes to that atom whole
    w_lower = jp.where(same, 1.0, upper - b)
    w_upper = jp.where(same, 0.0, b - lower)
    atoms = support.shape[0]
    one_hot = lambda index: jax.nn.one_hot(index.astype(jp.int32), atoms)
    return jp.einsum("ba,bak->bk", probs * w_lower, one_hot(lower)) + jp.einsum("ba,bak->bk", probs * w_upper, one_hot(upper))


def c51_critic_loss(critic_params, critic_apply: Apply, obs, action, target_probs) -> tuple[jp.ndarray, jp.ndarray]:
    """Sum over critic heads of the mean cross-entropy to the projected target distribution;
    also returns the logits."""
    logits = critic_apply(critic_params, obs, action)  # (heads, B, atoms)
    log_p = jax.nn.log_softmax(logits, axis=-1)
    return jp.sum(jp.mean(-jp.sum(jax.lax.stop_gradient(target_probs) * log_p, axis=-1), axis=-1)), logits


def polyak(target, online, tau):
    """target <- tau * online + (1 - tau) * target, leaf by leaf."""
    return jax.tree.map(lambda t, o: tau * o + (1.0 - tau) * t, target, online)


def icm_loss(params, icm_apply: Apply, obs, action, next_obs, beta) -> tuple[jp.ndarray, dict]:
    """ICM: (1 - beta) * inverse MSE (continuous actions are regressed) + beta * forward MSE.

    The forward model's target phi(s') is held fixed (stop-gradient) so the forward loss
    cannot be lowered by shrinking the features; the encoder learns from the inverse loss."""
    phi_next, phi_next_pred, action_pred = icm_apply(params, obs, action, next_obs)
    forward = 0.5 * jp.sum(jp.square(phi_next_pred - jax.lax.stop_gradient(phi_next)), axis=-1)
    inverse = jp.mean(jp.square(action_pred - action), axis=-1)
    loss = (1.0 - beta) * jp.mean(inverse) + beta * jp.mean(forward)
    return loss, {"icm/inverse": jp.mean(inverse), "icm/forward": jp.mean(forward)}


def rem_error(params, target_params, rem_apply: Apply, norm_obs) -> jp.ndarray:
    """REM (RND-like): per-sample mean squared disagreement of predictor and fixed random target."""
    predicted = rem_apply(params, norm_obs)
    target = jax.lax.stop_gradient(rem_apply(target_params, norm_obs))
    return jp.mean(jp.square(predicted - target), axis=-1)


def rem_loss(params, target_params, rem_apply: Apply, norm_obs) -> jp.ndarray:
    return jp.mean(rem_error(params, target_params, rem_apply, norm_obs))


def gaussian_log_prob(mean, log_std, x) -> jp.ndarray:
    """Log density of a diagonal Gaussian, summed over the last axis."""
    z = (x - mean) * jp.exp(-log_std)
    return jp.sum(-0.5 * jp.square(z) - log_std - 0.5 * jp.log(2.0 * jp.pi), axis=-1)


def a2c_loss(params, policy_apply: Apply, value_apply: Apply, obs, pre_tanh_action, returns, value_coef, entropy_coef,
             normalize_advantage: bool = False, axis_name: str | None = None):
    """Advantage actor-critic: -log pi(u) * A + value_coef * (R - V)^2 - entropy_coef * H.

    `pre_tanh_action` is the Gaussian sample u with action tanh(u); the tanh's Jacobian does
    not depend on the params, so log N(u) carries the whole policy gradient. With
    `normalize_advantage` A is standardised over the batch (all devices' with an axis name)."""
    mean, log_std = policy_apply(params["policy"], obs)
    value = value_apply(params["value"], obs)
    advantage = jax.lax.stop_gradient(returns - value)
    if normalize_advantage:
        centre = collectives.mean(jp.mean(advantage), axis_name)
        spread = jp.sqrt(collectives.mean(jp.mean(jp.square(advantage - centre)), axis_name) + 1e-8)
        advantage = (advantage - centre) / spread
    log_prob = gaussian_log_prob(mean, log_std, pre_tanh_action)
    entropy = jp.sum(log_std + 0.5 * jp.log(2.0 * jp.pi * jp.e), axis=-1)
    policy = -jp.mean(log_prob * advantage)
    value_loss = jp.mean(jp.square(returns - value))
    loss = policy + value_coef * value_loss - entropy_coef * jp.mean(entropy)
    return loss, {"a3c/policy_loss": policy, "a3c/value_loss": value_loss, "a3c/entropy": jp.mean(entropy), "a3c/value": jp.mean(value)}


def n_step_returns(rewards, terminals, truncations, bootstrap_values, final_value, discount) -> jp.ndarray:
    """Discounted returns over a (T, N) rollout, cut at terminals; at a timeout the return
    bootstraps from the value of the observation the episode reached (`bootstrap_values`),
    and after the last step from `final_value`."""

    def back(carry, x):
        reward, terminal, truncation, value_end = x
        ret = reward + discount * (1.0 - terminal) * jp.where(truncation > 0, value_end, carry)
        return ret, ret

    _, returns = jax.lax.scan(back, final_value, (rewards, terminals, truncations, bootstrap_values), reverse=True)
    return returns


def squashed_sample(mean, log_std, key) -> tuple[jp.ndarray, jp.ndarray]:
    """a = tanh(u), u ~ N(mean, exp(log_std)), and log pi(a): the Gaussian's log density of u
    less the tanh's log Jacobian, sum_i log(1 - tanh(u_i)^2), in its stable form
    2 (log 2 - u - softplus(-2u))."""
    u = mean + jp.exp(log_std) * jax.random.normal(key, mean.shape)
    log_jacobian = jp.sum(2.0 * (jp.log(2.0) - u - jax.nn.softplus(-2.0 * u)), axis=-1)
    return jp.tanh(u), gaussian_log_prob(mean, log_std, u) - log_jacobian


def sac_target(actor_apply: Apply, critic_apply: Apply, actor_params, target_critic, next_obs, reward, terminal, discount, alpha,
               key: jax.Array, output: int | None = None, entropy: bool = True) -> jp.ndarray:
    """Soft clipped double-Q target: y = r + discount * (1 - terminal) * (min_i Q'_i(s', a') -
    alpha * log pi(a' | s')), a' drawn from the current policy. `output` picks one output of
    a critic with several; `entropy=False` leaves the entropy term out (the intrinsic head's
    value is of the bonus alone)."""
    next_action, log_prob = squashed_sample(*actor_apply(actor_params, next_obs), key)
    q_next = jp.min(critic_apply(target_critic, next_obs, next_action), axis=0)
    if output is not None:
        q_next = q_next[..., output]
    soft = q_next - alpha * log_prob if entropy else q_next
    return reward + discount * (1.0 - terminal) * soft


def sac_actor_loss(actor_params, actor_apply: Apply, critic_params, critic_apply: Apply, obs, alpha, key: jax.Array,
                   intrinsic_weight=None) -> tuple[jp.ndarray, jp.ndarray]:
    """E[alpha * log pi(a | s) - min_i Q_i(s, a)], a drawn from the policy (reparameterised);
    with an intrinsic value output, Q = Q_ext + intrinsic_weight * Q_int per head. Also
    returns log pi of the drawn actions (for the temperature)."""
    action, log_prob = squashed_sample(*actor_apply(actor_params, obs), key)
    q = critic_apply(critic_params, obs, action)  # (heads, B) or (heads, B, 2)
    if intrinsic_weight is not None:
        q = q[..., 0] + intrinsic_weight * q[..., 1]
    return jp.mean(alpha * log_prob - jp.min(q, axis=0)), log_prob


def temperature_loss(log_alpha, log_prob, target_entropy) -> jp.ndarray:
    """SAC's temperature objective: -log alpha * E[log pi + target entropy] (log pi held
    fixed), which raises alpha while the policy's entropy is below the target."""
    return -log_alpha * jp.mean(jax.lax.stop_gradient(log_prob) + target_entropy)
