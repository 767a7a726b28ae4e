"""`python -m experiments.run_study`: the study of docs/RESULTS.md end to end, its choices made
by the pre-registered rules from the validation pairs (experiments/analyze.py), resumable.

    python -m experiments.run_study [OUT=docs/data/results/study] [MAX_SEEDS=32] [UNTIL=pilot|variants|e1|sparse|trap|dense]

In order: the pilot (pair draws and the number of seeds from its power analysis), the
bonus variants on the trap probe (the variant), E1 (the share), then the family's sweeps
(sparse, trap, dense) and the family's analysis. Each part is `experiments/study.sh PART`
with the choices so far; a rerun skips the cells already saved and makes the same choices
from them. The choices go to OUT/choices.json as they are made. The default folder is in the
repository, so that the cells one machine finishes are committed and the next resumes from them.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from irm_nav import cli, records
from irm_nav.typed_config import ConfigError, coerce
from experiments import analyze

PARTS = ("pilot", "variants", "e1", "sparse", "trap", "dense")
VARIANTS = {  # the variants sweep's irm_td3 arms -> the VARIANT fields of the parts after it
    "irm_td3-intrinsic.share=0.1": "",
    "irm_td3-intrinsic.share=0.1-intrinsic.centred=true": "intrinsic.centred=true",
    "irm_td3-intrinsic.share=0.1-intrinsic.episodic=false-intrinsic.value=separate": "intrinsic.episodic=false;intrinsic.value=separate",
}
TIE = 0.01  # a variant within this much validation SR of the paper's episodic one does not replace it
COMMAND = cli.Command(
    usage="python -m experiments.run_study [OUT=docs/data/results/study] [MAX_SEEDS=32] [UNTIL=<part>]",
    doc=__doc__,
    options={"OUT": cli.Option("the study's folder (default docs/data/results/study)"), "MAX_SEEDS": cli.Option("the most seeds per cell (default 32)"),
             "UNTIL": cli.Option(f"stop after this part: {', '.join(PARTS)} (default: all, then the family's analysis)")},
)


def part(name: str, out: Path, env: dict, seeds: int | None = None) -> None:
    command = ["bash", "experiments/study.sh", name] + ([str(seeds)] if seeds else [])
    print(f"== {name}: {' '.join(command)} with {json.dumps({k: env[k] for k in ('DRAWS', 'SHARE', 'VARIANT') if k in env})}", flush=True)
    subprocess.run(command, env={**os.environ, "OUT": str(out), "PYTHON": sys.executable, **env}, check=True)


def choose_variant(out: Path) -> str:
    rows = {cell: value for cell, value, _ in analyze.choose(out / "variants") if "irm_td3" in cell}
    by_variant = {VARIANTS[cell.removeprefix("trap_probe-sparse-")]: value for cell, value in rows.items()}
    best = max(by_variant, key=by_variant.get)
    return best if by_variant[best] > by_variant[""] + TIE else ""


def choose_share(out: Path) -> float:
    """The share of E1's grid with the best mean validation SR of irm_td3, among the shares
    that give a bonus (share 0, no bonus, is E1's reference)."""
    share = lambda cell: float(cell.split("intrinsic.share=")[1].split("-")[0])
    rows = [(cell, value) for cell, value, _ in analyze.choose(out / "e1") if "-irm_td3" in cell and share(cell) > 0]
    return share(rows[0][0])  # analyze.choose sorts best first


def main(argv: list[str]):
    def run(parsed: cli.Parsed):
        o = parsed.options
        out = Path(o.get("OUT", "docs/data/results/study"))
        max_seeds = coerce("MAX_SEEDS", o.get("MAX_SEEDS", "32"), int)
        until = o.get("UNTIL", PARTS[-1])
        if until not in PARTS:
            raise ConfigError(f"UNTIL={until!r}; choose one of: {', '.join(PARTS)}")
        choices_path = out / "choices.json"
        choices = json.loads(choices_path.read_text()) if choices_path.is_file() else {}

        def save(**new):
            choices.update(new)
            records.write_json(choices_path, choices)

        part("pilot", out, {})
        power = analyze.power(out, 0.05)
        draws = min(power["modes"], key=lambda m: power["modes"][m]["sd_difference"])
        seeds = min(max_seeds, power["modes"][draws]["seeds_for_delta"])
        save(draws=draws, seeds=seeds, power=power)
        env = {"DRAWS": draws}
        for name in PARTS[1:]:
            if PARTS.index(name) > PARTS.index(until):
                return choices
            if name == "variants":
                part(name, out, env)
                save(variant=choose_variant(out))
                env["VARIANT"] = choices["variant"]
            elif name == "e1":
                part(name, out, env)
                save(share=choose_share(out))
                env["SHARE"] = str(choices["share"])
            else:
                part(name, out, env, seeds)
        subprocess.run([sys.executable, "-m", "experiments.analyze", "family", f"STUDY={out}"], check=True)
        return choices

    return cli.run(COMMAND, argv, run)


if __name__ == "__main__":
    main(sys.argv[1:])
