"""python -m experiments.evaluate on a checkpoint of a tiny run: eval.json, the table, errors."""

import json
import shutil

import jax
import pytest

from experiments import evaluate
from irm_nav import records
from irm_nav.evaluation.protocol import METRICS


def test_evaluate_writes_every_figure(tiny_run, tmp_path, capsys):
    run_dir, config = tiny_run
    result = evaluate.main([f"RUN={run_dir}", "ALGO=irm_td3", "ENV=empty", "EPISODES=24", f"OUT={tmp_path / 'eval.json'}"])
    saved = json.loads((tmp_path / "eval.json").read_text())
    assert (saved["checkpoint_step"], saved["env_steps"], saved["algo"], saved["env"]) == (2, 1600, "irm_td3", "empty")
    assert saved["protocol"] == {"episodes": 24, "eval_seed": config.eval.seed, "max_steps": 60, "policy": "deterministic", "pairs": "all", "detour_ratio": 1.3}
    figures = saved["metrics"]
    for metric in METRICS:
        assert metric.key in figures and len(figures[f"{metric.key}_ci"]) == 2, metric.key
    assert figures["episodes"] == 24 == figures["successes"] + figures["collisions"] + figures["timeouts"]
    assert figures["spl_episodes"] == 24  # every pair of the empty arena has a path
    assert saved["shortest_path"] == {"grid_resolution_m": 0.05, "clearance_m": pytest.approx(0.1905), "pairs_without_path": 0, "detour_pairs": 0}
    assert figures["detour"]["episodes"] == 0  # nothing to go round in the empty arena
    assert saved["config"]["algo"] == "irm_td3" and saved["versions"]["jax"] == jax.__version__ and saved["device"].startswith("cpu")
    assert saved["config"]["eval"]["episodes"] == 24 and saved["config"]["env"]["max_steps"] == 60
    printed = capsys.readouterr().out
    for text in ("checkpoint 2 (1,600 env steps); 24 episodes", "success rate (SR)", "timeouts (rate)", "SPL", "eval.json"):
        assert text in printed
    again = evaluate.run(run_dir, out=tmp_path / "again.json", **{"eval.episodes": 24})
    assert records.jsonable(again["metrics"]) == records.jsonable(result["metrics"])  # same checkpoint, same pairs


def test_errors_are_one_line_not_tracebacks(tiny_run, tmp_path, capsys):
    run_dir, _ = tiny_run
    swapped = tmp_path / "swapped"  # the checkpoint of an irm_td3 run under the config of a td3 run (no ICM, no REM)
    shutil.copytree(run_dir, swapped)
    config = json.loads((swapped / "config.json").read_text())
    (swapped / "config.json").write_text(json.dumps({**config, "algo": "td3", "intrinsic": {**config["intrinsic"], "modules": []}}))
    cases = [
        ([f"RUN={tmp_path / 'nowhere'}"], "config.json not found: is"),
        ([f"RUN={run_dir}", "ALGO=td3"], "holds a run of irm_td3 on empty, but ALGO=td3 was asked for"),
        ([f"RUN={run_dir}", "ENV=static_maze"], "holds a run of irm_td3 on empty, but ENV=static_maze was asked for"),
        ([f"RUN={run_dir}", "STEP=9"], "no checkpoint 9 in"),
        ([f"RUN={run_dir}", "EPISODES=0"], "episodes must be >= 1, got 0"),
        (["EPISODES=5"], "give RUN=<run folder> (a trained policy) or POLICY=<reference policy>"),
        ([f"RUN={run_dir}", "SEED=1"], "SEED applies to POLICY=random, not to RUN="),
        ([f"RUN={run_dir}", "COLOUR=1"], "unknown option COLOUR; valid options: RUN, POLICY"),
        (["POLICY=astar"], "unknown policy 'astar'; choose one of: planner, dwa, random"),
        ([f"RUN={swapped}"], "does not fit the td3 run on empty that"),
        ([f"RUN={run_dir}", "SCENE=empty:test"], "scene spec 'empty:test': empty has one layout"),
    ]
    for argv, message in cases:
        with pytest.raises(SystemExit) as exit_info:
            evaluate.main(argv)
        assert exit_info.value.code == 2
        err = capsys.readouterr().err.strip()
        assert message in err and "\n" not in err, (argv, err)
