"""Throughput benchmark of the batched environment (a script, not a test).

    python -m experiments.bench [ENV=static_maze] [BATCH=1024,4096,16384] [STEPS=100]
                                [REPEATS=5] [DYNAMICS=planar] [OUT=bench.json]

For each batch size it compiles one program that runs STEPS vmapped control steps
(random actions drawn inside the program) under `lax.scan`, runs it once to warm up, then
REPEATS more times, and reports the median env-steps/s (all environments together), for
the bare `step` and for `step` under AutoReset (what training runs). Compile time is
reported separately. Results go to stdout as a markdown table and to OUT as JSON.
"""

from __future__ import annotations

import json
import platform
import statistics
import sys
import time
from importlib import metadata

import jax
from jax import numpy as jp

from irm_nav import envs
from irm_nav.config import parse_key_values
from irm_nav.envs.wrappers import AutoReset


def versions() -> dict:
    names = ("jax", "jaxlib", "mujoco", "mujoco-mjx", "brax", "flax", "optax")
    out = {"python": platform.python_version()}
    for name in names:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "missing"
    return out


def device_name() -> str:
    device = jax.devices()[0]
    return f"{device.platform}:{getattr(device, 'device_kind', '')}"


def rollout_program(env, num_envs: int, steps: int):
    """A jitted (state, key) -> state running `steps` vmapped steps with random actions."""
    step = jax.vmap(env.step)

    def run(state, key):
        def body(state, k):
            return step(state, jax.random.uniform(k, (num_envs, 2), minval=-1.0, maxval=1.0)), None

        return jax.lax.scan(body, state, jax.random.split(key, steps))[0]

    return jax.jit(run)


def time_program(program, state, repeats: int) -> tuple[float, list[float]]:
    """(compile + first run seconds, [seconds of each timed run])."""
    key = jax.random.PRNGKey(0)
    t0 = time.perf_counter()
    state = jax.block_until_ready(program(state, key))
    first = time.perf_counter() - t0
    times = []
    for r in range(repeats):
        t0 = time.perf_counter()
        state = jax.block_until_ready(program(state, jax.random.fold_in(key, r)))
        times.append(time.perf_counter() - t0)
    return first, times


def bench_env(name: str, batches: list[int], steps: int, repeats: int, **overrides) -> list[dict]:
    base = envs.make(name, **overrides)
    rows = []
    for label, env in (("step", base), ("step+autoreset", AutoReset(base))):
        for n in batches:
            state = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(1), n))
            first, times = time_program(rollout_program(env, n, steps), state, repeats)
            median = statistics.median(times)
            rows.append(
                {
                    "what": label,
                    "env": name,
                    "dynamics": base.config.dynamics,
                    "lidar": f"{base.config.lidar_impl} x{base.config.lidar_beams}",
                    "batch": n,
                    "steps_per_call": steps,
                    "compile_and_first_s": round(first, 2),
                    "median_s": median,
                    "env_steps_per_s": n * steps / median,
                    "spread": (max(times) - min(times)) / median,
                }
            )
            print(f"  {label:<15} batch {n:>6}: {n * steps / median / 1e6:8.3f} M env-steps/s", flush=True)
    return rows


def markdown(rows: list[dict]) -> str:
    lines = ["| what | env | dynamics | lidar | batch | env-steps/s | compile + first call (s) |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(
            f"| {r['what']} | {r['env']} | {r['dynamics']} | {r['lidar']} | {r['batch']:,} | "
            f"{r['env_steps_per_s'] / 1e6:.3f} M | {r['compile_and_first_s']} |"
        )
    return "\n".join(lines)


def main(argv: list[str]) -> dict:
    args = parse_key_values(argv)
    name = args.pop("ENV", "static_maze")
    default_batches = "1024,4096,16384" if jax.default_backend() == "gpu" else "64,256"
    batches = [int(b) for b in args.pop("BATCH", default_batches).split(",")]
    steps = int(args.pop("STEPS", "100"))
    repeats = int(args.pop("REPEATS", "5"))
    out = args.pop("OUT", "bench.json")
    overrides = {k.lower(): v for k, v in args.items()}
    info = {"device": device_name(), "versions": versions()}
    print(f"# {info['device']}  {info['versions']}", flush=True)
    rows = bench_env(name, batches, steps, repeats, **overrides)
    result = {**info, "rows": rows}
    with open(out, "w") as f:
        json.dump(result, f, indent=1)
    print(markdown(rows))
    return result


if __name__ == "__main__":
    main(sys.argv[1:])
