"""A run's deterministic actor as files a robot runs without JAX: an ONNX model built with
onnx.helper (Div, MatMul, Add, Relu, Slice, Tanh, Mul), a numpy `.npz` for `runner.Runner`,
and card.json (the contract, the training config, the held-out figures).

Both files take the RAW observation (card.json's layout, metres and radians) and fold in
training's normalisation (a division by the card's `obs_scale`); both return the action in
[-1, 1]^2 and the command (v, w) in m/s and rad/s (v = (a0 + 1) / 2 * v_max, w = a1 * w_max).

What an actor is to the exporter (`ActorGraph`): Dense layers with ReLU between them, and
the action tanh of the last layer's first `action_size` outputs. That is TD3's and DDPG's
actor (its outputs are the action's), SAC's squashed Gaussian (the mean's outputs come first:
tanh(mean) is its deterministic action) and A3C's Gaussian policy (outputs: the mean).
`state` names a recurrent actor's state tensors: every actor here is feed-forward, so it is
empty; a recurrent one adds inputs `state_in/<name>` and outputs `state_out/<name>` to the
ONNX graph and arrays to the runner, whose interface already takes and returns a state.

Every export checks itself: the files' actions on probe observations drawn over the
observation's ranges must equal the JAX policy's within `TOLERANCE`, or nothing is written.
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path
from typing import NamedTuple

import numpy as np
import onnx
from jax import numpy as jp
from onnx import TensorProto, helper, numpy_helper

from irm_nav import records
from irm_nav.envs import observation
from irm_nav.training.runs import load_policy
from irm_nav.deploy import contract as contracts
from irm_nav.deploy.policy import BACKENDS, CARD, FILES, onnx_runner
from irm_nav.deploy.runner import Runner

FORMATS = BACKENDS
TOLERANCE = 1e-5  # max |action difference| the export check allows
PROBES = 2048  # probe observations of the export check
OPSET = 17


class ExportError(ValueError):
    """A run the exporter cannot write (one line)."""


class ActorGraph(NamedTuple):
    layers: list  # (kernel (in, out), bias (out,)) float32 per Dense layer, ReLU between them
    action_size: int  # the action is tanh of the last layer's first action_size outputs
    head: str  # what those outputs are: "action" (TD3, DDPG) or "mean" (a Gaussian's, SAC and A3C)
    state: tuple = ()  # (name, shape) of each recurrent state tensor; () for a feed-forward actor


def actor_graph(params: dict, action_size: int) -> ActorGraph:
    """The actor of a run's parameters by module (`Policy.params`)."""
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
    return ActorGraph(layers, action_size, heads[outputs])


def obs_scale(contract: contracts.Contract) -> np.ndarray:
    """What the raw observation is divided by before the network: training's scale, or ones."""
    if not contract.normalize_obs:
        return np.ones(contract.observation_size, np.float32)
    return np.asarray(observation.scale(contract, contract.arena_diagonal), np.float32)


def command_map(contract: contracts.Contract) -> tuple[np.ndarray, np.ndarray]:
    """(scale, offset) with command = action * scale + offset (robot.action_to_command on [-1, 1])."""
    return np.array([0.5 * contract.v_max, contract.w_max], np.float32), np.array([0.5 * contract.v_max, 0.0], np.float32)


def onnx_model(graph: ActorGraph, contract: contracts.Contract) -> onnx.ModelProto:
    """The actor as an ONNX graph: observation (batch, obs) -> action (batch, 2), command (batch, 2)."""
    if graph.state:
        raise ExportError("a recurrent actor's state tensors are not built into the ONNX graph yet")
    init = [numpy_helper.from_array(obs_scale(contract), "obs_scale")]
    nodes = [helper.make_node("Div", ["observation", "obs_scale"], ["x0"])]
    x = "x0"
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
    batch = ["batch", None]
    inputs = [helper.make_tensor_value_info("observation", TensorProto.FLOAT, [batch[0], contract.observation_size])]
    outputs = [helper.make_tensor_value_info(name, TensorProto.FLOAT, [batch[0], graph.action_size]) for name in ("action", "command")]
    model = helper.make_model(helper.make_graph(nodes, "irm_nav_actor", inputs, outputs, init), opset_imports=[helper.make_opsetid("", OPSET)],
                              producer_name="irm_nav", ir_version=8)
    onnx.checker.check_model(model)
    return model


def write_npz(path: Path, graph: ActorGraph, contract: contracts.Contract) -> Path:
    scale, offset = command_map(contract)
    arrays = {f"{kind}_{i}": a for i, layer in enumerate(graph.layers) for kind, a in zip(("kernel", "bias"), layer)}
    np.savez(path, obs_scale=obs_scale(contract), layers=len(graph.layers), action_size=graph.action_size, command_scale=scale,
             command_offset=offset, **arrays)
    return path


def probe_observations(contract: contracts.Contract, count: int = PROBES, seed: int = 0) -> np.ndarray:
    """Raw observations drawn uniformly over each entry's range (sectors, goal distance up to
    the arena's diagonal, heading, previous command)."""
    rng = np.random.default_rng(seed)
    low = np.r_[np.zeros(contract.n_bins), 0.0, -np.pi, 0.0, -contract.w_max]
    high = np.r_[np.full(contract.n_bins, contract.lidar_max_range), contract.arena_diagonal, np.pi, contract.v_max, contract.w_max]
    return rng.uniform(low, high, (count, contract.observation_size)).astype(np.float32)


def jax_actions(policy, contract: contracts.Contract, raw: np.ndarray) -> np.ndarray:
    """The run's JAX policy on raw observations, normalised as training normalised them."""
    x = jp.asarray(raw, jp.float32)
    if contract.normalize_obs:
        x = observation.normalize(contract, x, contract.arena_diagonal)
    return np.asarray(policy.act(x))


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
                  "action": "tanh of the last layer's first action_size outputs", "recurrent_state": [list(s) for s in graph.state]},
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
    graph = actor_graph(policy.params, policy.env.action_size)
    probes = probe_observations(contract)
    reference = jax_actions(policy, contract, probes)
    out = Path(out) if out is not None else run_dir / "export"
    files, check = {}, {"probes": len(probes), "tolerance": TOLERANCE}
    with tempfile.TemporaryDirectory() as scratch:
        written = {}
        for fmt in formats:
            path = Path(scratch) / FILES[fmt]
            if fmt == "onnx":
                onnx.save(onnx_model(graph, contract), path)
                action = onnx_runner(path)(probes)[0]
            else:
                action = Runner(write_npz(path, graph, contract))(probes)[0]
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
