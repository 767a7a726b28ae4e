"""Memory (agent.history, agent.recurrent; docs/TRAINING.md): the observation history and the recurrent TD3 against
the cue corridor (tests/cue_corridor.py), whose junction a memoryless policy provably
gets right half the time; the carries' resets at episode ends; the time-ordered buffer's
windows; the n-step folding of sequences; the bad settings."""

from types import SimpleNamespace

import jax
import numpy as np
import pytest
from jax import numpy as jp

from irm_nav.agents import make_agent
from irm_nav.agents.memory import History
from irm_nav.agents.networks import orthogonal
from irm_nav.agents.recurrent import RecurrentMemory, RecurrentNetworks, fold, starts
from irm_nav.agents.replay import SequenceBuffer, Step
from irm_nav.envs import GOAL
from irm_nav.evaluation.protocol import MemoryPolicy, run_episodes
from irm_nav.training.config import make_config
from irm_nav.typed_config import ConfigError
from tests.cue_corridor import LENGTH, CueCorridor
from tests.point_env import PointGoal

ITERATIONS = 300  # of 16 environments: 4,800 env steps
PROBE = dict(n_step=1, batch_size=48, updates_per_step=2, learning_starts=320, expl_noise_start=0.5, expl_noise_end=0.1,
             expl_noise_decay_steps=3000)
ARMS = {"memoryless": {}, "history": {"history": LENGTH}, "gru": {"recurrent": "gru", "sequence": 8, "burn_in": 2, "gru_size": 16}}


def probe_config(**agent):
    return make_config("test", algo="td3", num_envs=16, hidden=(32, 32), discount=0.9, intrinsic={"modules": ()}, agent={**PROBE, **agent})


def balanced_keys(n: int = 100):
    """Reset keys of n episodes with cue -1 and n with cue +1."""
    keys = jax.random.split(jax.random.PRNGKey(7), 8 * n)
    cues = np.asarray(jax.vmap(CueCorridor().reset)(keys).pipeline_state[:, 0])
    return jp.concatenate([keys[np.flatnonzero(cues < 0)[:n]], keys[np.flatnonzero(cues > 0)[:n]]])


@pytest.fixture(scope="module")
def trained():
    """arm -> (agent, final state, the balanced episodes' outcomes) after ITERATIONS iterations."""
    env, keys, out = CueCorridor(), balanced_keys(), {}
    for arm, fields in ARMS.items():
        config = probe_config(**fields)
        agent = make_agent(config, env)
        state = jax.jit(agent.init)(jax.random.PRNGKey(0), config.hyper())
        state, _ = jax.jit(lambda s: jax.lax.scan(lambda s, _: agent.iteration(s), s, None, length=ITERATIONS))(state)
        episodes = jax.jit(lambda s: run_episodes(env, agent.policy(s), keys))(state)
        out[arm] = agent, state, np.asarray(episodes["outcome"])
    return out


@pytest.mark.parametrize("shape", [(64, 64), (8, 8), (20, 5), (5, 20), (3, 4, 6)])
def test_the_gru_kernels_initializer_is_flaxs_orthogonal_one(shape):
    key = jax.random.PRNGKey(3)
    q = np.asarray(orthogonal(2.0)(key, shape))
    np.testing.assert_allclose(q, np.asarray(jax.nn.initializers.orthogonal(2.0)(key, shape)), atol=1e-5)
    flat = q.reshape(-1, shape[-1])
    gram = flat.T @ flat if flat.shape[0] >= flat.shape[1] else flat @ flat.T
    np.testing.assert_allclose(gram, 4.0 * np.eye(len(gram)), atol=1e-5)


def test_the_recurrent_agents_init_calls_no_lapack_qr():
    # jaxlib's CPU QR kernel waits on the thread pool it runs on: many vmapped QRs block forever
    config = probe_config(**ARMS["gru"])
    agent = make_agent(config, CueCorridor())
    hlo = jax.jit(jax.vmap(agent.init, in_axes=(0, None))).lower(jax.random.split(jax.random.PRNGKey(0), 3), config.hyper()).as_text()
    assert "'gru'" in str(jax.tree_util.tree_structure(jax.eval_shape(agent.init, jax.random.PRNGKey(0), config.hyper()).learner))
    assert "geqrf" not in hlo and "custom_call" not in hlo


