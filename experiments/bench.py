"""`python -m experiments.bench`: where the time goes, throughput of each part of the
environment and of training, and compile times (a script, not a test).

    python -m experiments.bench [SECTIONS=physics,lidar,env,train,memory,compile,batch,beams,obstacles,mujoco]
                                [ENV=static_maze] [BATCH=16384] [STEPS=100] [REPEATS=5]
                                [DYNAMICS=planar,wheeled] [ALGOS=ddpg,td3,icm_td3,irm_td3,a3c]
                                [BATCHES=1024,...] [BEAMS=20,...] [OBSTACLES=10,...] [OUT=bench]

Sections (defaults depend on the backend: GPU sizes on a GPU, small ones on a CPU):
  physics    physics only (MJX substeps, no lidar or reward), each of DYNAMICS, at BATCH
  lidar      lidar only, each lidar_impl (unrolled, broadcast, vmapped mjx.ray), at BATCH
  env        the full env step, planar and wheeled, each lidar, bare and under AutoReset
  train      one training call of each algorithm (the gpu/cpu preset): env-steps/s,
             updates/s, the share of time spent collecting, GPU utilisation (nvidia-smi)
  memory     td3's training call of the preset memoryless, with a history of 4 observations
             and with the recurrent (GRU) actor and critics: time and device memory per update
  compile    compile time of the preset's programs (irm_td3's training call, the held-out
             evaluation, the env step with auto-reset), with each lidar_impl, the persistent
             cache off: what the first run of a command waits for
  batch      lidar and env step against the number of environments
  beams      lidar against the number of beams
  obstacles  lidar and env step against the number of boxes (random clutter scenes)
  mujoco     the sequential baseline: plain MuJoCo on one CPU core, one environment,
             mj_step + one mj_ray per beam from Python (and with mj_multiRay)

Every case is one jitted program of STEPS steps under `lax.scan`; its compile time is
measured apart (ahead-of-time `lower().compile()`), one run warms up, then REPEATS runs
are timed and the median is reported, with the program's device memory (arguments +
outputs + temporaries, from XLA's memory analysis). Rows go to OUT/bench.json after every
case (an interrupted run keeps what it measured), then OUT/bench.md and OUT/bench_batch.png.
Runs into the same OUT on the same device add to its rows, so a long benchmark can be run
in pieces (experiments/bench_gpu.sh does, each piece under a time limit).
"""

from __future__ import annotations

import contextlib
import json
import math
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Literal

import jax
import mujoco
import numpy as np
from jax import numpy as jp

from irm_nav import cli, envs, records
from irm_nav.training import compile_cache
from irm_nav.evaluation import protocol
from irm_nav.envs import robot
from irm_nav.envs import sensors
from irm_nav.typed_config import ConfigError, coerce, replace_checked
from irm_nav.envs.wrappers import AutoReset
from irm_nav import agents
from irm_nav.training.config import make_config
from irm_nav.training.trainer import device_trainer, env_steps_per_call, make_evaluate

SECTIONS = ("physics", "lidar", "env", "train", "memory", "compile", "batch", "beams", "obstacles", "mujoco")
SIZES = {  # per backend: (BATCH, batch sweep, beam sweep, obstacle sweep)
    "gpu": (16384, (1024, 4096, 16384, 65536), (20, 90, 180, 360, 720), (10, 25, 50, 100, 200)),
    "cpu": (256, (64, 256, 1024), (20, 180, 720), (10, 50, 200)),
}
MEMORY = {  # the memory section's td3 variants: config fields (the recurrent core at its defaults)
    "memoryless": {}, "history 4": {"agent.history": 4}, "gru": {"agent.recurrent": "gru"},
}
ASSETS = Path(__file__).resolve().parents[1] / "assets"


# -- measuring one program ---------------------------------------------------------------


def measure(fn, carry, repeats: int, work: float) -> dict:
    """Compiles `fn(carry, key) -> carry` ahead of time, warms up, times `repeats` runs;
    `work` is what one run does (env steps), so the rate is work / median seconds."""
    key = jax.random.PRNGKey(0)
    t0 = time.perf_counter()
    compiled = jax.jit(fn).lower(carry, key).compile()
    compile_s = time.perf_counter() - t0
    print(f" compiled in {compile_s:.1f} s,", end="", flush=True)  # a stalled case shows which half stalls
    carry = jax.block_until_ready(compiled(carry, key))
    times = []
    for r in range(repeats):
        t0 = time.perf_counter()
        carry = jax.block_until_ready(compiled(carry, jax.random.fold_in(key, r + 1)))
        times.append(time.perf_counter() - t0)
    median = statistics.median(times)
    return {
        "env_steps_per_s": work / median,
        "median_s": median,
        "spread": (max(times) - min(times)) / median,
        "compile_s": round(compile_s, 2),
        "memory_mb": program_memory_mb(compiled),
    }


