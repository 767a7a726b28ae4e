"""The sweep's cells on disk and what both executors share: which cells are done, saving
a program's records (atomically, one JSON per cell), and the report files.

A cell is saved as results/<NAME>/cells/<cell id>.json as soon as its program is tested,
so a later failure loses no finished cell; a rerun of the same command skips the saved
cells; a cell saved with other settings than the command's is an error (choose another NAME).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from irm_nav import records
from irm_nav.typed_config import ConfigError
from irm_nav.sweep.plan import Cell, SweepConfig, seeds_of
from irm_nav.training.config import config_from_json, config_to_json

INCOMPLETE = 3  # exit code while cells are left


def cell_path(sweep: SweepConfig, cell: Cell) -> Path:
    return Path(sweep.out) / sweep.name / "cells" / f"{cell.id}.json"


def other_scenes(record: dict) -> dict:
    """A cell's results on the EVAL_SCENES specs."""
    return record.get("other_scenes", {})


def is_done(sweep: SweepConfig, cell: Cell) -> bool:
    """Whether the cell is saved; an error if it was saved with other settings."""
    path = cell_path(sweep, cell)
    if not path.is_file():
        return False
    saved = json.loads(path.read_text())
    wanted, had = _flat(records.jsonable(config_to_json(cell.config))), _flat(_as_read(saved["config"]))
    differ = sorted(k for k in wanted if had.get(k) != wanted[k])
    differ += [] if saved["seeds"] == seeds_of(sweep, cell.config, cell.method) else ["seeds"]
    differ += [] if sorted(other_scenes(saved)) == sorted(sweep.eval_scenes) else ["EVAL_SCENES"]
    differ += [] if _same_sets(saved, sweep) else ["SETS"]
    if differ:
        raise ConfigError(f"{path} was trained with other settings ({', '.join(differ)}); choose another NAME or remove it")
    return True


def _as_read(saved: dict) -> dict:
    """A saved cell's config as this code reads it (`config_from_json`): a field added to the
    code after the cell was saved takes its default, the behaviour the cell was trained with,
    so that a new option (default off) does not void the saved cells."""
    try:
        return records.jsonable(config_to_json(config_from_json(saved)))
    except ConfigError:
        return saved


def _same_sets(record: dict, sweep: SweepConfig) -> bool:
    """Whether a saved cell was played on the sweep's pair sets: its shown set is the
    sweep's last (records older than the validation pairs showed the test pairs), and a
    learner's record has the validation pairs' too when the sweep plays both (a reference
    row plays only the last set)."""
    if record.get("pair_set", "test") != sweep.sets[-1]:
        return False
    return bool(record.get("reference_policy")) or ("validation" in record) == (len(sweep.sets) > 1)


def _flat(tree: dict, prefix: str = "") -> dict:
    out = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            out.update(_flat(value, f"{prefix}{key}."))
        else:
            out[prefix + key] = value
    return out


def pending(sweep: SweepConfig, programs: list[list[Cell]]) -> tuple[list[tuple[str, list[Cell]]], list[str]]:
    """(the programs with a cell not saved yet, each with its progress label; the ids of
    the cells saved before), printing the skipped programs."""
    todo, skipped = [], []
    for i, cells in enumerate(programs):
        label = f"[{i + 1}/{len(programs)}] {', '.join(cell.id for cell in cells)}"
        if all(is_done(sweep, cell) for cell in cells):
            print(f"{label}: done before, skipped")
            skipped += [cell.id for cell in cells]
        else:
            todo.append((label, cells))
    return todo, skipped


def save(sweep: SweepConfig, cells: list[Cell], cell_records: list[dict]) -> None:
    """Writes each record to its cell's file and prints a line per cell."""
    for record in cell_records:
        records.write_json(cell_path(sweep, next(c for c in cells if c.id == record["id"])), record)
        timing = record["program"]
        success = [s["success_rate"] for s in record["per_seed"]]
        print(f"{record['id']}: compile {timing['compile_s']:.0f} s, train {timing['train_s']:.0f} s "
              f"({timing['env_steps_per_s'] / 1e3:,.0f}k env-steps/s), test {timing['eval_s']:.0f} s on {record['device']}; "
              f"success {np.mean(success):.3f} over {len(success)} seeds", flush=True)
        for seed, problem in zip(record["seeds"], record["diverged"]):
            if problem:
                print(f"warning: {record['id']} seed {seed} diverged: {problem}")
