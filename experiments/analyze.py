"""`python -m experiments.analyze`: the study's analyses, from its saved cells.

    python -m experiments.analyze family [STUDY=docs/data/results/study] [OUT=<STUDY>/family]
    python -m experiments.analyze confirm [STUDY=docs/data/results/study] [OUT=<STUDY>/levers_confirm]
    python -m experiments.analyze power [STUDY=docs/data/results/study] [DELTA=0.05]
    python -m experiments.analyze choose SWEEP=docs/data/results/study/e1 [BY=success_rate] [FIELD=intrinsic.share]
    python -m experiments.analyze reread SWEEP=docs/data/results/table1_cpu [PAIR_WITH=td3] [ARMS=ddpg,sac] [ON=procedural_maze:test] [OUT=<SWEEP>] [NAME=reread]
    python -m experiments.analyze screen SWEEP=docs/data/results/study/levers [PAIR_WITH=td3] [OUT=<SWEEP>]

family   the pre-registered family of primary comparisons (irm_nav/evaluation/family.py) on
         the test pairs of the sweeps dense, sparse and trap: Holm-corrected, TOST, exact
         tests; writes family.json and family.md
confirm  the detour levers' confirmatory family (family.LEVERS, docs/results/levers.md) on the
         test pairs of the sweeps dense and trap; writes confirm.json and confirm.md
power    from the pilot sweeps (pilot_episode, pilot_time; validation pairs): per pair-draw
         mode the per-seed SD of the paired success-rate difference td3 - irm_td3, the
         correlation of the arms over the seeds, and the seeds that detect DELTA at 80 %
         power (two-sided, at alpha 0.05 and at the family's smallest Holm level)
choose   a choice, read from the validation pairs only: the cells of SWEEP ranked by their
         mean over seeds of BY (the test pairs are never read, even where played)
reread   an exploratory reading of a finished sweep's test pairs: every learner's paired test
         against the PAIR_WITH cell on SR and detour timeouts, Holm-corrected as one family,
         with the TOST of the pre-registered margins; writes reread.json and reread.md
         (ON=<an EVAL_SCENES spec of the sweep>: the same tests on that scene's test pairs,
         for example the held-out mazes; writes reread_on_<spec>.json and .md; ARMS=<ids or
         methods>: only those cells, for a reading that leaves out the arms of a pre-registered
         family; NAME=<stem>: the files' name, for several readings of one sweep)
screen   reread's tests on the validation pairs of a sweep that makes a choice (SETS=validation);
         writes screen.json and screen.md
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from irm_nav import cli, records
from irm_nav.evaluation import family, stats
from irm_nav.typed_config import ConfigError, coerce

FAMILIES = {  # mode -> (the study's sweeps it reads, its tests, its title, its default OUT under STUDY)
    "family": (("dense", "sparse", "trap"), family.PRIMARY, "Pre-registered family", "family"),
    "confirm": (("dense", "trap"), family.LEVERS, "The detour levers' confirmatory family", "levers_confirm"),
}
MODES = ("family", "confirm", "power", "choose", "reread", "screen")
COMMAND = cli.Command(
    usage="python -m experiments.analyze family|confirm|power|choose|reread|screen [STUDY=docs/data/results/study] [SWEEP=...] [BY=success_rate] [DELTA=0.05] [PAIR_WITH=td3] [ARMS=...] [ON=...] [OUT=...] [NAME=...]",
    doc=__doc__,
    options={"STUDY": cli.Option("the study's folder of sweeps (default docs/data/results/study)"), "SWEEP": cli.Option("choose: a sweep folder"),
             "BY": cli.Option("choose: the figure to rank by (default success_rate)"), "FIELD": cli.Option("choose: the field the cells differ in"),
             "DELTA": cli.Option("power: the paired difference to detect (default 0.05)"), "OUT": cli.Option("where family and reread write"),
             "PAIR_WITH": cli.Option("reread: the reference, a cell id or a method (its cell without fields; default td3)"),
             "ON": cli.Option("reread: an EVAL_SCENES spec the sweep also tested on, read instead of its own scene"),
             "ARMS": cli.Option("reread, screen: the cells read against PAIR_WITH, comma-separated ids or methods (default: every learner)"),
             "NAME": cli.Option("reread, screen: the stem of the files written (default reread, screen, reread_on_<ON>)")},
    flags={"--family": "the pre-registered family", "--confirm": "the detour levers' confirmatory family", "--power": "the pilot's power analysis", "--choose": "a choice on validation pairs",
           "--reread": "a sweep's paired tests, Holm-corrected (exploratory)", "--screen": "reread's tests on the validation pairs (a choice)"},
)


def cells_of(folder: Path) -> list[dict]:
    paths = sorted((folder / "cells").glob("*.json"))
    if not paths:
        raise FileNotFoundError(f"no cells in {folder / 'cells'}: run its part of experiments/study.sh first")
    return [json.loads(p.read_text()) for p in paths]


def validation_figures(cell: dict) -> list[dict]:
    """A cell's per-seed figures on the validation pairs (where a sweep played both sets, its
    `validation` record; a validation-only sweep's `per_seed`)."""
    if "validation" in cell:
        return cell["validation"]["per_seed"]
    if cell.get("pair_set") == "validation":
        return cell["per_seed"]
    raise ValueError(f"cell {cell['id']} has no validation figures (it predates the validation pairs)")


def figure(summary: dict, by: str) -> float:
    return float(summary["detour"][by.removeprefix("detour_")]) if by.startswith("detour_") else float(summary[by])