def program_memory_mb(compiled) -> float | None:
    try:
        m = compiled.memory_analysis()
        total = m.argument_size_in_bytes + m.output_size_in_bytes + m.temp_size_in_bytes - m.alias_size_in_bytes
        return round(total / 2**20, 1)
    except (AttributeError, NotImplementedError):
        return None


@contextlib.contextmanager
def gpu_utilisation():
    """Samples nvidia-smi every 50 ms while the block runs; yields a dict that gets the median %."""
    result = {"gpu_util_pct": None}
    smi = shutil.which("nvidia-smi")
    if smi is None or jax.default_backend() != "gpu":
        yield result
        return
    cmd = [smi, "--query-gpu=utilization.gpu", "--format=csv,noheader,nounits", "-lms", "50", "-i", "0"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        yield result
    finally:
        proc.terminate()
        samples = [int(x) for x in proc.communicate()[0].split() if x.isdigit()]
        result["gpu_util_pct"] = statistics.median(samples) if samples else None


# -- programs ----------------------------------------------------------------------------


def reset_batch(env, n: int):
    return jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(1), n))


def random_actions(key, n: int) -> jp.ndarray:
    return jax.random.uniform(key, (n, 2), minval=-1.0, maxval=1.0)


def env_program(env, n: int, steps: int):
    step = jax.vmap(env.step)
    return lambda state, key: jax.lax.scan(lambda s, k: (step(s, random_actions(k, n)), None), state, jax.random.split(key, steps))[0]


def physics_program(env, n: int, steps: int):
    """Only the substeps of MJX physics (no lidar, no collision test, no reward)."""
    cfg = env.config

    def one(data, action):
        return env._physics(data, jp.stack(robot.action_to_command(action, cfg.v_max, cfg.w_max)))

    physics = jax.vmap(one)
    return lambda data, key: jax.lax.scan(lambda d, k: (physics(d, random_actions(k, n)), None), data, jax.random.split(key, steps))[0]


def lidar_program(env, steps: int):
    """Only the lidar scan. Each scan turns and shifts the lidar by amounts that depend on the
    last scan, as driving would: nothing in the loop is invariant, so XLA can neither hoist
    work out of it nor keep beam directions from one step to the next."""
    site = env._lidar_site

    def one(data, nudge, key):
        c, s = jp.cos(nudge), jp.sin(nudge)
        turn = jp.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        rotation = turn @ data.site_xmat[site].reshape(3, 3)
        data = data.replace(
            site_xpos=data.site_xpos.at[site, 0].add(nudge), site_xmat=data.site_xmat.at[site].set(rotation.reshape(data.site_xmat[site].shape))
        )
        return nudge + 1e-3 * jp.mean(env.lidar_ranges(data, key))

    scan = jax.vmap(one, in_axes=(0, 0, None))

    def run(carry, key):
        data, nudge = carry
        body = lambda nudge, k: (scan(data, nudge, k), None)
        return data, jax.lax.scan(body, nudge, jax.random.split(key, steps))[0]

    return run


def env_case(name: str, what: str, n: int, steps: int, repeats: int, **overrides) -> dict:
    env = envs.make(name, **overrides)
    cfg = env.config
    row = {"what": what, "env": Path(cfg.mjcf).stem, "dynamics": cfg.dynamics, "lidar": cfg.lidar_impl, "beams": cfg.lidar_beams, "batch": n,
           "obstacles": len(env.obstacles.geom_ids)}
    if what == "physics":
        row.update(measure(physics_program(env, n, steps), reset_batch(env, n).pipeline_state, repeats, n * steps))
    elif what == "lidar":
        carry = (reset_batch(env, n).pipeline_state, jp.zeros(n))
        row.update(measure(lidar_program(env, steps), carry, repeats, n * steps))
    else:
        stepped = AutoReset(env) if what == "step+autoreset" else env
        row.update(measure(env_program(stepped, n, steps), reset_batch(stepped, n), repeats, n * steps))
    return row


