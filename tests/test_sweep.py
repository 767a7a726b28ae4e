"""python -m experiments.sweep: the grid, a smaller-than-quick run producing every file, resume."""

import csv
import json
import os
import sys
import threading

import pytest

from irm_nav import agents
from irm_nav import records
from irm_nav.sweep import local, plan, report, store
from experiments import sweep
from tests.conftest import SMALL_SWEEP_CELLS

FILES = ("table1.md", "table1.csv", "fig5_steps_hist.png", "fig6_timeouts.png", "learning_curves.png", "trajectories.png", "summary.json")


def test_hyperparameter_lists_share_a_program_and_shape_changing_ones_do_not():
    config, _ = sweep.parse_args(["--quick", "METHODS=td3,a3c", "REWARDS=dense,sparse", "agent.actor_lr=0.001|0.003", "agent.n_step=1|3",
                                  "env.max_steps=50"])
    programs = plan.plan(config)
    # td3: reward modes x n_step values, the two actor_lr values in each; a3c has neither field
    td3_programs = [p for p in programs if p[0].method == "td3"]
    assert len(td3_programs) == 2 * 2 and len(programs) == len(td3_programs) + 2
    assert all(len(program) == 2 for program in td3_programs)  # the two actor_lr values train together
    assert all(len(p) == 1 and p[0].values == () for p in programs if p[0].method == "a3c")
    first = programs[0]
    assert [cell.id for cell in first] == ["static_maze-dense-td3-agent.n_step=1-agent.actor_lr=0.001",
                                           "static_maze-dense-td3-agent.n_step=1-agent.actor_lr=0.003"]
    assert [cell.config.agent.actor_lr for cell in first] == [0.001, 0.003] and first[0].config.agent.n_step == 1
    assert (first[0].config.env.max_steps, first[0].config.env.reward_mode) == (50, "dense")
    assert programs[-1][0].config.algo == "a3c" and programs[-1][0].config.env.reward_mode == "sparse"
    assert first[0].config.total_env_steps == plan.QUICK_SIZING["total_env_steps"]
    assert plan.seeds_of(config, first[0].config) == [0, 1]
    gpu = plan.plan(sweep.parse_args([])[0])
    assert len(gpu) == 2 * len(agents.names()) and gpu[0][0].config.num_envs == 1024  # every registered method x dense, sparse


@pytest.mark.parametrize(
    "argv, message",
    [
        (["METHODS=td3,ppo"], "methods='ppo' is not valid; choose one of: 'ddpg', 'a3c', 'td3', 'icm_td3', 'irm_td3'"),
        (["agent.actor_lr=0.1|0.1"], "agent.actor_lr lists a value twice: 0.1|0.1"),
        (["SCENES=moon"], "unknown scene 'moon'; choose one of: static_maze, random_boxes, empty, dynamic_obstacles, procedural_maze"),
        (["EVAL_SCENES=moon"], "unknown environment 'moon'; choose one of: static_maze"),
        (["EVAL_SCENES=empty:test"], "scene spec 'empty:test': empty has one layout; ':test' applies to scenes with layout pools"),
        (["EVAL_SCENES=procedural_maze:val"], "layouts='val' is not valid; choose one of: 'train', 'test'"),
        (["REWARDS=shaped"], "reward_modes='shaped' is not valid; choose one of: 'dense', 'sparse'"),
        (["SEEDS=0"], "seeds must be >= 1, got 0"),
        (["FOO=1"], "unknown option FOO; valid options: NAME, METHODS"),
        (["algo=td3"], "set algo with METHODS, not algo="),
        (["agent.tau=x"], "tau must be a number, got 'x'"),
        (["env.reward_mode=sparse"], "set env.reward_mode with REWARDS"),
        (["num_envs=8|0"], "num_envs must be >= 1, got 0"),
        (["env.max_steps=many"], "max_steps must be an integer, got 'many'"),
        (["--fast"], "unknown flag --fast; valid flags: --quick, --report, --cells-only, --ray"),
        (["--report", "--cells-only"], "--report and --cells-only exclude each other"),
    ],
)
def test_bad_options_stop_before_compiling_with_one_line(argv, message, capsys):
    with pytest.raises(SystemExit) as exit_info:
        sweep.main(argv)
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err


