"""Result files: what produced them (package versions, device) and atomic, strict JSON.

JSON is written to a temporary file and renamed over the target, so a run killed while
writing leaves the previous file or the new one, never half of one; NaN and infinities
(undefined figures) become null, so any JSON parser reads the files. Objects are indented one
key per line, and a list of numbers or strings is written on one line: the files stay readable
and diffable by key while per-episode records (thousands of numbers per seed) stay compact.
"""

from __future__ import annotations

import json
import math
import os
import platform
from importlib import metadata
from pathlib import Path

import jax
import numpy as np

PACKAGES = ("jax", "jaxlib", "mujoco", "mujoco-mjx", "brax", "flax", "optax", "flashbax", "orbax-checkpoint", "numpy", "scipy", "rliable")


def versions() -> dict:
    """Python's and the main packages' versions (None for one not installed)."""
    out = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def device() -> str:
    """The first JAX device, e.g. "gpu:NVIDIA H100 80GB HBM3" or "cpu:cpu"."""
    first = jax.devices()[0]
    return f"{first.platform}:{getattr(first, 'device_kind', '')}"


def jsonable(value):
    """`value` with numpy scalars and arrays as Python numbers and lists, NaN/inf as None."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, (np.ndarray, jax.Array)):
        return jsonable(np.asarray(value).tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def dumps(value, depth: int = 0) -> str:
    """`value` (already `jsonable`) as strict JSON: one key per line, flat lists on one line."""
    pad, inner = " " * depth, " " * (depth + 1)
    if isinstance(value, dict) and value:
        items = (f"{inner}{json.dumps(k)}: {dumps(v, depth + 1)}" for k, v in value.items())
        return "{\n" + ",\n".join(items) + f"\n{pad}}}"
    if isinstance(value, list) and any(isinstance(v, (dict, list)) for v in value):
        return "[\n" + ",\n".join(inner + dumps(v, depth + 1) for v in value) + f"\n{pad}]"
    return json.dumps(value, separators=(",", ":") if isinstance(value, list) else None, allow_nan=False)


def write_json(path: str | Path, data) -> Path:
    return write_text(path, dumps(jsonable(data)))


def write_text(path: str | Path, text: str) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)
    return path
