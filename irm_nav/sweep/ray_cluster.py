"""The sweep on a Ray cluster: `python -m experiments.sweep --ray [ADDRESS] ...`.

Each program (the cells that share one compiled program: a method's vmapped seeds on one
scene and reward mode, with its hyperparameter list values) is one Ray task. It asks for
one GPU (DEVICES of them, when given) on a cluster with GPUs, and otherwise for all the
CPUs of the smallest node, since XLA's CPU backend already uses every core of a machine.
The worker rebuilds the sweep's plan from the same SweepConfig, compiles, trains and tests
its program (`program.compile_program`, `program.run_program`) and returns the cell records;
the driver writes each cell into the usual results/<NAME>/cells/ as soon as its task returns (atomically, with
`records.write_json`), so a later failure loses no finished cell, and writes the report
files at the end, as the local executor does (`irm_nav.sweep.local`). A rerun skips the saved cells, as without Ray.

A task whose worker dies (a killed process, a lost node) is run again, up to MAX_RETRIES
times; a program that raises, or dies more often, is reported and left for a rerun. The
nodes need the same code and packages (`pip install -e '.[distributed]'` on each).
"""

from __future__ import annotations

import os
import sys
import time

from irm_nav.evaluation import baselines
from irm_nav.typed_config import ConfigError, replace_checked
from irm_nav.sweep import store
from irm_nav.sweep.plan import SweepConfig, plan
from irm_nav.sweep.program import TestSets, compile_program, run_program, run_reference

MAX_RETRIES = 3
# Test hook (tests/test_ray_sweep.py): when set to a path, the first worker to start a
# program creates that file, writes its cell ids in it, and exits as a killed worker would,
# before training it (a death at any point of a task is retried alike; dying this early
# spares the test a second compilation); the retry finds the file and goes on.
DIE_ONCE = "IRM_NAV_TEST_DIE_ONCE"


def run(sweep: SweepConfig, address: str | None = None) -> dict:
    """Trains the unsaved programs on the Ray cluster at `address` (None: the one Ray finds
    or starts, as `ray.init()` does), writes the outputs; returns the ids of the cells
    trained now, skipped (saved before) and left (failed)."""
    try:
        import ray
    except ImportError as error:
        raise ImportError(f"--ray needs Ray, which did not import ({type(error).__name__}: {error}); pip install -e '.[distributed]'") from None
    from irm_nav.sweep import report

    if sweep.budget_s:
        raise ConfigError("BUDGET_S does not apply with --ray: every program is sent at once; leave it out")
    report.check_outputs(sweep)
    sweep = replace_checked(sweep, devices=sweep.devices or 1)  # one GPU per task unless DEVICES says more
    programs = plan(sweep)
    t_start = time.perf_counter()
    todo, skipped = store.pending(sweep, programs)
    if not ray.is_initialized():
        ray.init(address=address)
    task = ray.remote(max_retries=MAX_RETRIES)(_train_program).options(**task_resources(ray, sweep.devices))
    index = {id(cells): i for i, cells in enumerate(programs)}
    pending = {task.remote(sweep, index[id(cells)]): cells for _, cells in todo}
    print(f"sent {len(pending)} programs to Ray ({ray.cluster_resources().get('GPU', 0):g} GPUs, "
          f"{ray.cluster_resources().get('CPU', 0):g} CPUs)", flush=True)
    trained, left = [], []
    while pending:
        (ref,), _ = ray.wait(list(pending), num_returns=1)
        cells = pending.pop(ref)
        try:
            cell_records = ray.get(ref)
        except ray.exceptions.RayError as error:
            reason = str(error).strip().splitlines()[-1] if str(error).strip() else type(error).__name__
            print(f"error: program {', '.join(c.id for c in cells)} failed: {reason}", file=sys.stderr)
            left += [c.id for c in cells]
            continue
        store.save(sweep, cells, cell_records)
        trained += [c.id for c in cells]
    if left:
        print(f"{len(left)} cells left; rerun the same command to train them")
    report.write_outputs(sweep, programs, time.perf_counter() - t_start)
    return {"trained": trained, "skipped": skipped, "left": left}


def task_resources(ray, devices: int) -> dict:
    """What one program's task asks for: `devices` GPUs where the cluster has GPUs, else
    every CPU of the smallest node (one program per machine at a time)."""
    if ray.cluster_resources().get("GPU", 0) > 0:
        return {"num_gpus": devices}
    return {"num_cpus": min(cpus for node in ray.nodes() if node["Alive"] and (cpus := node["Resources"].get("CPU", 0)) > 0)}


def _train_program(sweep: SweepConfig, index: int) -> list[dict]:
    """On a worker: the records of program `index` of the sweep's plan."""
    cells = plan(sweep)[index]
    _die_once_for_tests(cells)
    if cells[0].method in baselines.NAMES:
        return [run_reference(sweep, cells[0], TestSets())]
    return run_program(sweep, cells, compile_program(sweep, cells, TestSets()), f"program {index + 1}", progress=False)


def _die_once_for_tests(cells) -> None:
    marker = os.environ.get(DIE_ONCE)
    if not marker:
        return
    try:
        fd = os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)  # one worker wins, even among concurrent ones
    except FileExistsError:
        return
    os.write(fd, "\n".join(cell.id for cell in cells).encode())
    os.close(fd)
    os._exit(1)
