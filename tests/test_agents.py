"""TD3 / DDPG / A3C learners and the intrinsic modules, against hand-computed cases."""

import jax
import numpy as np
import pytest
from jax import numpy as jp

from irm_nav.agents import losses
from irm_nav.agents.common import RunningMeanStd
from irm_nav.agents.intrinsic import Intrinsic, IntrinsicConfig
from irm_nav.agents.replay import Transition
from irm_nav.agents.td3 import TD3Learner
from irm_nav.training.config import make_config
from irm_nav.typed_config import hyper

OBS, ACT = 6, 2


def td3_learner(algo="td3", head=False, obs=OBS, **agent):
    """A TD3 learner of 16-16 networks, its config's traced scalars (learning rates 1e-3,
    tau 0.05, smoothing noise 0.2 clipped at 0.5) and the config."""
    config = make_config("test", algo=algo, hidden=(16, 16),
                         agent={"actor_lr": 1e-3, "critic_lr": 1e-3, "tau": 0.05, "policy_noise": 0.2, "noise_clip": 0.5, **agent})
    return TD3Learner(config, obs, ACT, head), config.hyper(), config


_, HYPER, _ = td3_learner()


def batch(key, n=32, terminal_every=4):
    k = jax.random.split(key, 4)
    next_obs = jax.random.normal(k[3], (n, OBS))
    return Transition(
        obs=jax.random.normal(k[0], (n, OBS)),
        action=jax.random.uniform(k[1], (n, ACT), minval=-1, maxval=1),
        reward=jax.random.normal(k[2], (n,)),
        intrinsic=jp.zeros(n),
        next_obs=next_obs,
        terminal=(jp.arange(n) % terminal_every == 0).astype(jp.float32),
        discount=jp.full(n, 0.9),
        step_obs=next_obs,
    )


def test_td3_target_matches_hand_computation():
    # linear "networks" so the target can be computed by hand in numpy
    actor_apply = lambda p, s: jp.tanh(s @ p)
    critic_apply = lambda p, s, a: jp.stack([s @ p[0] + a @ p[1], s @ p[2] + a @ p[3]])
    rng = np.random.default_rng(0)
    actor = jp.asarray(rng.normal(size=(OBS, ACT)), jp.float32)
    critic = [jp.asarray(rng.normal(size=shape), jp.float32) for shape in [(OBS,), (ACT,), (OBS,), (ACT,)]]
    next_obs = jp.asarray(rng.normal(size=(5, OBS)), jp.float32)
    reward = jp.asarray([1.0, -2.0, 0.5, 0.0, 3.0])
    terminal = jp.asarray([0.0, 1.0, 0.0, 0.0, 1.0])
    key = jax.random.PRNGKey(3)
    y = losses.td3_target(actor_apply, critic_apply, actor, critic, next_obs, reward, terminal, 0.9, 0.4, 0.5, key)

    eps = np.clip(0.4 * np.asarray(jax.random.normal(key, (5, ACT))), -0.5, 0.5)
    assert (np.abs(0.4 * np.asarray(jax.random.normal(key, (5, ACT)))) > 0.5).any()  # clipping exercised
    a = np.clip(np.tanh(np.asarray(next_obs) @ np.asarray(actor)) + eps, -1, 1)
    c = [np.asarray(x) for x in critic]
    q = np.minimum(np.asarray(next_obs) @ c[0] + a @ c[1], np.asarray(next_obs) @ c[2] + a @ c[3])
    expected = np.asarray(reward) + 0.9 * (1 - np.asarray(terminal)) * q
    np.testing.assert_allclose(np.asarray(y), expected, rtol=1e-5, atol=1e-5)
    # terminal transitions do not bootstrap: their target is the reward itself
    np.testing.assert_allclose(np.asarray(y)[[1, 4]], [-2.0, 3.0])

    loss, qs = losses.critic_loss(critic, critic_apply, next_obs, jp.asarray(a, jp.float32), y)
    q_all = np.stack([np.asarray(next_obs) @ c[0] + a @ c[1], np.asarray(next_obs) @ c[2] + a @ c[3]])
    assert float(loss) == pytest.approx(float(np.sum(np.mean((q_all - expected) ** 2, axis=1))), rel=1e-5)


