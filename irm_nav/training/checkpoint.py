"""Orbax checkpoints of the whole training state, plus the config as JSON beside them.

Saves are synchronous and atomic (orbax writes a temporary folder, then renames it), so a
run killed at any moment keeps its last finished checkpoint. The state is stored as its
flat list of leaves (orbax refuses the zero-size arrays that mjx.Data holds); restoring
needs a template state of the same structure, which the same config rebuilds.
"""

from __future__ import annotations

import json
from pathlib import Path

import jax
import numpy as np
import orbax.checkpoint as ocp

CONFIG_FILE = "config.json"


class Checkpointer:
    def __init__(self, run_dir: Path, keep: int = 2):
        self.dir = Path(run_dir).absolute() / "checkpoints"
        options = ocp.CheckpointManagerOptions(max_to_keep=keep, enable_async_checkpointing=False)
        self.manager = ocp.CheckpointManager(self.dir, options=options)

    def save(self, step: int, state) -> None:
        self.manager.save(step, args=ocp.args.StandardSave(_nonempty_leaves(state)), force=True)
        self.manager.wait_until_finished()

    def latest_step(self) -> int | None:
        return self.manager.latest_step()

    def restore(self, template, step: int | None = None):
        """The saved state, shaped like `template` (a state, or its `jax.eval_shape`, built
        from the same config)."""
        step = self.latest_step() if step is None else step
        if step is None:
            raise FileNotFoundError(f"no checkpoint in {self.dir}")
        # the template's placement, where it has one: a data-parallel state comes back split
        # over the devices as it was (irm_nav.training.distributed), not gathered onto one
        abstract = jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=getattr(x, "sharding", None)), _nonempty_leaves(template))
        saved = self.manager.restore(step, args=ocp.args.StandardRestore(abstract))
        leaves, treedef = jax.tree.flatten(template)
        return jax.tree.unflatten(treedef, [_placed_like(leaf, saved.get(str(i), leaf)) for i, leaf in enumerate(leaves)])

    def close(self) -> None:
        self.manager.close()


def _placed_like(template, restored):
    """Orbax returns arrays committed to a device and without weak types; where the
    template's leaf is uncommitted, the leaf comes back as the template has it (placement
    and weak type), so that programs jitted for the template, and the persistent
    compilation cache, are reused instead of compiled again."""
    if not isinstance(template, jax.Array) or template.committed:
        return restored
    restored = np.asarray(restored)  # off the device, to come back uncommitted
    return jax.lax.full_like(template, restored) if template.ndim == 0 else jax.numpy.asarray(restored)  # full_like keeps a weak type


def _nonempty_leaves(state) -> dict:
    return {str(i): leaf for i, leaf in enumerate(jax.tree.leaves(state)) if leaf.size > 0}


def save_config(run_dir: Path, config: dict) -> None:
    Path(run_dir).mkdir(parents=True, exist_ok=True)
    (Path(run_dir) / CONFIG_FILE).write_text(json.dumps(config, indent=1))


def load_config(run_dir: Path) -> dict:
    path = Path(run_dir) / CONFIG_FILE
    if not path.is_file():
        raise FileNotFoundError(f"{path} not found: is {run_dir} a training run folder?")
    return json.loads(path.read_text())
