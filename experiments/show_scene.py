"""`python -m experiments.show_scene`: a top-down picture of a scene (irm_nav.envs.drawing): walls,
re-placed boxes, the robot's footprint, the goal, lidar beams and hits, and where moving
obstacles go. Env fields are set as in training (`env.layouts=test` shows a held-out
procedural maze); `ENV=all` draws every registered scene to docs/images/<scene>.png.
"""

from __future__ import annotations

import sys
from pathlib import Path

import jax
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from irm_nav import cli, envs  # noqa: E402
from irm_nav.typed_config import ConfigError, coerce  # noqa: E402
from irm_nav.envs.drawing import draw_scene  # noqa: E402

COMMAND = cli.Command(
    usage="python -m experiments.show_scene ENV=static_maze|all [SEED=0] [OUT=docs/images/<env>.png] [env.field=value ...]",
    doc=__doc__,
    options={"ENV": cli.Option(lambda: "the scene, or all (default static_maze): " + ", ".join(envs.names())),
             "SEED": cli.Option("the reset's seed (default 0)"),
             "OUT": cli.Option("the picture written (default docs/images/<env>.png; with ENV=all, a folder)")},
    fields=envs.NavConfig(),
    fields_note="env.* fields (and a scene's own, such as procedural_maze's env.layouts), without the env. here:",
)


def main(argv: list[str]) -> Path | None:
    def show(parsed: cli.Parsed) -> Path | list[Path]:
        name = parsed.options.get("ENV", "static_maze")
        seed = coerce("SEED", parsed.options.get("SEED", "0"), int)
        fields = {}
        for key, value in parsed.fields.items():
            if not key.startswith("env."):
                raise ConfigError(f"{key}={value}: scene fields are set as env.<field>=value (env.{key}={value})")
            fields[key.removeprefix("env.")] = value
        if name == "all":
            folder = Path(parsed.options.get("OUT", "docs/images"))
            return [draw(scene, seed, folder / f"{scene}.png", fields) for scene in envs.names()]
        return draw(name, seed, Path(parsed.options.get("OUT", f"docs/images/{name}.png")), fields)

    def draw(name: str, seed: int, out: Path, fields: dict) -> Path:
        env = envs.make(name, **fields)
        state = jax.jit(env.reset)(jax.random.PRNGKey(seed))
        ranges = jax.jit(env.lidar_ranges)(state.pipeline_state, jax.random.PRNGKey(0))
        fig, ax = plt.subplots(figsize=(6, 6))
        draw_scene(ax, env, state.pipeline_state, ranges, trail_s=30.0)
        layout = f", {env.config.layouts} layout {int(env.layout(state.pipeline_state))}" if env.num_layouts > 1 else ""
        ax.set_title(f"{name}{layout}: {env.config.lidar_beams} beams, goal {float(state.info['distance_to_goal']):.1f} m away")
        out.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(out, dpi=110, bbox_inches="tight")
        print(f"wrote {out}")
        return out

    return cli.run(COMMAND, argv, show)


if __name__ == "__main__":
    main(sys.argv[1:])
