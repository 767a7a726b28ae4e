"""The intrinsic bonus: its scale, schedule, value head, stored or recomputed rewards, the
action echo, and the share the logs report, against hand computations."""

import json
from pathlib import Path

import jax
import numpy as np
import pytest
from jax import numpy as jp

from irm_nav.agents import make_agent
from irm_nav.agents.intrinsic import Intrinsic, IntrinsicConfig
from irm_nav.agents.td3 import TD3Learner
from irm_nav.typed_config import ConfigError, hyper
from irm_nav.training.config import make_config
from irm_nav.training.metrics import summarize_call
from irm_nav.agents.replay import Transition
from tests.point_env import PointGoal

OBS, ACT, ENVS = 6, 2, 8
GAMMA = 0.9
HYPER = hyper(IntrinsicConfig(weight=1.0, lr=1e-3, icm_beta=0.2, gamma=GAMMA))
ON = jp.bool_(True)  # learning has started: the statistics update


def module(command_slots=(), **overrides):
    config = IntrinsicConfig(**{"modules": ("icm", "rem"), "hidden": (16, 16), "features": 8, "norm_window": 0, **overrides})
    return Intrinsic(config, OBS, ACT, command_slots)


def rollout(seed: int, steps: int):
    """Random observations, actions, external rewards and episode ends for ENVS environments."""
    rng = np.random.default_rng(seed)
    f = lambda *shape: jp.asarray(rng.normal(size=shape), jp.float32)
    done = jp.asarray(rng.uniform(size=(steps, ENVS)) < 0.2, jp.float32)
    return f(steps, ENVS, OBS), jp.asarray(rng.uniform(-1, 1, (steps, ENVS, ACT)), jp.float32), f(steps, ENVS, OBS), done, 10 * f(steps, ENVS)


def discounted(rewards: np.ndarray, done: np.ndarray, gamma: float, episodic: bool = True) -> np.ndarray:
    """R_t = gamma * R_{t-1} + r_t per environment, restarted after an episode's last step."""
    out, ret = np.zeros_like(rewards), np.zeros(rewards.shape[1])
    for t in range(len(rewards)):
        ret = gamma * ret + rewards[t]
        out[t] = ret
        if episodic:
            ret = ret * (1 - done[t])
    return out


@pytest.mark.parametrize("unit", ["extrinsic", "raw"])
def test_bonus_is_r_hat_in_units_of_the_external_returns_std(unit):
    m = module(unit=unit)
    state = m.init(jax.random.PRNGKey(0), ENVS, HYPER)
    obs, action, next_obs, done, reward = rollout(1, 12)
    collect, raw_rewards = jax.jit(m.collect), jax.jit(m.raw_rewards)
    for t in range(12):
        icm, rem = raw_rewards(state, obs[t], action[t], next_obs[t])
        bonus, state, metrics = collect(state, obs[t], action[t], next_obs[t], done[t], reward[t], HYPER, ON)
    # the statistics of everything seen: the variance of every step's discounted external return
    returns = discounted(np.asarray(reward), np.asarray(done), GAMMA)
    expected_scale = np.sqrt(returns.var() + 1e-8) if unit == "extrinsic" else 1.0
    assert float(metrics["intrinsic/unit"]) == pytest.approx(expected_scale, rel=1e-3)
    r_hat = m.combine(icm / np.sqrt(state.icm_return_rms.var + 1e-8), rem / np.sqrt(state.rem_return_rms.var + 1e-8))
    np.testing.assert_allclose(np.asarray(bonus), expected_scale * np.asarray(r_hat), rtol=1e-3)
    assert float(metrics["intrinsic/icm_raw"]) == pytest.approx(float(jp.mean(icm)), rel=1e-5)


