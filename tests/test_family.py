"""The pre-registered family on hand-made cells: the right cells, the tests' figures against
the statistics' closed forms, Holm over the 15 tests, and the verdict words."""

import json

import numpy as np
import pytest

from irm_nav.evaluation import family, stats


def cell(method, scene, reward_mode, sr, detour_timeouts=None, values=None):
    seeds = list(range(len(sr)))
    per_seed = [{"success_rate": s, "detour": {"timeouts": (detour_timeouts or [0] * len(sr))[i]}} for i, s in enumerate(sr)]
    return {"id": f"{scene}-{reward_mode}-{method}", "method": method, "scene": scene, "reward_mode": reward_mode, "values": values or {},
            "seeds": seeds, "per_seed": per_seed, "pair_set": "test"}


def study(gap: float, n: int = 12, seed: int = 0):
    """Cells of the three arms in the three settings: irm_td3 `gap` above td3 in SR, icm_td3 level with td3."""
    rng = np.random.default_rng(seed)
    cells = []
    for scene, mode in (("static_maze", "dense"), ("static_maze", "sparse"), ("trap_probe", "sparse")):
        base = rng.uniform(0.5, 0.7, n) if scene == "static_maze" else rng.choice([0.0, 0.2], n)
        noise = lambda: rng.normal(0, 0.01, n)
        for method, shift in (("td3", 0.0), ("icm_td3", 0.0), ("irm_td3", gap)):
            sr = np.clip(base + shift + noise(), 0, 1) if scene == "static_maze" else (base if method != "irm_td3" else np.full(n, 0.3))
            cells.append(cell(method, scene, mode, list(sr), list(rng.integers(100, 140, n))))
    # a Table 1 arm beside td3 must not be taken for it
    cells.append(cell("td3", "static_maze", "dense", [0.0] * n, values={"agent.policy_delay": "1"}))
    return cells


def write_cells(folder, cells):
    """The cells as a sweep leaves them: one JSON per cell under folder/cells."""
    (folder / "cells").mkdir(parents=True, exist_ok=True)
    for c in cells:
        (folder / "cells" / f"{c['id']}.json").write_text(json.dumps(c, default=lambda v: v.item()))


def one_line_error(capsys, argv) -> str:
    """What `python -m experiments.analyze argv` prints when it stops on bad input: one line, no traceback."""
    from experiments import analyze

    capsys.readouterr()
    with pytest.raises(SystemExit):
        analyze.main(argv)
    err = capsys.readouterr().err.strip()
    assert "\n" not in err
    return err


def test_the_family_has_fifteen_tests_and_reads_the_primary_arms():
    result = family.analyse(study(gap=0.10))
    assert result["family_size"] == len(family.PRIMARY) == 15
    dense = [r for r in result["tests"] if r["outcome"] == "dense SR" and r["comparison"] == "irm_td3 - td3"][0]
    assert dense["mean_b"] > 0.4  # td3's primary arm, not the policy-delay arm at 0


def test_a_clear_gap_differs_a_tie_is_equivalent_and_the_rest_is_not_resolved():
    result = family.analyse(study(gap=0.10))
    by = {(r["comparison"], r["outcome"]): r for r in result["tests"]}
    assert by["irm_td3 - td3", "dense SR"]["verdict"] == "differs"
    assert by["icm_td3 - td3", "dense SR"]["verdict"] == "equivalent within +-5 points"
    # the trap: every irm seed learns (0.3 >= 5 %), td3's about half: McNemar on the discordant seeds
    trap = by["irm_td3 - td3", "trap seeds that learn"]
    a = [1.0] * 12
    b = [s["success_rate"] >= family.LEARNED for s in [c for c in study(0.10) if c["method"] == "td3" and c["scene"] == "trap_probe"][0]["per_seed"]]
    assert trap["p"] == pytest.approx(stats.mcnemar_exact(a, b))
    # Holm over the family: the adjusted p is at least the raw p, and a rejection needs p below alpha / (m - rank)
    for r in result["tests"]:
        assert r["p_holm"] >= r["p"] - 1e-12
    holm = stats.holm({f"{r['comparison']} | {r['outcome']}": r["p"] for r in result["tests"]})
    assert all(holm[f"{r['comparison']} | {r['outcome']}"]["rejected"] == r["differs"] for r in result["tests"])


