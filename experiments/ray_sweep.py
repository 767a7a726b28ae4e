"""The sweep's programs as Ray tasks: `python -m experiments.sweep --ray [ADDRESS] ...`.

Each program (the cells that share one compiled program: a method's vmapped seeds on one
scene and reward mode, with its hyperparameter list values) is one Ray task. It asks for
one GPU (DEVICES of them, when given) on a cluster with GPUs, and otherwise for all the
CPUs of the smallest node, since XLA's CPU backend already uses every core of a machine.
The worker rebuilds the sweep's plan from the same SweepConfig, compiles, trains and tests
its program (`sweep.compile_program`, `sweep.run_program`) and returns the cell records;
the driver writes each cell into the usual results/<NAME>/cells/ as soon as its task returns (atomically, with
`records.write_json`), so a later failure loses no finished cell, and writes the report
files at the end, as `sweep.run` does. A rerun skips the saved cells, as without Ray.

A task whose worker dies (a killed process, a lost node) is run again, up to MAX_RETRIES
times; a program that raises, or dies more often, is reported and left for a rerun. The
nodes need the same code and packages (`pip install -e '.[distributed]'` on each).
"""

from __future__ import annotations

import os
import sys
import time

import numpy as np

from experiments import sweep as sweeps
from irm_nav import records
from irm_nav.config import ConfigError, replace_checked

MAX_RETRIES = 3
# Test hook (tests/test_ray_sweep.py): when set to a path, the first worker to finish
# training a program creates that file, writes its cell ids in it, and exits as a killed
# worker would, before returning its result; the retry finds the file and goes on.
DIE_ONCE = "IRM_NAV_TEST_DIE_ONCE"


def run(sweep: sweeps.SweepConfig, address: str | None = None) -> dict:
    """Trains the unsaved programs on the Ray cluster at `address` (None: the one Ray finds
    or starts, as `ray.init()` does), writes the outputs; returns the ids of the cells
    trained now, skipped (saved before) and left (failed)."""
    try:
        import ray
    except ImportError as error:
        raise ImportError(f"--ray needs Ray, which did not import ({type(error).__name__}: {error}); pip install -e '.[distributed]'") from None
    from experiments import sweep_report

    if sweep.budget_s:
        raise ConfigError("BUDGET_S does not apply with --ray: every program is sent at once; leave it out")
    sweep_report.load_rliable()
    sweep = replace_checked(sweep, devices=sweep.devices or 1)  # one GPU per task unless DEVICES says more
    programs = sweeps.plan(sweep)
    t_start = time.perf_counter()
    if not ray.is_initialized():
        ray.init(address=address)
    task = ray.remote(max_retries=MAX_RETRIES)(_train_program).options(**task_resources(ray, sweep.devices))
    pending, skipped = {}, []
    for i, cells in enumerate(programs):
        ids = [cell.id for cell in cells]
        if all(sweeps.is_done(sweep, cell) for cell in cells):
            print(f"[{i + 1}/{len(programs)}] {', '.join(ids)}: done before, skipped")
            skipped += ids
        else:
            pending[task.remote(sweep, i)] = cells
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
        for cell, record in zip(cells, cell_records):
            records.write_json(sweeps.cell_path(sweep, cell), record)
            sr = [s["success_rate"] for s in record["per_seed"]]
            print(f"{cell.id}: trained on {record['device']} in {record['program']['train_s']:.0f} s; "
                  f"success {np.mean(sr):.3f} over {len(sr)} seeds", flush=True)
        trained += [c.id for c in cells]
    if left:
        print(f"{len(left)} cells left; rerun the same command to train them")
    sweeps.write_outputs(sweep, programs, time.perf_counter() - t_start)
    return {"trained": trained, "skipped": skipped, "left": left}


def task_resources(ray, devices: int) -> dict:
    """What one program's task asks for: `devices` GPUs where the cluster has GPUs, else
    every CPU of the smallest node (one program per machine at a time)."""
    if ray.cluster_resources().get("GPU", 0) > 0:
        return {"num_gpus": devices}
    return {"num_cpus": min(cpus for node in ray.nodes() if node["Alive"] and (cpus := node["Resources"].get("CPU", 0)) > 0)}


def _train_program(sweep: sweeps.SweepConfig, index: int) -> list[dict]:
    """On a worker: the records of program `index` of the sweep's plan."""
    cells = sweeps.plan(sweep)[index]
    out = sweeps.run_program(sweep, cells, sweeps.compile_program(sweep, cells, sweeps.TestSets()), f"program {index + 1}", progress=False)
    _die_once_for_tests(cells)
    return out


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