def test_td3_delays_actor_and_moves_targets_by_tau():
    td3, _, _ = td3_learner(heads=2, policy_delay=2, target_every=2)
    state = td3.init(jax.random.PRNGKey(0), HYPER)
    update = jax.jit(td3.update)
    leaf = lambda tree: np.asarray(jax.tree.leaves(tree)[0])
    for i in range(1, 7):
        previous = state
        state, metrics = update(state, batch(jax.random.PRNGKey(i)), jax.random.PRNGKey(100 + i), HYPER)
        assert not np.array_equal(leaf(state.critic), leaf(previous.critic))  # critic: every step
        delayed = i % 2 == 0
        assert float(metrics["actor_updates"]) == float(delayed)
        assert np.array_equal(leaf(state.actor), leaf(previous.actor)) != delayed
        if delayed:
            expected = jax.tree.map(lambda t, o: 0.05 * o + 0.95 * t, previous.target_critic, state.critic)
            for got, want in zip(jax.tree.leaves(state.target_critic), jax.tree.leaves(expected)):
                np.testing.assert_allclose(np.asarray(got), np.asarray(want), rtol=1e-6, atol=1e-7)
            expected = jax.tree.map(lambda t, o: 0.05 * o + 0.95 * t, previous.target_actor, state.actor)
            for got, want in zip(jax.tree.leaves(state.target_actor), jax.tree.leaves(expected)):
                np.testing.assert_allclose(np.asarray(got), np.asarray(want), rtol=1e-6, atol=1e-7)
        else:
            for got, want in zip(jax.tree.leaves(state.target_critic), jax.tree.leaves(previous.target_critic)):
                np.testing.assert_array_equal(np.asarray(got), np.asarray(want))
    assert int(state.critic_updates) == 6


def test_every_critic_layer_gets_a_gradient():
    td3, _, _ = td3_learner()
    state = td3.init(jax.random.PRNGKey(0), HYPER)
    b = batch(jax.random.PRNGKey(1))
    target = jp.ones(32)
    grads = jax.grad(lambda p: losses.critic_loss(p, td3.critic.apply, b.obs, b.action, target)[0])(state.critic)
    kernels = [g for path, g in jax.tree_util.tree_leaves_with_path(grads) if "kernel" in jax.tree_util.keystr(path)]
    assert len(kernels) == 6  # two heads x three layers
    assert all(float(jp.abs(g).max()) > 0 for g in kernels)


def test_ddpg_is_one_critic_without_smoothing_or_delay():
    td3, hyper, config = td3_learner("ddpg")
    c = config.agent
    assert (c.heads, c.policy_delay, c.target_every, c.target_smoothing) == (1, 1, 1, False)
    state = td3.init(jax.random.PRNGKey(0), hyper)
    new, metrics = td3.update(state, batch(jax.random.PRNGKey(1)), jax.random.PRNGKey(2), hyper)
    assert float(metrics["actor_updates"]) == 1.0  # actor every step
    # the target uses the target actor's action exactly (no noise): same key-independent value
    b = batch(jax.random.PRNGKey(5))
    y1 = losses.td3_target(td3.actor.apply, td3.critic.apply, state.target_actor, state.target_critic, b.next_obs, b.reward, b.terminal, 0.9, 0.0, 0.5, jax.random.PRNGKey(0))
    y2 = losses.td3_target(td3.actor.apply, td3.critic.apply, state.target_actor, state.target_critic, b.next_obs, b.reward, b.terminal, 0.9, 0.0, 0.5, jax.random.PRNGKey(9))
    np.testing.assert_array_equal(np.asarray(y1), np.asarray(y2))