def train_case(algo: str, preset: str, repeats: int, variant: str = "", **overrides) -> dict:
    """One training call (`iterations_per_call` iterations) of the preset. Updates start after
    a few calls of collecting, so the same compiled program times both phases: the share of
    time collecting is collect-only call time / full call time. `overrides` are config fields
    (the memory section's variants, named by `variant`)."""
    collect_calls = repeats + 1
    config = make_config(preset, algo=algo, **{"eval.every_calls": 0, **overrides})
    per_call = env_steps_per_call(config)
    collects = hasattr(config.agent, "learning_starts")  # an off-policy agent collects before it updates
    config = replace_checked(config, **({"agent.learning_starts": collect_calls * per_call} if collects else {}))
    trainer = device_trainer(config)
    t0 = time.perf_counter()
    state = jax.jit(trainer.init)(jax.random.PRNGKey(0))
    interval = jax.jit(trainer.interval).lower(state).compile()
    compile_s = time.perf_counter() - t0
    print(f" compiled in {compile_s:.1f} s,", end="", flush=True)

    def timed_calls(state, calls):
        times = []
        for _ in range(calls):
            t0 = time.perf_counter()
            state, metrics = jax.block_until_ready(interval(state))
            times.append(time.perf_counter() - t0)
        return state, metrics, times

    state, _, collect = timed_calls(state, collect_calls)
    state, _, _ = timed_calls(state, 1)  # buffer filled, first updating call
    with gpu_utilisation() as util:
        state, metrics, full = timed_calls(state, repeats)
    collect_s, full_s = statistics.median(collect[1:]), statistics.median(full)
    updates = float(metrics["count/updates"])
    return {
        "what": "train", "algo": algo, "variant": variant, "preset": preset, "batch": config.num_envs, "batch_size": getattr(config.agent, "batch_size", None),
        "updates_per_step": getattr(config.agent, "updates_per_step", None), "hidden": list(config.hidden),
        "env_steps_per_s": per_call / full_s, "updates_per_s": updates / full_s, "median_s": full_s, "ms_per_update": 1e3 * full_s / updates,
        # an on-policy agent (a3c) updates from its first call: it has no collect-only phase
        "collect_only_env_steps_per_s": per_call / collect_s if collects else None,
        "collect_share": collect_s / full_s if collects else None,
        "compile_s": round(compile_s, 2), "memory_mb": program_memory_mb(interval), **util,
    }


def compile_case(program: str, impl: str, preset: str) -> dict:
    """Compile time of one of the preset's programs (irm_td3) with lidar `impl`: "train call"
    (one `interval` of iterations_per_call iterations), "evaluation" (eval.episodes held-out
    episodes of max_steps) or "env step" (num_envs environments under auto-reset)."""
    config = make_config(preset, **{"env.lidar_impl": impl})
    trainer = device_trainer(config)
    state = jax.eval_shape(trainer.init, jax.random.PRNGKey(0))
    if program == "train call":
        lowered = jax.jit(trainer.interval).lower(state)
    elif program == "evaluation":
        keys = jax.random.split(jax.random.PRNGKey(config.eval.seed), config.eval.episodes)  # no shortest paths needed to compile
        test_set = protocol.TestSet(keys, *([None] * 5), 1.3, 0.0, 0.0)
        lowered = make_evaluate(trainer, test_set).lower(state)
    else:
        env = AutoReset(trainer.env)
        batch = jax.eval_shape(jax.vmap(env.reset), jax.random.split(jax.random.PRNGKey(0), config.num_envs))
        lowered = jax.jit(jax.vmap(env.step)).lower(batch, jax.ShapeDtypeStruct((config.num_envs, 2), jax.numpy.float32))
    t0 = time.perf_counter()
    lowered.compile()
    compile_s = time.perf_counter() - t0
    return {"what": "compile", "program": program, "env": config.env_name, "lidar": impl, "preset": preset, "batch": config.num_envs,
            "episodes": config.eval.episodes, "iterations_per_call": config.iterations_per_call, "compile_s": round(compile_s, 2),
            "env_steps_per_s": float("nan")}


