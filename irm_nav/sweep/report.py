"""The tables and figures of a sweep, from its saved cells (irm_nav.sweep.store writes them).

A setting is a scene x reward mode; its rows are its cells (a method, with the list values
it was trained with). Over the seeds of a cell each figure gets its mean with a 95 %
Student t interval and the interquartile mean (IQM, rliable's `aggregate_iqm`) with a 95 %
stratified bootstrap interval (rliable's `get_interval_estimates`, percentile method). A
seed where a figure is undefined (ASS of a seed without successes) is left out of that
figure's statistics; `seeds_defined` counts the rest.

Paired comparisons. Every cell is compared with its setting's reference cell (PAIR_WITH:
a method, optionally with list values, `td3` by default): all cells share seeds and test
pairs, so the difference of a figure is taken seed by seed, d_s = x_s - x_s(reference),
and reported as the mean of d with its 95 % paired t interval over the seeds both have.

Exploration. From the training curves: the env steps (per seed) at which its training
episodes had reached 100 goals in all, and the share of seeds whose held-out success
reached 50 %.

Files (in results/<NAME>/):

  table1.md / table1.csv  the paper's Table 1: SR, CR, ASS, CS, timeouts (of each seed's
                          test episodes), SPL, SR and timeouts on the detour pairs, gradient
                          and actor updates, per cell; the paired differences and the
                          exploration figures; per EVAL_SCENES scene, SR and CR there (the
                          csv: every figure)
  fig5_steps_hist.png     steps of successful test episodes per method (per test of
                          eval_episodes, averaged over seeds), with the count within 0-80 steps
  fig6_timeouts.png       timeout episodes per method (mean over seeds, t interval)
  learning_curves.png     training success rate and the weighted bonus's share of the reward vs env steps
                          per seed: mean over seeds, shaded from the lowest to the highest seed
  trajectories.png        the first test episodes of each method's first seed, top down
  summary.json            every number above, per-seed figures, and the wall-clock of each stage
                          (compile, train, test: summed over programs, whichever run did them)
"""

from __future__ import annotations

import csv
import json
import dataclasses
import io
import textwrap
import time
import warnings
from functools import partial
from operator import itemgetter
from pathlib import Path

import jax
import matplotlib
from jax import numpy as jp

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from irm_nav import envs, records  # noqa: E402
from irm_nav.envs.drawing import draw_scene  # noqa: E402
from irm_nav.envs import COLLISION, GOAL  # noqa: E402
from irm_nav.evaluation.protocol import episode_starts  # noqa: E402
from irm_nav.evaluation.stats import mean_or_nan, paired_t, t_interval, wilson_interval  # noqa: E402
from irm_nav.sweep import store  # noqa: E402
from irm_nav.sweep.plan import Cell, SweepConfig  # noqa: E402
from irm_nav.sweep.store import other_scenes  # noqa: E402
from irm_nav.training.config import config_from_json  # noqa: E402
from irm_nav.training.trainer import make_env  # noqa: E402

# (key in `seed_figures`, column, scale and format in the markdown table)
TABLE = (
    ("success_rate", "SR (%)", 100.0, ".1f"),
    ("collision_rate", "CR (%)", 100.0, ".1f"),
    ("ass", "ASS (steps)", 1.0, ".1f"),
    ("cs", "CS (steps)", 1.0, ".1f"),
    ("timeouts", "timeouts", 1.0, ".1f"),
    ("spl", "SPL", 1.0, ".3f"),
    ("detour_success_rate", "detour SR (%)", 100.0, ".1f"),
    ("detour_timeouts", "detour timeouts", 1.0, ".1f"),
    ("updates", "updates (k)", 1e-3, ".1f"),
    ("actor_updates", "actor updates (k)", 1e-3, ".1f"),
    ("bonus_share_early", "bonus share, 1st quarter (%)", 100.0, ".1f"),
    ("bonus_share_late", "bonus share, last quarter (%)", 100.0, ".1f"),
)
PAIRED = ("success_rate", "detour_timeouts", "timeouts")
# what the reference rows are (irm_nav.evaluation.baselines), in their labels
REFERENCE_ROWS = {"planner": "sees the map: upper reference, 1 run", "dwa": "lidar only, 1 run", "random": "uniform actions"}  # the figures compared seed by seed with the reference
GOALS_FOR_FIRST = 100  # exploration: env steps until the training episodes reached this many goals
REACHED = 0.5  # exploration: the held-out success a seed must reach
ELSEWHERE = ("success_rate", "collision_rate")  # the TABLE figures table1.md shows per eval scene
SMOKE = "SMOKE RUN (--quick): tiny networks and budgets; these numbers test the pipeline, not the methods"
FAST_STEPS = 80  # fig5 counts successes within 0-80 steps, as the paper does
OUTCOME_COLOURS = {GOAL: "tab:green", COLLISION: "tab:red"}  # anything else: a timeout