def test_the_junction_looks_the_same_whatever_the_cue():
    env = CueCorridor()
    states = jax.vmap(env.reset)(balanced_keys(2))
    for _ in range(LENGTH - 1):
        states = jax.vmap(env.step)(states, jp.zeros((4, 2)))
    obs = np.asarray(states.obs)
    assert obs[:, 2].tolist() == [1.0] * 4 and (obs == obs[0]).all()  # at the junction, one observation for both cues


@pytest.mark.slow  # three training runs (the module's fixture)
def test_a_memoryless_policy_is_right_half_the_time_and_a_recurrent_one_every_time(trained):
    # the junction's observation is the same for both cues (the test above), so a policy of
    # the observation turns one way for both: right on exactly the 100 episodes of one cue
    success = {arm: float(np.mean(outcome == GOAL)) for arm, (_, _, outcome) in trained.items()}
    assert success["memoryless"] == 0.5
    assert success["gru"] >= 0.95 and success["history"] >= 0.95
    # the arms made the same env steps and the same gradient updates
    steps = {arm: int(state.env_steps) for arm, (_, state, _) in trained.items()}
    updates = {arm: int(agent.updates(state)) for arm, (agent, state, _) in trained.items()}
    assert len(set(steps.values())) == 1 and len(set(updates.values())) == 1 and updates["gru"] > 0


@pytest.mark.slow  # three training runs (the module's fixture)
def test_the_agents_stored_sequences_reset_at_every_episode_start(trained):
    agent, state, _ = trained["gru"]
    windows, _, _ = agent.sequences.sample(state.buffer, jax.random.PRNGKey(1), 2000, agent.replay_length)
    first = np.asarray(windows.obs[..., 1]) == 0  # the corridor's step 0: an episode's first step
    reset = np.asarray(starts(windows.done)) > 0
    # inside a window the unroll resets exactly where an episode starts ...
    np.testing.assert_array_equal(reset[:, 1:], first[:, 1:])
    # ... and a window that opens on an episode's first step starts from zero hidden states and action
    for name in ("actor_hidden", "critic_hidden", "prev_action"):
        opened = np.asarray(getattr(windows, name))[:, 0][first[:, 0]]
        assert opened.size and not opened.any(), name
    later = np.asarray(windows.actor_hidden)[:, 0][~first[:, 0]]
    assert np.abs(later).max() > 0  # mid-episode states are stored, not zeros


def test_sampled_windows_are_consecutive_steps_of_one_environment_and_reset_at_every_boundary():
    capacity, envs, rows, length = 10, 3, 25, 5
    buffer = SequenceBuffer(capacity, envs)
    example = Step(*(jp.zeros(2) if i in (0, 4) else jp.zeros(()) if i != 1 else jp.zeros(1) for i in range(7)))
    state = buffer.init(example)
    episode = np.zeros(envs, int)
    for t in range(rows):  # environment e's episodes end every 3 + e steps
        done = np.array([(t + 1) % (3 + e) == 0 for e in range(envs)], np.float32)
        obs = jp.asarray(np.stack([np.full(envs, t), episode], -1), jp.float32)  # (time, episode) by hand
        state = buffer.add(state, Step(obs, jp.zeros((envs, 1)), jp.zeros(envs), jp.zeros(envs), obs, jp.zeros(envs), jp.asarray(done)))
        episode = episode + done.astype(int)
    windows, env, _ = buffer.sample(state, jax.random.PRNGKey(0), 3000, length)
    time, ep = np.asarray(windows.obs[..., 0]), np.asarray(windows.obs[..., 1])
    assert set(np.asarray(env).tolist()) == {0, 1, 2}
    np.testing.assert_array_equal(np.diff(time, axis=1), 1)  # consecutive, never across the ring's newest step
    assert time.min() == rows - capacity and time.max() == rows - 1  # every kept step can be drawn, nothing older
    boundary = np.diff(ep, axis=1) != 0
    np.testing.assert_array_equal(np.asarray(starts(windows.done))[:, 1:] > 0, boundary)
    assert boundary.any()


