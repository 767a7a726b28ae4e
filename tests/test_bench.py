"""experiments.bench runs end to end on a tiny case and refuses bad options (no timing is asserted)."""

import json

import pytest

from irm_nav.tools import bench


def test_tiny_bench_writes_rows_and_adds_to_them(tmp_path):
    args = ["SECTIONS=lidar,mujoco", "BATCH=8", "STEPS=2", "REPEATS=1", f"OUT={tmp_path}"]
    bench.main(args)
    rows = json.loads((tmp_path / "bench.json").read_text())["rows"]
    assert [(r["what"], r["lidar"]) for r in rows] == [
        ("lidar", "unrolled"), ("lidar", "broadcast"), ("lidar", "mjx"), ("mujoco cpu loop", "mj_ray"), ("mujoco cpu loop", "mj_multiRay")
    ]
    assert all(r["env_steps_per_s"] > 0 for r in rows) and rows[0]["batch"] == 8 and rows[0]["compile_s"] >= 0
    assert "| lidar | static_maze | planar | unrolled | 180 | 16 | 8 |" in (tmp_path / "bench.md").read_text()
    bench.main(["SECTIONS=lidar", "BATCH=8", "STEPS=2", "REPEATS=1", f"OUT={tmp_path}"])  # same device: rows add up
    assert len(json.loads((tmp_path / "bench.json").read_text())["rows"]) == 8


@pytest.mark.parametrize(
    "argv, message",
    [
        (["SECTIONS=lidar,gpu"], "unknown bench section(s) gpu; choose from: physics, lidar, env"),
        (["STEPS=many"], "STEPS must be an integer, got 'many'"),
        (["ALGOS=ppo"], "ALGOS='ppo' is not valid; choose one of:"),
        (["ENV=moon"], "unknown environment 'moon'; choose one of:"),
        (["COLOUR=red"], "unknown option COLOUR; valid options: SECTIONS"),
    ],
)
def test_bad_options_name_the_problem(argv, message, capsys):
    with pytest.raises(SystemExit) as exit_info:
        bench.main(argv)
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err
