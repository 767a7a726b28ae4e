"""`python -m experiments.sweep`: trains and tests a grid of methods x seeds x scenes x reward
modes x fields given as lists, and writes Table 1, its paired comparisons and figures.

    python -m experiments.sweep [--quick] [--report] [NAME=table1] [METHODS=<the registry's algorithms>]
        [SEEDS=5] [SCENES=static_maze] [REWARDS=dense,sparse] [PRESET=gpu|cpu] [STEPS=n] [NUM_ENVS=n]
        [EPISODES=n] [PAIR_WITH=td3] [EVAL_SCENES=...] [BUDGET_S=0] [OUT=results] [--ray [ADDRESS]]
        [field=value ...] [field='v1|v2' ...]

Any training field (`python -m irm_nav.train --help`: `agent.actor_lr`, `intrinsic.share`,
`env.max_steps`, ...) is set for every run; values separated by | make it an axis of the grid.
A method may carry its own fields, `td3:agent.policy_delay=1`. Seed s trains what
`python -m irm_nav.train SEED=s` trains. A cell's seeds, and cells that differ only in
traced fields (learning rates, noises, the intrinsic weight), train in one compiled program.
A rerun skips the cells already saved; BUDGET_S starts no program after that many seconds
and exits with code 3 while cells are left; `--report` writes the outputs of the saved
cells only. Outputs: results/<NAME>/{table1.md, table1.csv, summary.json, figures}.
`--quick` is a CPU smoke run of the pipeline (its files say SMOKE RUN). Sizing, devices,
Ray and every option: docs/SWEEP.md.
"""

from __future__ import annotations

import sys

from irm_nav import cli, records
from irm_nav.training import compile_cache
from irm_nav.typed_config import replace_checked
from irm_nav.sweep import local, store
from irm_nav.sweep.plan import QUICK, SweepConfig, method_choices, plan
from irm_nav.training.config import TrainConfig

COMMAND = cli.Command(
    usage="python -m experiments.sweep [--quick] [--report] [--cells-only] [NAME=table1] [METHODS=...] [SEEDS=5] [field=value|value ...] [--ray [ADDRESS]]",
    doc=__doc__,
    options={
        "NAME": cli.Option("results go to OUT/NAME/ (default table1)"),
        "METHODS": cli.Option(f"comma-separated: {', '.join(method_choices())} (and arms method:field=value;...)"),
        "SEEDS": cli.Option("seeds per cell (default 5)"),
        "SCENES": cli.Option("comma-separated training scenes (default static_maze)"),
        "REWARDS": cli.Option("comma-separated reward modes: dense, sparse (default both)"),
        "OUT": cli.Option("default results"),
        "TRACE": cli.Option("test episodes per cell drawn in trajectories.png (default 3)"),
        "BOOTSTRAP": cli.Option("bootstrap resamples of the IQM intervals (default 10000)"),
        "BUDGET_S": cli.Option("start no program after this many seconds; exit code 3 while cells are left (default 0: no limit)"),
        "DEVICES": cli.Option("devices of this host a program uses (default 0: all)"),
        "PARALLEL": cli.Option("seeds (split the runs over the devices, the default) or envs (split each run's environments)"),
        "EVAL_SCENES": cli.Option("comma-separated scene specs the policies are also tested on (name or name:layouts)"),
        "PAIR_WITH": cli.Option("the reference of the paired comparisons: method or method:field=value,... (default td3)"),
        "PRESET": cli.Option("gpu (default: the GPU sizing) or cpu (the cpu preset as it is)"),
        "CACHE": cli.Option("the persistent compilation cache: a folder, or off"),
        "STEPS": cli.Option("env steps per seed", "total_env_steps"),
        "NUM_ENVS": cli.Option("environments per seed", "num_envs"),
        "EPISODES": cli.Option("test episodes per seed", "eval.episodes"),
        "PAIRS": cli.Option("all or detour: the test pairs", "eval.pairs"),
        "SETS": cli.Option("the pair sets played after training: validation,test (default) or validation (a sweep that makes a choice)"),
    },
    flags={"--quick": "the smoke-run sizing (tiny networks, 2 seeds, dense reward)", "--report": "train nothing: the outputs of the saved cells",
           "--cells-only": "save the cells, write no outputs (where rliable or matplotlib is missing; --report writes them later)",
           "--ray": "send each program to a Ray cluster (ADDRESS, or the one Ray finds)"},
    value_flags=("--ray",),
    fields=TrainConfig(),
    fields_note="training fields, set for every run; a list v1|v2 (quote it) is an axis of the grid:",
)
OPTIONS = {"NAME": "name", "METHODS": "methods", "SEEDS": "seeds", "SCENES": "scenes", "REWARDS": "reward_modes", "OUT": "out",
           "TRACE": "trace_episodes", "BOOTSTRAP": "bootstrap_reps", "BUDGET_S": "budget_s", "DEVICES": "devices", "PARALLEL": "parallel",
           "EVAL_SCENES": "eval_scenes", "PAIR_WITH": "pair_with", "PRESET": "preset", "CACHE": "cache", "SETS": "sets"}


def parse_args(argv: list[str]) -> tuple[SweepConfig, dict]:
    """(the sweep, its flags) of a command line."""
    parsed = cli.parse(COMMAND, argv)
    quick = "--quick" in parsed.flags
    options = {OPTIONS[key]: value for key, value in parsed.options.items()}
    fields = tuple(f"{key}={value}" for key, value in parsed.fields.items())
    sweep = replace_checked(SweepConfig(), **{**(QUICK if quick else {}), **options}, quick=quick,
                            report_only="--report" in parsed.flags, cells_only="--cells-only" in parsed.flags, train_fields=fields)
    return sweep, parsed.flags


def main(argv: list[str]) -> dict:
    def sweep_main(_):
        sweep, flags = parse_args(argv)
        compile_cache.enable(sweep.cache or None)
        programs = plan(sweep)
        print(f"sweep {sweep.name}{' (SMOKE RUN: --quick)' if sweep.quick else ''}: {sum(map(len, programs))} cells in "
              f"{len(programs)} programs, {sweep.seeds} seeds each, device {records.device()}", flush=True)
        if "--ray" in flags:
            from irm_nav.sweep import ray_cluster

            return ray_cluster.run(sweep, flags["--ray"])
        return local.run(sweep)

    result = cli.run(COMMAND, argv, sweep_main, errors=(ImportError,))
    if result and result["left"]:
        raise SystemExit(store.INCOMPLETE)
    return result or {}


if __name__ == "__main__":
    main(sys.argv[1:])