INTRINSIC = IntrinsicConfig(modules=("icm", "rem"), weight=1.0, lr=1e-3, icm_beta=0.2, gamma=0.99)
INTRINSIC_HYPER = hyper(INTRINSIC)


@pytest.fixture(scope="module")
def intrinsic():
    module = Intrinsic(IntrinsicConfig(modules=("icm", "rem"), hidden=(64, 64), features=16), OBS, ACT)
    state = module.init(jax.random.PRNGKey(0), 8, INTRINSIC_HYPER)
    return module, state


def trained_on(module, state, b, steps=300):
    update = jax.jit(module.update)
    history = []
    for _ in range(steps):
        state, metrics = update(state, b.obs, b.action, b.next_obs, INTRINSIC_HYPER)
        history.append({k: float(v) for k, v in metrics.items()})
    return state, history


def test_icm_and_rem_losses_fall_and_rem_target_is_fixed(intrinsic):
    module, state = intrinsic
    b = batch(jax.random.PRNGKey(1), n=64)
    state = state.replace(obs_rms=state.obs_rms.update(b.obs))
    new, history = trained_on(module, state, b)
    assert history[-1]["loss/icm"] < 0.5 * history[0]["loss/icm"]
    assert history[-1]["loss/rem"] < 0.2 * history[0]["loss/rem"]
    for got, want in zip(jax.tree.leaves(new.rem_target), jax.tree.leaves(state.rem_target)):
        np.testing.assert_array_equal(np.asarray(got), np.asarray(want))
    assert not np.array_equal(np.asarray(jax.tree.leaves(new.rem_params)[0]), np.asarray(jax.tree.leaves(state.rem_params)[0]))


def test_intrinsic_reward_is_larger_for_novel_states(intrinsic):
    module, state = intrinsic
    seen = batch(jax.random.PRNGKey(1), n=64)
    state = state.replace(obs_rms=state.obs_rms.update(seen.obs))
    state, _ = trained_on(module, state, seen)
    novel = batch(jax.random.PRNGKey(2), n=64)
    novel = novel._replace(obs=novel.obs + 2.0, next_obs=novel.next_obs + 2.0)  # a region never trained on
    raw_rewards = jax.jit(module.raw_rewards)
    icm_seen, rem_seen = raw_rewards(state, seen.obs, seen.action, seen.next_obs)
    icm_new, rem_new = raw_rewards(state, novel.obs, novel.action, novel.next_obs)
    assert float(jp.mean(icm_new)) > 3 * float(jp.mean(icm_seen))
    assert float(jp.mean(rem_new)) > 3 * float(jp.mean(rem_seen))


def test_intrinsic_return_stops_at_episode_end(intrinsic):
    module, state = intrinsic
    b = batch(jax.random.PRNGKey(3), n=8)
    done = jp.array([0, 1, 0, 0, 1, 0, 0, 0], jp.float32)
    collect = jax.jit(module.collect)
    reward, new, _ = collect(state, b.obs, b.action, b.next_obs, done, b.reward, INTRINSIC_HYPER, jp.bool_(True))
    assert float(jp.min(reward)) >= 0.0
    # the running intrinsic return restarts where an episode ended and keeps going elsewhere
    assert np.all(np.asarray(new.icm_return)[[1, 4]] == 0) and np.all(np.asarray(new.rem_return)[[1, 4]] == 0)
    assert np.all(np.asarray(new.icm_return)[[0, 2, 3]] > 0)
    # a second step: ended environments accumulate only the new episode's reward
    reward2, newer, _ = collect(new, b.obs, b.action, b.next_obs, jp.zeros(8), b.reward, INTRINSIC_HYPER, jp.bool_(True))
    icm2, _ = module.raw_rewards(new, b.obs, b.action, b.next_obs)
    np.testing.assert_allclose(np.asarray(newer.icm_return)[[1, 4]], np.asarray(icm2)[[1, 4]], rtol=1e-6)


