"""`python -m experiments.render`: a video (GIF or MP4) of a few test episodes of a trained run.

    python -m experiments.render RUN=runs/static_maze-irm_td3-s0 [EPISODES=3] [OUT=<RUN>/episodes.gif]
        [BACKEND=auto|mujoco|matplotlib] [FPS=10] [EVERY=1] [SIZE=480] [STEP=<latest>]

The episodes are the first EPISODES of the run's test protocol (`experiments.evaluate`:
its eval_seed pairs, the deterministic policy), shown one after another. BACKEND=mujoco
draws each frame with MuJoCo's renderer (`mujoco.Renderer`, a camera straight above the
arena), which needs an OpenGL context: on a headless GPU machine run with MUJOCO_GL=egl.
`auto` (the default) uses it where a context can be made and otherwise, as on a CPU machine
without a display, says so in one line and draws top-down frames with matplotlib
(`irm_nav.envs.drawing.draw_scene`: walls, footprint, goal, lidar beams, plus the path so
far). EVERY=k keeps every k-th step (and each episode's last). A .gif is written with
Pillow; a .mp4 needs ffmpeg on the PATH.
"""

from __future__ import annotations

import dataclasses
import shutil
import subprocess
import sys
import warnings
from operator import itemgetter
from pathlib import Path
from typing import Iterator, Literal

import jax
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from mujoco import mjx  # noqa: E402
from PIL import Image  # noqa: E402

from irm_nav import cli  # noqa: E402
from irm_nav.typed_config import ConfigError, replace_checked, require  # noqa: E402
from irm_nav.envs.drawing import draw_scene  # noqa: E402
from irm_nav.envs import COLLISION, GOAL  # noqa: E402
from irm_nav.evaluation.protocol import episode_starts  # noqa: E402
from irm_nav.training.runs import load_run  # noqa: E402
from irm_nav.training.trainer import Trainer, make_evaluate, make_test_set  # noqa: E402

OUTCOMES = {GOAL: "goal", COLLISION: "collision"}  # anything else at the end: a timeout


@dataclasses.dataclass(frozen=True)
class RenderConfig:
    run: str = ""  # a run folder of python -m irm_nav.train
    episodes: int = 3
    out: str = ""  # default: <run>/episodes.gif
    backend: Literal["auto", "mujoco", "matplotlib"] = "auto"
    fps: int = 10  # the control rate: real time
    every: int = 1
    size: int = 480  # frame width and height in pixels
    step: int | None = None  # checkpoint; None: the latest

    def check(self) -> None:
        require(bool(self.run), "RUN=<run folder> is required (a folder written by python -m irm_nav.train)")
        for name in ("episodes", "fps", "every"):
            require(getattr(self, name) >= 1, f"{name} must be >= 1, got {getattr(self, name)}")
        require(16 <= self.size <= 4096, f"size must be in [16, 4096], got {self.size}")
        require(self.output().suffix in (".gif", ".mp4"), f"OUT must end in .gif or .mp4, got {self.output().name}")
        if self.output().suffix == ".mp4":
            ffmpeg()

    def output(self) -> Path:
        return Path(self.out) if self.out else Path(self.run) / "episodes.gif"


def play(trainer: Trainer, state) -> list[dict]:
    """The run's first `eval_episodes` test episodes, each a dict of `start` (its reset
    mjx.Data), `qpos` and `position` per step, `steps` and `outcome`."""
    count = trainer.config.eval.episodes
    test_set = make_test_set(trainer)
    played = jax.device_get(make_evaluate(trainer, test_set, trace=count)(state))
    starts = jax.device_get(episode_starts(trainer.env, test_set.keys))
    episodes = []
    for i in range(count):
        steps = int(played["steps"][i])
        episodes.append({
            "start": jax.tree.map(itemgetter(i), starts),
            "qpos": played["trace_qpos"][i, : steps + 1],
            "position": played["trace_position"][i, : steps + 1],
            "steps": steps,
            "outcome": OUTCOMES.get(int(played["outcome"][i]), "timeout"),
        })
    return episodes


