"""An exported policy behind one interface, whichever file runs it:
`act(raw observation(s), state=None) -> (action, command, state)` (runner.Runner's), with the
contract read from card.json. Needs numpy, and onnxruntime for the ONNX file; not JAX's
training stack."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Callable, NamedTuple

import numpy as np

from irm_nav.deploy import contract as contracts
from irm_nav.deploy.runner import Runner, reset_state

BACKENDS = ("onnx", "npz")
FILES = {"onnx": "policy.onnx", "npz": "policy.npz"}
CARD = "card.json"


class Exported(NamedTuple):
    act: Callable  # (raw observation(s), state=None) -> (action, command, state)
    contract: contracts.Contract
    card: dict


def onnx_runner(path: Path) -> Callable:
    """(raw observation(s), state=None) -> (action, command, state) with onnxruntime on the CPU;
    the graph's state_in/<name> inputs get runner.reset_state's at an episode's first step (state None)."""
    import onnxruntime  # the deploy extra; the numpy file runs without it

    session = onnxruntime.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    sizes = {i.name.removeprefix("state_in/"): i.shape[-1] for i in session.get_inputs() if i.name.startswith("state_in/")}
    names = ["action", "command", *(f"state_out/{n}" for n in sizes)]

    def act(obs, state=None):
        obs = np.asarray(obs, np.float32)
        batch = lambda x, size: np.asarray(x, np.float32).reshape(-1, size)
        feeds = {"observation": batch(obs, obs.shape[-1])}
        if sizes:
            state = reset_state(sizes, obs) if state is None else state
            feeds.update({f"state_in/{n}": batch(state[n], size) for n, size in sizes.items()})
        action, command, *out = (x.reshape(*obs.shape[:-1], -1) for x in session.run(names, feeds))
        return action, command, dict(zip(sizes, out)) if sizes else state

    return act


def load(folder: str | Path, backend: str = "onnx") -> Exported:
    """The policy in `folder` (python -m experiments.export's OUT), run by onnxruntime or numpy."""
    folder = Path(folder)
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; choose one of: {', '.join(BACKENDS)}")
    if not (folder / CARD).is_file():
        raise FileNotFoundError(f"{folder / CARD} not found: is {folder} a folder python -m experiments.export wrote?")
    card = json.loads((folder / CARD).read_text())
    path = folder / FILES[backend]
    if not path.is_file():
        raise FileNotFoundError(f"{path} not found: the export holds {', '.join(card['files']) or 'no policy file'}")
    act = onnx_runner(path) if backend == "onnx" else Runner(path)
    return Exported(act, contracts.from_json(card["contract"]), card)
