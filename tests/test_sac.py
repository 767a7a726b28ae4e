"""SAC's pieces against hand computations: the squashed Gaussian's log density, the soft
target, the actor's objective, the temperature's direction, and the learner's update
cadence (actor every policy_delay, targets every target_every)."""

import jax
import numpy as np
import pytest
from jax import numpy as jp
from scipy import stats

from irm_nav.agents import losses
from irm_nav.agents.replay import Transition
from irm_nav.agents.sac import SACLearner
from irm_nav.training.config import make_config

OBS, ACT = 5, 2


def test_squashed_sample_log_density_is_the_change_of_variables():
    mean, log_std = jp.array([[0.3, -1.2], [2.0, 0.0]]), jp.array([[-0.5, 0.2], [0.1, -1.0]])
    action, log_prob = losses.squashed_sample(mean, log_std, jax.random.PRNGKey(0))
    u = np.arctanh(np.clip(np.asarray(action, np.float64), -1 + 1e-12, 1 - 1e-12))
    std = np.exp(np.asarray(log_std, np.float64))
    expected = np.sum(stats.norm.logpdf(u, np.asarray(mean), std) - np.log(1 - np.tanh(u) ** 2), axis=-1)
    np.testing.assert_allclose(np.asarray(log_prob), expected, rtol=1e-4, atol=1e-4)
    assert np.all(np.abs(np.asarray(action)) < 1)


def linear_critic(q):
    """A critic that returns the fixed values q (heads, B) whatever its input."""
    return lambda params, obs, action: q


def test_soft_target_against_a_hand_computation():
    actor_apply = lambda p, obs: (jp.zeros((obs.shape[0], ACT)), jp.full((obs.shape[0], ACT), -1.0))
    q = jp.array([[1.0, 4.0], [2.0, 3.0]])  # heads x batch: min is [1, 3]
    reward, terminal, discount, alpha = jp.array([0.5, -1.0]), jp.array([0.0, 1.0]), jp.array([0.9, 0.9]), 0.2
    key = jax.random.PRNGKey(3)
    y = losses.sac_target(actor_apply, linear_critic(q), None, None, jp.zeros((2, OBS)), reward, terminal, discount, alpha, key)
    _, log_prob = losses.squashed_sample(*actor_apply(None, jp.zeros((2, OBS))), key)  # the same draw
    expected = np.array([0.5 + 0.9 * (1.0 - 0.2 * float(log_prob[0])), -1.0])  # the second is terminal
    np.testing.assert_allclose(np.asarray(y), expected, rtol=1e-6)
    without = losses.sac_target(actor_apply, linear_critic(q), None, None, jp.zeros((2, OBS)), reward, terminal, discount, alpha, key, entropy=False)
    np.testing.assert_allclose(np.asarray(without), [0.5 + 0.9 * 1.0, -1.0], rtol=1e-6)


def test_the_actor_objective_is_alpha_log_pi_minus_the_smaller_q():
    actor_apply = lambda p, obs: (jp.zeros((obs.shape[0], ACT)), jp.zeros((obs.shape[0], ACT)))
    q = jp.array([[1.0, 4.0], [2.0, 3.0]])
    key = jax.random.PRNGKey(5)
    loss, log_prob = losses.sac_actor_loss(None, actor_apply, None, linear_critic(q), jp.zeros((2, OBS)), 0.5, key)
    assert float(loss) == pytest.approx(float(np.mean(0.5 * np.asarray(log_prob) - np.array([1.0, 3.0]))), rel=1e-6)


def test_the_temperature_rises_while_the_entropy_is_below_its_target():
    log_prob = jp.array([1.0, 2.0])  # entropy about -1.5, below a target of -2 * -1 ... i.e. log pi + target > 0
    grad = jax.grad(losses.temperature_loss)(jp.log(0.1), log_prob, -1.0)
    assert float(grad) < 0  # gradient descent raises log alpha
    grad = jax.grad(losses.temperature_loss)(jp.log(0.1), jp.array([-3.0, -4.0]), -1.0)
    assert float(grad) > 0  # entropy above the target: alpha falls


def batch(seed, n=32):
    rng = np.random.default_rng(seed)
    f = lambda *shape: jp.asarray(rng.normal(size=shape), jp.float32)
    return Transition(f(n, OBS), jp.asarray(rng.uniform(-1, 1, (n, ACT)), jp.float32), f(n), jp.zeros(n), f(n, OBS),
                      jp.zeros(n), jp.full(n, 0.9), f(n, OBS))


def test_sac_updates_the_actor_and_temperature_every_policy_delay_and_targets_every_target_every():
    config = make_config("test", algo="sac", hidden=(16, 16), agent={"policy_delay": 2, "target_every": 3, "tau": 0.1})
    learner, hyper = SACLearner(config, OBS, ACT), config.hyper()
    state = learner.init(jax.random.PRNGKey(0), hyper)
    assert float(jp.exp(state.log_alpha)) == pytest.approx(config.agent.init_alpha)
    update = jax.jit(learner.update)
    leaf = lambda tree: np.asarray(jax.tree.leaves(tree)[0])
    for i in range(1, 7):
        previous = state
        state, metrics = update(state, batch(i), jax.random.PRNGKey(10 + i), hyper)
        assert not np.array_equal(leaf(state.critic), leaf(previous.critic))
        actor_moved = not np.array_equal(leaf(state.actor), leaf(previous.actor))
        assert actor_moved == (i % 2 == 0) == (float(state.log_alpha) != float(previous.log_alpha))
        targets_moved = not np.array_equal(leaf(state.target_critic), leaf(previous.target_critic))
        assert targets_moved == (i % 3 == 0)
        if targets_moved:
            expected = jax.tree.map(lambda t, o: 0.1 * o + 0.9 * t, previous.target_critic, state.critic)
            for got, want in zip(jax.tree.leaves(state.target_critic), jax.tree.leaves(expected)):
                np.testing.assert_allclose(np.asarray(got), np.asarray(want), rtol=1e-6, atol=1e-7)
    # evaluation takes the mean action: deterministic, inside [-1, 1]
    obs = batch(99).obs
    a1, a2 = learner.policy(state)(obs), learner.policy(state)(obs)
    np.testing.assert_array_equal(np.asarray(a1), np.asarray(a2))
    assert np.all(np.abs(np.asarray(a1)) <= 1)