def shown_steps(steps: int, every: int) -> list[int]:
    return sorted(set(range(0, steps + 1, every)) | {steps})


def mujoco_frames(env, episodes: list[dict], renderer: mujoco.Renderer, every: int) -> Iterator[np.ndarray]:
    model = env.mj_model
    data = mujoco.MjData(model)
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_FREE
    camera.lookat[:2] = 0.5 * (env.arena_lo + env.arena_hi)
    camera.elevation, camera.azimuth = -90.0, 90.0  # straight down, +x to the right, +y up
    half_extent = 0.5 * float(np.max(env.arena_hi - env.arena_lo)) + 0.3
    camera.distance = half_extent / np.tan(np.radians(0.5 * model.vis.global_.fovy))
    # mocap positions at every step: moving obstacles follow their paths, the rest stays put
    times = np.arange(env.config.max_steps + 1) * env.config.control_dt
    poses = jax.jit(jax.vmap(lambda start, t: env.move_obstacles(start, t).mocap_pos, in_axes=(None, 0)))
    for episode in episodes:
        data.mocap_quat[:] = episode["start"].mocap_quat
        mocap_pos = np.asarray(poses(episode["start"], times))
        for t in shown_steps(episode["steps"], every):
            data.qpos[:], data.mocap_pos[:] = episode["qpos"][t], mocap_pos[t]
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera)
            yield renderer.render().copy()


def matplotlib_frames(env, episodes: list[dict], size: int, every: int, title: str) -> Iterator[np.ndarray]:
    dt = env.config.control_dt  # moving obstacles follow their paths
    posed = jax.jit(jax.vmap(lambda start, q, t: mjx.kinematics(env.mjx_model, env.move_obstacles(start.replace(qpos=q), t * dt)), in_axes=(None, 0, 0)))
    scan = jax.jit(jax.vmap(env.lidar_ranges, in_axes=(0, None)))
    fig, ax = plt.subplots(figsize=(size / 100, size / 100), dpi=100)
    length = env.config.max_steps + 1  # every episode padded to one shape: one compilation
    for i, episode in enumerate(episodes):
        qpos = np.pad(episode["qpos"], ((0, length - len(episode["qpos"])), (0, 0)), mode="edge")
        datas = posed(episode["start"], qpos, np.arange(length))
        ranges = jax.device_get(scan(datas, jax.random.PRNGKey(0)))
        datas = jax.device_get(datas)
        for t in shown_steps(episode["steps"], every):
            ax.clear()
            draw_scene(ax, env, jax.tree.map(itemgetter(t), datas), ranges[t])
            path = episode["position"][: t + 1]
            ax.plot(path[:, 0], path[:, 1], color="tab:blue", lw=1.2)
            end = f": {episode['outcome']}" if t == episode["steps"] else ""
            ax.set_title(f"{title}, episode {i + 1}/{len(episodes)}, step {t}{end}", fontsize=8)
            ax.set_xticks([])
            ax.set_yticks([])
            fig.canvas.draw()
            yield np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
    plt.close(fig)


def open_renderer(env, cfg: RenderConfig) -> mujoco.Renderer | None:
    """MuJoCo's renderer, or None (with a note) when `auto` finds no OpenGL context."""
    if cfg.backend == "matplotlib":
        return None
    try:
        with warnings.catch_warnings():  # GLFW warns twice on its way to failing; the note below says it once
            warnings.simplefilter("ignore")
            return mujoco.Renderer(env.mj_model, cfg.size, cfg.size)
    except Exception as error:  # mujoco.FatalError without a context; EGL / OSMesa loaders raise others
        if cfg.backend == "mujoco":
            raise ConfigError(
                f"MuJoCo's renderer found no OpenGL context ({type(error).__name__}); "
                "set MUJOCO_GL=egl on a headless GPU machine, or BACKEND=matplotlib"
            ) from None
        print(f"note: no OpenGL context for MuJoCo's renderer ({type(error).__name__}); drawing top-down frames with matplotlib instead")
        return None


