"""The pre-registered analysis of the study (docs/RESULTS.md, "Pre-registered analysis"): its
family of primary comparisons, Holm-corrected as one family, with an equivalence test (TOST)
where the text would say "ties", and an exact test for the trap probe's all-or-nothing seeds.

`PRIMARY` names the family before any of its runs: 3 comparisons (IRM+TD3 vs TD3, ICM+TD3
vs TD3, IRM+TD3 vs ICM+TD3) x 5 outcomes (success rate and detour-pair timeouts on
static_maze with the dense and the sparse reward; the share of seeds that learn the trap
probe) = 15 tests. `LEVERS` names the detour levers' confirmatory family the same way
(docs/results/levers.md): the screen's candidate, TD3 with the planner as a teacher,
against TD3 and against IRM+TD3 x 3 outcomes (dense SR and detour timeouts, the trap
probe's seeds that learn) = 6 tests. `analyse(cells)` reads the cells' test pairs (`per_seed`) only and returns
every test with its raw and Holm-adjusted p, its interval, the TOST verdict and the words
the text may use: "differs" (Holm-rejected), "equivalent within +-margin" (TOST rejected,
Holm-corrected over the same family) or "not resolved".
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from irm_nav.evaluation import stats

ALPHA = 0.05
LEARNED = 0.05  # a trap-probe seed has learned when its test success rate reaches this (50 of 1,000 episodes)


class CellError(ValueError):
    """A cell the analysis cannot read (validation figures only) or a family's cell missing:
    bad input, which the command line reports in one line."""


class Outcome(NamedTuple):
    name: str
    scene: str
    reward_mode: str
    figure: str  # per_seed key: success_rate, detour_timeouts, or learned (success_rate >= LEARNED)
    margin: float | None  # the TOST margin, in the figure's units; None: no equivalence test (binary)
    test: str  # paired_t or mcnemar


OUTCOMES = (
    Outcome("dense SR", "static_maze", "dense", "success_rate", 0.05, "paired_t"),
    Outcome("dense detour timeouts", "static_maze", "dense", "detour_timeouts", 16.0, "paired_t"),
    Outcome("sparse SR", "static_maze", "sparse", "success_rate", 0.05, "paired_t"),
    Outcome("sparse detour timeouts", "static_maze", "sparse", "detour_timeouts", 16.0, "paired_t"),
    Outcome("trap seeds that learn", "trap_probe", "sparse", "learned", None, "mcnemar"),
)
COMPARISONS = (("irm_td3", "td3"), ("icm_td3", "td3"), ("irm_td3", "icm_td3"))
PRIMARY = tuple((a, b, outcome) for outcome in OUTCOMES for a, b in COMPARISONS)


class Arm(NamedTuple):
    """A cell of a family: its method and the names of the config fields its arm sets
    (empty: the method's own cell, whatever bonus share it runs at)."""
    method: str
    fields: frozenset = frozenset()
    label: str = ""


TEACHER = Arm("td3", frozenset({"privileged.teacher", "privileged.teacher_steps"}), "td3+teacher")
LEVER_OUTCOMES = ("dense SR", "dense detour timeouts", "trap seeds that learn")
LEVERS = tuple((TEACHER, b, outcome) for outcome in OUTCOMES if outcome.name in LEVER_OUTCOMES for b in ("td3", "irm_td3"))


def seed_values(cell: dict, figure: str, pairs: str = "test", on: str | None = None) -> dict[int, float]:
    """seed -> the figure on the cell's test pairs (or, for a screen that makes a choice, its
    validation pairs); `on`: an EVAL_SCENES spec the sweep also tested the cell's policies on
    (for example procedural_maze:test, the held-out mazes), whose figures are of the same set."""
    if pairs == "validation":
        per_seed = cell["validation"]["per_seed"] if "validation" in cell else cell["per_seed"] if cell.get("pair_set") == "validation" else None
        if per_seed is None:
            raise CellError(f"cell {cell['id']} has no validation figures")
    elif cell.get("pair_set", "test") != "test":
        raise CellError(f"cell {cell['id']} holds {cell['pair_set']} figures; the analysis reads the test pairs")
    else:
        per_seed = cell["per_seed"]
    if on is not None:
        if pairs == "validation":
            raise CellError("ON= is for reread (the test pairs); a screen reads the validation pairs of the sweep's own scene")
        scenes = cell.get("other_scenes") or {}
        if on not in scenes:
            raise CellError(f"cell {cell['id']} was not tested on {on!r}; it was on: {', '.join(scenes) or 'no other scene'}")
        per_seed = scenes[on]
    out = {}
    for seed, summary in zip(cell["seeds"], per_seed):
        if figure == "learned":
            out[seed] = float(summary["success_rate"] >= LEARNED)
        elif figure == "detour_timeouts":
            out[seed] = float(summary["detour"]["timeouts"])
        else:
            out[seed] = float(summary[figure])
    return out


def find(cells: list[dict], arm: str | Arm, scene: str, reward_mode: str) -> dict:
    """The one cell of `arm` in the setting. A method's name: its only arm, or, among several
    (Table 1's `td3:agent.policy_delay=1` beside `td3`), the arm without fields of its own;
    an `Arm` with fields: the cell whose arm sets exactly those fields."""
    arm = Arm(arm) if isinstance(arm, str) else arm
    matches = [c for c in cells if c["method"] == arm.method and c["scene"] == scene and c["reward_mode"] == reward_mode and not c.get("reference_policy")]
    if arm.fields:
        matches = [c for c in matches if set(c["values"]) == arm.fields]
    elif len(matches) > 1:
        matches = [c for c in matches if not c["values"]]
    if len(matches) != 1:
        raise CellError(f"{len(matches)} cells of {arm.label or arm.method} on {scene} ({reward_mode}); the family needs one (its sweep: experiments/study.sh)")
    return matches[0]


def analyse(cells: list[dict], alpha: float = ALPHA, tests=PRIMARY, title: str = "Pre-registered family") -> dict:
    """Every test of the family `tests` (PRIMARY, or LEVERS): per test its comparison, n,
    estimate, interval, raw p, the TOST p where it has a margin; then Holm over the family
    for the differences and for the equivalences, and the verdict."""
    name = lambda arm: arm if isinstance(arm, str) else arm.label
    rows = [_test(find(cells, a, o.scene, o.reward_mode), find(cells, b, o.scene, o.reward_mode), o, f"{name(a)} - {name(b)}", alpha)
            for a, b, o in tests]
    return {"alpha": alpha, "family_size": len(rows), "learned_threshold": LEARNED, "tests": _correct(rows, alpha), "title": title}


def reread(cells: list[dict], reference: dict, alpha: float = ALPHA, pairs: str = "test", on: str | None = None) -> dict:
    """An exploratory reading of one setting's cells (a finished sweep): every other learner
    of the reference's scene and reward against `reference` on SR and on detour timeouts (the
    trap probe: its seeds that learn), one Holm family over all of them, TOST with the
    pre-registered margins. pairs="validation": the same tests on the validation pairs, a
    screen that makes a choice (it never reads the test pairs). `on`: the same tests on an
    EVAL_SCENES spec the cells were also tested on (`seed_values`)."""
    reward_mode = reference["reward_mode"]
    scene = reference["scene"] if on is None else on.split(":")[0]
    sr = Outcome("SR", scene, reward_mode, "success_rate", 0.05, "paired_t")
    second = (Outcome("trap seeds that learn", scene, reward_mode, "learned", None, "mcnemar") if scene == "trap_probe"
              else Outcome("detour timeouts", scene, reward_mode, "detour_timeouts", 16.0, "paired_t"))
    outcomes = (sr, second)
    others = [c for c in cells if c is not reference and not c.get("reference_policy")
              and (c["scene"], c["reward_mode"]) == (reference["scene"], reference["reward_mode"])]
    rows = [_test(c, reference, o, f"{c['id']} - {reference['id']}", alpha, pairs, on) for o in outcomes for c in others]
    title = "Exploratory reading" if pairs == "test" else "Screen on the validation pairs (a choice; exploratory)"
    if on is not None:
        title += f", the policies tested on {on}"
    return {"alpha": alpha, "family_size": len(rows), "learned_threshold": LEARNED, "tests": _correct(rows, alpha), "title": title, "pairs": pairs,
            "on": on}


def _test(cell_a: dict, cell_b: dict, outcome: Outcome, comparison: str, alpha: float, pairs: str = "test", on: str | None = None) -> dict:
    x, y = seed_values(cell_a, outcome.figure, pairs, on), seed_values(cell_b, outcome.figure, pairs, on)
    seeds = sorted(set(x) & set(y))
    xa, ya = np.array([x[s] for s in seeds]), np.array([y[s] for s in seeds])
    row = {"comparison": comparison, "outcome": outcome.name, "seeds": len(seeds), "mean_a": float(np.mean(xa)), "mean_b": float(np.mean(ya))}
    if outcome.test == "mcnemar":
        row.update(estimate=float(np.mean(xa) - np.mean(ya)), ci=None, p=stats.mcnemar_exact(xa, ya),
                   learned=(int(xa.sum()), int(ya.sum())), fisher_p=stats.fisher_exact(int(xa.sum()), len(xa), int(ya.sum()), len(ya)))
    else:
        c = stats.paired_t(xa, ya)
        row.update(estimate=c.mean, ci=list(c.ci), p=c.p, sd=c.sd, correlation=c.correlation)
    if outcome.margin is not None:
        e = stats.tost(xa, ya, outcome.margin, alpha)
        row.update(margin=outcome.margin, tost_p=e.p, tost_ci=list(e.ci))
    return row


def _correct(rows: list[dict], alpha: float) -> list[dict]:
    """Holm over the rows' differences and, separately, over their equivalence tests."""
    key = lambda r: f"{r['comparison']} | {r['outcome']}"
    differences = stats.holm({key(r): r["p"] for r in rows}, alpha)
    equivalences = stats.holm({key(r): r["tost_p"] for r in rows if "tost_p" in r}, alpha)
    for r in rows:
        r["p_holm"], r["differs"] = differences[key(r)]["p_holm"], differences[key(r)]["rejected"]
        if "tost_p" in r:
            r["tost_p_holm"], r["equivalent"] = equivalences[key(r)]["p_holm"], equivalences[key(r)]["rejected"]
        r["verdict"] = ("differs" if r["differs"] else f"equivalent within +-{_margin_text(r)}" if r.get("equivalent") else "not resolved")
    return rows


def _margin_text(row: dict) -> str:
    return f"{100 * row['margin']:.0f} points" if row["outcome"].endswith("SR") else f"{row['margin']:.0f} pairs"


def markdown(result: dict) -> str:
    """The family as a table: estimate [95 % interval], raw and Holm p, TOST, verdict."""
    lines = [f"{result.get('title', 'Pre-registered family')}: {result['family_size']} tests, Holm-corrected at alpha {result['alpha']} (differences) and, "
             f"separately, for the equivalence tests (TOST); {result.get('pairs', 'test')} pairs; a trap-probe seed has learned at test SR >= {100 * result['learned_threshold']:.0f} %.", "",
             "| comparison | outcome | seeds | A | B | A - B [95 % CI] | p | p (Holm) | TOST p (Holm) | verdict |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in result["tests"]:
        scale = 100.0 if r["outcome"].endswith("SR") or r["outcome"].startswith("trap") else 1.0
        fmt = lambda v: f"{scale * v:+.1f}"
        ci = f" [{fmt(r['ci'][0])}, {fmt(r['ci'][1])}]" if r.get("ci") else f" ({r['learned'][0]} vs {r['learned'][1]} seeds, McNemar exact)"
        tost = f"{r['tost_p_holm']:.3g}" if "tost_p_holm" in r else "-"
        lines.append(f"| {r['comparison']} | {r['outcome']} | {r['seeds']} | {scale * r['mean_a']:.1f} | {scale * r['mean_b']:.1f} | {fmt(r['estimate'])}{ci} | "
                     f"{r['p']:.3g} | {r['p_holm']:.3g} | {tost} | {r['verdict']} |")
    return "\n".join(lines) + "\n"
