"""A run's deterministic actor as files a robot runs without JAX: an ONNX model built with
onnx.helper (Div, MatMul, Add, Relu, Slice, Tanh, Mul; with a memory also Concat, Sigmoid,
Sub, Identity), a numpy `.npz` for `runner.Runner`, and card.json (the contract, the
training config, the held-out figures).

Both files take the RAW observation (card.json's layout, metres and radians) and fold in
training's normalisation (a division by the card's `obs_scale`); both return the action in
[-1, 1]^2 and the command (v, w) in m/s and rad/s (v = (a0 + 1) / 2 * v_max, w = a1 * w_max).

What an actor is to the exporter (`ActorGraph`): Dense layers with ReLU between them, and
the action tanh of the last layer's first `action_size` outputs. That is TD3's and DDPG's
actor (its outputs are the action's), SAC's squashed Gaussian (the mean's outputs come first:
tanh(mean) is its deterministic action) and A3C's Gaussian policy (outputs: the mean).

An actor with a memory (agents/memory.py) carries state tensors from step to step: ONNX
inputs `state_in/<name>` and outputs `state_out/<name>`, the runner's `state` dict.
`agent.history=k`: `frames`, the previous k - 1 raw observations, oldest first; the MLP reads
them and the observation (k observations) and `state_out/frames` drops the oldest. At an
episode's first step `frames` holds its first observation k - 1 times, so that the stack
holds it k times, as History's `fresh` rule does. `agent.recurrent=gru`: `h`, the actor's GRU
hidden state, and `prev_action`, the action of the step before; the core reads (observation,
prev_action), the MLP (new h, observation); both are zeros at an episode's first step, as
RecurrentMemory's carry is. `runner.reset_state` is that rule for both files.

Every export checks itself: the files' actions on probe observations drawn over the
observation's ranges (played as short episodes by an actor with a memory, from the reset
state) must equal the JAX policy's within `TOLERANCE`, or nothing is written.
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path
from typing import NamedTuple

import jax
import numpy as np
import onnx
from jax import numpy as jp
from onnx import TensorProto, helper, numpy_helper

from irm_nav import records
from irm_nav.envs import observation
from irm_nav.evaluation.protocol import MemoryPolicy
from irm_nav.training.runs import load_policy
from irm_nav.deploy import contract as contracts
from irm_nav.deploy.policy import BACKENDS, CARD, FILES, onnx_runner
from irm_nav.deploy.runner import GRU_WEIGHTS, Runner

FORMATS = BACKENDS
TOLERANCE = 1e-5  # max |action difference| the export check allows
PROBES = 2048  # probe observations of the export check
PROBE_STEPS = 8  # steps of each probe episode of an actor with a memory (PROBES / PROBE_STEPS episodes)
OPSET = 17


class ExportError(ValueError):
    """A run the exporter cannot write (one line)."""


class ActorGraph(NamedTuple):
    layers: list  # (kernel (in, out), bias (out,)) float32 per Dense layer, ReLU between them
    action_size: int  # the action is tanh of the last layer's first action_size outputs
    head: str  # what those outputs are: "action" (TD3, DDPG) or "mean" (a Gaussian's, SAC and A3C)
    memory: str = "none"  # "none", "history" (agent.history=k) or "gru" (agent.recurrent=gru)
    history: int = 1  # k: observations the MLP reads (history)
    gru: dict | None = None  # the GRU core's kernels and biases by runner.GRU_WEIGHTS name (gru)

    @property
    def state(self) -> tuple:
        """(name, size) of each state tensor, carried as (batch, size); () without a memory."""
        if self.memory == "history":
            return (("frames", self.layers[0][0].shape[0] // self.history * (self.history - 1)),)
        if self.memory == "gru":
            return (("h", self.gru["hr_kernel"].shape[0]), ("prev_action", self.action_size))
        return ()


RESET = {"frames": "the episode's first raw observation k - 1 times (the stack then holds it k times)",
         "h": "zeros", "prev_action": "zeros"}
HOLDS = {"frames": "the previous k - 1 raw observations, oldest first", "h": "the actor's GRU hidden state",
         "prev_action": "the action of the step before, in [-1, 1]"}


def gru_weights(tree: dict) -> dict:
    """A flax GRUCell's parameters by runner.GRU_WEIGHTS name."""
    try:
        return {name: np.asarray(tree[name[:2]][name[3:]], np.float32) for name in GRU_WEIGHTS}
    except KeyError:
        raise ExportError(f"the actor's GRU has parameters {', '.join(sorted(tree))}; the exporter reads flax's GRUCell (ir, iz, in, hr, hz, hn)") from None