def load_rliable():
    """rliable's library and metrics modules, or a one-line ImportError saying what is missing."""
    try:
        from rliable import library, metrics
    except Exception as error:  # ImportError when missing; arch 7, which it uses, raises TypeError under pandas 3
        reason = (str(error).splitlines() or [""])[0]
        raise ImportError(
            f"the sweep's IQM intervals need rliable, which did not import ({type(error).__name__}: {reason}); "
            "install it with: pip install rliable==1.2.0 'pandas<3'"
        ) from None
    return library, metrics


def validation_view(cell: dict) -> dict:
    """A cell played on both pair sets as if it had been played on the validation pairs alone."""
    if "validation" not in cell:
        return cell
    return {**cell, **cell["validation"], "pair_set": "validation", "traces": [], "other_scenes": {}}


def pair_set(cells: list[dict]) -> str:
    """The pair set the cells' figures come from: test, or validation for a sweep that
    played only the validation pairs (a sweep that makes a choice)."""
    return "validation" if any(cell.get("pair_set") == "validation" for cell in cells) else "test"


def write(out_dir: Path, sweep, cells: list[dict], wall_s: float) -> list[Path]:
    """Writes every output file from `cells`; returns their paths. The figures are the test
    pairs' (once per cell) where played; with both sets, table1_validation.md/.csv hold the
    validation pairs' figures of the same cells."""
    t0 = time.perf_counter()
    groups = settings(cells)
    smoke = any(cell["smoke_run"] for cell in cells)
    reference = getattr(sweep, "pair_with", "td3")
    rows = aggregate(groups, sweep.bootstrap_reps, reference)
    paths = [
        records.write_text(out_dir / "table1.md", table_markdown(rows, groups, sweep.bootstrap_reps, smoke)),
        records.write_text(out_dir / "table1.csv", table_csv(rows, smoke)),
    ]
    if any("validation" in cell for cell in cells):
        views = settings([validation_view(cell) for cell in cells])
        validation_rows = aggregate(views, sweep.bootstrap_reps, reference)
        paths += [records.write_text(out_dir / "table1_validation.md", table_markdown(validation_rows, views, sweep.bootstrap_reps, smoke)),
                  records.write_text(out_dir / "table1_validation.csv", table_csv(validation_rows, smoke))]
    title = f"sweep {sweep.name}" + (f": {SMOKE}" if smoke else "")
    for name, draw in (("fig5_steps_hist.png", fig5_steps_hist), ("fig6_timeouts.png", fig6_timeouts),
                       ("learning_curves.png", learning_curves), ("trajectories.png", trajectories)):
        fig = draw(groups, rows)
        fig.suptitle(textwrap.fill(title, int(11 * fig.get_figwidth())), fontsize=10, color="tab:red" if smoke else "black")
        paths.append(_save(fig, out_dir / name))
    programs = {tuple(cell["program"]["cells"]): cell["program"] for cell in cells}.values()
    stages = {stage: sum(p[f"{stage}_s"] for p in programs) for stage in ("compile", "train", "eval")}
    summary = {
        "name": sweep.name,
        "smoke_run": smoke,
        **({"note": SMOKE} if smoke else {}),
        "sweep": dataclasses.asdict(sweep),
        "table": rows,
        "cells": [{k: v for k, v in cell.items() if k not in ("curves", "episodes", "traces")} for cell in cells],
        "wall_s": {**stages, "report": time.perf_counter() - t0, "this_invocation": wall_s + time.perf_counter() - t0},
        "trained_on": _trained_on(cells),  # the cells' devices; "device" is the report's
        "device": records.device(),
        "versions": records.versions(),
        "files": [p.name for p in paths],
    }
    paths.append(records.write_json(out_dir / "summary.json", summary))
    return paths


def settings(cells: list[dict]) -> dict[str, list[dict]]:
    """The cells grouped by setting (scene, reward mode), in sweep order."""
    groups = {}
    for cell in cells:
        groups.setdefault(f"{cell['scene']}, {cell['reward_mode']} reward", []).append(cell)
    return groups


