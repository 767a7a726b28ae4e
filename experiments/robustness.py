"""`python -m experiments.robustness`: a trained policy's success rate under lidar noise, lost
returns, action latency and a turned scanner, before a robot sees it.

    python -m experiments.robustness RUN=runs/<run> [RUN2=runs/<run>] [EPISODES=1000] [SET=test|validation]
        [AXES=noise,dropout,latency,yaw] [OUT=<RUN>/robustness.json] [FIGURE=<OUT>.png] [env.field=value ...]

Each point of `irm_nav.evaluation.robustness.AXES` plays the run's test pairs (EPISODES of
them, from its eval seed; SET=validation the validation pairs) with one perturbation set
and the others off: lidar noise std 0.02-0.2 m (env.lidar_noise_std), dropout 5-40 % of
the beams (env.lidar_dropout), one control step of latency (env.action_latency=1), the
scanner turned 2-20 degrees against the body (env.lidar_yaw_deg). The first point has
every perturbation off, also for a run trained with them on (domain randomisation), and is
the figure `python -m experiments.evaluate` gives on the same pairs. AXES plays only those
named. RUN2 plays a second run on the same pairs (same scene and env fields, but for the
perturbations it was trained with) and plots it beside the first. env.* fields change the
env both play in (env.robot=turtlebot3 ...), as for experiments.evaluate.

OUT holds every point of every run (each figure of `irm_nav.evaluation.protocol.METRICS`
with its interval: Wilson for the rates), the protocol, the versions, the device and the
wall time; FIGURE (matplotlib Agg) plots the success rate against each axis with its 95 %
Wilson interval.
"""

from __future__ import annotations

import sys
import time
import typing
from pathlib import Path

from irm_nav import cli, envs, records
from irm_nav.evaluation import protocol, robustness
from irm_nav.training import compile_cache
from irm_nav.training.config import TrainConfig, config_to_json
from irm_nav.training.runs import load_policy
from irm_nav.typed_config import ConfigError, coerce

COMMAND = cli.Command(
    usage="python -m experiments.robustness RUN=<run folder> [RUN2=<run folder>] [EPISODES=1000] [AXES=...] [OUT=...] [FIGURE=...]",
    doc=__doc__,
    options={
        "RUN": cli.Option("a run folder of python -m irm_nav.train"),
        "RUN2": cli.Option("a second run, played on the same pairs and plotted beside the first"),
        "EPISODES": cli.Option("test episodes per point (default 1000)"),
        "SET": cli.Option("test (default) or validation: the pairs played"),
        "AXES": cli.Option(f"the perturbations, comma-separated (default all): {', '.join(robustness.AXIS_NAMES)}"),
        "OUT": cli.Option("the JSON written (default <RUN>/robustness.json)"),
        "FIGURE": cli.Option("the PNG written (default OUT with .png)"),
        "CACHE": cli.Option("the persistent compilation cache: a folder, or off"),
    },
    fields=TrainConfig(),
    fields_note="env.* fields, set by name (the env both runs play in):",
)
PERTURBED = tuple(f"env.{axis.field}" for axis in robustness.AXES)


