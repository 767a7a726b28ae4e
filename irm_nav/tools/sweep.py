"""Trains and evaluates a grid: methods x seeds x scenes x reward modes x fields given as lists.

    python -m experiments.sweep [--quick] [--report] [NAME=table1] [METHODS=ddpg,a3c,td3,icm_td3,irm_td3]
        [SEEDS=5] [SCENES=static_maze] [REWARDS=dense,sparse] [OUT=results] [TRACE=3]
        [BOOTSTRAP=10000] [BUDGET_S=0] [STEPS=n] [NUM_ENVS=n] [EPISODES=n]
        [DEVICES=0] [PARALLEL=seeds|envs] [--ray [ADDRESS]] [EVAL_SCENES=procedural_maze:test,dynamic_obstacles]
        [field=value ...] [field='v1|v2' ...] [env.field=value ...] [--help]

Any training field (`python -m irm_nav.train --help`) or environment field (env.<field>) is
set for every run; several values separated by | (quote them in the shell) make it an axis
of the grid. STEPS, NUM_ENVS and EPISODES stand for total_env_steps (per seed), num_envs
(per seed) and eval_episodes; `seed` offsets the seeds (seed, seed + 1, ...).

Cells and programs. A cell is one method x scene x reward mode x list values, with all its
seeds. The seeds of a cell, and cells that differ only in continuous hyperparameters (the
`Hyper` fields: learning rates, discount, tau, noises, intrinsic weights), train in ONE
compiled program: `jax.vmap(trainer.chunk)` called once per logging interval, so progress
and throughput are reported per call. Seed s starts from PRNGKey(s), so it trains what
`python -m irm_nav.train SEED=s` trains (vmapped runs equal separate ones: tests/test_train.py).
Methods, scenes, reward modes and shape-changing fields are separate programs, run one
after another. After training, each program's runs play the test protocol of
`experiments.evaluate` (eval_episodes on the eval_seed pairs, deterministic policy, vmapped
over runs and episodes) and each cell is saved atomically to results/<NAME>/cells/<cell>.json. While one program
trains, the next one compiles on a worker thread, so only the first compile is waited for.

Elsewhere. EVAL_SCENES lists scenes the trained policies are also tested on, with the same
protocol: a registered name, or name:layouts for a pool of layouts (procedural_maze:test is
the held-out mazes). Each keeps the training env's fields that it has (the observation's),
so SCENES=procedural_maze EVAL_SCENES=procedural_maze:test,dynamic_obstacles trains on
training mazes and tests on unseen mazes and among moving obstacles; table1.md gains SR
and CR columns per listed scene.

Resume. A rerun of the same command skips the cells already saved (a program whose cells
are all saved is not compiled) and redoes an unfinished program from its start. BUDGET_S
starts no program once that many seconds have passed since the sweep started, writes the
outputs of the cells done and exits with code 3: for machines that cut a command off after
a time limit, rerun the same command until it exits with 0. `--report` trains nothing: it
writes the outputs from the cells saved so far (cells trained elsewhere, copied into
cells/), names the ones missing and exits with code 3 if any are. A cell saved with other
settings than the command's is an error (choose another NAME).

Devices. DEVICES=n (0, the default: all of this host's) with PARALLEL=seeds (the default)
splits each program's runs over n devices, each device running its share of the vmapped
runs with no communication; per-seed results are those of the one-device run. With
PARALLEL=envs every run's environments and replay buffer are split over the n devices
instead (the training field `devices`: data parallel, see irm_nav/distributed.py, which
also says why seeds is the default). --ray [ADDRESS] sends each program to a Ray cluster
as one task (experiments/ray_sweep.py); the files and the resume are the same.

Outputs in results/<NAME>/ (experiments/sweep_report.py): table1.md, table1.csv,
fig5_steps_hist.png, fig6_timeouts.png, learning_curves.png, trajectories.png and
summary.json, written at the end of every invocation from all the cells saved so far.

Sizing. The default is meant for one H100: the `gpu` preset with 1,024 environments per
seed, batch 1,024 (the preset's 2 replayed samples per new transition), a 1M-transition
buffer and 12M env steps per seed, exploration noise decaying over the first 6M. Why: the
single-seed `gpu` run (4,096 envs) stepped 0.73 M env-steps/s and reached 92.5 % held-out
success after 56M steps and 27k updates. Five seeds of 1,024 envs step 5,120 envs and
sample 5 x 2 batches of 1,024 per iteration, about 1.25 times one 4,096-env iteration.
Measured on one H100: 0.50-0.74 M env-steps/s for the off-policy methods, so 12M steps x 5
seeds train in 82-120 s per cell (a3c: 33-37 s), and the 10 cells of 5 methods x {dense,
sparse} on static_maze take about 18 minutes in one command (only the first of their 36-85 s
compiles is waited for). Each seed gets 23k updates of batch 1,024, as many updates as the
92.5 % run, on 5x fewer env steps.
`--quick` is a smoke run of the whole pipeline in under 10 minutes on a 2-core CPU: the
5 methods on static_maze with the dense reward only, the `test` preset's tiny networks, 2
seeds, 3,200 env steps per seed (a3c: one call of 4,000), 100 test episodes. Compiling
takes most of it (about 40 s per program on an idle 2-core CPU), so REWARDS=dense,sparse
doubles it. Its files say SMOKE RUN: its numbers measure nothing.
"""

from __future__ import annotations

import sys

from irm_nav import cli, compile_cache, records
from irm_nav.config import replace_checked
from irm_nav.sweep import local, store
from irm_nav.sweep.plan import QUICK, SweepConfig, plan
from irm_nav.training.config import TrainConfig

COMMAND = cli.Command(
    usage="python -m experiments.sweep [--quick] [--report] [NAME=table1] [METHODS=...] [SEEDS=5] [field=value|value ...] [--ray [ADDRESS]]",
    doc=__doc__,
    options={
        "NAME": cli.Option("results go to OUT/NAME/ (default table1)"),
        "METHODS": cli.Option("comma-separated: ddpg, a3c, td3, icm_td3, irm_td3 (and arms method:field=value;...), planner, dwa, random"),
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
    },
    flags={"--quick": "the smoke-run sizing (tiny networks, 2 seeds, dense reward)", "--report": "train nothing: the outputs of the saved cells",
           "--ray": "send each program to a Ray cluster (ADDRESS, or the one Ray finds)"},
    value_flags=("--ray",),
    fields=TrainConfig(),
    fields_note="training fields, set for every run; a list v1|v2 (quote it) is an axis of the grid:",
)
OPTIONS = {"NAME": "name", "METHODS": "methods", "SEEDS": "seeds", "SCENES": "scenes", "REWARDS": "reward_modes", "OUT": "out",
           "TRACE": "trace_episodes", "BOOTSTRAP": "bootstrap_reps", "BUDGET_S": "budget_s", "DEVICES": "devices", "PARALLEL": "parallel",
           "EVAL_SCENES": "eval_scenes", "PAIR_WITH": "pair_with", "PRESET": "preset", "CACHE": "cache"}


def parse_args(argv: list[str]) -> tuple[SweepConfig, dict]:
    """(the sweep, its flags) of a command line."""
    parsed = cli.parse(COMMAND, argv)
    quick = "--quick" in parsed.flags
    options = {OPTIONS[key]: value for key, value in parsed.options.items()}
    fields = tuple(f"{key}={value}" for key, value in parsed.fields.items())
    sweep = replace_checked(SweepConfig(), **{**(QUICK if quick else {}), **options}, quick=quick,
                            report_only="--report" in parsed.flags, train_fields=fields)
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