def test_the_acting_carries_reset_where_an_episode_ends():
    config = probe_config(**ARMS["gru"])
    nets = RecurrentNetworks(config, 3, 2)
    memory = RecurrentMemory(nets)
    params = dict(zip(("actor", "critic"), nets.init(jax.random.PRNGKey(0), jax.random.PRNGKey(1))))
    learner = SimpleNamespace(**params)
    carry, _ = memory.observe(learner, memory.init(2), jp.ones((2, 3)))
    action = jp.full((2, 2), 0.5)
    after = memory.after_step(carry, action, jp.array([1.0, 0.0]))
    for name in ("actor", "critic", "prev_action"):
        now = np.asarray(getattr(after, name))
        was = np.asarray(getattr(carry._replace(prev_action=action), name))
        env_axis = 1 if name == "critic" else 0
        assert not np.take(now, 0, env_axis).any()  # the ended episode's environment starts from zeros
        np.testing.assert_array_equal(np.take(now, 1, env_axis), np.take(was, 1, env_axis))
    assert np.abs(np.asarray(carry.actor)).max() > 0
    # the history: an episode's first observation fills every slot
    history = History(3, 2)
    stack, _ = history.observe(None, history.init(1), jp.array([[1.0, 1.0]]))
    stack, _ = history.observe(None, stack, jp.array([[2.0, 2.0]]))
    stack = history.after_step(stack, None, jp.array([1.0]))
    _, x = history.observe(None, stack, jp.array([[9.0, 9.0]]))
    np.testing.assert_array_equal(np.asarray(x), [[9.0] * 6])


def test_the_unroll_resets_at_a_boundary_inside_a_sequence_as_a_step_by_step_loop_does():
    config = probe_config(**ARMS["gru"])
    nets = RecurrentNetworks(config, 3, 2)
    actor, _ = nets.init(jax.random.PRNGKey(0), jax.random.PRNGKey(1))
    rng = np.random.default_rng(0)
    length, boundary = 7, 4  # step 3 ends an episode, step 4 starts the next
    obs, prev = (jp.asarray(rng.normal(size=(1, length, d)), jp.float32) for d in (3, 2))
    done = jp.zeros((1, length)).at[0, boundary - 1].set(1.0)
    h0 = jp.asarray(rng.normal(size=(1, 16)), jp.float32)
    steps = Step(obs, prev, jp.zeros((1, length)), jp.zeros((1, length)), obs, jp.zeros((1, length)), done, prev_action=prev)
    hs = np.asarray(nets.unroll(nets.actor_core, actor, h0, steps, burn_in=2))
    h, expected = h0, []
    for t in range(length):
        h = jp.zeros_like(h) if t == boundary else h
        h = nets.actor_core(actor, h, obs[:, t], prev[:, t])
        expected.append(np.asarray(h)[0])
    np.testing.assert_allclose(hs[0], np.stack(expected), rtol=1e-5, atol=1e-6)
    fresh = np.asarray(nets.actor_core(actor, jp.zeros((1, 16)), obs[:, boundary], prev[:, boundary]))[0]
    np.testing.assert_allclose(hs[0, boundary], fresh, rtol=1e-5, atol=1e-6)  # nothing of the ended episode is left


