"""The tables and figures of a sweep, from its saved cells (`experiments.sweep` writes them).

A setting is a scene x reward mode x list values; its rows are the methods. Over the seeds
of a cell each figure gets its mean with a 95 % Student t interval and the interquartile
mean (IQM, rliable's `aggregate_iqm`) with a 95 % stratified bootstrap interval (rliable's
`get_interval_estimates`, percentile method). A seed where a figure is undefined (ASS of a
seed without successes) is left out of that figure's statistics; `seeds_defined` counts
the rest. Files (in results/<NAME>/):

  table1.md / table1.csv  the paper's Table 1: SR, CR, ASS, CS, timeouts (of each seed's
                          test episodes), and SPL, per method; per EVAL_SCENES scene, SR and
                          CR there (the csv: every figure)
  fig5_steps_hist.png     steps of successful test episodes per method (per test of
                          eval_episodes, averaged over seeds), with the count within 0-80 steps
  fig6_timeouts.png       timeout episodes per method (mean over seeds, t interval)
  learning_curves.png     training success rate and intrinsic reward per step vs env steps
                          per seed: mean over seeds, shaded from the lowest to the highest seed
  trajectories.png        the first test episodes of each method's first seed, top down
  summary.json            every number above, per-seed figures, and the wall-clock of each stage
                          (compile, train, test: summed over programs, whichever run did them)
"""

from __future__ import annotations

import csv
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

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from experiments.show_scene import draw_scene  # noqa: E402
from irm_nav import envs, records, train  # noqa: E402
from irm_nav.config import replace_checked  # noqa: E402
from irm_nav.envs import COLLISION, GOAL  # noqa: E402
from irm_nav.evaluation import episode_starts  # noqa: E402
from irm_nav.stats import mean_or_nan, t_interval  # noqa: E402

# (key in the per-seed summaries, column, scale and format in the markdown table, upper
# bound of the figure: t intervals over a few seeds are clipped to [0, bound])
TABLE = (
    ("success_rate", "SR (%)", 100.0, ".1f", 1.0),
    ("collision_rate", "CR (%)", 100.0, ".1f", 1.0),
    ("ass", "ASS (steps)", 1.0, ".1f", "max_steps"),
    ("cs", "CS (steps)", 1.0, ".1f", "max_steps"),
    ("timeouts", "timeouts", 1.0, ".1f", "episodes"),
    ("spl", "SPL", 1.0, ".3f", 1.0),
)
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


def write(out_dir: Path, sweep, cells: list[dict], wall_s: float) -> list[Path]:
    """Writes every output file from `cells`; returns their paths."""
    t0 = time.perf_counter()
    groups = settings(cells)
    smoke = any(cell["smoke_run"] for cell in cells)
    rows = aggregate(groups, sweep.bootstrap_reps)
    paths = [
        records.write_text(out_dir / "table1.md", table_markdown(rows, groups, sweep.bootstrap_reps, smoke)),
        records.write_text(out_dir / "table1.csv", table_csv(rows, smoke)),
    ]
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
    """The cells grouped by setting (scene, reward mode, list values), in sweep order."""
    groups = {}
    for cell in cells:
        label = ", ".join([cell["scene"], f"{cell['reward_mode']} reward", *(f"{k}={v}" for k, v in cell["values"].items())])
        groups.setdefault(label, []).append(cell)
    return groups


def aggregate(groups: dict[str, list[dict]], reps: int) -> list[dict]:
    """One row per setting and method: each TABLE figure over the seeds."""
    rows = []
    for label, cells in groups.items():
        for cell in cells:
            row = {"setting": label, "scene": cell["scene"], "reward_mode": cell["reward_mode"], "values": cell["values"],
                   "method": cell["method"], "seeds": len(cell["seeds"]), "episodes_per_seed": cell["per_seed"][0]["episodes"]}
            limits = {"episodes": row["episodes_per_seed"], "max_steps": _env_config(cell["config"]).max_steps}
            row.update(_figures(cell["per_seed"], limits, reps))
            # the eval scenes keep the training env's max_steps and the cell's eval_episodes
            row["elsewhere"] = {spec: _figures(per_seed, limits, reps) for spec, per_seed in cell.get("elsewhere", {}).items()}
            rows.append(row)
    return rows


