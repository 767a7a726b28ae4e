"""python -m experiments.render without OpenGL: the matplotlib fallback writes a GIF."""

import re

import mujoco
import pytest
from PIL import Image

from experiments import render


def no_context(*args, **kwargs):
    raise mujoco.FatalError("an OpenGL platform library has not been loaded into this process")


def test_without_opengl_auto_falls_back_to_matplotlib(tiny_run, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(mujoco, "Renderer", no_context)  # whatever MUJOCO_GL this machine has
    run_dir, _ = tiny_run
    out = render.main([f"RUN={run_dir}", "EPISODES=2", "EVERY=8", "SIZE=120", f"OUT={tmp_path / 'episodes.gif'}"])
    printed = capsys.readouterr().out
    assert printed.count("note: no OpenGL context for MuJoCo's renderer (FatalError); drawing top-down frames with matplotlib") == 1
    frames = int(re.search(r"(\d+) frames \(matplotlib\)", printed).group(1))
    with Image.open(out) as gif:
        assert gif.n_frames == frames >= 2 and gif.size == (120, 120)
    with pytest.raises(SystemExit) as exit_info:  # asked for MuJoCo's renderer outright: an error, not a fallback
        render.main([f"RUN={run_dir}", "BACKEND=mujoco"])
    assert exit_info.value.code == 2
    assert "MuJoCo's renderer found no OpenGL context (FatalError); set MUJOCO_GL=egl" in capsys.readouterr().err


def test_render_options_are_checked(capsys):
    for argv, message in [(["RUN=x", "OUT=x.avi"], "OUT must end in .gif or .mp4, got x.avi"),
                          (["RUN=x", "BACKEND=opengl"], "backend='opengl' is not valid; choose one of: 'auto', 'mujoco', 'matplotlib'"),
                          (["EPISODES=2"], "RUN=<run folder> is required")]:
        with pytest.raises(SystemExit):
            render.main(argv)
        assert message in capsys.readouterr().err
