"""`python -m experiments.export`: a trained run's deterministic policy as files a robot runs.

    python -m experiments.export RUN=runs/<run> [FORMAT=onnx|npz|both] [OUT=<RUN>/export] [STEP=<latest>]

Writes policy.onnx (onnxruntime, or any ONNX runtime) and/or policy.npz (numpy alone, with
irm_nav/deploy/runner.py), both taking the RAW observation in metres and radians (training's
normalisation is folded in) and returning the action in [-1, 1]^2 and the command (v, w) in
m/s and rad/s; an actor with a memory (agent.history, agent.recurrent) also takes its state
in and gives it out. And card.json: the observation's layout, units and normalisation, the
action's map to (v, w), the state tensors and their reset, the lidar the policy expects, the
training config and the held-out figures (summary.json's test and validation). The export
checks itself before writing: each file's actions on probe observations equal the JAX
policy's within 1e-5. docs/DEPLOY.md is the guide.
"""

from __future__ import annotations

import sys
import typing

from irm_nav import cli
from irm_nav.deploy.export import ExportError, FORMATS, export
from irm_nav.typed_config import coerce

COMMAND = cli.Command(
    usage="python -m experiments.export RUN=<run folder> [FORMAT=onnx|npz|both] [OUT=<RUN>/export] [STEP=<latest>]",
    doc=__doc__,
    options={
        "RUN": cli.Option("a run folder of python -m irm_nav.train"),
        "FORMAT": cli.Option("onnx, npz or both (default both)"),
        "OUT": cli.Option("the folder written (default RUN/export)"),
        "STEP": cli.Option("the checkpoint (default: the latest)"),
    },
)


def main(argv: list[str]) -> dict:
    def export_main(parsed: cli.Parsed) -> dict:
        o = parsed.options
        if "RUN" not in o:
            raise ExportError("give RUN=<run folder> (a folder written by python -m irm_nav.train)")
        fmt = coerce("FORMAT", o.get("FORMAT", "both"), typing.Literal["onnx", "npz", "both"])
        step = coerce("STEP", o["STEP"], int) if "STEP" in o else None
        card = export(o["RUN"], o.get("OUT"), FORMATS if fmt == "both" else (fmt,), step)
        out = o.get("OUT") or f"{o['RUN']}/export"
        check = card["export_check"]
        print(f"{card['algo']} on {card['env']}, checkpoint {card['checkpoint_step']}: wrote {', '.join(card['files'].values())} and card.json to {out}")
        print("max |action - JAX policy's| on {} probe observations: {}".format(
            check["probes"], ", ".join(f"{f} {check[f'max_abs_action_diff_{f}']:.2e}" for f in card["files"])))
        test = card["held_out"]["test"]
        if test:
            print(f"held-out test: success {test['success_rate']:.3f}, collisions {test['collision_rate']:.3f} ({test['episodes']} episodes)")
        return card

    return cli.run(COMMAND, argv, export_main, errors=(ExportError,)) or {}


if __name__ == "__main__":
    main(sys.argv[1:])
