"""python -m experiments.robustness on a tiny run: every point plays the pairs and gives the
figures of experiments.evaluate with the same env fields; one-line errors."""

import dataclasses
import json
import shutil

import pytest

from experiments import evaluate
from experiments import robustness as command
from irm_nav import envs, records
from irm_nav.evaluation import robustness


def test_each_point_is_experiments_evaluate_on_the_same_pairs(tiny_run, tmp_path):
    run_dir, _ = tiny_run
    out = tmp_path / "robustness.json"
    result = command.main([f"RUN={run_dir}", f"RUN2={run_dir}", "EPISODES=24", "AXES=latency", f"OUT={out}"])
    saved = json.loads(out.read_text())
    assert records.jsonable(result) == saved and (tmp_path / "robustness.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [r["run"] for r in saved["runs"]] == [str(run_dir)] * 2
    assert saved["runs"][0]["points"] == saved["runs"][1]["points"]  # one policy twice: the same figures
    points = saved["runs"][0]["points"]
    assert [(p["axis"], p["field"], p["value"]) for p in points] == [("none", None, None), ("latency", "action_latency", 1)]
    assert all(p["metrics"]["episodes"] == 24 for p in points)
    plain = evaluate.main([f"RUN={run_dir}", "EPISODES=24", f"OUT={tmp_path / 'plain.json'}"])
    late = evaluate.main([f"RUN={run_dir}", "EPISODES=24", "env.action_latency=1", f"OUT={tmp_path / 'late.json'}"])
    assert points[0]["metrics"] == records.jsonable(plain["metrics"])
    assert points[1]["metrics"] == records.jsonable(late["metrics"])
    lo, hi = points[0]["metrics"]["success_rate_ci"]
    assert lo <= points[0]["metrics"]["success_rate"] <= hi


def test_every_point_turns_the_other_perturbations_off():
    trained = dataclasses.replace(envs.default_config("static_maze"), lidar_noise_std=0.05, lidar_dropout=0.1, action_latency=1)
    off = robustness.perturbed_config(trained)
    assert (off.lidar_noise_std, off.lidar_dropout, off.action_latency, off.lidar_yaw_deg) == (0.0, 0.0, 0, 0.0)
    turned = robustness.perturbed_config(trained, "lidar_yaw_deg", 5.0)
    assert (turned.lidar_noise_std, turned.lidar_dropout, turned.action_latency, turned.lidar_yaw_deg) == (0.0, 0.0, 0, 5.0)
    assert len(robustness.points(robustness.AXES)) == 1 + sum(len(a.values) - 1 for a in robustness.AXES)


def test_errors_are_one_line(tiny_run, tmp_path, capsys):
    run_dir, _ = tiny_run
    other = tmp_path / "other"  # the tiny run's checkpoint under a config with another goal radius: other pairs
    shutil.copytree(run_dir, other)
    config = json.loads((other / "config.json").read_text())
    (other / "config.json").write_text(json.dumps({**config, "env": {**config["env"], "goal_radius": 0.5}}))
    cases = [
        (["EPISODES=5"], "give RUN=<run folder>"),
        ([f"RUN={run_dir}", "AXES=noise,wind"], "unknown axis 'wind'; choose from: noise, dropout, latency, yaw"),
        ([f"RUN={run_dir}", "AXES="], "no axis chosen; choose from: noise, dropout, latency, yaw"),
        ([f"RUN={run_dir}", "EPISODES=0"], "EPISODES must be >= 1, got 0"),
        ([f"RUN={run_dir}", "EPISODES=many"], "EPISODES must be an integer, got 'many'"),
        ([f"RUN={run_dir}", "env.lidar_noise_std=0.1"], "env.lidar_noise_std is an axis of the sweep, set at every point"),
        ([f"RUN={run_dir}", "COLOUR=1"], "unknown option COLOUR; valid options: RUN, RUN2"),
        ([f"RUN={run_dir}", "SET=train"], "SET='train' is not valid; choose one of: 'test', 'validation'"),
        ([f"RUN={tmp_path / 'nowhere'}"], "config.json not found"),
        ([f"RUN={run_dir}", f"RUN2={other}"], "RUN2 must be tested on the same pairs"),
    ]
    for argv, message in cases:
        with pytest.raises(SystemExit) as exit_info:
            command.main(argv)
        assert exit_info.value.code == 2
        err = capsys.readouterr().err.strip()
        assert message in err and "\n" not in err, (argv, err)