def _figures(per_seed: list[dict], limits: dict, reps: int) -> dict:
    """Each TABLE figure over the seeds' summaries: mean, t interval, IQM, bootstrap interval."""
    library, metrics = load_rliable()
    values = np.array([[np.nan if s[key] is None else s[key] for key, *_ in TABLE] for s in per_seed], float)
    columns = [col[np.isfinite(col)] for col in values.T]
    iqm, iqm_ci = _iqm_intervals(library, metrics, columns, reps)
    out = {}
    for (key, *_, bound), column, point, interval in zip(TABLE, columns, iqm, iqm_ci):
        ci = t_interval(column, bounds=(0.0, limits.get(bound, bound)))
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
    lines = ["# Table 1: test figures per method", ""]
    if smoke:
        lines += [f"**{SMOKE}**", ""]
    for label, cells in groups.items():
        config = cells[0]["config"]
        setting = [r for r in rows if r["setting"] == label]
        lines += [
            f"## {label}", "",
            f"{config['eval_episodes']} test episodes per seed (start/goal pairs from eval_seed {config['eval_seed']}, "
            f"at most {_env_config(config).max_steps} steps, deterministic policy), {setting[0]['seeds']} seeds per method, "
            f"{config['total_env_steps']:,} training env steps per seed, trained on {', '.join(_trained_on(cells))}. "
            "timeouts: episodes of a test that hit the step limit.", "",
        ]
        specs = _specs(setting)
        if specs:
            lines += [f"Columns ending in a scene ({', '.join(specs)}): the same policies and test protocol played in that scene; "
                      "name:test is a scene's held-out layouts, plain name its training layouts.", ""]
        extra = [(spec, entry) for spec in specs for entry in TABLE if entry[0] in ELSEWHERE]
        header = [column for _, column, *_ in TABLE] + [f"{column} {spec}" for spec, (_, column, *_) in extra]
        for statistic, caption in (("mean", "Mean over seeds [95 % t interval]"),
                                   ("iqm", f"IQM over seeds [95 % stratified bootstrap interval, rliable, {reps:,} resamples]")):
            lines += [f"{caption}:", "", "| method | " + " | ".join(header) + " |", "|---" * (len(header) + 1) + "|"]
            for row in setting:
                cells_text = [_estimate(row[key], statistic, scale, fmt, row["seeds"]) for key, _, scale, fmt, _ in TABLE]
                cells_text += [_estimate(row["elsewhere"][spec][key], statistic, scale, fmt, row["seeds"]) for spec, (key, _, scale, fmt, _) in extra]
                lines.append(f"| {row['method']} | " + " | ".join(cells_text) + " |")
            lines.append("")
    return "\n".join(lines)


def _trained_on(cells: list[dict]) -> list[str]:
    return sorted({cell["device"] for cell in cells})


def _specs(rows: list[dict]) -> list[str]:
    """The eval scenes (every cell of a sweep was tested on the same: `sweep.is_done`)."""
    return list(rows[0]["elsewhere"]) if rows else []


def _estimate(figure: dict, statistic: str, scale: float, fmt: str, seeds: int) -> str:
    """"value [lo, hi]", n/a where undefined, and how many seeds define it if not all."""
    value, (lo, hi) = figure[statistic], figure["ci" if statistic == "mean" else "iqm_ci"]
    text = f"{_number(value, scale, fmt)} [{_number(lo, scale, fmt)}, {_number(hi, scale, fmt)}]"
    return text if figure["seeds_defined"] == seeds else f"{text} ({figure['seeds_defined']}/{seeds} seeds)"