def choose(folder: Path, by: str = "success_rate") -> list[tuple[str, float, int]]:
    """(cell id, mean of `by` over its seeds on the validation pairs, seeds), best first
    (timeouts and collisions: lowest first)."""
    rows = []
    for cell in cells_of(folder):
        if cell.get("reference_policy"):
            continue
        values = [figure(s, by) for s in validation_figures(cell)]
        rows.append((cell["id"], float(np.mean(values)), len(values)))
    lower_is_better = "timeout" in by or "collision" in by
    return sorted(rows, key=lambda r: r[1] if lower_is_better else -r[1])


def power(study: Path, delta: float) -> dict:
    out = {"delta": delta, "smallest_holm_alpha": family.ALPHA / len(family.PRIMARY), "modes": {}}
    for draws in ("episode", "time"):
        folder = study / f"pilot_{draws}"
        if not (folder / "cells").is_dir():
            continue
        cells = cells_of(folder)
        by_method = {c["method"]: c for c in cells}
        td3, irm = by_method["td3"], by_method["irm_td3"]
        sr = lambda cell: dict(zip(cell["seeds"], (s["success_rate"] for s in validation_figures(cell))))
        a, b = sr(irm), sr(td3)
        seeds = sorted(set(a) & set(b))
        c = stats.paired_t([a[s] for s in seeds], [b[s] for s in seeds])
        out["modes"][draws] = {
            "seeds": c.n, "sd_difference": c.sd, "correlation": c.correlation, "mean_difference": c.mean,
            "sd_td3": float(np.std([b[s] for s in seeds], ddof=1)), "sd_irm_td3": float(np.std([a[s] for s in seeds], ddof=1)),
            "seeds_for_delta": stats.seeds_for_power(c.sd, delta),
            "seeds_for_delta_at_smallest_holm_alpha": stats.seeds_for_power(c.sd, delta, alpha=out["smallest_holm_alpha"]),
        }
    if not out["modes"]:
        raise FileNotFoundError(f"no pilot sweeps in {study}: run experiments/study.sh pilot first")
    return out


def reread(folder: Path, pair_with: str = "td3", pairs: str = "test", on: str | None = None, arms: list[str] | None = None) -> dict:
    """Every learner cell of a sweep (`arms`: only those named) against the `pair_with` cell,
    each named by a cell's id or a method (its cell without fields), on the test pairs (`on`:
    those of an EVAL_SCENES spec), by `family.reread` (one Holm family)."""
    cells = [c for c in cells_of(folder) if not c.get("reference_policy")]
    reference = named(cells, pair_with, folder, "PAIR_WITH")
    if arms is not None:
        chosen = [named(cells, a, folder, "ARMS") for a in arms]
        cells = [reference] + [c for c in chosen if c is not reference]
    return family.reread(cells, reference, pairs=pairs, on=on)


def named(cells: list[dict], name: str, folder: Path, option: str) -> dict:
    """The one cell that `name` names: its id, else its method with no fields."""
    found = [c for c in cells if c["id"] == name] or [c for c in cells if c["method"] == name and not c["values"]]
    if len(found) != 1:
        raise ConfigError(f"{option}: {name!r} names {len(found)} cells of {folder}; choose from: {', '.join(sorted(c['id'] for c in cells))}")
    return found[0]


def main(argv: list[str]):
    def analyze(parsed: cli.Parsed):
        which = [f for f in MODES if f"--{f}" in parsed.flags]
        o = parsed.options
        study = Path(o.get("STUDY", "docs/data/results/study"))
        if which and which[0] in FAMILIES:
            parts, tests, title, default_out = FAMILIES[which[0]]
            cells = [c for name in parts for c in cells_of(study / name)]
            result = family.analyse(cells, tests=tests, title=title)
            folder = Path(o.get("OUT", study / default_out))
            records.write_json(folder / f"{which[0]}.json", {**result, "versions": records.versions()})
            text = family.markdown(result)
            records.write_text(folder / f"{which[0]}.md", text)
            print(text)
            return result
        if which == ["power"]:
            result = power(study, coerce("DELTA", o.get("DELTA", "0.05"), float))
            print(json.dumps(result, indent=1))
            records.write_json(study / "power.json", result)
            return result
        if which == ["choose"]:
            if "SWEEP" not in o:
                raise ConfigError("choose needs SWEEP=<a sweep folder>")
            rows = choose(Path(o["SWEEP"]), o.get("BY", "success_rate"))
            print(f"validation pairs, mean {o.get('BY', 'success_rate')} over seeds, best first:")
            for cell, value, n in rows:
                print(f"  {value:.4f}  ({n} seeds)  {cell}")
            return rows
        if which in (["reread"], ["screen"]):
            if "SWEEP" not in o:
                raise ConfigError(f"{which[0]} needs SWEEP=<a sweep folder>")
            sweep = Path(o["SWEEP"])
            on = o.get("ON")
            arms = [a for a in o["ARMS"].split(",") if a] if "ARMS" in o else None
            result = reread(sweep, o.get("PAIR_WITH", "td3"), "test" if which == ["reread"] else "validation", on, arms)
            folder = Path(o.get("OUT", sweep))
            name = o.get("NAME") or (which[0] if on is None else f"{which[0]}_on_{on.replace(':', '_')}")
            records.write_json(folder / f"{name}.json", {**result, "versions": records.versions()})
            text = family.markdown(result)
            records.write_text(folder / f"{name}.md", text)
            print(text)
            return result
        raise ConfigError(f"give one of: {', '.join(MODES)}")

    argv = [f"--{a}" if a in MODES else a for a in argv]
    return cli.run(COMMAND, argv, analyze, errors=(family.CellError,))


if __name__ == "__main__":
    main(sys.argv[1:])