def cluttered_scene(n_boxes: int, directory: Path, seed: int = 0) -> str:
    """A scene file: the arena with `n_boxes` static boxes (0.2 x 0.2 m, random yaw) scattered
    over it, for the cost-against-obstacles curves."""
    rng = np.random.default_rng(seed)
    xy = rng.uniform(-4.5, 4.5, (n_boxes, 2))
    yaw = rng.uniform(0, 180, n_boxes)
    geoms = "\n".join(
        f'<geom name="clutter{i}" class="wall" pos="{x:.3f} {y:.3f} 0.25" size="0.1 0.1 0.25" euler="0 0 {a:.1f}"/>'
        for i, ((x, y), a) in enumerate(zip(xy, yaw))
    )
    path = directory / f"clutter_{n_boxes}.xml"
    path.write_text(
        f'<mujoco model="clutter_{n_boxes}"><include file="{ASSETS / "arena.xml"}"/><include file="{ASSETS / "p3dx.xml"}"/>'
        f"<worldbody>{geoms}</worldbody></mujoco>"
    )
    return str(path)


def mujoco_baseline(name: str, seconds: float, repeats: int, multiray: bool) -> dict:
    """One environment on one CPU core, stepped from Python the way a Gazebo-style loop runs:
    per control step, the servo set-points, `substeps` mj_step calls, then the lidar."""
    env = envs.make(name)
    m, cfg = env.mj_model, env.config
    d = mujoco.MjData(m)
    d.qpos[:3] = [0.5, -2.5, 0.0]  # a free spot of every scene
    mujoco.mj_forward(m, d)
    site = m.site("lidar").id
    directions = env.lidar.directions.astype(np.float64)
    groups = np.array([int(g in (0, 1)) for g in range(6)], np.uint8)
    geomid = np.zeros(1, np.int32)
    geomids = np.zeros(len(directions), np.int32)
    dists = np.zeros(len(directions))
    rng = np.random.default_rng(0)

    def control_step():
        v, w = robot.action_to_command(rng.uniform(-1, 1, 2), cfg.v_max, cfg.w_max)
        v, w = float(v), float(w)
        for _ in range(env._substeps):
            d.ctrl[:] = [v * math.cos(d.qpos[2]), v * math.sin(d.qpos[2]), w]
            mujoco.mj_step(m, d)
        rays = directions @ d.site_xmat[site].reshape(3, 3).T
        if multiray:
            mujoco.mj_multiRay(m, d, d.site_xpos[site], rays.ravel(), groups, 1, -1, geomids, dists, None, len(rays), cfg.lidar_max_range)
        else:
            for ray in rays:
                mujoco.mj_ray(m, d, d.site_xpos[site], ray, groups, 1, -1, geomid)

    rates = []
    for _ in range(repeats):
        count, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            control_step()
            count += 1
        rates.append(count / (time.perf_counter() - t0))
    return {"what": "mujoco cpu loop", "env": name, "lidar": "mj_multiRay" if multiray else "mj_ray", "beams": len(directions),
            "batch": 1, "env_steps_per_s": statistics.median(rates), "spread": (max(rates) - min(rates)) / statistics.median(rates)}


# -- the run -----------------------------------------------------------------------------


def cases(sections, name: str, sizes, dynamics, steps: int, repeats: int, algos, preset: str, scratch: Path):
    """Yields (section, label, thunk) for every case of the chosen sections, in order."""
    batch, batches, beams, obstacles = sizes

    def case(section, what, n=batch, **overrides):
        label = f"{what:<14} batch {n:>6} " + " ".join(f"{k}={Path(str(v)).stem}" for k, v in overrides.items())
        return section, label, lambda: env_case(name, what, n, steps, repeats, **overrides)

    if "physics" in sections:
        for mode in dynamics:
            yield case("physics", "physics", dynamics=mode)
    if "lidar" in sections:
        for impl in sensors.LIDAR_IMPLS:
            yield case("lidar", "lidar", lidar_impl=impl)
    if "env" in sections:
        for mode in dynamics:
            for impl in sensors.LIDAR_IMPLS:
                for what in ("step", "step+autoreset"):
                    yield case("env", what, dynamics=mode, lidar_impl=impl)
    if "train" in sections:
        for algo in algos:
            yield "train", f"train {algo}", lambda algo=algo: train_case(algo, preset, repeats)
    if "memory" in sections:
        for variant, fields in MEMORY.items():
            yield "memory", f"train td3 {variant}", lambda variant=variant, fields=fields: train_case("td3", preset, repeats, variant, **fields)
    if "compile" in sections:
        for program in ("train call", "evaluation", "env step"):
            for impl in ("unrolled", "broadcast"):
                yield "compile", f"compile {program} lidar={impl}", lambda program=program, impl=impl: compile_case(program, impl, preset)
    if "batch" in sections:
        for n in batches:
            for impl in sensors.LIDAR_IMPLS:
                yield case("batch", "lidar", n, lidar_impl=impl)
            yield case("batch", "step+autoreset", n)
    if "beams" in sections:
        for b in beams:
            for impl in sensors.LIDAR_IMPLS:
                yield case("beams", "lidar", lidar_impl=impl, lidar_beams=b)
    if "obstacles" in sections:
        for k in obstacles:
            scene = cluttered_scene(k, scratch)
            for impl in sensors.LIDAR_IMPLS:
                yield case("obstacles", "lidar", mjcf=scene, lidar_impl=impl)
            yield case("obstacles", "step+autoreset", mjcf=scene)
    if "mujoco" in sections:
        for multiray in (False, True):
            yield "mujoco", f"mujoco cpu loop multiray={multiray}", lambda multiray=multiray: mujoco_baseline(name, 2.0, repeats, multiray)


