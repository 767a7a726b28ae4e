"""The exported files of TD3 runs with a memory, an observation history (agent.history=3) and
a GRU core (agent.recurrent=gru), against the JAX MemoryPolicy they came from: on 10,000
observations of real episodes played step by step, episodes restarting mid-rollout, each
file's actions and state outputs equal the policy's and its carry's (1e-5), the files'
state reset at every episode's first step as the card states it."""

import dataclasses

import jax
import numpy as np
import onnx
import pytest
from jax import numpy as jp

from irm_nav import envs
from irm_nav.deploy import contract as contracts, export, policy as policies
from irm_nav.deploy.runner import reset_state
from irm_nav.envs import observation
from irm_nav.envs.wrappers import AutoReset
from irm_nav.evaluation.protocol import MemoryPolicy
from irm_nav.training.config import run_name
from irm_nav.training.loop import run
from irm_nav.training.runs import load_policy
from tests.conftest import tiny_run_config

pytestmark = pytest.mark.slow  # the module fixture trains two runs

OBSERVATIONS, ENVS = 10_000, 100
K = 3
ARMS = {"history": {"agent.history": K}, "gru": {"agent.recurrent": "gru", "agent.sequence": 8, "agent.burn_in": 2, "agent.gru_size": 16}}


@pytest.fixture(scope="module")
def memory_runs(tmp_path_factory):
    """{arm: (export folder, Policy, card)}: a tiny TD3 run of each memory, exported in both formats."""
    out = {}
    for name, overrides in ARMS.items():
        config = tiny_run_config(algo="td3", **overrides)
        runs = tmp_path_factory.mktemp(f"{name}_runs")
        run(config, out=runs, progress=False)
        folder = runs / run_name(config)
        target = tmp_path_factory.mktemp(f"export_{name}")
        card = export.export(folder, target)
        out[name] = (target, load_policy(folder), card)
    return out


