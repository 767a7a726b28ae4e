"""Several hosts, one program: `jax.distributed.initialize()` when the launch asks for it.

JAX runs one process per host; every process runs the same program, `jax.devices()` lists
the devices of all hosts and a mesh over them spans the hosts. `python -m irm_nav.train`
calls `initialize()` first thing; it starts the distributed runtime only when the
environment describes a launch of several processes:

- JAX_COORDINATOR_ADDRESS=host:port, JAX_NUM_PROCESSES=n and JAX_PROCESS_ID=i, set by
  hand or by any launcher (the README's two-host commands); or
- a Slurm job step of several tasks (`srun`), whose variables JAX reads itself.

Otherwise nothing is called and the process runs alone, as before.
"""

from __future__ import annotations

import os
from typing import Mapping

import jax

from irm_nav.typed_config import ConfigError, require


def launch_arguments(environ: Mapping[str, str]) -> dict | None:
    """The arguments of `jax.distributed.initialize` that `environ` describes, or None for
    a process that runs alone."""
    if "JAX_COORDINATOR_ADDRESS" in environ:
        count, index = _integer(environ, "JAX_NUM_PROCESSES"), _integer(environ, "JAX_PROCESS_ID")
        require(count >= 1 and 0 <= index < count, f"JAX_PROCESS_ID must be in 0 .. JAX_NUM_PROCESSES - 1, got {index} of {count}")
        return {"coordinator_address": environ["JAX_COORDINATOR_ADDRESS"], "num_processes": count, "process_id": index}
    if "SLURM_JOB_ID" in environ and environ.get("SLURM_NTASKS", "1").isdigit() and int(environ["SLURM_NTASKS"]) > 1:
        return {}  # JAX finds the coordinator, the count and this task's id in Slurm's variables
    return None


def _integer(environ: Mapping[str, str], name: str) -> int:
    value = environ.get(name)
    if value is None or not value.strip().isdigit():
        raise ConfigError(f"JAX_COORDINATOR_ADDRESS is set, so {name} must be a non-negative integer, got {value!r}")
    return int(value)


def initialize(environ: Mapping[str, str] = os.environ) -> bool:
    """Joins the other processes of a multi-host launch; returns whether it did."""
    arguments = launch_arguments(environ)
    if arguments is None:
        return False
    jax.distributed.initialize(**arguments)
    return True


def is_primary() -> bool:
    """Whether this process writes the files that all processes share (logs, summaries)."""
    return jax.process_index() == 0