def run(run_dirs: list[str], episodes: int = 1000, which: str = "test", chosen=robustness.AXES, out: str | Path | None = None,
        figure: str | Path | None = None, **overrides) -> dict:
    """Plays every point for each run, writes the JSON and the figure; returns the JSON's content."""
    t0 = time.perf_counter()
    overrides = {**overrides, ("eval.episodes" if which == "test" else "eval.validation_episodes"): episodes}
    policies = [load_policy(run_dir, **overrides) for run_dir in run_dirs]
    first = policies[0].config
    common = robustness.perturbed_config(first.env)
    e = first.eval
    seed = e.seed if which == "test" else e.validation_seed
    for run_dir, policy in zip(run_dirs[1:], policies[1:]):
        if policy.config.env_name != first.env_name or robustness.perturbed_config(policy.config.env) != common or \
                (policy.config.eval.seed, policy.config.eval.validation_seed) != (e.seed, e.validation_seed):
            raise ConfigError(f"{run_dir} plays another scene, env or eval seed than {run_dirs[0]} (beyond the perturbations); "
                              "RUN2 must be tested on the same pairs")
    test_set = protocol.make_test_set(envs.build(first.env_name, common), seed, episodes, e.pairs, e.detour_ratio)
    results = []
    for run_dir, policy in zip(run_dirs, policies):
        print(f"{run_dir}: {policy.config.algo} on {policy.config.env_name}, checkpoint {policy.step} ({policy.env_steps:,} env steps); "
              f"{episodes} {which} episodes per point from seed {seed}", flush=True)
        t_run = time.perf_counter()
        swept = robustness.sweep(policy.act, first.env_name, policy.config.env, test_set, chosen, report=lambda line: print(line, flush=True))
        trained = {axis.field: getattr(policy.trained.env, axis.field) for axis in robustness.AXES}
        results.append({"run": str(run_dir), "algo": policy.config.algo, "env": policy.config.env_name, "checkpoint_step": policy.step,
                        "env_steps": policy.env_steps, "trained_with": trained, "points": swept, "config": config_to_json(policy.config),
                        "wall_s": time.perf_counter() - t_run})
    result = {
        "protocol": {"set": which, "episodes": episodes, "eval_seed": seed, "max_steps": common.max_steps, "policy": "deterministic", "pairs": e.pairs},
        "axes": [{"name": axis.name, "field": axis.field, "values": list(axis.values), "label": axis.label} for axis in chosen],
        "runs": results,
        "versions": records.versions(),
        "device": records.device(),
        "wall_s": time.perf_counter() - t0,
    }
    path = records.write_json(Path(out) if out else Path(run_dirs[0]) / "robustness.json", result)
    picture = plot(result, Path(figure) if figure else path.with_suffix(".png"))
    print(f"wrote {path} and {picture}")
    return result


def plot(result: dict, path: Path) -> Path:
    """Success rate against each axis, one line per run, with 95 % Wilson intervals."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    chosen = result["axes"]
    fig, panels = plt.subplots(1, len(chosen), figsize=(3.4 * len(chosen), 3.2), sharey=True, squeeze=False)
    for panel, axis in zip(panels[0], chosen):
        for k, run_result in enumerate(result["runs"]):
            points = [p for p in run_result["points"] if p["axis"] in ("none", axis["name"])]
            x = [axis["values"][0] if p["axis"] == "none" else p["value"] for p in points]
            sr = [100 * p["metrics"]["success_rate"] for p in points]
            lo = [sr_k - 100 * p["metrics"]["success_rate_ci"][0] for sr_k, p in zip(sr, points)]
            hi = [100 * p["metrics"]["success_rate_ci"][1] - sr_k for sr_k, p in zip(sr, points)]
            panel.errorbar(x, sr, yerr=[lo, hi], marker="o", ms=4, capsize=3, label=Path(run_result["run"]).name, color=f"C{k}")
        panel.set_xlabel(axis["label"])
        panel.grid(alpha=0.3)
    panels[0][0].set_ylabel("success rate (%), 95 % Wilson")
    panels[0][0].set_ylim(0, 100)
    panels[0][-1].legend(fontsize=7, loc="lower left")
    p = result["protocol"]
    fig.suptitle(f"{p['episodes']} {p['set']} pairs per point (seed {p['eval_seed']}), one perturbation at a time", fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def main(argv: list[str]) -> dict:
    def robustness_main(parsed: cli.Parsed) -> dict:
        o = parsed.options
        compile_cache.enable(o.get("CACHE"))
        if "RUN" not in o:
            raise ConfigError("give RUN=<run folder> (a trained policy)")
        wrong = sorted(set(parsed.fields) & set(PERTURBED))
        if wrong:
            raise ConfigError(f"{wrong[0]} is an axis of the sweep, set at every point; AXES= chooses the axes")
        episodes = coerce("EPISODES", o.get("EPISODES", "1000"), int)
        if episodes < 1:
            raise ConfigError(f"EPISODES must be >= 1, got {episodes}")
        which = coerce("SET", o.get("SET", "test"), typing.Literal["test", "validation"])
        chosen = robustness.axes([a.strip() for a in o.get("AXES", ",".join(robustness.AXIS_NAMES)).split(",") if a.strip()])
        runs = [o["RUN"]] + ([o["RUN2"]] if "RUN2" in o else [])
        return run(runs, episodes, which, chosen, o.get("OUT"), o.get("FIGURE"), **parsed.fields)

    return cli.run(COMMAND, argv, robustness_main) or {}


if __name__ == "__main__":
    main(sys.argv[1:])