def test_fold_sums_n_step_rewards_up_to_an_end_and_bootstraps_where_they_stop():
    length, n, burn_in, gamma = 8, 3, 2, 0.9
    reward = jp.arange(1.0, length + 1.0)[None]
    done = jp.zeros((1, length)).at[0, 4].set(1.0)  # step 4 ends an episode (a goal)
    terminal = done
    zeros = jp.zeros((1, length, 1))
    steps = Step(zeros, zeros, reward, jp.zeros((1, length)), zeros, terminal, done)
    batch = fold(steps, gamma, n, burn_in)
    # trained steps 2..5 (T = 8 - 2 - 3 + 1 = 4); windows [2,3,4], [3,4|], [4|], [5,6,7]
    np.testing.assert_allclose(np.asarray(batch.reward), [3 + 0.9 * 4 + 0.81 * 5, 4 + 0.9 * 5, 5, 6 + 0.9 * 7 + 0.81 * 8], rtol=1e-6)
    np.testing.assert_array_equal(np.asarray(batch.next_obs.index), [[4, 4, 4, 7]])
    np.testing.assert_allclose(np.asarray(batch.discount), [0.9**3, 0.9**2, 0.9, 0.9**3], rtol=1e-6)
    np.testing.assert_array_equal(np.asarray(batch.terminal), [1, 1, 1, 0])
    np.testing.assert_array_equal(np.asarray(batch.obs.index), [[2, 3, 4, 5]])


def test_run_episodes_carries_a_memory_policy():
    # a hand-written policy that keeps the first observation's cue solves the corridor
    remember = MemoryPolicy(lambda n: jp.zeros(n), lambda obs, cue: (jp.stack([jp.where(cue == 0, obs[:, 0], cue), jp.zeros(len(obs))], -1),
                                                                     jp.where(cue == 0, obs[:, 0], cue)))
    episodes = run_episodes(CueCorridor(), remember, balanced_keys(20))
    assert (np.asarray(episodes["outcome"]) == GOAL).all() and (np.asarray(episodes["steps"]) == LENGTH).all()


@pytest.mark.parametrize("fields, message", [
    ({"agent.history": 0}, "history must be >= 1 (1: the observation alone), got 0"),
    ({"agent.recurrent": "gru", "agent.sequence": 6, "agent.burn_in": 6}, "burn_in (6) must be >= 0 and shorter than sequence (6)"),
    ({"agent.recurrent": "gru", "agent.sequence": 8, "agent.burn_in": 2, "agent.n_step": 1, "agent.batch_size": 48, "agent.buffer_size": 112},
     "agent.sequence (8) must not exceed the steps the buffer keeps per environment, agent.buffer_size // num_envs = 7"),
    ({"agent.recurrent": "gru", "agent.sequence": 10, "agent.burn_in": 2, "agent.n_step": 3}, "batch_size (64) must be a multiple of the steps each sequence trains"),
    ({"agent.recurrent": "gru", "agent.history": 2}, "history (2) and recurrent=gru are two memories; choose one"),
    ({"algo": "sac", "agent.recurrent": "gru"}, "recurrent=gru is TD3's and DDPG's"),
    ({"agent.recurrent": "lstm"}, "recurrent='lstm' is not valid; choose one of: 'none', 'gru'"),
])
def test_bad_memory_settings_stop_with_one_line_errors(fields, message):
    with pytest.raises(ConfigError) as error:
        make_config("test", **{"algo": "td3", **fields})
    assert message in str(error.value) and "\n" not in str(error.value)


# -- the history with every off-policy learner and the intrinsic modules, on the point env --

K = 3
HISTORY_ARMS = {
    "td3": dict(algo="td3"),
    "sac": dict(algo="sac"),
    "irm_td3": dict(algo="irm_td3"),
    "irm_td3 separate": dict(algo="irm_td3", intrinsic={"value": "separate", "episodic": False}),
}


def point_run(algo, iterations=60, intrinsic=None, **agent):
    """(agent, state, metrics, the initial state): `iterations` iterations of 8 point environments (20-step episodes)."""
    fields = {**dict(n_step=1, batch_size=32, buffer_size=2000, learning_starts=80), **agent}
    config = make_config("test", algo=algo, num_envs=8, hidden=(16, 16), agent=fields, **({"intrinsic": intrinsic} if intrinsic else {}))
    agent = make_agent(config, PointGoal())

    def run(key):
        initial = agent.init(key, config.hyper())
        return *jax.lax.scan(lambda s, _: agent.iteration(s), initial, None, length=iterations), initial

    state, metrics, initial = jax.jit(run)(jax.random.PRNGKey(0))
    return agent, state, metrics, initial


