"""The protocol of a study that decides: three disjoint pair sets (training draws,
validation, test), every choice read from validation, the test read once per figure; and the
statistics of its comparisons against closed forms and scipy/statsmodels."""

from __future__ import annotations

import json

import jax
import numpy as np
import pytest
from jax import numpy as jp
from scipy import stats as scipy_stats

from experiments import tune_dwa
from irm_nav.agents import collectives
from irm_nav.envs.wrappers import PAIRS_STREAM, AutoReset
from irm_nav.evaluation import stats
from irm_nav.training import loop
from irm_nav.training.config import EvalConfig, make_config
from irm_nav.typed_config import ConfigError
from tests.conftest import tiny_run_config


def keys_of(seed: int, n: int) -> set[bytes]:
    return {k.tobytes() for k in np.asarray(jax.random.split(jax.random.PRNGKey(seed), n))}


def training_reset_keys(seed: int, num_envs: int, episodes: int) -> set[bytes]:
    """Every key a run of `seed` resets an environment from, in its first `episodes`
    episodes per environment (the agents' key flow: PRNGKey(seed) -> k_env -> one key per
    environment; then the pair draws' fold_in(pairs key, k))."""
    k_env = jax.random.split(jax.random.PRNGKey(seed), 4)[0]
    first = jax.random.split(collectives.own_key(k_env, None), num_envs)
    pairs = jax.vmap(jax.random.fold_in, in_axes=(0, None))(first, PAIRS_STREAM)
    later = jax.vmap(jax.vmap(jax.random.fold_in, in_axes=(None, 0)), in_axes=(0, None))(pairs, np.arange(1, episodes))
    return {k.tobytes() for k in np.asarray(first)} | {k.tobytes() for k in np.asarray(later).reshape(-1, 2)}


def test_the_three_pair_sets_are_disjoint(get_env):
    e = EvalConfig()
    test, validation = keys_of(e.seed, e.episodes), keys_of(e.validation_seed, e.validation_episodes)
    assert len(test) == e.episodes and len(validation) == e.validation_episodes and not test & validation
    for seed in range(8):  # the seeds a study trains
        training = training_reset_keys(seed, 16, 200)
        assert not training & test and not training & validation
    # and the pairs themselves: no start/goal pair of one set is in another
    compiled = get_env("static_maze")

    def pairs(keys):
        data = compiled.reset_batch(keys).pipeline_state
        start, goal = np.asarray(data.qpos[:, :2]), np.asarray(data.mocap_pos[:, compiled.env._goal_mocap, :2])
        return {tuple(row) for row in np.round(np.concatenate([start, goal], axis=1), 5)}

    test_pairs = pairs(jax.random.split(jax.random.PRNGKey(e.seed), 64))
    validation_pairs = pairs(jax.random.split(jax.random.PRNGKey(e.validation_seed), 64))
    assert len(test_pairs) == len(validation_pairs) == 64 and not test_pairs & validation_pairs


def test_training_cannot_draw_from_the_held_out_seeds():
    for seed, which in ((EvalConfig().seed, "test"), (EvalConfig().validation_seed, "validation")):
        with pytest.raises(ConfigError, match=f"is the seed of the {which} pairs"):
            make_config("test", seed=seed)
    with pytest.raises(ConfigError, match="seed and validation_seed must differ"):
        make_config("test", **{"eval.validation_seed": EvalConfig().seed})


def test_episode_draws_give_every_arm_the_same_pairs_per_environment(get_env):
    # two "arms" whose episodes end at different times (one stands still and times out at
    # 25 steps, one drives straight at the wall and often crashes first): by episode, the
    # k-th episode of the environment starts from the same pair in both; by time, not
    env = get_env("static_maze", max_steps=25).env
    starts = {}
    for draws in ("episode", "time"):
        wrapped = AutoReset(env, draws)
        reset, step = jax.jit(wrapped.reset), jax.jit(wrapped.step)
        for arm, action in {"still": jp.array([-1.0, 0.0]), "straight": jp.array([1.0, 0.0])}.items():
            state = reset(jax.random.PRNGKey(3))
            seen, ends = [], []
            for t in range(300):
                state = step(state, action)
                if float(state.done) > 0:
                    seen.append(tuple(np.round(np.asarray(state.pipeline_state.qpos[:2]), 5)))
                    ends.append(t)
            starts[draws, arm] = seen
            starts[draws, arm, "ends"] = ends
    assert starts["episode", "still", "ends"] != starts["episode", "straight", "ends"]  # the arms do end at other times
    common = min(len(starts["episode", "still"]), len(starts["episode", "straight"]))
    assert common >= 10 and starts["episode", "still"][:common] == starts["episode", "straight"][:common]
    assert starts["time", "still"][:common] != starts["time", "straight"][:common]


@pytest.mark.slow
def test_the_stop_reads_validation_and_the_test_is_read_once(tmp_path, monkeypatch):
    # a validation reading of 100 % success at the first evaluation must stop training there;
    # the test pairs are played once, after it
    config = tiny_run_config(**{"eval.every_calls": 1, "eval.target_success": 0.5, "eval.validation_seed": 17})
    read = []
    original = loop.summarize_test

    def summarize(episodes, test_set):
        which = "validation" if np.array_equal(np.asarray(test_set.keys[:1]), np.asarray(jax.random.split(jax.random.PRNGKey(17), 1))) else "test"
        read.append(which)
        summary = original(episodes, test_set)
        return {**summary, "success_rate": 1.0} if which == "validation" else summary

    monkeypatch.setattr(loop, "summarize_test", summarize)
    summary = loop.run(config, out=tmp_path, progress=False).summary
    assert read == ["validation", "test"]
    assert summary["env_steps"] == 800 and summary["time_to_target_s"] is not None  # stopped after the first call
    assert summary["validation"]["success_rate"] == 1.0 and summary["test"]["episodes"] == config.eval.episodes
    header = (tmp_path / "empty-irm_td3-s0" / "metrics.csv").read_text().splitlines()[0]
    assert "val/success_rate" in header and "test/" not in header and "eval/" not in header
    saved = json.loads((tmp_path / "empty-irm_td3-s0" / "summary.json").read_text())
    assert set(saved) >= {"validation", "test"}