def actor_graph(params: dict, action_size: int, history: int = 1) -> ActorGraph:
    """The actor of a run's parameters by module (`Policy.params`); `history`: agent.history."""
    if "actor" in params and "gru" in params["actor"]["params"]:  # agent.recurrent=gru: a GRU core and an MLP head
        tree = params["actor"]["params"]
        mlp = tree["mlp"]
        names = [f"dense_{i}" for i in range(len(mlp))]
        if sorted(mlp) != sorted(names) or mlp[names[-1]]["bias"].shape[0] != action_size:
            raise ExportError(f"the recurrent actor's head has layers the exporter does not know ({', '.join(sorted(mlp))}); it exports Dense + ReLU stacks with {action_size} outputs")
        layers = [(np.asarray(mlp[n]["kernel"], np.float32), np.asarray(mlp[n]["bias"], np.float32)) for n in names]
        return ActorGraph(layers, action_size, "action", memory="gru", gru=gru_weights(tree["gru"]))
    if "actor" in params:  # TD3 / DDPG (outputs: the action's) or SAC (outputs: mean, then log std)
        tree, kind, heads = params["actor"], "the actor", {action_size: "action", 2 * action_size: "mean"}
    elif "A3C" in params:  # outputs: the mean (the log std is a parameter of its own)
        tree, kind, heads = params["A3C"]["policy"], "A3C's policy", {action_size: "mean"}
    else:
        raise ExportError(f"no actor among the run's modules ({', '.join(params)}); the exporter reads an 'actor' or A3C's policy")
    mlp = tree["params"].get("MLP_0", {})
    names = [f"dense_{i}" for i in range(len(mlp))]
    if not mlp or sorted(mlp) != sorted(names):
        raise ExportError(f"{kind} has layers the exporter does not know ({', '.join(sorted(mlp)) or 'no MLP_0'}); it exports Dense + ReLU stacks")
    layers = [(np.asarray(mlp[n]["kernel"], np.float32), np.asarray(mlp[n]["bias"], np.float32)) for n in names]
    outputs = layers[-1][1].shape[0]
    if outputs not in heads:
        raise ExportError(f"{kind}'s last layer has {outputs} outputs; an action of {action_size} needs {' or '.join(map(str, heads))}")
    if history > 1:
        return ActorGraph(layers, action_size, heads[outputs], memory="history", history=history)
    return ActorGraph(layers, action_size, heads[outputs])


def obs_scale(contract: contracts.Contract) -> np.ndarray:
    """What the raw observation is divided by before the network: training's scale, or ones."""
    if not contract.normalize_obs:
        return np.ones(contract.observation_size, np.float32)
    return np.asarray(observation.scale(contract, contract.arena_diagonal), np.float32)


def command_map(contract: contracts.Contract) -> tuple[np.ndarray, np.ndarray]:
    """(scale, offset) with command = action * scale + offset (robot.action_to_command on [-1, 1])."""
    return np.array([0.5 * contract.v_max, contract.w_max], np.float32), np.array([0.5 * contract.v_max, 0.0], np.float32)


def dense(name: str, x: str, kernel: np.ndarray, bias: np.ndarray | None) -> tuple[list, list, str]:
    """(initializers, nodes, output) of x @ kernel (+ bias), the tensors named after `name`."""
    init = [numpy_helper.from_array(kernel, f"{name}_kernel")]
    nodes = [helper.make_node("MatMul", [x, f"{name}_kernel"], [f"{name}_matmul"])]
    if bias is None:
        return init, nodes, f"{name}_matmul"
    init.append(numpy_helper.from_array(bias, f"{name}_bias"))
    nodes.append(helper.make_node("Add", [f"{name}_matmul", f"{name}_bias"], [name]))
    return init, nodes, name