def test_irm_combination():
    module = Intrinsic(IntrinsicConfig(modules=("icm", "rem")), OBS, ACT)
    r = module.combine(jp.array([1.0, 4.0, 0.0]), jp.array([1.0, 1.0, 2.0]))
    np.testing.assert_allclose(np.asarray(r), [1.0, 7.0 / 3.0, 2.0 / 3.0], rtol=1e-6)
    only_icm = Intrinsic(IntrinsicConfig(modules=("icm",)), OBS, ACT)
    np.testing.assert_allclose(np.asarray(only_icm.combine(jp.array([2.0]), jp.array([5.0]))), [2.0])


def test_running_mean_std_matches_numpy():
    data = np.random.default_rng(0).normal(3.0, 2.0, (5, 100, 4)).astype(np.float32)
    rms = RunningMeanStd.create((4,))
    for chunk in data:
        rms = rms.update(jp.asarray(chunk))
    flat = data.reshape(-1, 4)
    np.testing.assert_allclose(np.asarray(rms.mean), flat.mean(0), rtol=1e-3)
    np.testing.assert_allclose(np.asarray(rms.var), flat.var(0), rtol=1e-3)


def test_n_step_returns_hand_computed():
    rewards = jp.array([[1.0], [2.0], [3.0], [4.0]])
    terminal = jp.array([[0.0], [1.0], [0.0], [0.0]])
    truncation = jp.array([[0.0], [0.0], [1.0], [0.0]])
    bootstrap = jp.array([[0.0], [0.0], [10.0], [0.0]])
    final = jp.array([20.0])
    g = 0.5
    returns = np.asarray(losses.n_step_returns(rewards, terminal, truncation, bootstrap, final, g))[:, 0]
    # t=3: 4 + g*20; t=2: timeout -> 3 + g*10; t=1: terminal -> 2; t=0: 1 + g*2
    np.testing.assert_allclose(returns, [1 + g * 2, 2, 3 + g * 10, 4 + g * 20])


def test_n_step_transition_hand_computed():
    from irm_nav.agents.replay import n_step

    n, envs = 3, 3
    obs = jp.arange(n * envs, dtype=jp.float32).reshape(n, envs, 1)
    window = Transition(
        obs=obs,
        action=jp.zeros((n, envs, ACT)),
        reward=jp.array([[1.0, 1.0, 1.0], [2.0, 2.0, 2.0], [4.0, 4.0, 4.0]]),
        intrinsic=jp.array([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 0.0, 0.0]]),
        next_obs=obs + 100.0,
        terminal=jp.array([[0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.0]]),
        discount=jp.full((n, envs), 0.5),
        step_obs=obs + 100.0,
    )
    # env 0 runs on; env 1 crashes at its 2nd step; env 2 times out at its 1st step
    done = jp.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.0]])
    t = n_step(window, done, 0.5)
    np.testing.assert_allclose(np.asarray(t.reward), [1 + 0.5 * 2 + 0.25 * 4, 1 + 0.5 * 2, 1])
    np.testing.assert_allclose(np.asarray(t.intrinsic), [1 + 0.5 + 0.25, 0, 0])
    np.testing.assert_allclose(np.asarray(t.discount), [0.125, 0.25, 0.5])
    np.testing.assert_allclose(np.asarray(t.terminal), [0, 1, 0])  # the timeout bootstraps
    np.testing.assert_allclose(np.asarray(t.next_obs)[:, 0], [106, 104, 102])  # obs reached where it stopped
    np.testing.assert_allclose(np.asarray(t.step_obs)[:, 0], [100, 101, 102])  # one step after obs
    np.testing.assert_allclose(np.asarray(t.obs)[:, 0], [0, 1, 2])