def ffmpeg() -> str:
    path = shutil.which("ffmpeg")
    if path is None:
        raise ConfigError("writing an .mp4 needs ffmpeg on the PATH; write a .gif instead (OUT=<name>.gif)")
    return path


def write_video(frames: Iterator[np.ndarray], path: Path, fps: int) -> int:
    """Writes the frames as a GIF (Pillow) or an MP4 (ffmpeg); returns how many."""
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix == ".gif":
        images = [Image.fromarray(frame) for frame in frames]
        images[0].save(path, save_all=True, append_images=images[1:], duration=round(1000 / fps), loop=0)
        return len(images)
    first = next(frames)
    height, width = first.shape[:2]
    command = [ffmpeg(), "-loglevel", "error", "-y", "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{width}x{height}", "-r", str(fps),
               "-i", "-", "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2", "-pix_fmt", "yuv420p", str(path)]
    with subprocess.Popen(command, stdin=subprocess.PIPE) as process:
        count = 0
        for frame in (first, *frames):
            process.stdin.write(np.ascontiguousarray(frame).tobytes())
            count += 1
        process.stdin.close()
    if process.returncode:
        raise RuntimeError(f"ffmpeg failed writing {path} (exit code {process.returncode})")
    return count


def render(cfg: RenderConfig) -> Path:
    trainer, state, _ = load_run(cfg.run, cfg.step, **{"eval.episodes": cfg.episodes})
    env = trainer.env
    renderer = open_renderer(env, cfg)  # before playing: a missing context is a quick error
    episodes = play(trainer, state)
    if renderer is None:
        frames = matplotlib_frames(env, episodes, cfg.size, cfg.every, Path(cfg.run).name)
    else:
        frames = mujoco_frames(env, episodes, renderer, cfg.every)
    try:
        count = write_video(frames, cfg.output(), cfg.fps)
    finally:
        if renderer is not None:
            renderer.close()
    backend = "matplotlib" if renderer is None else "mujoco"
    summary = ", ".join(f"{e['outcome']} at step {e['steps']}" for e in episodes)
    print(f"wrote {cfg.output()}: {count} frames ({backend}) of {len(episodes)} test episodes ({summary})")
    return cfg.output()


COMMAND = cli.Command(
    usage="python -m experiments.render RUN=runs/<run> [EPISODES=3] [OUT=<RUN>/episodes.gif] [BACKEND=auto|mujoco|matplotlib] [...]",
    doc=__doc__,
    options={"RUN": cli.Option("a run folder of python -m irm_nav.train"), "EPISODES": cli.Option("test episodes shown (default 3)"),
             "OUT": cli.Option("a .gif or .mp4 (default <RUN>/episodes.gif)"), "BACKEND": cli.Option("auto, mujoco or matplotlib"),
             "FPS": cli.Option("frames per second (default 10: real time)"), "EVERY": cli.Option("keep every k-th step (default 1)"),
             "SIZE": cli.Option("frame width and height in pixels (default 480)"), "STEP": cli.Option("the checkpoint (default: the latest)")},
)
_OPTIONS = {"RUN": "run", "EPISODES": "episodes", "OUT": "out", "BACKEND": "backend", "FPS": "fps", "EVERY": "every", "SIZE": "size", "STEP": "step"}


def main(argv: list[str]) -> Path | None:
    return cli.run(COMMAND, argv, lambda parsed: render(replace_checked(RenderConfig(), **{_OPTIONS[k]: v for k, v in parsed.options.items()})))


if __name__ == "__main__":
    main(sys.argv[1:])