def gru_nodes(gru: dict, x: str, h: str, out: str) -> tuple[list, list]:
    """flax's GRUCell as ONNX nodes: r = sigmoid(x W_ir + b_ir + h W_hr), z likewise,
    n = tanh(x W_in + b_in + r * (h W_hn + b_hn)), out = (1 - z) * n + z * h."""
    init, nodes, t = [numpy_helper.from_array(np.ones(1, np.float32), "gru_one")], [], {}
    for name in ("ir", "iz", "in", "hr", "hz", "hn"):
        i, n, t[name] = dense(f"gru_{name}", x if name[0] == "i" else h, gru[f"{name}_kernel"], gru.get(f"{name}_bias"))
        init, nodes = init + i, nodes + n
    nodes += [helper.make_node("Add", [t["ir"], t["hr"]], ["gru_r_pre"]), helper.make_node("Sigmoid", ["gru_r_pre"], ["gru_r"]),
              helper.make_node("Add", [t["iz"], t["hz"]], ["gru_z_pre"]), helper.make_node("Sigmoid", ["gru_z_pre"], ["gru_z"]),
              helper.make_node("Mul", ["gru_r", t["hn"]], ["gru_r_hn"]), helper.make_node("Add", [t["in"], "gru_r_hn"], ["gru_n_pre"]),
              helper.make_node("Tanh", ["gru_n_pre"], ["gru_n"]),
              helper.make_node("Sub", ["gru_one", "gru_z"], ["gru_keep_n"]), helper.make_node("Mul", ["gru_keep_n", "gru_n"], ["gru_new"]),
              helper.make_node("Mul", ["gru_z", h], ["gru_old"]), helper.make_node("Add", ["gru_new", "gru_old"], [out])]
    return init, nodes


def onnx_model(graph: ActorGraph, contract: contracts.Contract) -> onnx.ModelProto:
    """The actor as an ONNX graph: observation (batch, obs) and state_in/<name> (batch, size)
    -> action (batch, 2), command (batch, 2) and state_out/<name> (batch, size)."""
    scale = obs_scale(contract)
    if graph.memory == "history":  # the MLP reads (frames, observation), each raw observation divided by the scale
        init = [numpy_helper.from_array(np.tile(scale, graph.history), "obs_scale")]
        d, total = contract.observation_size, contract.observation_size * graph.history
        init += [numpy_helper.from_array(np.array(v, np.int64), n) for n, v in (("frames_start", [d]), ("frames_end", [total]), ("frames_axis", [-1]))]
        nodes = [helper.make_node("Concat", ["state_in/frames", "observation"], ["stack"], axis=-1),
                 helper.make_node("Slice", ["stack", "frames_start", "frames_end", "frames_axis"], ["state_out/frames"]),
                 helper.make_node("Div", ["stack", "obs_scale"], ["x0"])]
    else:
        init = [numpy_helper.from_array(scale, "obs_scale")]
        nodes = [helper.make_node("Div", ["observation", "obs_scale"], ["x0"])]
    x = "x0"
    if graph.memory == "gru":  # the core reads (observation, prev_action), the MLP (new h, observation)
        gru_init, gru = gru_nodes(graph.gru, "core_in", "state_in/h", "state_out/h")
        init += gru_init
        nodes += [helper.make_node("Concat", ["x0", "state_in/prev_action"], ["core_in"], axis=-1), *gru,
                  helper.make_node("Concat", ["state_out/h", "x0"], ["head_in"], axis=-1)]
        x = "head_in"
    for i, (kernel, bias) in enumerate(graph.layers):
        init += [numpy_helper.from_array(kernel, f"kernel_{i}"), numpy_helper.from_array(bias, f"bias_{i}")]
        nodes += [helper.make_node("MatMul", [x, f"kernel_{i}"], [f"matmul_{i}"]), helper.make_node("Add", [f"matmul_{i}", f"bias_{i}"], [f"dense_{i}"])]
        x = f"dense_{i}"
        if i < len(graph.layers) - 1:
            nodes.append(helper.make_node("Relu", [x], [f"relu_{i}"]))
            x = f"relu_{i}"
    if graph.layers[-1][1].shape[0] != graph.action_size:
        init += [numpy_helper.from_array(np.array(v, np.int64), n) for n, v in (("slice_start", [0]), ("slice_end", [graph.action_size]), ("slice_axis", [-1]))]
        nodes.append(helper.make_node("Slice", [x, "slice_start", "slice_end", "slice_axis"], ["head"]))
        x = "head"
    scale, offset = command_map(contract)
    init += [numpy_helper.from_array(scale, "command_scale"), numpy_helper.from_array(offset, "command_offset")]
    nodes += [helper.make_node("Tanh", [x], ["action"]), helper.make_node("Mul", ["action", "command_scale"], ["command_scaled"]),
              helper.make_node("Add", ["command_scaled", "command_offset"], ["command"])]
    if graph.memory == "gru":
        nodes.append(helper.make_node("Identity", ["action"], ["state_out/prev_action"]))
    tensor = lambda name, size: helper.make_tensor_value_info(name, TensorProto.FLOAT, ["batch", size])
    inputs = [tensor("observation", contract.observation_size), *(tensor(f"state_in/{n}", size) for n, size in graph.state)]
    outputs = [tensor("action", graph.action_size), tensor("command", graph.action_size), *(tensor(f"state_out/{n}", size) for n, size in graph.state)]
    model = helper.make_model(helper.make_graph(nodes, "irm_nav_actor", inputs, outputs, init), opset_imports=[helper.make_opsetid("", OPSET)],
                              producer_name="irm_nav", ir_version=8)
    onnx.checker.check_model(model)
    return model