@pytest.mark.parametrize("episodic", [True, False])
def test_module_returns_restart_at_episode_ends_only_when_episodic(episodic):
    m = module(episodic=episodic)
    state = m.init(jax.random.PRNGKey(0), ENVS, HYPER)
    obs, action, next_obs, done, reward = rollout(2, 6)
    raw, collect, raw_rewards = [], jax.jit(m.collect), jax.jit(m.raw_rewards)
    for t in range(6):  # the modules do not learn here, so the raw rewards are those of a fixed module ...
        raw.append(np.asarray(raw_rewards(state, obs[t], action[t], next_obs[t])[1]))
        _, state, _ = collect(state, obs[t], action[t], next_obs[t], done[t], reward[t], HYPER, ON)
    # ... but obs_rms moves, so compare each step's return with the raw rewards it was fed
    expected = discounted(np.stack(raw), np.asarray(done), GAMMA, episodic)[-1] * (1 - np.asarray(done[-1]) if episodic else 1)
    np.testing.assert_allclose(np.asarray(state.rem_return), expected, rtol=1e-5, atol=1e-6)
    # the external return restarts at episode ends in both cases
    ext = discounted(np.asarray(reward), np.asarray(done), GAMMA)[-1] * (1 - np.asarray(done[-1]))
    np.testing.assert_allclose(np.asarray(state.ext_return), ext, rtol=1e-5, atol=1e-4)


def test_statistics_start_with_learning_and_hold_their_window():
    m = module(norm_window=64)
    state = m.init(jax.random.PRNGKey(0), ENVS, HYPER)
    obs, action, next_obs, done, reward = rollout(3, 40)
    collect = jax.jit(m.collect)
    for t in range(5):  # before learning starts: the returns accumulate, their statistics stay at their prior
        _, state, _ = collect(state, obs[t], action[t], next_obs[t], done[t], reward[t], HYPER, jp.bool_(False))
    for rms in (state.icm_return_rms, state.rem_return_rms, state.ext_return_rms, state.bonus_abs_rms, state.ext_abs_rms):
        assert float(rms.count) == pytest.approx(1e-4) and float(rms.var) == 1.0
    assert float(jp.abs(state.ext_return).sum()) > 0
    for t in range(5, 40):
        _, state, _ = collect(state, obs[t], action[t], next_obs[t], done[t], reward[t], HYPER, ON)
    assert float(state.ext_abs_rms.count) == pytest.approx(64 + ENVS)  # at most the window, plus the last batch
    # |r_ext|'s mean: a window of 64 samples forgets the start (the last batches weigh most)
    recent = np.abs(np.asarray(reward[-8:])).mean()
    assert abs(float(state.ext_abs_rms.mean) - recent) < abs(np.abs(np.asarray(reward[5:])).mean() - recent) + 0.5


def echo_data(key, n=256):
    """s, a, s' where s' ends with the action just taken, as the env's previous command
    does, and s ends with the command before it; everything else is noise. Fresh data at
    every step, so that nothing is memorised."""
    k_obs, k_action, k_next = jax.random.split(key, 3)
    obs = jax.random.normal(k_obs, (n, OBS))
    action = jax.random.uniform(k_action, (n, ACT), minval=-1, maxval=1)
    return obs, action, jp.concatenate([jax.random.normal(k_next, (n, OBS - ACT)), action], axis=-1)


def trained_icm(inputs: str):
    """An ICM trained on `echo_data`; its inverse and forward losses on unseen data."""
    m = Intrinsic(IntrinsicConfig(modules=("icm",), hidden=(32, 32), features=16, inputs=inputs, icm_beta=0.5), OBS, ACT,
                  command_slots=(OBS - 2, OBS - 1))
    state = m.init(jax.random.PRNGKey(0), 8, HYPER)
    state = state.replace(obs_rms=state.obs_rms.update(jp.concatenate(echo_data(jax.random.PRNGKey(1), 4096)[::2])))

    @jax.jit
    def train(state):
        step = lambda s, key: (m.update(s, *echo_data(key), HYPER)[0], None)
        return jax.lax.scan(step, state, jax.random.split(jax.random.PRNGKey(2), 400))[0]

    _, metrics = jax.jit(lambda s: m.update(s, *echo_data(jax.random.PRNGKey(3)), HYPER))(train(state))
    return float(metrics["icm/inverse"]), float(metrics["icm/forward"])