@pytest.mark.slow
def test_a_run_for_a_choice_never_plays_the_test_pairs(tmp_path, monkeypatch):
    read = []
    original = loop.summarize_test
    monkeypatch.setattr(loop, "summarize_test", lambda episodes, test_set: read.append(len(test_set.keys)) or original(episodes, test_set))
    summary = loop.run(tiny_run_config(**{"eval.test": False, "eval.validation_episodes": 16}), out=tmp_path, progress=False).summary
    assert summary["test"] is None and read == [16]


def test_tune_dwa_reads_the_validation_pairs(monkeypatch, capsys):
    seen = {}
    monkeypatch.setattr(tune_dwa.dwa, "tune", lambda env, seed, episodes: seen.update(seed=seed, episodes=episodes) or [])
    tune_dwa.main(["EPISODES=8"])
    assert seen == {"seed": EvalConfig().validation_seed, "episodes": 8}
    with pytest.raises(SystemExit):
        tune_dwa.main([f"SEED={EvalConfig().seed}"])
    assert "draws the test pairs" in capsys.readouterr().err


# -- the statistics of a comparison ------------------------------------------------------------


def test_paired_t_matches_scipy():
    rng = np.random.default_rng(0)
    a, b = rng.normal(0.7, 0.1, 12), rng.normal(0.65, 0.1, 12)
    got = stats.paired_t(a, b)
    want = scipy_stats.ttest_rel(a, b)
    assert got.p == pytest.approx(want.pvalue, rel=1e-9) and got.mean == pytest.approx(np.mean(a - b))
    lo, hi = scipy_stats.t.interval(0.95, 11, loc=np.mean(a - b), scale=scipy_stats.sem(a - b))
    assert got.ci == pytest.approx((lo, hi)) and got.correlation == pytest.approx(np.corrcoef(a, b)[0, 1])
    # not clipped: a rate's difference interval may reach past +-1
    wide = stats.paired_t([1.0, 0.0, 1.0], [0.0, 1.0, 0.0])
    assert wide.ci[0] < -1 and wide.ci[1] > 1


def test_holm_matches_statsmodels():
    from statsmodels.stats.multitest import multipletests

    p = {"a": 0.001, "b": 0.02, "c": 0.03, "d": 0.2, "e": 0.011}
    got = stats.holm(p)
    rejected, adjusted, *_ = multipletests(list(p.values()), alpha=0.05, method="holm")
    for name, r, adj in zip(p, rejected, adjusted):
        assert got[name]["rejected"] == bool(r) and got[name]["p_holm"] == pytest.approx(adj)


def test_tost_is_two_one_sided_t_tests():
    d = np.array([0.01, -0.02, 0.03, 0.0, 0.015, -0.01, 0.02, 0.005])
    result = stats.tost(d, np.zeros_like(d), margin=0.05)
    se = np.std(d, ddof=1) / np.sqrt(len(d))
    lower = scipy_stats.t.sf((d.mean() + 0.05) / se, len(d) - 1)
    upper = scipy_stats.t.cdf((d.mean() - 0.05) / se, len(d) - 1)
    assert result.p == pytest.approx(max(lower, upper)) and result.p < 0.05
    assert -0.05 < result.ci[0] < result.ci[1] < 0.05  # the 90 % interval inside the margins
    assert stats.tost(d + 0.04, np.zeros_like(d), margin=0.05).p > 0.05  # a difference near the margin is not a tie


def test_exact_tests_of_all_or_nothing_seeds():
    assert stats.fisher_exact(3, 10, 1, 10) == pytest.approx(0.5820, abs=1e-4)  # the E2 pair
    assert stats.fisher_exact(8, 10, 1, 10) == pytest.approx(scipy_stats.fisher_exact([[8, 2], [1, 9]])[1])
    a, b = [1, 1, 1, 1, 1, 0, 1, 0], [0, 0, 0, 0, 0, 0, 1, 0]
    assert stats.mcnemar_exact(a, b) == pytest.approx(2 * 0.5**5)  # 5 discordant, all one way
    assert stats.mcnemar_exact([1, 0], [1, 0]) == 1.0


def test_power_of_a_paired_t_test():
    # the study-design figures: an SD of 9 points needs 28 seeds for 5 points; 5 seeds resolve about 15
    assert stats.seeds_for_power(9.0, 5.0) == 28
    assert stats.detectable_difference(9.0, 5) == pytest.approx(15.1, abs=0.2)
    # against a simulation of the t test
    rng = np.random.default_rng(1)
    n, sd, delta = 10, 1.0, 0.8
    draws = rng.normal(delta, sd, (20000, n))
    p = scipy_stats.ttest_1samp(draws, 0.0, axis=1).pvalue
    assert stats.power_of(sd, delta, n) == pytest.approx(np.mean(p < 0.05), abs=0.01)
