"""Per-call metrics: the reduction over a call's iterations (in the program), the host-side
summary of one call, and the divergence check."""

from __future__ import annotations

import math

import jax
from jax import numpy as jp


def reduce_metrics(stacked: dict) -> dict:
    """Per-iteration metrics -> one value per call: counts and sums added, update metrics
    averaged over the iterations that updated, the rest averaged."""
    updated = jp.maximum(jp.sum(stacked["count/update_iterations"]), 1.0)
    out = {}
    for key, value in stacked.items():
        if key.startswith(("count/", "sum/")):
            out[key] = jp.sum(value)
        elif key.startswith("update/"):
            out[key] = jp.sum(value) / updated
        else:
            out[key] = jp.mean(value)
    return out


def summarize_call(metrics: dict) -> dict:
    """Host-side scalars of one call: rates and means from the counts."""
    m = {k: float(v) for k, v in metrics.items()}
    episodes = max(m["count/episodes"], 1.0)
    steps = max(m["count/env_steps"], 1.0)
    bonus_abs = m.get("sum/reward_intrinsic_abs", m["sum/reward_intrinsic"])
    magnitude = m["sum/reward_external_abs"] + bonus_abs
    out = {
        "episodes": m["count/episodes"],
        "train/goals": m["count/goals"],
        "train/success_rate": m["count/goals"] / episodes,
        "train/collision_rate": m["count/collisions"] / episodes,
        "train/timeout_rate": m["count/timeouts"] / episodes,
        "train/episode_return": m["sum/episode_return"] / episodes,
        "train/episode_intrinsic": m["sum/episode_intrinsic"] / episodes,
        "train/episode_length": m["sum/episode_length"] / episodes,
        "reward/external": m["sum/reward_external"] / steps,
        "reward/intrinsic": m["sum/reward_intrinsic"] / steps,
        # the weighted bonus's share of all the reward the critic learns from, by magnitude
        "train/intrinsic_share": bonus_abs / max(magnitude, 1e-12),
        "reward/magnitude": magnitude / steps,  # |r_ext| + |w b| per env step: the share's denominator
        "updates": m["count/updates"],
        # each term of the task's reward per env step (irm_nav/envs/reward.py)
        **{f"reward/{k.removeprefix('sum/reward_')}": v / steps for k, v in m.items()
           if k.startswith("sum/reward_") and k not in ("sum/reward_external", "sum/reward_external_abs", "sum/reward_intrinsic", "sum/reward_intrinsic_abs")},
    }
    if "count/curriculum_episodes" in m:  # the curriculum's replayed pairs (irm_nav/agents/curriculum.py)
        out["curriculum/episodes"] = m["count/curriculum_episodes"]
        out["curriculum/episode_success_rate"] = m["count/curriculum_goals"] / max(m["count/curriculum_episodes"], 1.0)
    out.update({k.removeprefix("update/"): v for k, v in m.items() if k.startswith("update/")})
    out.update({k: v for k, v in m.items() if not k.startswith(("count/", "sum/", "update/"))})
    return out


# Which module a non-finite loss or parameter belongs to, for the divergence message.
_LOSS_MODULES = {"loss/critic": "critic", "loss/actor": "actor", "loss/icm": "ICM", "loss/rem": "REM", "loss/a3c": "A3C"}


class TrainingDiverged(RuntimeError):
    pass


def find_nan(summary: dict, params: dict) -> str | None:
    """Names the module whose loss or parameters (`agent.params(state)`) went NaN/inf, or
    None if all is finite."""
    for key, module in _LOSS_MODULES.items():
        if key in summary and not math.isfinite(summary[key]):
            return f"{module} loss is {summary[key]}"
    for path, leaf in jax.tree_util.tree_leaves_with_path(params):
        if not bool(jp.all(jp.isfinite(leaf))):
            return f"non-finite parameters in {jax.tree_util.keystr(path[:2])}"
    return None