def _number(x: float, scale: float, fmt: str) -> str:
    return format(scale * x, fmt) if np.isfinite(x) else "n/a"


def table_csv(rows: list[dict], smoke: bool) -> str:
    """Method rows; rates as fractions; per figure: mean, t interval, IQM, bootstrap interval;
    then the same for every eval scene, as <scene>/<figure>_..."""
    specs = _specs(rows)
    header = ["run", "scene", "reward_mode", "values", "method", "seeds", "episodes_per_seed"]
    for prefix in ["", *(f"{spec}/" for spec in specs)]:
        for key, *_ in TABLE:
            header += [f"{prefix}{key}_{s}" for s in ("mean", "ci_lo", "ci_hi", "iqm", "iqm_lo", "iqm_hi", "seeds_defined")]
    buffer = io.StringIO()
    writer = csv.writer(buffer)
    writer.writerow(header)
    for row in rows:
        line = ["smoke" if smoke else "sweep", row["scene"], row["reward_mode"], ";".join(f"{k}={v}" for k, v in row["values"].items()),
                row["method"], row["seeds"], row["episodes_per_seed"]]
        for figures in [row, *(row["elsewhere"][spec] for spec in specs)]:
            for key, *_ in TABLE:
                f = figures[key]
                line += [f["mean"], *f["ci"], f["iqm"], *f["iqm_ci"], f["seeds_defined"]]
        writer.writerow(["" if isinstance(x, float) and not np.isfinite(x) else x for x in line])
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
            ax.set_title(f"{cell['method']}\n{label}", fontsize=8)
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
        ax.set_xticks(x, [r["method"] for r in setting], rotation=30, fontsize=8)
        ax.set_ylabel(f"timeouts per test of {setting[0]['episodes_per_seed']} episodes")
        ax.set_title(f"{label}\n(mean over {setting[0]['seeds']} seeds, 95 % t interval)", fontsize=8)
    return fig


def learning_curves(groups: dict, rows: list[dict]):
    fig, axes = _grid(len(groups), 2, 5.0, 3.2)
    for r, (label, cells) in enumerate(groups.items()):
        for c, (key, ylabel) in enumerate((("success_rate", "training success rate"), ("intrinsic_reward", "intrinsic reward per step"))):
            ax = axes[r, c]
            for cell in cells:
                x = np.asarray(cell["curves"]["env_steps"])
                y = np.asarray(cell["curves"][key], float)  # (seeds, calls)
                (line,) = ax.plot(x, np.mean(y, axis=0), marker=".", label=cell["method"])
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
        env, starts = _test_starts(cells[0]["config"], traced)
        for j in range(traced):
            data = jax.tree.map(itemgetter(j), starts)
            for c, cell in enumerate(cells):
                ax = axes[g * traced + j, c]
                draw_scene(ax, env, data)
                trace = cell["traces"][j]
                path = np.asarray(trace["position"])
                ax.plot(path[:, 0], path[:, 1], color=OUTCOME_COLOURS.get(trace["outcome"], "tab:orange"), lw=1.5)
                outcome = {GOAL: "goal", COLLISION: "collision"}.get(trace["outcome"], "timeout")
                ax.set_title(f"{cell['method']}: {outcome} at step {trace['steps']}", fontsize=8)
                ax.set_xticks([])
                ax.set_yticks([])
            axes[g * traced + j, 0].set_ylabel(f"{label}\ntest episode {j + 1}", fontsize=8)
    return fig


def _test_starts(config: dict, count: int):
    """The env of a cell and the reset states of its first `count` test episodes."""
    config = train.config_from_json(config)
    env = train.make_env(config)
    return env, episode_starts(env, jax.random.PRNGKey(config.eval_seed), count)


def _env_config(config: dict) -> envs.NavConfig:
    config = train.config_from_json(config)
    return replace_checked(envs.default_config(config.env), **config.env_kwargs())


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