def test_a3c_scales_rewards_by_the_running_std_of_the_discounted_return():
    from irm_nav.agents.a3c import scale_rewards
    from irm_nav.agents.common import RunningMeanStd

    rng = np.random.default_rng(0)
    reward = rng.normal(size=(2, 5, 3)).astype(np.float32) * 50  # two rollouts of 5 steps, 3 environments
    done = (rng.uniform(size=(2, 5, 3)) < 0.3).astype(np.float32)
    rms, ret = RunningMeanStd.create(), jp.zeros(3)
    expected_ret, seen = np.zeros(3), []
    for k in range(2):
        scaled, rms, ret = scale_rewards(jp.asarray(reward[k]), jp.asarray(done[k]), rms, ret, 0.9)
        for t in range(5):
            expected_ret = 0.9 * expected_ret + reward[k, t]
            seen.append(expected_ret.copy())
            expected_ret *= 1 - done[k, t]
        np.testing.assert_allclose(np.asarray(scaled), reward[k] / np.sqrt(np.var(seen)), rtol=1e-3)
    np.testing.assert_allclose(np.asarray(ret), expected_ret, rtol=1e-5)


def test_a2c_advantages_are_standardised_per_batch():
    policy = lambda p, obs: (obs @ p, jp.zeros((obs.shape[0], 1)))
    value = lambda p, obs: jp.zeros(obs.shape[0])
    obs = jp.ones((4, 1))
    params = {"policy": jp.ones((1, 1)), "value": None}
    u = jp.array([[2.0], [0.0], [1.0], [1.0]])
    returns = jp.array([10.0, 30.0, 20.0, 20.0])  # advantages (values 0): standardised to [-1.41, 1.41, 0, 0]
    _, parts = losses.a2c_loss(params, policy, value, obs, u, returns, 0.5, 0.0, normalize_advantage=True)
    log_prob = -0.5 * (np.array([2.0, 0.0, 1.0, 1.0]) - 1.0) ** 2 - 0.5 * np.log(2 * np.pi)
    adv = np.array([-1.0, 1.0, 0.0, 0.0]) * np.sqrt(2.0)
    assert float(parts["a3c/policy_loss"]) == pytest.approx(-np.mean(log_prob * adv), rel=1e-4)


def test_policy_delay_defaults_to_each_algorithms_own_and_can_equalise_actor_updates():
    delay = lambda algo, **kw: make_config("test", algo=algo, **kw).agent.policy_delay
    assert (delay("td3"), delay("irm_td3"), delay("ddpg")) == (2, 2, 1)
    # the fair arms: TD3 with DDPG's actor-update count, DDPG with TD3's
    assert (delay("td3", **{"agent.policy_delay": 1}), delay("ddpg", **{"agent.policy_delay": 2})) == (1, 2)


def test_targets_move_at_their_own_rate_whatever_the_actor_delay():
    # policy delay 1 (an actor step at every critic step) with targets every third step
    td3, hyper, _ = td3_learner(policy_delay=1, target_every=3)
    state = td3.init(jax.random.PRNGKey(0), hyper)
    update = jax.jit(td3.update)
    leaf = lambda tree: np.asarray(jax.tree.leaves(tree)[0])
    for i in range(1, 7):
        previous = state
        state, metrics = update(state, batch(jax.random.PRNGKey(i)), jax.random.PRNGKey(100 + i), hyper)
        assert float(metrics["actor_updates"]) == 1.0
        moved = not np.array_equal(leaf(state.target_critic), leaf(previous.target_critic))
        assert moved == (i % 3 == 0)
        if moved:
            expected = jax.tree.map(lambda t, o: 0.05 * o + 0.95 * t, previous.target_actor, state.actor)
            for got, want in zip(jax.tree.leaves(state.target_actor), jax.tree.leaves(expected)):
                np.testing.assert_allclose(np.asarray(got), np.asarray(want), rtol=1e-6, atol=1e-7)