def cell_label(cell: dict) -> str:
    """The method, with the list values the cell was trained with; a reference policy's
    row says what it is."""
    values = ", ".join(f"{k}={v}" for k, v in cell["values"].items())
    if cell.get("reference_policy"):
        return f"{cell['method']} ({REFERENCE_ROWS.get(cell['method'], 'reference')})"
    return f"{cell['method']} ({values})" if values else cell["method"]


def seed_figures(cell: dict) -> list[dict]:
    """Per seed, every TABLE figure (None where undefined), and under <figure>_ci its 95 %
    interval over that seed's test episodes where the summary has one."""
    out = []
    for i, summary in enumerate(cell["per_seed"]):
        detour = summary.get("detour") or {}
        episodes = summary["episodes"]
        figures = {key: summary.get(key) for key in ("success_rate", "collision_rate", "ass", "cs", "timeouts", "spl")}
        figures.update({
            "detour_success_rate": detour.get("success_rate"),
            "detour_timeouts": detour.get("timeouts"),
            "updates": _at(cell.get("updates_per_seed"), i),
            "actor_updates": _at(cell.get("actor_updates_per_seed"), i),
            "bonus_share_early": _bonus_share(cell, i, first=True),
            "bonus_share_late": _bonus_share(cell, i, first=False),
        })
        intervals = {key: summary.get(f"{key}_ci") for key in ("success_rate", "collision_rate", "ass", "cs", "spl")}
        intervals["timeouts"] = _scaled(summary.get("timeout_rate_ci"), episodes)
        intervals["detour_success_rate"] = detour.get("success_rate_ci")
        intervals["detour_timeouts"] = _scaled(detour.get("timeout_rate_ci"), detour.get("episodes"))
        figures.update({f"{key}_ci": value for key, value in intervals.items() if value is not None})
        out.append(figures)
    return out


def _scaled(interval, n):
    return None if interval is None or n is None else [n * x if x is not None else None for x in interval]


def _at(values, i):
    return None if values is None else values[i]


