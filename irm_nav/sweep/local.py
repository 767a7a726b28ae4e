"""The sweep on this host: the programs one after another, the next one compiling on a
worker thread while one trains (XLA compiles without the GIL), so that only the first
compile is waited for.

BUDGET_S starts no program once that many seconds have passed since the sweep started
(a program is assumed to take as long as the one before it, so its successor is not even
compiled if it would not start), writes the outputs of the cells done and leaves the rest
(exit code 3): for machines that cut a command off after a time limit, rerun the same
command until it exits with 0.
"""

from __future__ import annotations

import time
from concurrent.futures import ThreadPoolExecutor

from irm_nav.evaluation import baselines
from irm_nav.sweep import store
from irm_nav.sweep.plan import SweepConfig, plan
from irm_nav.sweep.program import TestSets, compile_program, run_program, run_reference


def run(sweep: SweepConfig, progress: bool = True) -> dict:
    """Runs the programs whose cells are not saved yet, then writes the outputs. Returns
    the ids of the cells trained now, skipped (saved before) and left (budget, --report)."""
    from irm_nav.sweep import report

    report.check_outputs(sweep)
    programs = plan(sweep)
    t_start = time.perf_counter()
    todo, skipped = store.pending(sweep, programs)
    trained, left = [], []
    if sweep.report_only:
        left, todo = [cell.id for _, cells in todo for cell in cells], []
    test_sets = TestSets()
    learns = lambda cells: cells[0].method not in baselines.NAMES
    with ThreadPoolExecutor(max_workers=1) as compiler:
        upcoming, last_s = None, 0.0
        for n, (label, cells) in enumerate(todo):
            started = time.perf_counter() - t_start
            if sweep.budget_s and started > sweep.budget_s:
                left += [cell.id for _, program in todo[n:] for cell in program]
                break
            if not learns(cells):
                cell_records = [run_reference(sweep, cells[0], test_sets)]
            else:
                compiled = upcoming.result() if upcoming else compile_program(sweep, cells, test_sets)
                upcoming = None
                following = next((program for _, program in todo[n + 1 :] if learns(program)), None)
                if following and (not sweep.budget_s or started + last_s < sweep.budget_s):
                    upcoming = compiler.submit(compile_program, sweep, following, test_sets)
                cell_records = run_program(sweep, cells, compiled, label, progress)
            store.save(sweep, cells, cell_records)
            trained += [cell.id for cell in cells]
            last_s = time.perf_counter() - t_start - started
    if left and sweep.report_only:
        print(f"--report: {len(left)} cells not trained yet: {', '.join(left)}")
    elif left:
        print(f"time budget of {sweep.budget_s:g} s used: {len(left)} cells left; rerun the same command to continue")
    report.write_outputs(sweep, programs, time.perf_counter() - t_start)
    return {"trained": trained, "skipped": skipped, "left": left}
