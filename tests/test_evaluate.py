"""python -m experiments.evaluate on a checkpoint of a tiny run: eval.json, the table, errors."""

import json
import shutil

import jax
import numpy as np
from jax import numpy as jp
import pytest

from experiments import evaluate
from irm_nav import records
from irm_nav.typed_config import ConfigError
from irm_nav.evaluation.protocol import METRICS


def test_evaluate_writes_every_figure(tiny_run, tmp_path, capsys):
    run_dir, config = tiny_run
    result = evaluate.main([f"RUN={run_dir}", "ALGO=irm_td3", "ENV=empty", "EPISODES=24", f"OUT={tmp_path / 'eval.json'}"])
    saved = json.loads((tmp_path / "eval.json").read_text())
    assert (saved["checkpoint_step"], saved["env_steps"], saved["algo"], saved["env"]) == (2, 1600, "irm_td3", "empty")
    assert saved["protocol"] == {"set": "test", "episodes": 24, "eval_seed": config.eval.seed, "max_steps": 60, "policy": "deterministic", "pairs": "all",
                                 "detour_ratio": 1.3}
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
    for text in ("checkpoint 2 (1,600 env steps); 24 test episodes", "success rate (SR)", "timeouts (rate)", "SPL", "eval.json"):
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


def test_the_policy_loads_apart_from_the_training_state_and_plays_elsewhere(tiny_run, tmp_path):
    # the run trained planar; its policy plays on the wheeled base, whose state has another shape
    run_dir, config = tiny_run
    result = evaluate.main([f"RUN={run_dir}", "EPISODES=6", "env.dynamics=wheeled", f"OUT={tmp_path / 'wheeled.json'}",
                            f"EPISODES_OUT={tmp_path / 'episodes.csv'}"])
    assert result["config"]["env"]["dynamics"] == "wheeled" and result["metrics"]["episodes"] == 6
    rows = (tmp_path / "episodes.csv").read_text().splitlines()
    assert rows[0].startswith("episode,start_x,start_y,start_yaw,goal_x,goal_y,layout,outcome,steps") and len(rows) == 7
    # the rows are the test pairs: the same starts and yaws the env resets them to
    from irm_nav.evaluation import protocol
    from irm_nav.training.runs import load_policy

    policy = load_policy(run_dir, **{"env.dynamics": "wheeled"})
    pairs = protocol.make_test_set(policy.env, config.eval.seed, 6)
    first = rows[1].split(",")
    np.testing.assert_allclose([float(x) for x in first[1:6]], [*pairs.start[0], pairs.yaw[0], *pairs.goal[0]], atol=1e-4)
    with pytest.raises(ConfigError, match="only env.. and eval.. fields may change"):
        load_policy(run_dir, **{"agent.actor_lr": 0.1})


def test_reset_to_puts_the_robot_where_asked(get_env):
    compiled = get_env("static_maze")
    env = compiled.env
    drawn = compiled.reset(jax.random.PRNGKey(5))
    pos, yaw = env.base_pose(drawn.pipeline_state)
    again = jax.jit(env.reset_to)(pos, yaw, env.goal_position(drawn.pipeline_state), drawn.info["rng"])
    # the same pose and goal: the same observation up to the lidar noise's key (noise-free here)
    np.testing.assert_allclose(np.asarray(again.obs), np.asarray(drawn.obs), atol=1e-5)
    placed = jax.jit(env.reset_to)(jp.array([1.0, -2.0]), 0.5, jp.array([3.0, 1.0]))
    p, y = env.base_pose(placed.pipeline_state)
    np.testing.assert_allclose(np.asarray(p), [1.0, -2.0], atol=1e-6)
    assert float(y) == pytest.approx(0.5, abs=1e-6)
    np.testing.assert_allclose(np.asarray(env.goal_position(placed.pipeline_state)), [3.0, 1.0])