def write_npz(path: Path, graph: ActorGraph, contract: contracts.Contract) -> Path:
    scale, offset = command_map(contract)
    arrays = {f"{kind}_{i}": a for i, layer in enumerate(graph.layers) for kind, a in zip(("kernel", "bias"), layer)}
    if graph.memory == "gru":
        arrays.update({f"gru_{name}": a for name, a in graph.gru.items()})
    np.savez(path, obs_scale=obs_scale(contract), layers=len(graph.layers), action_size=graph.action_size, command_scale=scale,
             command_offset=offset, memory=graph.memory, history=graph.history, **arrays)
    return path


def probe_observations(contract: contracts.Contract, count: int = PROBES, seed: int = 0) -> np.ndarray:
    """Raw observations drawn uniformly over each entry's range (sectors, goal distance up to
    the arena's diagonal, heading, previous command)."""
    rng = np.random.default_rng(seed)
    low = np.r_[np.zeros(contract.n_bins), 0.0, -np.pi, 0.0, -contract.w_max]
    high = np.r_[np.full(contract.n_bins, contract.lidar_max_range), contract.arena_diagonal, np.pi, contract.v_max, contract.w_max]
    return rng.uniform(low, high, (count, contract.observation_size)).astype(np.float32)


def jax_actions(policy, contract: contracts.Contract, raw: np.ndarray, first: np.ndarray | None = None) -> np.ndarray:
    """The run's JAX policy on raw observations, normalised as training normalised them.
    A `MemoryPolicy` plays raw (T, N, obs) as N episodes over T steps, its carry restarted
    where `first` (T, N) marks an episode's first step (default: at step 0 only)."""
    x = jp.asarray(raw, jp.float32)
    if contract.normalize_obs:
        x = observation.normalize(contract, x, contract.arena_diagonal)
    if not isinstance(policy.act, MemoryPolicy):
        return np.asarray(policy.act(x))
    memory = policy.act
    first = np.zeros(raw.shape[:2], bool) if first is None else np.array(first, bool)
    first[0] = True

    def step(carry, inputs):
        obs, fresh = inputs
        start = memory.init_carry(obs.shape[0])
        carry = jax.tree.map(lambda s, c: jp.where(fresh.reshape(-1, *[1] * (c.ndim - 1)), s, c), start, carry)
        action, carry = memory.apply(obs, carry)
        return carry, action

    return np.asarray(jax.jit(lambda x, first: jax.lax.scan(step, memory.init_carry(x.shape[1]), (x, first))[1])(x, jp.asarray(first)))


def file_actions(act, raw: np.ndarray, memory: bool) -> np.ndarray:
    """An exported file's actions (`act`: runner.Runner's interface) on raw observations:
    with a memory, raw (T, N, obs) played as N episodes from the reset state (state None)."""
    if not memory:
        return act(raw)[0]
    actions, state = [], None
    for obs in raw:
        action, _, state = act(obs, state)
        actions.append(action)
    return np.stack(actions)