def test_the_echo_of_the_action_is_left_out_of_s_prime_only():
    # inverse model: with the echo it reads a off s'; without (either way) nothing predicts it
    assert trained_icm("full")[0] < 0.02
    assert trained_icm("no_command")[0] > 0.25 and trained_icm("no_echo")[0] > 0.25  # uniform actions have variance 1/3
    # s' holds s's command slots under no_echo: the modules never see the action there
    m = module(command_slots=(OBS - 2, OBS - 1), inputs="no_echo")
    state = m.init(jax.random.PRNGKey(0), ENVS, HYPER)
    obs, action, next_obs = echo_data(jax.random.PRNGKey(4), 8)
    x, x_next = m.inputs(state, obs, next_obs)
    np.testing.assert_array_equal(np.asarray(x_next[:, -2:]), np.asarray(x[:, -2:]))
    np.testing.assert_array_equal(np.asarray(x_next[:, :-2]), np.asarray(state.obs_rms.normalize(next_obs)[:, :-2]))


def test_s_keeps_its_command_for_the_forward_model_unless_no_command():
    # the previous command is the forward model's only proxy for the lagging velocity: no_echo
    # keeps it in s (and copies it into s'); no_command leaves it out of both
    obs, _, next_obs = echo_data(jax.random.PRNGKey(5), 8)
    for inputs, width in (("no_echo", OBS), ("no_command", OBS - 2), ("full", OBS)):
        m = module(command_slots=(OBS - 2, OBS - 1), inputs=inputs)
        state = m.init(jax.random.PRNGKey(0), ENVS, HYPER)
        x, x_next = m.inputs(state, obs, next_obs)
        assert x.shape[-1] == x_next.shape[-1] == width
        normalized = state.obs_rms.normalize(obs)
        np.testing.assert_array_equal(np.asarray(x), np.asarray(normalized if width == OBS else normalized[:, :-2]))


def test_the_env_names_its_command_slots(get_env):
    env = get_env("empty").env
    reset = get_env("empty").reset(jax.random.PRNGKey(0))
    state = get_env("empty").step(reset, jp.array([0.0, 0.5]))
    v, w = env.config.v_max * 0.5, env.config.w_max * 0.5
    command = np.asarray(state.obs)[list(env.command_slots)]
    np.testing.assert_allclose(command, [v, w], rtol=1e-6)  # the raw observation's previous command


def agent_with(**overrides):
    """irm_td3 on the point env (its registry default holds the bonus at a share; share=0 gives a fixed weight)."""
    config = make_config("test", algo="irm_td3", **overrides)
    return make_agent(config, PointGoal()), config


def test_weight_schedule_constant_and_linear():
    agent, config = agent_with(intrinsic=dict(share=0.0, weight=0.4, schedule="linear", decay_steps=1000))
    h = config.hyper()
    state = agent.intrinsic.init(jax.random.PRNGKey(0), 4, h.intrinsic)
    got = [float(agent.intrinsic_weight(h, jp.int32(t), state)) for t in (0, 250, 1000, 5000)]
    np.testing.assert_allclose(got, [0.4, 0.3, 0.0, 0.0], atol=1e-7)
    agent, config = agent_with(**{"intrinsic.share": 0.0, "intrinsic.weight": 0.4})
    assert float(agent.intrinsic_weight(config.hyper(), jp.int32(10**6), state)) == pytest.approx(0.4)


def test_the_share_mode_sets_the_weight_from_the_bonus_and_reward_magnitudes():
    agent, config = agent_with(intrinsic=dict(share=0.2, weight=7.0))
    h = config.hyper()
    state = agent.intrinsic.init(jax.random.PRNGKey(0), 4, h.intrinsic)
    state = state.replace(ext_abs_rms=state.ext_abs_rms._replace(mean=jp.float32(3.0)), bonus_abs_rms=state.bonus_abs_rms._replace(mean=jp.float32(0.5)))
    w = float(agent.intrinsic_weight(h, jp.int32(0), state))
    assert w == pytest.approx(0.2 / 0.8 * 3.0 / 0.5, rel=1e-5)  # then |w b| / (|r| + |w b|) = 1.5 / 4.5 ... = 0.2 of the magnitude
    assert w * 0.5 / (3.0 + w * 0.5) == pytest.approx(0.2, rel=1e-5)