def test_the_family_refuses_validation_figures():
    cells = study(gap=0.1)
    cells[0]["pair_set"] = "validation"
    with pytest.raises(ValueError, match="the analysis reads the test pairs"):
        family.analyse(cells)
    assert "| comparison | outcome |" in family.markdown(family.analyse(study(gap=0.1)))


def test_reread_holds_every_learner_of_the_setting_against_the_reference_in_one_family(tmp_path):
    from experiments import analyze

    cells = [c for c in study(gap=0.10) if (c["scene"], c["reward_mode"]) == ("static_maze", "dense")]
    cells[-1]["id"] += "-agent.policy_delay=1"
    cells.append({**cell("planner", "static_maze", "dense", [0.99]), "reference_policy": True})
    write_cells(tmp_path, cells)
    result = analyze.main(["reread", f"SWEEP={tmp_path}"])
    # three learners beside td3 (icm, irm, the policy-delay arm) x (SR, detour timeouts); the planner is no learner
    assert result["family_size"] == 6 and (tmp_path / "reread.md").is_file()
    td3 = family.seed_values(cells[0], "success_rate")
    irm = family.seed_values(cells[2], "success_rate")
    row = [r for r in result["tests"] if r["comparison"].startswith(cells[2]["id"]) and r["outcome"] == "SR"][0]
    assert row["p"] == pytest.approx(stats.paired_t(list(irm.values()), list(td3.values())).p)
    smallest = min(result["tests"], key=lambda r: r["p"])
    assert smallest["p_holm"] == pytest.approx(min(1.0, 6 * smallest["p"]))  # Holm's first step: p x m
    assert row["verdict"] == "differs"
    with pytest.raises(SystemExit):
        analyze.main(["reread", f"SWEEP={tmp_path}", "PAIR_WITH=sac"])


def test_a_screen_reads_the_validation_pairs_and_never_the_test_pairs(tmp_path, capsys):
    from experiments import analyze

    cells = [c for c in study(gap=0.10) if (c["scene"], c["reward_mode"]) == ("static_maze", "dense")][:3]
    for c in cells:  # a validation-only sweep's cells (SETS=validation) hold their validation figures as per_seed
        c["pair_set"] = "validation"
    write_cells(tmp_path, cells)
    result = analyze.main(["screen", f"SWEEP={tmp_path}"])
    assert result["pairs"] == "validation" and result["family_size"] == 4 and (tmp_path / "screen.md").is_file()
    assert "validation pairs" in (tmp_path / "screen.md").read_text()
    td3, irm = (family.seed_values(c, "success_rate", "validation") for c in (cells[0], cells[2]))
    row = [r for r in result["tests"] if r["comparison"].startswith(cells[2]["id"]) and r["outcome"] == "SR"][0]
    assert row["p"] == pytest.approx(stats.paired_t(list(irm.values()), list(td3.values())).p)
    assert "holds validation figures; the analysis reads the test pairs" in one_line_error(capsys, ["reread", f"SWEEP={tmp_path}"])


def test_the_levers_family_reads_the_teacher_arm_against_td3_and_irm_td3(tmp_path, capsys):
    from experiments import analyze

    n = 12
    cells = [c for c in study(gap=0.0, n=n) if not (c["scene"], c["reward_mode"]) == ("static_maze", "sparse")]
    td3 = {(c["scene"]): c for c in cells if c["method"] == "td3" and not c["values"]}
    teacher = {"privileged.teacher": "1", "privileged.teacher_steps": "120000"}
    for scene, c in td3.items():  # the teacher: 20 points above td3 on every seed of the maze, level on the trap
        shift = 0.2 if scene == "static_maze" else 0.0
        cells.append({**cell("td3", scene, c["reward_mode"], [s["success_rate"] + shift for s in c["per_seed"]],
                             [s["detour"]["timeouts"] for s in c["per_seed"]], values=teacher), "id": f"{c['id']}-teacher"})
    # a lever arm with other fields is not the teacher
    cells.append(cell("td3", "static_maze", "dense", [1.0] * n, values={"privileged.teacher": "1", "privileged.teacher_steps": "1", "curriculum.pool": "256"}))
    for part, scene in (("dense", "static_maze"), ("trap", "trap_probe")):
        (tmp_path / part / "cells").mkdir(parents=True)
        for c in cells:
            if c["scene"] == scene:
                (tmp_path / part / "cells" / f"{c['id']}{len(c['values'])}.json").write_text(json.dumps(c, default=lambda v: v.item()))
    result = analyze.main(["confirm", f"STUDY={tmp_path}"])
    assert result["family_size"] == len(family.LEVERS) == 6 and (tmp_path / "levers_confirm" / "confirm.md").is_file()
    by = {(r["comparison"], r["outcome"]): r for r in result["tests"]}
    assert set(by) == {(f"td3+teacher - {b}", o) for b in ("td3", "irm_td3") for o in ("dense SR", "dense detour timeouts", "trap seeds that learn")}
    assert by["td3+teacher - td3", "dense SR"]["estimate"] == pytest.approx(0.2) and by["td3+teacher - td3", "dense SR"]["verdict"] == "differs"
    assert by["td3+teacher - td3", "trap seeds that learn"]["p"] == 1.0  # the same seeds learn
    for path in (tmp_path / "dense" / "cells").glob("*irm_td3*"):  # a family's cell not run yet: one line, no traceback
        path.unlink()
    assert "0 cells of irm_td3 on static_maze (dense); the family needs one" in one_line_error(capsys, ["confirm", f"STUDY={tmp_path}"])