def markdown(rows: list[dict]) -> str:
    env_rows = [r for r in rows if r["what"] not in ("train", "compile")]
    lines = ["| what | env | dynamics | lidar | beams | obstacles | batch | env-steps/s | compile (s) | memory (MB) |", "|" + "---|" * 10]
    for r in env_rows:
        lines.append(
            f"| {r['what']} | {r['env']} | {r.get('dynamics', 'planar')} | {r.get('lidar', '')} | {r.get('beams', '')} | "
            f"{r.get('obstacles', '')} | {r['batch']:,} | {r['env_steps_per_s'] / 1e6:.3f} M | {r.get('compile_s', '')} | {r.get('memory_mb', '')} |"
        )
    train_rows = [r for r in rows if r["what"] == "train"]
    if train_rows:
        lines += ["", "| algorithm | envs | batch | env-steps/s | updates/s | ms per update | collect-only env-steps/s | time collecting | GPU util | compile (s) | memory (MB) |",
                  "|" + "---|" * 11]
        for r in train_rows:
            share = "" if r["collect_share"] is None else f"{100 * r['collect_share']:.0f} %"
            collect = "" if r["collect_only_env_steps_per_s"] is None else f"{r['collect_only_env_steps_per_s'] / 1e6:.3f} M"
            util = "" if r["gpu_util_pct"] is None else f"{r['gpu_util_pct']:.0f} %"
            batch = "" if r["batch_size"] is None else f"{r['batch_size']:,}"  # on-policy (a3c): no replay batch
            lines.append(
                f"| {r['algo']}{' ' + r['variant'] if r.get('variant') else ''} | {r['batch']:,} | {batch} | {r['env_steps_per_s'] / 1e6:.3f} M | "
                f"{r['updates_per_s']:.0f} | {r.get('ms_per_update', float('nan')):.2f} | {collect} | {share} | {util} | {r['compile_s']} | {r.get('memory_mb', '')} |"
            )
    compile_rows = [r for r in rows if r["what"] == "compile"]
    if compile_rows:
        lines += ["", "| program (irm_td3, preset) | lidar | envs | episodes | compile (s) |", "|" + "---|" * 5]
        for r in compile_rows:
            lines.append(f"| {r['program']} ({r['preset']}) | {r['lidar']} | {r['batch']:,} | {r['episodes']:,} | {r['compile_s']} |")
    return "\n".join(lines)


_PLOT_LABELS = {"physics": "physics only", "lidar": "lidar only", "step": "env step", "step+autoreset": "env step + auto-reset"}