def replayed(n=16, seed=3):
    rng = np.random.default_rng(seed)
    f = lambda *shape: jp.asarray(rng.normal(size=shape), jp.float32)
    z = jp.zeros(n)
    return Transition(f(n, 5), jp.asarray(rng.uniform(-1, 1, (n, 2)), jp.float32), f(n), f(n) ** 2, f(n, 5), z, jp.full(n, 0.9), f(n, 5),
                      step_intrinsic=f(n) ** 2, step_terminal=jp.ones(n))


@pytest.mark.parametrize("source", ["stored", "recomputed"])
def test_the_critic_learns_stored_or_recomputed_bonuses_with_their_weight(source):
    agent, config = agent_with(intrinsic=dict(share=0.0, weight=0.5, reward=source), agent=dict(n_step=1))
    h = config.hyper()
    state = jax.jit(agent.init)(jax.random.PRNGKey(0), h)
    b = replayed()._replace(step_intrinsic=None, step_terminal=None)
    got = agent.critic_batch(b, state.intrinsic, h, jp.float32(0.5))
    bonus = b.intrinsic if source == "stored" else agent.intrinsic.bonus(state.intrinsic, b.obs, b.action, b.step_obs)
    np.testing.assert_allclose(np.asarray(got.reward), np.asarray(b.reward + 0.5 * bonus), rtol=1e-6)
    if source == "recomputed":  # from the current modules: not what was stored
        assert not np.allclose(np.asarray(bonus), np.asarray(b.intrinsic))


def head_learner(**agent):
    """A TD3 learner with the intrinsic head: no smoothing noise, intrinsic discount 0.8."""
    config = make_config("test", algo="td3", hidden=(16, 16), agent={"policy_noise": 0.0, **agent}, intrinsic={"gamma": 0.8})
    return TD3Learner(config, 5, 2, intrinsic_head=True), config.hyper()


@pytest.mark.parametrize("episodic", [True, False])
def test_intrinsic_head_targets_cut_only_episodic_bonuses(episodic):
    td3, h = head_learner()
    state = td3.init(jax.random.PRNGKey(0), h)
    b = replayed()
    b = b._replace(continued_obs=None if episodic else b.obs[::-1])  # every first step ended an episode
    _, metrics = td3.update(state, b, jax.random.PRNGKey(1), h, jp.float32(0.7))
    critic = lambda obs: td3.critic.apply(state.target_critic, obs, td3.actor.apply(state.target_actor, obs))  # (heads, n, 2)
    if episodic:
        expected_int = b.step_intrinsic  # terminal: no bootstrap
    else:
        expected_int = b.step_intrinsic + 0.8 * jp.min(critic(b.continued_obs)[..., 1], axis=0)
    expected_ext = b.reward + b.discount * jp.min(critic(b.next_obs)[..., 0], axis=0)
    assert float(metrics["q/intrinsic_target"]) == pytest.approx(float(jp.mean(expected_int)), rel=1e-5)
    assert float(metrics["q/target"]) == pytest.approx(float(jp.mean(expected_ext)), rel=1e-5)


def test_actor_ascends_external_plus_weighted_intrinsic_value():
    td3, h = head_learner(policy_delay=1)
    state = td3.init(jax.random.PRNGKey(0), h)
    b = replayed()
    new, metrics = td3.update(state, b, jax.random.PRNGKey(1), h, jp.float32(0.7))
    # with policy_delay 1 the actor steps at once, against the critic this update produced
    q = td3.critic.apply(new.critic, b.obs, td3.actor.apply(state.actor, b.obs))[0]
    assert float(metrics["loss/actor"]) == pytest.approx(-float(jp.mean(q[:, 0] + 0.7 * q[:, 1])), rel=1e-5)


@pytest.mark.parametrize(
    "overrides, message",
    [
        ({"intrinsic.episodic": False}, "episodic=false needs value=separate"),
        ({"intrinsic.reward": "recomputed", "agent.n_step": 3}, "intrinsic.reward=recomputed needs agent.n_step=1 or intrinsic.value=separate"),
        ({"intrinsic.schedule": "linear"}, "schedule=linear needs decay_steps >= 1"),
        ({"intrinsic.unit": "huge"}, "unit='huge' is not valid; choose one of: 'extrinsic', 'raw'"),
        ({"intrinsic.share": 1.0}, "share must be in [0, 1), got 1.0"),
    ],
)
def test_bad_intrinsic_options_are_one_line(overrides, message):
    with pytest.raises(ConfigError) as error:
        make_config("test", algo="irm_td3", **overrides)
    assert message in str(error.value) and "\n" not in str(error.value)