def test_c51_projection_against_a_hand_computation():
    support = jp.linspace(-2.0, 2.0, 5)  # atoms at -2, -1, 0, 1, 2
    probs = jp.array([[0.0, 0.5, 0.5, 0.0, 0.0]])
    # r = 0.5, discount 0.5: the two atoms' values -1 -> 0, 0 -> 0.5 (half to 0, half to 1)
    values = 0.5 + 0.5 * support[None]
    projected = np.asarray(losses.c51_project(values, probs, support))[0]
    np.testing.assert_allclose(projected, [0.0, 0.0, 0.75, 0.25, 0.0], atol=1e-6)
    # beyond the support: clipped to its end atoms; the mass is kept
    far = np.asarray(losses.c51_project(jp.array([[-9.0, 9.0, 1.5, 0.0, 0.0]]), jp.array([[0.2, 0.3, 0.5, 0.0, 0.0]]), support))[0]
    np.testing.assert_allclose(far, [0.2, 0.0, 0.0, 0.25, 0.55], atol=1e-6)
    assert float(far.sum()) == pytest.approx(1.0)


def test_c51_target_takes_the_head_with_the_smaller_expectation():
    support = jp.linspace(-1.0, 1.0, 3)
    actor_apply = lambda p, s: jp.zeros((s.shape[0], ACT))
    # head 0 all mass on +1, head 1 all mass on 0: the target keeps head 1's distribution
    critic_apply = lambda p, s, a: jp.stack([jp.tile(jp.array([-20.0, -20.0, 20.0]), (s.shape[0], 1)), jp.tile(jp.array([-20.0, 20.0, -20.0]), (s.shape[0], 1))])
    target = losses.c51_target(actor_apply, critic_apply, None, None, jp.zeros((2, OBS)), jp.array([0.0, 0.5]), jp.array([0.0, 1.0]),
                               jp.array([0.9, 0.9]), 0.0, 0.5, jax.random.PRNGKey(0), support)
    # sample 0: 0 + 0.9 * 0 = 0 -> atom 0; sample 1: terminal, the reward 0.5 -> half on 0, half on 1
    np.testing.assert_allclose(np.asarray(target), [[0.0, 1.0, 0.0], [0.0, 0.5, 0.5]], atol=1e-5)


@pytest.mark.slow  # a training iteration
def test_per_environment_noise_levels_are_drawn_in_range_and_again_when_an_episode_ends():
    from irm_nav.agents import make_agent
    from tests.point_env import PointGoal

    config = make_config("test", algo="td3", num_envs=64, agent=dict(expl_noise_per_env=(0.05, 0.4), learning_starts=0))
    agent = make_agent(config, PointGoal())
    state = agent.init(jax.random.PRNGKey(0), config.hyper())
    sigma = np.asarray(state.exploration)
    assert sigma.min() >= 0.05 and sigma.max() <= 0.4 and np.std(sigma) > 0.05
    step = jax.jit(agent.iteration)
    new, _ = step(state)
    ended = np.asarray(new.env_state.done) > 0
    np.testing.assert_array_equal(np.asarray(new.exploration)[~ended], sigma[~ended])
    for _ in range(30):  # PointGoal's episodes last at most 20 steps: every environment has ended one
        new, _ = step(new)
    assert np.all(np.asarray(new.exploration) != sigma)


def test_a_windowed_running_mean_std_forgets_what_came_before():
    rng = np.random.default_rng(1)
    first, second = rng.normal(0.0, 1.0, (100, 100)), rng.normal(5.0, 2.0, (100, 100))
    windowed, cumulative = RunningMeanStd.create(), RunningMeanStd.create()
    for chunk in np.concatenate([first, second]):
        windowed = windowed.update(jp.asarray(chunk, jp.float32), window=1000)
        cumulative = cumulative.update(jp.asarray(chunk, jp.float32))
    assert float(cumulative.mean) == pytest.approx(np.concatenate([first, second]).mean(), abs=1e-3)  # everything seen
    assert float(windowed.mean) == pytest.approx(5.0, abs=0.15) and float(windowed.var) == pytest.approx(4.0, rel=0.15)  # the recent
    assert float(windowed.count) == pytest.approx(1100)