def episodes(policy):
    """The policy's MemoryPolicy playing ENVS environments of its env for OBSERVATIONS // ENVS
    steps, each episode followed by a fresh one (AutoReset) and the carry restarted there:
    (raw observations (T, N, obs), first (T, N): the observation starts an episode, actions
    (T, N, 2), the carry after each step)."""
    memory, contract = policy.act, contracts.from_env(policy.env)
    assert isinstance(memory, MemoryPolicy)
    raw_env = AutoReset(envs.build(policy.config.env_name, dataclasses.replace(policy.config.env, normalize_obs=False)))

    def body(carry, _):
        state, mem, first = carry
        start = memory.init_carry(ENVS)
        mem = jax.tree.map(lambda s, c: jp.where(first.reshape(-1, *[1] * (c.ndim - 1)), s, c), start, mem)
        action, mem = memory.apply(observation.normalize(contract, state.obs, contract.arena_diagonal), mem)
        after = jax.vmap(raw_env.step)(state, action)
        return (after, mem, after.done > 0), (state.obs, first, action, mem)

    @jax.jit
    def play(keys):
        init = (jax.vmap(raw_env.reset)(keys), memory.init_carry(ENVS), jp.ones(ENVS, bool))
        return jax.lax.scan(body, init, None, length=OBSERVATIONS // ENVS)[1]

    raw, first, actions, carry = play(jax.random.split(jax.random.PRNGKey(5), ENVS))
    return np.asarray(raw), np.asarray(first), np.asarray(actions), jax.tree.map(np.asarray, carry)


def expected_state(name, carry, scale):
    """The files' state outputs as the JAX carry holds them: the history's frames after the
    oldest (normalised there, raw in the files), the GRU's hidden state and action."""
    if name == "history":
        frames = carry.frames[:, :, 1:]  # (T, N, K - 1, obs)
        return {"frames": (frames * scale).reshape(*frames.shape[:2], -1)}
    h, action = carry
    return {"h": h, "prev_action": action}


@pytest.mark.parametrize("name", list(ARMS))
def test_the_exported_files_carry_the_state_as_the_jax_policy_on_real_episodes(memory_runs, name):
    target, policy, card = memory_runs[name]
    contract = contracts.from_env(policy.env)
    raw, first, reference, carry = episodes(policy)
    assert raw.shape == (OBSERVATIONS // ENVS, ENVS, contract.observation_size)
    assert first[0].all() and first[1:].sum() >= ENVS  # every environment starts a second episode mid-rollout (max_steps 60)
    assert len(np.unique(raw.reshape(OBSERVATIONS, -1).round(4), axis=0)) > 0.9 * OBSERVATIONS
    wanted = expected_state(name, carry, np.asarray(observation.scale(contract, contract.arena_diagonal)))
    sizes = {s["input"].removeprefix("state_in/"): s["shape"][1] for s in card["actor"]["state"]}
    assert sizes == {n: x.shape[-1] for n, x in wanted.items()}
    for backend in policies.BACKENDS:
        exported = policies.load(target, backend)
        state, worst, worst_state = None, 0.0, 0.0
        for t in range(len(raw)):
            if state is not None:  # an episode's first step starts from the reset state, as the card states it
                fresh = reset_state(sizes, raw[t])
                state = {n: np.where(first[t][:, None], fresh[n], x) for n, x in state.items()}
            action, command, state = exported.act(raw[t], state)
            worst = max(worst, float(np.abs(action - reference[t]).max()))
            worst_state = max(worst_state, max(float(np.abs(state[n] - wanted[n][t]).max()) for n in sizes))
        assert worst <= 1e-5, f"{name} {backend}: actions differ by {worst:.2e}"
        assert worst_state <= 1e-5, f"{name} {backend}: state outputs differ by {worst_state:.2e}"
    one, _, state = policies.load(target, "onnx").act(raw[0, 0])  # one observation, no batch axis, from the reset state
    assert one.shape == (2,) and {n: x.shape for n, x in state.items()} == {n: (s,) for n, s in sizes.items()}
    assert np.abs(one - reference[0, 0]).max() <= 1e-5


def test_the_card_states_each_state_tensor_and_its_reset(memory_runs):
    for name, (target, policy, card) in memory_runs.items():
        d = policy.env.observation_size
        actor = card["actor"]
        assert actor["memory"] == name and card["export_check"]["probe_steps"] == export.PROBE_STEPS
        assert max(card["export_check"][f"max_abs_action_diff_{f}"] for f in policies.BACKENDS) <= 1e-5
        model = onnx.load(target / "policy.onnx")
        graph_state = sorted(i.name for i in model.graph.input if i.name != "observation")
        assert graph_state == sorted(s["input"] for s in actor["state"])
        assert sorted(o.name for o in model.graph.output if o.name.startswith("state_out/")) == sorted(s["output"] for s in actor["state"])
        ops = {node.op_type for node in model.graph.node}
        if name == "history":
            assert actor["state"] == [{"input": "state_in/frames", "output": "state_out/frames", "shape": ["batch", (K - 1) * d],
                                       "holds": "the previous k - 1 raw observations, oldest first",
                                       "reset": "at an episode's first step: the episode's first raw observation k - 1 times (the stack then holds it k times)"}]
            assert actor["history"] == K and actor["layers"][0][0] == K * d
            assert ops <= {"Concat", "Slice", "Div", "MatMul", "Add", "Relu", "Tanh", "Mul"}
        else:
            assert [(s["input"], s["shape"], s["reset"]) for s in actor["state"]] == [
                ("state_in/h", ["batch", 16], "at an episode's first step: zeros"), ("state_in/prev_action", ["batch", 2], "at an episode's first step: zeros")]
            assert actor["gru_size"] == 16 and actor["layers"][0][0] == 16 + d
            assert ops <= {"Div", "Concat", "MatMul", "Add", "Sigmoid", "Tanh", "Mul", "Sub", "Relu", "Identity"} and {"Sigmoid", "Sub"} <= ops