def plot_batch(rows: list[dict], path: Path, device: str) -> None:
    """env-steps/s against batch size on static_maze with 180 beams (planar), one line per
    (what, lidar), from every section that measured that setting."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    series: dict[str, dict] = {}
    for r in rows:
        if r["what"] in _PLOT_LABELS and r["env"] == "static_maze" and r["beams"] == 180 and r["dynamics"] == "planar":
            label = _PLOT_LABELS[r["what"]] + ("" if r["what"] == "physics" else f" ({r['lidar']} lidar)")
            series.setdefault(label, {})[r["batch"]] = r["env_steps_per_s"]
    if not any(len(points) > 1 for points in series.values()):
        return
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    for label, points in sorted(series.items()):
        ax.plot(*zip(*sorted(points.items())), marker="o", label=label)
    ax.set(xscale="log", yscale="log", xlabel="environments", ylabel="env-steps/s", title=f"static_maze, 180 beams, planar, {device}")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


COMMAND = cli.Command(
    usage="python -m experiments.bench [SECTIONS=...] [ENV=static_maze] [BATCH=16384] [STEPS=100] [REPEATS=5] [OUT=bench] [...]",
    doc=__doc__,
    options={name: cli.Option(text) for name, text in (
        ("SECTIONS", "comma-separated, from: " + ", ".join(SECTIONS)), ("ENV", "the scene (default static_maze)"),
        ("BATCH", "environments of the single-batch sections (default: 16384 on a GPU, 256 on a CPU)"),
        ("STEPS", "steps per timed program (default 100)"), ("REPEATS", "timed runs per case, the median reported (default 5)"),
        ("DYNAMICS", "planar, wheeled or both"), ("ALGOS", "the train section's algorithms"), ("BATCHES", "the batch section's sizes"),
        ("BEAMS", "the beams section's counts"), ("OBSTACLES", "the obstacles section's box counts"), ("OUT", "the folder of bench.json (default bench)"),
        ("PRESET", "the preset of the train and compile sections (default: gpu on a GPU, cpu otherwise)"))},
)


def main(argv: list[str]) -> dict:
    def measured(parsed):
        with compile_cache.disabled():  # compile times are measured, not loaded
            return bench(parsed.options)

    return cli.run(COMMAND, argv, measured)


def bench(args: dict) -> dict:
    args = dict(args)
    backend = "gpu" if jax.default_backend() == "gpu" else "cpu"
    preset = args.pop("PRESET", backend)
    sizes = list(SIZES[backend])
    sections = args.pop("SECTIONS", ",".join(SECTIONS)).split(",")
    unknown = sorted(set(sections) - set(SECTIONS))
    if unknown:
        raise ConfigError(f"unknown bench section(s) {', '.join(unknown)}; choose from: {', '.join(SECTIONS)}")
    name = args.pop("ENV", "static_maze")
    if name not in envs.names():
        raise ConfigError(f"unknown environment {name!r}; choose one of: {', '.join(envs.names())}")
    sizes[0] = coerce("BATCH", args.pop("BATCH", sizes[0]), int)
    for i, key in enumerate(("BATCHES", "BEAMS", "OBSTACLES"), start=1):
        sizes[i] = coerce(key, args.pop(key, sizes[i]), tuple[int, ...])
    dynamics = coerce("DYNAMICS", args.pop("DYNAMICS", ("planar", "wheeled")), tuple[Literal["planar", "wheeled"], ...])
    steps = coerce("STEPS", args.pop("STEPS", 100), int)
    repeats = coerce("REPEATS", args.pop("REPEATS", 5), int)
    algos = coerce("ALGOS", args.pop("ALGOS", tuple(agents.names())), tuple[str, ...])
    for algo in algos:
        agents.get(algo)  # a one-line error for an unknown name
    out = Path(args.pop("OUT", "bench"))
    out.mkdir(parents=True, exist_ok=True)
    result = {"device": records.device(), "versions": records.versions(), "repeats": repeats, "rows": []}
    print(f"# {result['device']}  {result['versions']}", flush=True)
    previous = json.loads((out / "bench.json").read_text()) if (out / "bench.json").exists() else None
    if previous and previous["device"] == result["device"] and previous["versions"] == result["versions"]:
        result["rows"] = previous["rows"]
        print(f"# adding to the {len(previous['rows'])} rows already in {out / 'bench.json'}", flush=True)
    with tempfile.TemporaryDirectory() as scratch:
        for section, label, run_case in cases(sections, name, sizes, dynamics, steps, repeats, algos, preset, Path(scratch)):
            print(f"  {label:<70}", end="", flush=True)
            row = {"section": section, "steps_per_call": steps, **run_case()}
            result["rows"].append(row)
            records.write_json(out / "bench.json", result)
            print(f" {row['env_steps_per_s'] / 1e6:9.4f} M env-steps/s", flush=True)
    if backend == "gpu":
        result[f"peak_device_memory_mb/{'+'.join(sections)}"] = round(jax.devices()[0].memory_stats().get("peak_bytes_in_use", 0) / 2**20, 1)
        records.write_json(out / "bench.json", result)
    table = markdown(result["rows"])
    (out / "bench.md").write_text(f"{result['device']}, {result['versions']}\n\n{table}\n")
    plot_batch(result["rows"], out / "bench_batch.png", result["device"])
    print(table)
    return result


if __name__ == "__main__":
    main(sys.argv[1:])