def card(policy, contract: contracts.Contract, graph: ActorGraph, run_dir: Path, files: dict, check: dict) -> dict:
    summary_path = run_dir / "summary.json"
    summary = json.loads(summary_path.read_text()) if summary_path.is_file() else {}
    c = policy.trained.env
    scale, offset = command_map(contract)
    return {
        "what": "a deterministic navigation policy exported by python -m experiments.export (docs/DEPLOY.md)",
        "run": str(run_dir), "algo": policy.trained.algo, "env": policy.trained.env_name,
        "checkpoint_step": policy.step, "env_steps": policy.env_steps,
        "files": files,
        "input": {"name": "observation", "shape": ["batch", contract.observation_size], "dtype": "float32",
                  "units": "raw: metres, radians, m/s and rad/s as in observation.layout; the files divide it by obs_scale"},
        "outputs": {"action": {"shape": ["batch", graph.action_size], "range": [-1.0, 1.0]},
                    "command": {"shape": ["batch", graph.action_size], "units": ["m/s", "rad/s"],
                                "from_action": "v = (a0 + 1) / 2 * v_max (never backwards), w = a1 * w_max",
                                "scale": scale.tolist(), "offset": offset.tolist()}},
        "actor": {"layers": [list(k.shape) for k, _ in graph.layers], "hidden_activation": "relu", "head": graph.head,
                  "action": "tanh of the last layer's first action_size outputs", "memory": graph.memory,
                  "history": graph.history, "gru_size": graph.gru["hr_kernel"].shape[0] if graph.gru else None,
                  "state": [{"input": f"state_in/{n}", "output": f"state_out/{n}", "shape": ["batch", size], "holds": HOLDS[n],
                             "reset": f"at an episode's first step: {RESET[n]}"} for n, size in graph.state]},
        "contract": contract.to_json(),
        "observation": {"size": contract.observation_size, "layout": contracts.layout(contract),
                        "normalization": {"applied_in_files": contract.normalize_obs, "obs_scale": obs_scale(contract).tolist(),
                                          "rule": "sectors / (lidar_obs_range, or lidar_max_range where it is null), goal distance / arena_diagonal, heading / pi, (v, w) / (v_max, w_max)"}},
        "lidar": {"fov_deg": contract.lidar_fov_deg, "beams": contract.lidar_beams, "sectors": contract.n_bins, "max_range_m": contract.lidar_max_range,
                  "min_range_m": contract.lidar_min_range, "yaw_deg_trained": c.lidar_yaw_deg,
                  "beam_layout": "centred in equal slices of the fov, 0 = straight ahead, positive to the left",
                  "noise_std_m": contract.lidar_noise_std, "dropout": contract.lidar_dropout, "mount_in_base_m": list(contract.lidar_mount),
                  "lost_return": "a miss, a dropout or a return nearer than min_range_m reads max_range_m"},
        "robot": {"name": c.robot, "control_dt_s": contract.control_dt, "v_max": contract.v_max, "w_max": contract.w_max, "accel_max": c.accel_max,
                  "alpha_max": c.alpha_max, "dynamics": c.dynamics, "action_latency_steps": c.action_latency, "goal_radius_m": contract.goal_radius},
        "training_config": json.loads((run_dir / "config.json").read_text()),
        "held_out": {"test": summary.get("test"), "validation": summary.get("validation")},
        "export_check": check,
        "versions": {**records.versions(), "onnx": onnx.__version__},
    }


def export(run_dir: str | Path, out: str | Path | None = None, formats: tuple[str, ...] = FORMATS, step: int | None = None) -> dict:
    """Writes the run's actor in `formats` and card.json to `out` (default <run>/export); returns the card."""
    unknown = [f for f in formats if f not in FORMATS]
    if unknown or not formats:
        raise ExportError(f"unknown format {unknown[0] if unknown else '(none)'!r}; choose onnx, npz or both")
    run_dir = Path(run_dir)
    policy = load_policy(run_dir, step)
    contract = contracts.from_env(policy.env)
    graph = actor_graph(policy.params, policy.env.action_size, getattr(policy.trained.agent, "history", 1))
    probes = probe_observations(contract)
    if graph.state:  # short episodes from the reset state, so that the state tensors are checked too
        probes = probes.reshape(PROBE_STEPS, -1, contract.observation_size)
    reference = jax_actions(policy, contract, probes)
    out = Path(out) if out is not None else run_dir / "export"
    files, check = {}, {"probes": PROBES, "probe_steps": PROBE_STEPS if graph.state else 1, "tolerance": TOLERANCE}
    with tempfile.TemporaryDirectory() as scratch:
        written = {}
        for fmt in formats:
            path = Path(scratch) / FILES[fmt]
            if fmt == "onnx":
                onnx.save(onnx_model(graph, contract), path)
                action = file_actions(onnx_runner(path), probes, bool(graph.state))
            else:
                action = file_actions(Runner(write_npz(path, graph, contract)), probes, bool(graph.state))
            diff = float(np.max(np.abs(action - reference)))
            if not diff <= TOLERANCE:
                raise ExportError(f"the {fmt} file's actions differ from the JAX policy's by {diff:.2e} > {TOLERANCE:g} on probe observations")
            check[f"max_abs_action_diff_{fmt}"] = diff
            written[fmt] = path
        out.mkdir(parents=True, exist_ok=True)
        for fmt, path in written.items():
            (out / FILES[fmt]).write_bytes(path.read_bytes())
            files[fmt] = FILES[fmt]
    result = card(policy, contract, graph, run_dir, files, check)
    records.write_json(out / CARD, result)
    return result