def _bonus_share(cell: dict, i: int, first: bool):
    """Seed i's bonus share over the first (or last) quarter of its logging calls after
    learning starts (before it the bonus is masked): sum |w b| / sum (|r_ext| + |w b|) over
    the quarter's env steps, the quantity `intrinsic.share` holds over its statistics'
    window; what part of the reward the critic learned from was the bonus. Each call's share
    is weighted by its reward magnitude (a call without external reward and with a small
    bonus counts for little); a cell without the magnitude curve gives it, for an uncentred
    (non-negative) bonus, as the call's mean bonus over its share."""
    curves = cell.get("curves") or {}
    shares = curves.get("intrinsic_share")
    if not shares:
        return None
    config = cell.get("config", {})
    agent = config.get("agent", config.get("learner", {}))
    starts = agent.get("learning_starts", 0)
    after = np.asarray(curves["env_steps"]) > starts
    share = np.asarray(shares[i], float)[after]
    if "reward_magnitude" in curves:
        magnitude = np.asarray(curves["reward_magnitude"][i], float)[after]
    elif not (config.get("intrinsic") or {}).get("centred", False) and "intrinsic_reward" in curves:
        bonus = np.asarray(curves["intrinsic_reward"][i], float)[after]
        magnitude = np.divide(bonus, share, out=np.zeros_like(bonus), where=share > 0)
    else:
        return None
    if not len(share):
        return None
    quarter = max(1, -(-len(share) // 4))
    part = slice(None, quarter) if first else slice(-quarter, None)
    total = np.nansum(magnitude[part])
    if total > 0:
        return float(np.nansum(share[part] * magnitude[part]) / total)
    return 0.0 if np.all(share[part] == 0) else None  # no bonus at all: share 0


def aggregate(groups: dict[str, list[dict]], reps: int, reference: str = "td3") -> list[dict]:
    """One row per cell: each TABLE figure over the seeds, its paired differences with the
    setting's reference cell, and its exploration figures."""
    rows = []
    for label, cells in groups.items():
        ref = reference_cell(cells, reference)
        for cell in cells:
            row = {"setting": label, "scene": cell["scene"], "reward_mode": cell["reward_mode"], "values": cell["values"],
                   "method": cell["method"], "label": cell_label(cell), "seeds": len(cell["seeds"]),
                   "episodes_per_seed": cell["per_seed"][0]["episodes"], "detour_pairs": _detour_pairs(cell),
                   "reference_policy": bool(cell.get("reference_policy"))}
            row.update(_figures(seed_figures(cell), reps))
            # the eval scenes keep the training env's max_steps and the cell's eval_episodes
            row["other_scenes"] = {spec: _figures(seed_figures({**cell, "per_seed": per_seed}), reps)
                                   for spec, per_seed in other_scenes(cell).items()}
            row["paired"] = paired_differences(cell, ref) if ref is not None and ref is not cell else None
            row["reference"] = None if ref is None else cell_label(ref)
            row["exploration"] = exploration(cell)
            rows.append(row)
    return rows


def _detour_pairs(cell: dict) -> int | None:
    detour = cell["per_seed"][0].get("detour")
    return None if detour is None else detour["episodes"]


def reference_cell(cells: list[dict], reference: str) -> dict | None:
    """The cell of `reference` ("method" or "method:field=value,..."): of that method, with
    those values; None if the setting has none (or several match)."""
    method, _, values = reference.partition(":")
    wanted = dict(item.split("=", 1) for item in values.split(",")) if values else {}
    matches = [c for c in cells if c["method"] == method and all(_same(c["values"].get(k), v) for k, v in wanted.items())]
    if not wanted and len(matches) > 1:  # a method trained with several values: the one without any
        matches = [c for c in matches if not c["values"]]
    return matches[0] if len(matches) == 1 else None


def _same(a, b) -> bool:
    if a is None:
        return False
    try:
        return float(a) == float(b)
    except ValueError:
        return str(a) == str(b)


def paired_differences(cell: dict, ref: dict) -> dict:
    """Per PAIRED figure: the mean over shared seeds of (cell - reference), its 95 % paired t
    interval, the number of seeds, and both means. A cell with one run (a deterministic
    reference policy) is paired with every seed of the other."""
    mine, theirs = seed_figures(cell), seed_figures(ref)
    if len(mine) == 1 or len(theirs) == 1:
        pairs = [(m, t) for m in mine for t in theirs]
    else:
        at = dict(zip(ref["seeds"], theirs))
        pairs = [(m, at[s]) for s, m in zip(cell["seeds"], mine) if s in at]
    out = {}
    for key in PAIRED:
        value = lambda figures: np.nan if figures[key] is None else figures[key]
        a = np.array([value(m) for m, _ in pairs], float)
        b = np.array([value(t) for _, t in pairs], float)
        c = paired_t(a, b)
        out[key] = {"mean": c.mean, "ci": c.ci, "seeds": c.n, "p": c.p, "sd": c.sd, "correlation": c.correlation,
                    "cell_mean": mean_or_nan(a[np.isfinite(a - b)]), "reference_mean": mean_or_nan(b[np.isfinite(a - b)])}
    return out


def first_goals(cell: dict, goals: int = GOALS_FOR_FIRST) -> list[float]:
    """Per seed, the env steps of the logging call by which its training episodes had
    reached `goals` goals (NaN if they never did)."""
    steps = np.asarray(cell["curves"]["env_steps"], float)
    if not len(steps):  # nothing trained (a reference policy)
        return [float("nan")] * len(cell["seeds"])
    per_call = np.asarray(cell["curves"].get("goals", np.zeros((len(cell["seeds"]), len(steps)))), float)
    out = []
    for row in np.atleast_2d(per_call):
        reached = np.flatnonzero(np.cumsum(row) >= goals)
        out.append(float(steps[reached[0]]) if len(reached) else float("nan"))
    return out


def exploration(cell: dict) -> dict:
    first = np.array(first_goals(cell))
    success = np.array([s["success_rate"] for s in cell["per_seed"]], float)
    reached = int(np.sum(success >= REACHED))
    return {
        "first_goals": first.tolist(),
        "first_goals_median": float(np.median(first[np.isfinite(first)])) if np.isfinite(first).any() else float("nan"),
        "seeds_with_goals": int(np.sum(np.isfinite(first))),
        "seeds_reached": reached,
        "seeds_reached_ci": wilson_interval(reached, len(success)),
    }


def _figures(per_seed: list[dict], reps: int) -> dict:
    """Each TABLE figure over the seeds' figures: mean, t interval, IQM, bootstrap interval."""
    library, metrics = load_rliable()
    values = np.array([[np.nan if s[key] is None else s[key] for key, *_ in TABLE] for s in per_seed], float)
    columns = [col[np.isfinite(col)] for col in values.T]
    iqm, iqm_ci = _iqm_intervals(library, metrics, columns, reps)
    out = {}
    for (key, *_), column, point, interval in zip(TABLE, columns, iqm, iqm_ci):
        ci = t_interval(column)  # not clipped: an interval reaching past a rate's bounds says how little a few seeds resolve
        if len(per_seed) == 1 and per_seed[0].get(f"{key}_ci") is not None:  # one run: the interval over its episodes
            ci = tuple(np.nan if x is None else float(x) for x in per_seed[0][f"{key}_ci"])
        out[key] = {"mean": mean_or_nan(column), "ci": ci, "iqm": point, "iqm_ci": interval, "seeds_defined": len(column)}
    return out


def _iqms(metrics, *columns) -> np.ndarray:
    return np.array([metrics.aggregate_iqm(c) for c in columns])


def _iqm_intervals(library, metrics, columns: list[np.ndarray], reps: int):
    """IQM of each column and its stratified bootstrap interval (NaN with fewer than 2 values)."""
    point = [float(metrics.aggregate_iqm(c)) if len(c) else np.nan for c in columns]
    interval = [(np.nan, np.nan)] * len(columns)
    usable = [i for i, c in enumerate(columns) if len(c) >= 2]
    if usable:
        scores = [columns[i][:, None] for i in usable]  # (runs, tasks = 1) each
        with warnings.catch_warnings():  # arch deprecates the RandomState rliable passes it
            warnings.simplefilter("ignore", FutureWarning)
            _, ci = library.get_interval_estimates({"m": scores}, partial(_iqms, metrics), reps=reps, random_state=np.random.RandomState(0))
        for j, i in enumerate(usable):
            interval[i] = (float(ci["m"][0, j]), float(ci["m"][1, j]))
    return point, interval


# -- tables -----------------------------------------------------------------------------------


def table_markdown(rows: list[dict], groups: dict, reps: int, smoke: bool) -> str:
    which = pair_set([cell for cells in groups.values() for cell in cells])
    lines = [f"# Table 1: {which} figures per method", ""]
    if which == "validation":
        lines += ["**Validation pairs**: the data of a choice, not a reported figure (the test pairs were not played).", ""]
    if smoke:
        lines += [f"**{SMOKE}**", ""]
    for label, cells in groups.items():
        config = cells[0]["config"]
        setting = [r for r in rows if r["setting"] == label]
        detour = setting[0]["detour_pairs"]
        e = config["eval"]
        episodes, seed = (e.get("validation_episodes", e["episodes"]), e.get("validation_seed")) if which == "validation" else (e["episodes"], e["seed"])
        lines += [
            f"## {label}", "",
            f"{episodes} {which} episodes per seed (start/goal pairs from seed {seed}"
            f"{', detour pairs only' if config['eval'].get('pairs') == 'detour' else ''}, "
            f"at most {_env_config(config).max_steps} steps, deterministic policy), {setting[0]['seeds']} seeds per cell, "
            f"{config['total_env_steps']:,} training env steps per seed, trained on {', '.join(_trained_on(cells))}. "
            "timeouts: episodes of a test that hit the step limit; a row of 1 run (a deterministic reference policy) "
            "gives the 95 % interval over its test episodes (Wilson for rates) instead"
            + (f"; detour: the {detour} pairs whose shortest path is >= {config['eval'].get('detour_ratio', 1.3)}x the straight line."
               if detour is not None else "."), "",
        ]
        specs = _specs(setting)
        if specs:
            lines += [f"Columns ending in a scene ({', '.join(specs)}): the same policies and test protocol played in that scene; "
                      "name:test is a scene's held-out layouts, plain name its training layouts.", ""]
        extra = [(spec, entry) for spec in specs for entry in TABLE if entry[0] in ELSEWHERE]
        header = [column for _, column, *_ in TABLE] + [f"{column} {spec}" for spec, (_, column, *_) in extra]
        for statistic, caption in (("mean", "Mean over seeds [95 % t interval]"),
                                   ("iqm", f"IQM over seeds [95 % stratified bootstrap interval, rliable, {reps:,} resamples]")):
            lines += [f"{caption}:", "", "| cell | " + " | ".join(header) + " |", "|---" * (len(header) + 1) + "|"]
            for row in setting:
                cells_text = [_estimate(row[key], statistic, scale, fmt, row["seeds"]) for key, _, scale, fmt in TABLE]
                cells_text += [_estimate(row["other_scenes"][spec][key], statistic, scale, fmt, row["seeds"]) for spec, (key, _, scale, fmt) in extra]
                lines.append(f"| {row['label']} | " + " | ".join(cells_text) + " |")
            lines.append("")
        lines += _paired_markdown(setting) + _exploration_markdown(setting)
    return "\n".join(lines)


def _paired_markdown(setting: list[dict]) -> list[str]:
    compared = [row for row in setting if row["paired"]]
    if not compared:
        return []
    columns = {key: column for key, column, *_ in TABLE}
    scales = {key: (scale, fmt) for key, _, scale, fmt in TABLE}
    lines = [f"Paired with {compared[0]['reference']} (the same seeds and pairs): mean difference over seeds, cell minus reference "
             "[95 % paired t interval], two-sided paired t p (uncorrected: exploratory unless a pre-registered family corrects it), "
             "and r, the per-seed correlation of the two arms (what pairing buys):", "",
             "| cell | " + " | ".join(f"diff. {columns[key]}" for key in PAIRED) + " | seeds |", "|---" * (len(PAIRED) + 2) + "|"]
    for row in compared:
        texts = []
        for key in PAIRED:
            d = row["paired"][key]
            scale, fmt = scales[key]
            extra = f"; p {d['p']:.3g}, r {d['correlation']:+.2f}" if "p" in d and np.isfinite(d.get("p", np.nan)) else ""
            texts.append(f"{_signed(d['mean'], scale, fmt)} [{_signed(d['ci'][0], scale, fmt)}, {_signed(d['ci'][1], scale, fmt)}]{extra}")
        lines.append(f"| {row['label']} | " + " | ".join(texts) + f" | {row['paired'][PAIRED[0]]['seeds']} |")
    return lines + [""]


def _signed(x: float, scale: float, fmt: str) -> str:
    return format(scale * x, "+" + fmt) if np.isfinite(x) else "n/a"


def _exploration_markdown(setting: list[dict]) -> list[str]:
    lines = [f"Exploration: env steps per seed until its training episodes reached {GOALS_FOR_FIRST} goals (median over the seeds "
             f"that did), and the seeds whose held-out SR reached {100 * REACHED:.0f} % [95 % Wilson interval of the share]:", "",
             f"| cell | first {GOALS_FOR_FIRST} goals (M env steps) | seeds that got there | seeds with SR >= {100 * REACHED:.0f} % |",
             "|---|---|---|---|"]
    for row in (r for r in setting if not r["reference_policy"]):
        e = row["exploration"]
        lo, hi = e["seeds_reached_ci"]
        median = f"{e['first_goals_median'] / 1e6:.3f}" if np.isfinite(e["first_goals_median"]) else "never"
        lines.append(f"| {row['label']} | {median} | {e['seeds_with_goals']} of {row['seeds']} | "
                     f"{e['seeds_reached']} of {row['seeds']} [{100 * lo:.0f}, {100 * hi:.0f}] % |")
    return lines + [""]


def _trained_on(cells: list[dict]) -> list[str]:
    return sorted({cell["device"] for cell in cells})


def _specs(rows: list[dict]) -> list[str]:
    """The eval scenes (every cell of a sweep was tested on the same: `sweep.is_done`)."""
    return list(rows[0]["other_scenes"]) if rows else []


def _estimate(figure: dict, statistic: str, scale: float, fmt: str, seeds: int) -> str:
    """"value [lo, hi]", n/a where undefined, and how many seeds define it if not all."""
    value, (lo, hi) = figure[statistic], figure["ci" if statistic == "mean" else "iqm_ci"]
    text = f"{_number(value, scale, fmt)} [{_number(lo, scale, fmt)}, {_number(hi, scale, fmt)}]"
    return text if figure["seeds_defined"] == seeds else f"{text} ({figure['seeds_defined']}/{seeds} seeds)"


def _number(x: float, scale: float, fmt: str) -> str:
    return format(scale * x, fmt) if np.isfinite(x) else "n/a"


def table_csv(rows: list[dict], smoke: bool) -> str:
    """Cell rows; rates as fractions; per figure: mean, t interval, IQM, bootstrap interval;
    then the same for every eval scene, as <scene>/<figure>_...; the paired differences
    with the reference (paired/<figure>_...), and the exploration figures."""
    specs = _specs(rows)
    header = ["run", "scene", "reward_mode", "values", "method", "seeds", "episodes_per_seed", "detour_pairs"]
    for prefix in ["", *(f"{spec}/" for spec in specs)]:
        for key, *_ in TABLE:
            header += [f"{prefix}{key}_{s}" for s in ("mean", "ci_lo", "ci_hi", "iqm", "iqm_lo", "iqm_hi", "seeds_defined")]
    header += ["reference"] + [f"paired/{key}_{s}" for key in PAIRED for s in ("mean", "ci_lo", "ci_hi", "seeds", "p", "correlation")]
    header += ["first_goals_median", "seeds_with_goals", "seeds_reached"]
    buffer = io.StringIO()
    writer = csv.writer(buffer)
    writer.writerow(header)
    for row in rows:
        line = ["smoke" if smoke else "sweep", row["scene"], row["reward_mode"], ";".join(f"{k}={v}" for k, v in row["values"].items()),
                row["method"], row["seeds"], row["episodes_per_seed"], row["detour_pairs"]]
        for figures in [row, *(row["other_scenes"][spec] for spec in specs)]:
            for key, *_ in TABLE:
                f = figures[key]
                line += [f["mean"], *f["ci"], f["iqm"], *f["iqm_ci"], f["seeds_defined"]]
        line.append(row["reference"] if row["paired"] else "")
        for key in PAIRED:
            d = row["paired"][key] if row["paired"] else {"mean": np.nan, "ci": (np.nan, np.nan), "seeds": ""}
            line += [d["mean"], *d["ci"], d["seeds"], d.get("p", np.nan), d.get("correlation", np.nan)]
        e = row["exploration"]
        line += [e["first_goals_median"], e["seeds_with_goals"], e["seeds_reached"]]
        writer.writerow(["" if (isinstance(x, float) and not np.isfinite(x)) or x is None else x for x in line])
    return buffer.getvalue()


# -- figures ----------------------------------------------------------------------------------


def fig5_steps_hist(groups: dict, rows: list[dict]):
    fig, axes = _grid(len(groups), max(map(len, groups.values())), 3.2, 2.6)
    for r, (label, cells) in enumerate(groups.items()):
        for c, cell in enumerate(cells):
            ax = axes[r, c]
            outcome, steps = (np.asarray(cell["episodes"][k]) for k in ("outcome", "steps"))
            max_steps = _env_config(cell["config"]).max_steps
            success = outcome == GOAL
            seeds, episodes = outcome.shape
            ax.hist(steps[success], bins=np.arange(0, max_steps + 10, 10), weights=np.full(success.sum(), 1.0 / seeds), color="tab:blue")
            fast = np.mean(np.sum(success & (steps <= FAST_STEPS), axis=1))
            ax.text(0.97, 0.95, f"{fast:.1f} of {episodes} in 0-{FAST_STEPS} steps", transform=ax.transAxes, ha="right", va="top",
                    fontsize=8, bbox={"facecolor": "white", "alpha": 0.8, "edgecolor": "none"})
            ax.set_title(f"{cell_label(cell)}\n{label}", fontsize=8)
            ax.set_ylim(bottom=0)
            ax.set_xlabel("steps to the goal")
            ax.set_ylabel(f"episodes per test (mean of {seeds} seeds)", fontsize=7)
    return fig


def fig6_timeouts(groups: dict, rows: list[dict]):
    fig, axes = _grid(1, len(groups), 1.1 * max(map(len, groups.values())) + 1.5, 3.2)
    for c, label in enumerate(groups):
        ax = axes[0, c]
        setting = [r for r in rows if r["setting"] == label]
        mean = np.array([r["timeouts"]["mean"] for r in setting])
        lo, hi = (np.array([r["timeouts"]["ci"][i] for r in setting]) for i in (0, 1))
        error = np.nan_to_num(np.stack([mean - lo, hi - mean]))
        x = np.arange(len(setting))
        ax.bar(x, mean, yerr=error, capsize=3, color="tab:orange")
        for xi, m in zip(x, mean):
            ax.text(xi, m, f"{m:.1f}", ha="center", va="bottom", fontsize=8)
        ax.set_xticks(x, [r["label"] for r in setting], rotation=30, fontsize=8, ha="right")
        ax.set_ylabel(f"timeouts per test of {setting[0]['episodes_per_seed']} episodes")
        ax.set_title(f"{label}\n(mean over {setting[0]['seeds']} seeds, 95 % t interval)", fontsize=8)
    return fig


def learning_curves(groups: dict, rows: list[dict]):
    fig, axes = _grid(len(groups), 2, 5.0, 3.2)
    for r, (label, cells) in enumerate(groups.items()):
        panels = (("success_rate", "training success rate"), ("intrinsic_share", "weighted bonus's share of the reward"))
        for c, (key, ylabel) in enumerate(panels):
            ax = axes[r, c]
            for cell in cells:
                if key not in cell["curves"]:  # a reference row without training
                    continue
                x = np.asarray(cell["curves"]["env_steps"])
                y = np.asarray(cell["curves"][key], float)  # (seeds, calls)
                (line,) = ax.plot(x, np.mean(y, axis=0), marker=".", label=cell_label(cell))
                ax.fill_between(x, np.min(y, axis=0), np.max(y, axis=0), color=line.get_color(), alpha=0.2)
            ax.set_xlabel("env steps per seed")
            ax.set_ylabel(ylabel)
            ax.set_title(label, fontsize=8)
            ax.legend(fontsize=7)
    return fig


def trajectories(groups: dict, rows: list[dict]):
    traced = max((len(cell["traces"]) for cells in groups.values() for cell in cells), default=0)
    methods = max(map(len, groups.values()))
    fig, axes = _grid(len(groups) * max(traced, 1), methods, 3.0, 3.0)
    for g, (label, cells) in enumerate(groups.items()):
        if not traced:
            axes[g, 0].text(0.5, 0.5, "no traced episodes (TRACE=0)", ha="center", transform=axes[g, 0].transAxes)
            continue
        env, starts = _test_starts(cells[0]["config"], [trace["key"] for trace in cells[0]["traces"]])
        for j in range(traced):
            data = jax.tree.map(itemgetter(j), starts)
            for c, cell in enumerate(cells):
                ax = axes[g * traced + j, c]
                draw_scene(ax, env, data)
                trace = cell["traces"][j]
                path = np.asarray(trace["position"])
                ax.plot(path[:, 0], path[:, 1], color=OUTCOME_COLOURS.get(trace["outcome"], "tab:orange"), lw=1.5)
                outcome = {GOAL: "goal", COLLISION: "collision"}.get(trace["outcome"], "timeout")
                ax.set_title(f"{cell_label(cell)}: {outcome} at step {trace['steps']}", fontsize=8)
                ax.set_xticks([])
                ax.set_yticks([])
            axes[g * traced + j, 0].set_ylabel(f"{label}\ntest episode {j + 1}", fontsize=8)
    return fig


def _test_starts(config: dict, keys: list):
    """The env of a cell and the reset states of the test episodes of `keys`."""
    env = make_env(config_from_json(config))
    return env, episode_starts(env, jp.asarray(np.asarray(keys, np.uint32)))


def _env_config(config: dict) -> envs.NavConfig:
    return config_from_json(config).env


def _grid(rows: int, cols: int, width: float, height: float):
    return plt.subplots(rows, cols, figsize=(width * cols, height * rows + 0.8), squeeze=False)


def _save(fig, path: Path) -> Path:
    for ax in fig.axes:  # panels a setting with fewer methods left empty
        if not (ax.lines or ax.patches or ax.collections or ax.texts):
            ax.set_visible(False)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp.png")
    fig.tight_layout()
    fig.savefig(tmp, dpi=100)
    plt.close(fig)
    tmp.replace(path)
    return path


def check_outputs(sweep: SweepConfig) -> None:
    """Where the sweep writes outputs (not --cells-only), the one-line ImportError of a
    missing rliable, raised before training rather than after it."""
    if not sweep.cells_only:
        load_rliable()


def write_outputs(sweep: SweepConfig, programs: list[list[Cell]], wall_s: float) -> None:
    """The report files of all the cells saved so far; none with --cells-only."""
    if sweep.cells_only:
        return
    cells = [json.loads(store.cell_path(sweep, cell).read_text()) for program in programs for cell in program if store.cell_path(sweep, cell).is_file()]
    if cells:
        written = write(Path(sweep.out) / sweep.name, sweep, cells, wall_s=wall_s)
        print(f"wrote {', '.join(p.name for p in written)} in {Path(sweep.out) / sweep.name}")
