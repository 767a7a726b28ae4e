"""experiments.bench runs end to end on a tiny case and refuses bad options (no timing is asserted)."""

import json

import pytest

from experiments import bench


@pytest.mark.slow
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


def test_the_memory_variants_are_valid_configs_of_every_preset():
    from irm_nav.training.config import make_config

    assert list(bench.MEMORY) == ["memoryless", "history 4", "gru"]
    for preset in ("gpu", "cpu", "test"):
        for fields in bench.MEMORY.values():
            make_config(preset, algo="td3", **fields)  # a bad combination stops with a ConfigError


@pytest.mark.slow
def test_the_memory_section_times_td3_with_and_without_memory(tmp_path, monkeypatch):
    # two of the section's variants (the recurrent core's training is tests/test_memory.py's)
    monkeypatch.setattr(bench, "MEMORY", {"memoryless": {}, "history 2": {"agent.history": 2}})
    rows = bench.main(["SECTIONS=memory", "PRESET=test", "REPEATS=1", f"OUT={tmp_path}"])["rows"]
    assert [(r["algo"], r["variant"]) for r in rows] == [("td3", "memoryless"), ("td3", "history 2")]
    for r in rows:  # the same update count per call in every variant, and each figure from the row's own median
        assert r["ms_per_update"] == pytest.approx(1e3 / r["updates_per_s"]) and r["updates_per_s"] == pytest.approx(rows[0]["updates_per_s"] * rows[0]["median_s"] / r["median_s"])
    assert "| td3 history 2 | 16 | 64 |" in (tmp_path / "bench.md").read_text()


def test_the_train_table_shows_an_on_policy_row_without_a_replay_batch():
    # a3c's row has no replay batch, no updates per step and no collect-only figure
    common = {"what": "train", "variant": "", "batch": 4096, "env_steps_per_s": 2.5e6, "updates_per_s": 123.0, "ms_per_update": 8.13,
              "collect_share": None, "collect_only_env_steps_per_s": None, "gpu_util_pct": 100, "compile_s": 31.0, "memory_mb": 654.4}
    table = bench.markdown([{**common, "algo": "a3c", "batch_size": None},
                            {**common, "algo": "td3", "batch_size": 4096, "collect_share": 0.47, "collect_only_env_steps_per_s": 2.97e6}])
    assert "| a3c | 4,096 |  | 2.500 M | 123 | 8.13 |  |  | 100 % | 31.0 | 654.4 |" in table
    assert "| td3 | 4,096 | 4,096 | 2.500 M | 123 | 8.13 | 2.970 M | 47 % | 100 % | 31.0 | 654.4 |" in table


@pytest.mark.parametrize(
    "argv, message",
    [
        (["SECTIONS=lidar,gpu"], "unknown bench section(s) gpu; choose from: physics, lidar, env"),
        (["STEPS=many"], "STEPS must be an integer, got 'many'"),
        (["ALGOS=ppo"], "unknown algorithm 'ppo'; choose one of:"),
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


@pytest.mark.slow
def test_time_to_result_smoke_run_rows_agree_with_their_medians(tmp_path):
    # two seeds of the tiny run's config (its programs come from the session's compilation
    # cache); whether a seed reaches the target is whatever its validation evaluations say,
    # and every figure must agree with its row
    import statistics

    from experiments import time_to_result

    result = time_to_result.main(["PRESET=test", "ENV=empty", "ALGO=irm_td3", "STEPS=1600", "SEEDS=2", "TARGET=0.05", "TEST_EPISODES=32",
                                  "env.max_steps=60", "agent.learning_starts=801", f"OUT={tmp_path}"])
    saved = json.loads((tmp_path / "time_to_result.json").read_text())
    assert [r["seed"] for r in saved["seeds"]] == [0, 1] and saved["validation_seed"] not in (saved["test_seed"], 0, 1)
    for row in saved["seeds"]:
        assert row["reached"] == (row["validation_success"] >= 0.05)
        assert row["test"]["episodes"] == 32 and 0 <= row["test"]["success_rate"] <= 1
        if row["reached"]:
            assert row["time_to_target_without_startup_s"] == pytest.approx(row["time_to_target_s"] - row["startup_s"])
        else:
            assert row["time_to_target_s"] is None and row["env_steps"] > 0
    times = [r["time_to_target_s"] if r["reached"] else float("inf") for r in saved["seeds"]]
    median = statistics.median(times)
    assert result["median"]["time_to_target_s"] == median and result["median"]["reached"] == sum(r["reached"] for r in saved["seeds"])
    assert "| seed | reached |" in (tmp_path / "time_to_result.md").read_text()
