"""`python -m irm_nav.train`: trains one agent (`make train ENV=static_maze` runs this).

Builds the config from the preset and the words given, then runs the training loop
(irm_nav/training/loop.py): progress bar, metrics.csv and TensorBoard events, checkpoints,
held-out evaluations, summary.json. Watch it: tensorboard --logdir OUT (or OUT/RUN/metrics.csv).
"""

from __future__ import annotations

import sys

import jax

from irm_nav import agents, cli, envs
from irm_nav.training import compile_cache, multihost
from irm_nav.training.config import TrainConfig, describe_algorithms, make_config
from irm_nav.training.loop import run
from irm_nav.training.metrics import TrainingDiverged

COMMAND = cli.Command(
    usage="python -m irm_nav.train [ENV=static_maze] [ALGO=irm_td3] [PRESET=gpu|cpu|paper|test] [field=value ...] [--resume]",
    doc=__doc__,
    options={
        "ENV": cli.Option(lambda: "the scene: " + ", ".join(envs.names()), "env_name"),
        "ALGO": cli.Option(lambda: "the algorithm (irm_td3: the paper's): " + ", ".join(agents.names()), "algo"),
        "SEED": cli.Option("the run's seed", "seed"),
        "STEPS": cli.Option("env steps of all environments together", "total_env_steps"),
        "NUM_ENVS": cli.Option("environments stepped together", "num_envs"),
        "DEVICES": cli.Option("split the environments and replay over this many devices (data parallel; over several hosts "
                              "it counts all their devices: docs/SWEEP.md, Scaling out)", "devices"),
        "PRESET": cli.Option("gpu | cpu | paper | test; default: gpu on a GPU, cpu otherwise (irm_nav/training/config.py)"),
        "OUT": cli.Option("the folder of run folders (default runs)"),
        "RUN": cli.Option("the run folder's name (default <env>-<algo>-s<seed>, <env>-<algo>-<robot>-s<seed> for a robot other than p3dx)"),
        "CACHE": cli.Option("the persistent compilation cache: a folder, or off (default ~/.cache/irm_nav/jax)"),
    },
    flags={"--resume": "continue OUT/RUN from its last checkpoint, with its saved config"},
    fields=TrainConfig(),
    fields_note="fields (defaults of the gpu preset; agent.* are the algorithm's own, here irm_td3's; env.* the scene's own):",
    more_help=describe_algorithms,
)


def main(argv: list[str]) -> dict | None:
    def train(parsed: cli.Parsed):
        multihost.initialize()  # before anything touches a device; only for a launch of several processes
        config = make_config(parsed.options.get("PRESET"), **parsed.fields)
        compile_cache.enable(parsed.options.get("CACHE"))
        print(f"{config.algo} on {config.env_name}: {config.num_envs} envs, {config.total_env_steps:,} env steps, "
              f"device {jax.devices()[0].platform}", flush=True)
        result = run(config, out=parsed.options.get("OUT", "runs"), name=parsed.options.get("RUN"), resume="--resume" in parsed.flags).summary
        if jax.default_backend() == "cpu":
            print("to go further: a longer run here (STEPS=1000000 reaches about 90 % in twice the time), or on a GPU "
                  "the same `make train ENV=static_maze`, which there trains the gpu preset (4,096 environments; docs/TRAINING.md)")
        return result

    return cli.run(COMMAND, argv, train, errors=(TrainingDiverged,))


if __name__ == "__main__":
    main(sys.argv[1:])