def slots(x):
    """Stacked point observations (B, K * 5) -> (B, K, 5): position, goal, time per slot, oldest first."""
    return np.asarray(x).reshape(len(x), K, PointGoal.observation_size)


@pytest.mark.slow
@pytest.mark.parametrize("arm", list(HISTORY_ARMS))
def test_the_history_feeds_every_learner_the_last_k_observations_of_the_episode(arm):
    agent, state, metrics, _ = point_run(**HISTORY_ARMS[arm], history=K)
    assert int(agent.updates(state)) > 0
    assert all(np.isfinite(np.asarray(v)).all() for v in metrics.values())
    batch = agent.buffer.sample(state.buffer, jax.random.PRNGKey(1)).experience
    obs, next_obs = slots(batch.obs), slots(batch.next_obs)
    time = obs[..., 4]
    # the point env's observation holds its episode's goal and step: every slot is of the
    # same episode, and the slots are its last K steps (the first repeated at its start)
    np.testing.assert_array_equal(obs[..., 2:4], np.broadcast_to(obs[:, -1:, 2:4], obs[..., 2:4].shape))
    np.testing.assert_array_equal(time, np.maximum(time[:, -1:] - np.arange(K - 1, -1, -1), 0))
    assert (time[:, -1] == 0).any() and (time[:, 0] > 0).any()
    # one-step transitions: the next input is the input shifted by the observation reached
    np.testing.assert_array_equal(next_obs[:, :-1], obs[:, 1:])
    np.testing.assert_array_equal(next_obs[:, -1, 4], time[:, -1] + 1)
    if batch.continued_obs is not None:  # past an episode's end: the next episode's first input
        continued = slots(batch.continued_obs)
        same = (continued == next_obs).all(axis=(1, 2))
        fresh = (continued == continued[:, :1]).all(axis=(1, 2)) & (continued[:, 0, 4] == 0)
        assert (same | fresh).all() and same.any() and (fresh & ~same).any()
    if state.intrinsic is not None:  # the modules read the newest observation alone
        assert state.intrinsic.obs_rms.mean.shape == (PointGoal.observation_size,)
        assert float(metrics["intrinsic/weight"][-1]) > 0
    # the evaluation policy stacks as acting does, and acts as the learner's policy on the stack
    policy, act = agent.policy(state), agent.learner.policy(state.learner)
    assert isinstance(policy, MemoryPolicy)
    seen = jax.random.uniform(jax.random.PRNGKey(2), (4, 2, PointGoal.observation_size))
    carry, oracle = policy.init_carry(2), [[0, 0, 0], [0, 0, 1], [0, 1, 2], [1, 2, 3]]
    for t, order in enumerate(oracle):
        action, carry = policy.apply(seen[t], carry)
        stacked = jp.concatenate([seen[i] for i in order], axis=-1)
        np.testing.assert_allclose(np.asarray(action), np.asarray(act(stacked)), rtol=1e-6, atol=1e-6)


@pytest.mark.slow
def test_the_recurrent_td3_learns_with_the_intrinsic_modules():
    # recomputed: the bonus of every replayed step from the current modules (a sequence's shape)
    agent, state, metrics, initial = point_run("irm_td3", intrinsic={"reward": "recomputed"}, recurrent="gru", sequence=8, burn_in=2,
                                               gru_size=8, batch_size=36)  # 6 sequences of 6 trained steps
    assert int(agent.updates(state)) > 0
    assert all(np.isfinite(np.asarray(v)).all() for v in metrics.values())
    assert state.intrinsic.obs_rms.mean.shape == (PointGoal.observation_size,)
    for name in ("icm_params", "rem_params"):  # the modules train on the replayed sequences' steps
        moved = jax.tree.map(lambda a, b: float(jp.abs(a - b).max()), getattr(initial.intrinsic, name), getattr(state.intrinsic, name))
        assert max(jax.tree.leaves(moved)) > 0, name
    stored = np.asarray(state.buffer.data.intrinsic)
    assert np.abs(stored).max() > 0  # the bonus is stored with the steps