def test_small_sweep_writes_every_file_and_a_rerun_trains_nothing(small_sweep, capsys):
    # tests/conftest.py's SMALL_SWEEP (one program, also tested on held-out mazes), run once for this file and test_ray_sweep
    args, folder, first, _ = small_sweep
    ids = SMALL_SWEEP_CELLS
    assert (first["trained"], first["skipped"], first["left"]) == (ids, [], [])
    for name in FILES:
        assert (folder / name).stat().st_size > 0, name

    summary = json.loads((folder / "summary.json").read_text())
    assert summary["smoke_run"] and "SMOKE RUN" in summary["note"] and len(summary["table"]) == 2
    row = summary["table"][0]
    assert (row["method"], row["seeds"], row["episodes_per_seed"], row["values"]) == ("td3", 2, 12, {"agent.actor_lr": "0.001"})
    assert set(row["success_rate"]) == {"mean", "ci", "iqm", "iqm_ci", "seeds_defined"}
    assert all(summary["wall_s"][stage] > 0 for stage in ("compile", "train", "eval", "report"))
    markdown = (folder / "table1.md").read_text()
    assert "SMOKE RUN" in markdown and "| td3 (agent.actor_lr=0.001) |" in markdown and "| SR (%) procedural_maze:test | CR (%) procedural_maze:test |" in markdown
    assert "| detour SR (%) | detour timeouts | updates (k) | actor updates (k) |" in markdown and "first 100 goals" in markdown
    assert summary["trained_on"] == [records.device()] and f"trained on {records.device()}." in (folder / "table1.md").read_text()
    with open(folder / "table1.csv") as f:
        table = list(csv.DictReader(f))
    assert [r["run"] for r in table] == ["smoke", "smoke"] and float(table[0]["success_rate_mean"]) >= 0
    assert 0 <= float(table[0]["procedural_maze:test/collision_rate_mean"]) <= 1
    other = summary["table"][0]["other_scenes"]["procedural_maze:test"]
    assert other["success_rate"]["seeds_defined"] == 2 and set(other) == set(row) & set(other)

    cell = json.loads((folder / "cells" / f"{ids[0]}.json").read_text())
    assert cell["seeds"] == [0, 1] and len(cell["per_seed"]) == 2 and cell["env_steps_per_seed"] == 800
    assert len(cell["episodes"]["outcome"]) == 2 and len(cell["episodes"]["outcome"][0]) == 12
    assert len(cell["curves"]["success_rate"]) == 2 and len(cell["curves"]["env_steps"]) == 1  # seeds x calls
    assert len(cell["traces"]) == 2 and len(cell["traces"][0]["position"]) == cell["traces"][0]["steps"] + 1
    assert cell["updates_per_seed"][0] > 0 and len(cell["curves"]["goals"]) == 2 and len(cell["episodes"]["detour"]) == 12
    assert cell["config"]["agent"]["actor_lr"] == 0.001 and cell["program"]["cells"] == ids
    (maze_test,) = cell["other_scenes"]["procedural_maze:test"][:1]
    assert maze_test["episodes"] == 12 == maze_test["successes"] + maze_test["collisions"] + maze_test["timeouts"]
    assert maze_test["spl_episodes"] >= 10  # shortest paths in each episode's held-out maze

    saved = {path: path.stat().st_mtime_ns for path in (folder / "cells").iterdir()}
    capsys.readouterr()
    second = sweep.main(args)
    assert (second["trained"], second["skipped"]) == ([], ids)
    assert "done before, skipped" in capsys.readouterr().out
    assert {path: path.stat().st_mtime_ns for path in (folder / "cells").iterdir()} == saved  # not written again

    # a cell saved before a field existed (the field at its default) is still done; one saved with another value is not
    path = folder / "cells" / f"{ids[0]}.json"
    original = path.read_text()
    older = json.loads(original)
    del older["config"]["agent"]["history"], older["config"]["env"]["robot"]
    path.write_text(json.dumps(older))
    assert sweep.main(args)["skipped"] == ids
    older["config"]["agent"]["actor_lr"] = 0.5
    path.write_text(json.dumps(older))
    with pytest.raises(SystemExit):
        sweep.main(args)
    assert "was trained with other settings (agent.actor_lr)" in capsys.readouterr().err
    path.write_text(original)
    os.utime(path, ns=(saved[path], saved[path]))  # as saved, for the mtime checks below

    (folder / "table1.md").unlink()
    with pytest.raises(SystemExit) as exit_info:  # --report: the outputs again from the saved cells, the missing ones named
        sweep.main([a.replace("METHODS=td3", "METHODS=td3,ddpg") for a in args] + ["--report"])
    assert exit_info.value.code == store.INCOMPLETE and "| td3 (agent.actor_lr=0.003) |" in (folder / "table1.md").read_text()
    assert ("--report: 2 cells not trained yet: empty-dense-ddpg-agent.actor_lr=0.001, empty-dense-ddpg-agent.actor_lr=0.003"
            in capsys.readouterr().out)
    assert {path: path.stat().st_mtime_ns for path in (folder / "cells").iterdir()} == saved

    with pytest.raises(SystemExit) as exit_info:  # the same NAME with other settings: an error, nothing trained
        sweep.main([*args, "STEPS=1600"])
    assert exit_info.value.code == 2 and "was trained with other settings (total_env_steps)" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_info:
        sweep.main([a for a in args if not a.startswith("EVAL_SCENES=")] + ["EVAL_SCENES=dynamic_obstacles"])
    assert exit_info.value.code == 2 and "was trained with other settings (EVAL_SCENES)" in capsys.readouterr().err