def test_intrinsic_share_is_the_weighted_bonus_share_of_the_reward_magnitude():
    counts = {k: 0.0 for k in ("count/episodes", "count/goals", "count/collisions", "count/timeouts", "sum/episode_return",
                               "sum/episode_intrinsic", "sum/episode_length", "sum/reward_external", "count/updates")}
    metrics = {**counts, "count/env_steps": 100.0, "sum/reward_external_abs": 30.0, "sum/reward_intrinsic": 10.0}
    summary = summarize_call(metrics)
    assert summary["train/intrinsic_share"] == pytest.approx(10.0 / 40.0)
    assert summary["reward/intrinsic"] == pytest.approx(0.1) and summary["reward/magnitude"] == pytest.approx(40.0 / 100.0)



@pytest.fixture(scope="module")
def point_run():
    """irm_td3 on the point env: 200 iterations of 16 environments, learning from env step
    320 on, the bonus held at a 30 % share of the reward's magnitude (statistics over about
    the last 20 iterations); the metrics of every iteration and the final state."""
    config = make_config("test", algo="irm_td3", num_envs=16, agent=dict(learning_starts=320, batch_size=32),
                         intrinsic=dict(share=0.3, norm_window=320))
    agent = make_agent(config, PointGoal())
    state = agent.init(jax.random.PRNGKey(0), config.hyper())
    step = jax.jit(agent.iteration)
    history = []
    for _ in range(200):
        state, metrics = step(state)
        history.append(jax.device_get(metrics))
    return config, agent, state, history


@pytest.mark.slow
def test_no_bonus_before_learning_starts(point_run):
    config, agent, state, history = point_run
    before = [m for i, m in enumerate(history) if (i + 1) * 16 <= config.agent.learning_starts]
    assert len(before) == 20 and all(float(m["sum/reward_intrinsic"]) == 0.0 for m in before)
    assert any(float(m["sum/reward_intrinsic"]) > 0 for m in history[25:])


@pytest.mark.slow
def test_the_agents_intrinsic_sums_add_up(point_run):
    # every weighted bonus the critic was given is in an episode's sum, ended or still running
    config, agent, state, history = point_run
    given = sum(float(m["sum/reward_intrinsic"]) for m in history)
    in_episodes = sum(float(m["sum/episode_intrinsic"]) for m in history) + float(jp.sum(state.episode_intrinsic))
    assert in_episodes == pytest.approx(given, rel=1e-4)


@pytest.mark.slow
def test_the_share_mode_holds_the_measured_share(point_run):
    config, agent, state, history = point_run
    late = history[60:]
    bonus = sum(float(m["sum/reward_intrinsic_abs"]) for m in late)
    external = sum(float(m["sum/reward_external_abs"]) for m in late)
    assert bonus / (bonus + external) == pytest.approx(0.3, abs=0.06)


def test_the_bonus_methods_start_at_a_share_and_a_weight_needs_share_zero():
    # E1's choice on the validation pairs (docs/data/results/study/choices.json)
    chosen = json.loads((Path(__file__).parents[1] / "docs/data/results/study/choices.json").read_text())["share"]
    assert make_config("test", algo="irm_td3").intrinsic.share == make_config("test", algo="icm_td3").intrinsic.share == chosen == 0.03
    agent, config = agent_with(intrinsic=dict(weight=7.0))  # a weight alone does not leave the share mode
    h = config.hyper()
    state = agent.intrinsic.init(jax.random.PRNGKey(0), 4, h.intrinsic)
    state = state.replace(ext_abs_rms=state.ext_abs_rms._replace(mean=jp.float32(2.0)), bonus_abs_rms=state.bonus_abs_rms._replace(mean=jp.float32(1.0)))
    assert float(agent.intrinsic_weight(h, jp.int32(0), state)) == pytest.approx(0.03 / 0.97 * 2.0, rel=1e-5)
