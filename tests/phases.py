"""`python -m tests.phases FOLDER`: the sums of a test run's JAX phases, written by the
suite with IRM_NAV_TEST_PHASES=FOLDER (tests/conftest.py, `JaxPhases`): seconds per phase
over every test of every worker, and the functions whose tracing cost most."""

import json
import sys
from pathlib import Path


def summarize(folder: Path, top: int = 10) -> str:
    tests, traced = {}, {}
    for path in sorted(folder.glob("*.json")):
        data = json.loads(path.read_text())
        tests.update(data["tests"])
        for name, t in data["traced"].items():
            seconds, count = traced.get(name, (0.0, 0))
            traced[name] = (seconds + t["seconds"], count + t["traces"])
    if not tests:
        raise SystemExit(f"no phases in {folder}: run the suite with IRM_NAV_TEST_PHASES={folder}")
    total = sum(t["total"] for t in tests.values())
    phases = {p: sum(t.get(p, 0.0) for t in tests.values()) for p in ("trace", "lower", "compile")}
    phases["the rest (running, Python)"] = total - sum(phases.values())
    lines = [f"{len(tests)} tests, {total:.0f} s in all (summed over the workers)"]
    lines += [f"  {name:28s} {s:7.1f} s  {100 * s / total:4.1f} %" for name, s in phases.items()]
    lines += [f"  (compile holds loading from the cache: {sum(t.get('cache_load', 0.0) for t in tests.values()):.1f} s)", "traced most:"]
    for name, (seconds, count) in sorted(traced.items(), key=lambda kv: -kv[1][0])[:top]:
        lines.append(f"  {name:28s} {seconds:7.1f} s in {count} traces")
    return "\n".join(lines)


if __name__ == "__main__":
    if len(sys.argv) != 2:
        raise SystemExit("usage: python -m tests.phases FOLDER")
    print(summarize(Path(sys.argv[1])))