def test_a_spent_budget_stops_with_exit_code_3(tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        sweep.main(["--quick", f"OUT={tmp_path}", "METHODS=td3,ddpg", "BUDGET_S=1e-9"])
    assert exit_info.value.code == store.INCOMPLETE
    assert "2 cells left; rerun the same command to continue" in capsys.readouterr().out


def test_without_rliable_the_sweep_stops_before_training_and_says_why(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "rliable", None)  # as on an image without it
    with pytest.raises(SystemExit) as exit_info:
        sweep.main(["--quick", f"OUT={tmp_path}", "METHODS=td3"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip()
    assert "the sweep's IQM intervals need rliable, which did not import (ModuleNotFoundError" in err and "pip install rliable==1.2.0" in err
    assert "\n" not in err and not (tmp_path / "quick").exists()


def test_cells_only_trains_without_rliable_and_writes_no_outputs(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "rliable", None)  # as on the GPU image
    monkeypatch.setattr(local, "compile_program", lambda config, cells, test_sets: "program")
    monkeypatch.setattr(local, "run_program", lambda config, cells, compiled, label, progress=True: [])
    result = local.run(sweep.parse_args(["--quick", "--cells-only", f"OUT={tmp_path}", "METHODS=td3"])[0], progress=False)
    assert result["trained"] == ["static_maze-dense-td3"]
    assert not list(tmp_path.rglob("table1.md")) and not list(tmp_path.rglob("summary.json"))


@pytest.mark.slow
def test_the_next_program_compiles_while_one_trains(tmp_path, monkeypatch):
    compiled_once = {}  # method -> set once its program has compiled

    def fake_compile(config, cells, test_sets):
        compiled_once.setdefault(cells[0].method, threading.Event()).set()
        return f"program of {cells[0].method}"

    def fake_run(config, cells, compiled, label, progress=True):
        assert compiled == f"program of {cells[0].method}"
        following = {"ddpg": "td3", "td3": "a3c"}.get(cells[0].method)
        if following:  # returns only once the following program has compiled meanwhile
            assert compiled_once.setdefault(following, threading.Event()).wait(timeout=30), f"{following} did not compile during {cells[0].method}"
        return []

    monkeypatch.setattr(local, "compile_program", fake_compile)
    monkeypatch.setattr(local, "run_program", fake_run)
    result = local.run(sweep.parse_args(["--quick", f"OUT={tmp_path}", "METHODS=ddpg,td3,a3c"])[0], progress=False)
    assert result["trained"] == ["static_maze-dense-ddpg", "static_maze-dense-td3", "static_maze-dense-a3c"]


def reported_cell(method, values, seeds, success, detour_timeouts, goals_per_call=((0, 0),)):
    per_seed = [{"episodes": 40, "success_rate": sr, "collision_rate": 0.0, "ass": 10.0, "cs": None, "timeouts": 5, "spl": 0.5,
                 "detour": {"episodes": 20, "success_rate": 0.5, "timeouts": t}} for sr, t in zip(success, detour_timeouts)]
    return {"method": method, "values": values, "seeds": seeds, "per_seed": per_seed,
            "curves": {"env_steps": [1000 * (i + 1) for i in range(len(goals_per_call[0]))], "goals": [list(g) for g in goals_per_call]}}


def test_paired_differences_and_exploration_against_a_hand_computation():
    sweep_report = report
    reference = reported_cell("td3", {}, [0, 1, 2], [0.5, 0.6, 0.7], [10, 8, 6])
    other = reported_cell("irm_td3", {}, [0, 1, 2], [0.6, 0.6, 0.9], [7, 8, 3], goals_per_call=((60, 30, 20), (0, 50, 50), (0, 0, 10)))
    weighted = reported_cell("irm_td3", {"intrinsic_weight": "0"}, [0, 1, 2], [0.5, 0.6, 0.7], [10, 8, 6])
    assert sweep_report.reference_cell([other, reference], "td3") is reference
    assert sweep_report.reference_cell([other, weighted], "irm_td3:intrinsic_weight=0.0") is weighted  # values compare as numbers
    assert sweep_report.reference_cell([other], "ddpg") is None
    d = sweep_report.paired_differences(other, reference)
    # differences 0.1, 0, 0.2: mean 0.1, sample sd 0.1, t(0.975, 2) = 4.302653
    half = 4.302653 * 0.1 / 3**0.5
    assert d["success_rate"]["mean"] == pytest.approx(0.1) and d["success_rate"]["ci"] == pytest.approx((0.1 - half, 0.1 + half), abs=1e-6)
    assert d["detour_timeouts"]["mean"] == pytest.approx(-2.0) and d["success_rate"]["seeds"] == 3
    assert (d["success_rate"]["cell_mean"], d["success_rate"]["reference_mean"]) == pytest.approx((0.7, 0.6))
    # cumulative goals per call: seed 0 60, 90, 110; seed 1 0, 50, 100; seed 2 0, 0, 10 (never 100)
    assert sweep_report.first_goals(other) == [3000.0, 3000.0, pytest.approx(float("nan"), nan_ok=True)]
    e = sweep_report.exploration(other)
    assert (e["seeds_with_goals"], e["seeds_reached"], e["first_goals_median"]) == (2, 3, 3000.0)


def test_method_arms_and_reference_rows_are_cells_of_their_own():
    config, _ = sweep.parse_args(["--quick", "METHODS=td3,td3:agent.policy_delay=1,ddpg:agent.policy_delay=2;agent.tau=0.01,planner",
                                  "REWARDS=dense"])
    cells = [program[0] for program in plan.plan(config)]
    assert [c.id for c in cells] == ["static_maze-dense-td3", "static_maze-dense-td3-agent.policy_delay=1",
                                     "static_maze-dense-ddpg-agent.policy_delay=2-agent.tau=0.01", "static_maze-dense-planner"]
    assert [c.config.agent.policy_delay for c in cells[:3]] == [2, 1, 2] and cells[2].config.agent.tau == 0.01
    assert cells[1].values == (("agent.policy_delay", "1"),) and cells[3].values == ()
    assert plan.seeds_of(config, cells[3].config, "planner") == [0]  # deterministic: one run
    for argv, message in [(["METHODS=td3:agent.policy_delay"], "must be name or name:field=value;field=value"),
                          (["METHODS=dwa:tau=1"], "the reference policies take no fields")]:
        with pytest.raises(Exception, match=message):
            sweep.parse_args(argv)


def test_bonus_share_columns_pool_the_first_and_last_quarter_of_calls_after_learning_starts():
    from irm_nav.sweep.report import _bonus_share

    # ten calls of 100 env steps; learning starts at 200: the first two calls (bonus masked) do not count
    shares = [[0.0, 0.0, 0.4, 0.2, 0.1, 0.1, 0.0, 0.0, 0.3, 0.1], [0.0, 0.0, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5]]
    magnitude = [[1.0, 1.0, 1.0, 3.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0], [1.0] * 10]
    curves = {"env_steps": list(range(100, 1001, 100)), "intrinsic_share": shares, "reward_magnitude": magnitude}
    cell = {"config": {"agent": {"learning_starts": 200}}, "curves": curves}
    # sum |w b| / sum (|r_ext| + |w b|): (0.4 * 1 + 0.2 * 3) / (1 + 3) over the quarter's two calls
    assert _bonus_share(cell, 0, first=True) == pytest.approx(0.25) and _bonus_share(cell, 0, first=False) == pytest.approx(0.2)
    assert _bonus_share(cell, 1, first=True) == pytest.approx(0.5)  # a quarter of 8 calls: 2
    # without the magnitude curve, an uncentred bonus gives it: the call's mean bonus over its share
    older = {"env_steps": curves["env_steps"], "intrinsic_share": [[0.0, 0.0, 0.5, 0.25] + [0.5] * 6],
             "intrinsic_reward": [[0.0, 0.0, 1.0, 3.0] + [1.0] * 6]}  # magnitudes 2 and 12
    assert _bonus_share({"config": {"agent": {"learning_starts": 200}}, "curves": older}, 0, first=True) == pytest.approx(4.0 / 14.0)
    assert _bonus_share({"config": {"agent": {"learning_starts": 200}, "intrinsic": {"centred": True}}, "curves": older}, 0, first=True) is None
    assert _bonus_share({"curves": {}}, 0, first=True) is None
