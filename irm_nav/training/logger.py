"""Scalars to TensorBoard (tensorboardX) and to a CSV with the same columns.

A resumed run continues the log of its checkpoint: the rows logged after it (by the calls
the kill lost) are dropped from the CSV, and the TensorBoard events are written again from
the CSV into one fresh event file, so both read as one run with no step logged twice.
"""

from __future__ import annotations

import csv
import math
import shutil
from pathlib import Path

from tensorboardX import SummaryWriter


class Logger:
    """`enabled=False` writes nothing: the other processes of a multi-host run.
    `resume_after`: the env steps of the checkpoint a resumed run continues from."""

    def __init__(self, run_dir: Path, enabled: bool = True, resume_after: int | None = None):
        self.dir, self.enabled = Path(run_dir), enabled
        if not enabled:
            return
        self.csv_path = self.dir / "metrics.csv"
        self._columns = None
        self.resumed_wall_s = 0.0  # the kept log's last time/wall_s: a resumed run's clock goes on from it
        kept = []
        if self.csv_path.exists():  # a resumed run appends under the same header
            with open(self.csv_path) as f:
                rows = list(csv.reader(f))
            self._columns = rows[0] if rows else None
            kept = [row for row in rows[1:] if resume_after is not None and int(row[0]) <= resume_after]
            with open(self.csv_path, "w", newline="") as f:
                csv.writer(f).writerows(([self._columns] if self._columns else []) + kept)
            shutil.rmtree(self.dir / "tb", ignore_errors=True)
        if kept and "time/wall_s" in self._columns:
            self.resumed_wall_s = float(kept[-1][self._columns.index("time/wall_s")])
        self.tb = SummaryWriter(str(self.dir / "tb"))
        for row in kept:  # the events of what the checkpoint holds, again, in one file
            for column, text in zip(self._columns[1:], row[1:]):
                value = float(text) if text not in ("", "nan") else math.nan
                if math.isfinite(value):
                    self.tb.add_scalar(column, value, int(row[0]))

    def write(self, step: int, scalars: dict) -> None:
        if not self.enabled:
            return
        for key, value in scalars.items():
            if isinstance(value, (int, float)) and math.isfinite(value):
                self.tb.add_scalar(key, value, step)
        if self._columns is None:
            self._columns = ["env_steps", *sorted(scalars)]
            with open(self.csv_path, "w", newline="") as f:
                csv.writer(f).writerow(self._columns)
        row = {"env_steps": step, **scalars}
        with open(self.csv_path, "a", newline="") as f:
            csv.writer(f).writerow([row.get(c, "") for c in self._columns])
        self.tb.flush()

    def close(self) -> None:
        if self.enabled:
            self.tb.close()