def test_reread_on_another_scene_reads_the_policies_tested_there(tmp_path, capsys):
    from experiments import analyze

    cells = [c for c in study(gap=0.0) if (c["scene"], c["reward_mode"]) == ("static_maze", "dense")][:3]
    rng = np.random.default_rng(3)
    held_out = {}
    for i, c in enumerate(cells):  # on the held-out mazes irm_td3 (the third) is 20 points ahead, its own scene level
        sr = np.clip(rng.uniform(0.4, 0.6, 12) + (0.2 if i == 2 else 0.0), 0, 1)
        held_out[c["method"]] = sr
        c["other_scenes"] = {"procedural_maze:test": [{"success_rate": float(s), "detour": {"timeouts": 50}} for s in sr]}
    write_cells(tmp_path, cells)
    result = analyze.main(["reread", f"SWEEP={tmp_path}", "ON=procedural_maze:test"])
    assert result["on"] == "procedural_maze:test" and (tmp_path / "reread_on_procedural_maze_test.md").is_file()
    row = [r for r in result["tests"] if r["comparison"].startswith(cells[2]["id"]) and r["outcome"] == "SR"][0]
    assert row["mean_a"] == pytest.approx(held_out["irm_td3"].mean()) and row["mean_b"] == pytest.approx(held_out["td3"].mean())
    assert row["p"] == pytest.approx(stats.paired_t(held_out["irm_td3"], held_out["td3"]).p) and row["verdict"] == "differs"
    own = analyze.main(["reread", f"SWEEP={tmp_path}"])  # the sweep's own scene: level
    assert [r for r in own["tests"] if r["comparison"].startswith(cells[2]["id"]) and r["outcome"] == "SR"][0]["verdict"] != "differs"
    err = one_line_error(capsys, ["reread", f"SWEEP={tmp_path}", "ON=random_boxes"])
    assert "was not tested on 'random_boxes'; it was on: procedural_maze:test" in err


def test_reread_of_named_arms_reads_only_them_and_names_its_files(tmp_path, capsys):
    from experiments import analyze

    cells = [c for c in study(gap=0.10) if (c["scene"], c["reward_mode"]) == ("static_maze", "dense")]
    cells[-1]["id"] += "-agent.policy_delay=1"
    write_cells(tmp_path, cells)
    delay = cells[-1]["id"]
    result = analyze.main(["reread", f"SWEEP={tmp_path}", f"ARMS=icm_td3,{delay}", "NAME=exploratory"])
    # two arms beside td3 x (SR, detour timeouts); irm_td3 is left out, and Holm's m is 4, not 6
    assert result["family_size"] == 4 and (tmp_path / "exploratory.md").is_file() and not (tmp_path / "reread.md").exists()
    assert not any(r["comparison"].startswith(cells[2]["id"]) for r in result["tests"])
    smallest = min(result["tests"], key=lambda r: r["p"])
    assert smallest["p_holm"] == pytest.approx(min(1.0, 4 * smallest["p"]))
    err = one_line_error(capsys, ["reread", f"SWEEP={tmp_path}", "ARMS=ddpg"])
    assert "ARMS: 'ddpg' names 0 cells" in err and delay in err
