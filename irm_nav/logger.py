"""Scalars to TensorBoard (tensorboardX) and to a CSV with the same columns."""

from __future__ import annotations

import csv
import math
from pathlib import Path

from tensorboardX import SummaryWriter


class Logger:
    """`enabled=False` writes nothing: the other processes of a multi-host run."""

    def __init__(self, run_dir: Path, enabled: bool = True):
        self.dir, self.enabled = Path(run_dir), enabled
        if not enabled:
            return
        self.tb = SummaryWriter(str(self.dir / "tb"))
        self.csv_path = self.dir / "metrics.csv"
        self._columns = None
        if self.csv_path.exists():  # a resumed run appends under the same header
            with open(self.csv_path) as f:
                self._columns = next(csv.reader(f), None)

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
