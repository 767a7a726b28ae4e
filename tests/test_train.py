"""The training step and loop: vmapped seeds, learning, resume, divergence, bad config."""

import csv
import json
import os
import subprocess
import sys

import jax
import numpy as np
import pytest
from jax import numpy as jp

from irm_nav import train
from irm_nav.evaluation import baselines
from irm_nav.training.checkpoint import Checkpointer
from irm_nav.typed_config import ConfigError
from irm_nav.evaluation.protocol import run_episodes, summarize
from irm_nav.training.config import make_config, run_name
from irm_nav.training.loop import run
from irm_nav.training.make import make_train
from irm_nav.training.metrics import TrainingDiverged, find_nan, summarize_call
from irm_nav.training.trainer import env_steps_per_call, make_evaluate, make_test_set
from tests.conftest import TINY, TINY_RUN_WORDS, tiny_run_config
from tests.point_env import PointGoal


@pytest.mark.parametrize(
    "overrides, message",
    [
        ({"num_envs": 0}, "num_envs must be >= 1, got 0"),
        ({"agent.batch_size": 5000, "agent.buffer_size": 1000}, "batch_size (5000) must not exceed buffer_size (1000)"),
        ({"learning_rate": 0.1}, "unknown field 'learning_rate' for TrainConfig; valid fields: "),
        ({"agent.batch_sise": 8}, "unknown field 'agent.batch_sise' for TD3Config; valid fields: actor_lr, batch_size"),
        ({"num_envs": "many"}, "num_envs must be an integer, got 'many'"),
        ({"algo": "ppo"}, "unknown algorithm 'ppo'; choose one of: ddpg, a3c, td3, icm_td3, irm_td3"),
        ({"env_name": "moon"}, "unknown environment 'moon'; choose one of: static_maze, random_boxes, empty"),
        ({"env.max_steps": "soon"}, "max_steps must be an integer, got 'soon'"),
        ({"discount": 1.5}, "discount must be in (0, 1], got 1.5"),
        ({"environment.max_steps": 3}, "unknown field 'environment' for TrainConfig; valid fields: agent, algo"),
        ({"algo": "a3c", "intrinsic.modules": "icm"}, "a3c takes no intrinsic bonus; intrinsic.modules must be empty, got icm"),
        ({"algo": "a3c", "agent.batch_size": 8}, "unknown field 'agent.batch_size' for A3CConfig"),
    ],
)
def test_bad_config_is_one_clear_line(overrides, message):
    with pytest.raises(ConfigError) as error:
        make_config("test", **overrides)
    assert message in str(error.value) and "\n" not in str(error.value)


def test_command_line_errors_exit_before_compiling(capsys):
    for argv, message in [
        (["NUM_ENVS=0"], "num_envs must be >= 1, got 0"),
        (["PRESET=huge"], "unknown preset 'huge'; choose one of: gpu, cpu, paper, test"),
        (["--resum"], "unknown flag --resum"),
        (["env.lidar_beams=lots"], "lidar_beams must be an integer, got 'lots'"),
        (["STEP=5"], "unknown option STEP; valid options: ENV, ALGO, SEED, STEPS"),
        (["agent.batch_sise=5"], "unknown field 'agent.batch_sise' for TD3Config"),
    ]:
        with pytest.raises(SystemExit) as exit_info:
            train.main(argv)
        assert exit_info.value.code == 2
        err = capsys.readouterr().err.strip()
        assert message in err and "\n" not in err


def test_help_lists_fields_with_defaults(capsys):
    train.main(["--help"])
    out = capsys.readouterr().out
    for text in ("ENV=", "--resume", "num_envs", "4096", "intrinsic.weight", "agent.batch_size", "env.reward_mode", "tensorboard --logdir",
                 "# transitions per gradient update",  # each field's comment is its help
                 "agent.* fields of a3c (A3CConfig):", "agent.entropy_coef", "float (traced)"):  # every algorithm's own fields, from the registry
        assert text in out
    for name in ("ddpg", "a3c", "td3", "icm_td3", "irm_td3"):
        assert f"  {name} " in out
        assert text in out


def final_params(state):
    return state.learner.actor if hasattr(state, "learner") else state.params


@pytest.mark.slow
def test_vmapped_seeds_and_hyperparameters_equal_separate_runs():
    # one compiled program runs three agents: seeds 0 and 1 at the default actor_lr, and
    # seed 0 again at ten times that rate. On the point env: what vmap must preserve is the
    # learner's arithmetic; the vmapped MJX env is tested in test_api.py
    trainer = make_train(make_config("test", **TINY, iterations_per_call=10), PointGoal())
    base = trainer.config.hyper()
    hypers = jax.tree.map(lambda x: jp.stack([x, x, x]), base)
    hypers = hypers._replace(agent=hypers.agent._replace(actor_lr=jp.array([1e-3, 1e-3, 1e-2])))
    key0, key1 = jax.random.split(jax.random.PRNGKey(0))
    together, _ = jax.jit(jax.vmap(trainer.train))(jp.stack([key0, key1, key0]), hypers)
    single = jax.jit(trainer.train)
    for i, key in enumerate([key0, key1]):
        alone, _ = single(key, base)
        for a, b in zip(jax.tree.leaves(final_params(alone)), jax.tree.leaves(final_params(together))):
            np.testing.assert_allclose(np.asarray(a), np.asarray(b)[i], rtol=2e-5, atol=2e-6)
    first = lambda i: np.asarray(jax.tree.leaves(final_params(together))[0][i])
    assert not np.allclose(first(0), first(1))  # the two seeds differ
    assert not np.allclose(first(0), first(2))  # so do the two learning rates
    np.testing.assert_allclose(np.asarray(together.learner.actor_opt.hyperparams["learning_rate"]), [1e-3, 1e-3, 1e-2])


@pytest.mark.slow
@pytest.mark.parametrize(
    "algo, overrides",
    [
        ("ddpg", {}),
        ("icm_td3", {}),
        # the bonus's own value head, across episodes, recomputed at replay, its weight decaying
        ("irm_td3", {"intrinsic": dict(value="separate", episodic=False, reward="recomputed", schedule="linear", decay_steps=1000)}),
        ("a3c", {"agent.minibatches": 4}),
        ("sac", {}),
        ("sac", {"intrinsic": dict(modules=("icm", "rem"), value="separate", episodic=False)}),
    ],
)
def test_every_algorithm_trains(algo, overrides):
    # on the point env: what is tested (every agent's whole iteration, updates, counts) does
    # not depend on the physics, and it compiles in a fraction of the MJX scene's time
    trainer = make_train(make_config("test", **TINY, algo=algo, **overrides), PointGoal())
    state, metrics = jax.jit(trainer.train)(jax.random.PRNGKey(1))
    steps_per_call = trainer.config.num_envs * trainer.config.iterations_per_call * (trainer.config.agent.n_steps if algo == "a3c" else 1)
    assert int(state.env_steps) == trainer.num_calls * steps_per_call == trainer.num_calls * env_steps_per_call(trainer.config)
    assert float(jp.sum(metrics["count/updates"])) > 0 and float(jp.sum(metrics["count/episodes"])) > 0
    if algo == "a3c":  # one gradient step per slice of the rollout
        assert float(jp.sum(metrics["count/updates"])) == 4 * trainer.num_calls * trainer.config.iterations_per_call
    for key, value in metrics.items():
        assert np.isfinite(np.asarray(value)).all(), key
    assert find_nan(summarize_call(jax.tree.map(lambda x: x[-1], metrics)), trainer.agent.params(state)) is None
    assert int(trainer.agent.updates(state)) == float(jp.sum(metrics["count/updates"]))


@pytest.mark.slow
def test_updates_wait_until_the_buffer_holds_a_batch():
    # 16 envs, 3-step transitions: the buffer gets its first 16 at iteration 3 and holds the
    # 64 of a batch at iteration 6, so 50 iterations make 45 updating ones
    trainer = make_train(make_config("test", **TINY, agent=dict(learning_starts=0, batch_size=64, n_step=3)))
    _, metrics = jax.jit(trainer.interval)(jax.jit(trainer.init)(jax.random.PRNGKey(0)))
    assert float(metrics["count/update_iterations"]) == 45


# A tiny task: the empty arena with goals 1-2.5 m away and 100-step episodes.
LEARN = {
    "env_name": "empty", "env": dict(goal_dist_max=2.5, max_steps=100), "total_env_steps": 16_000, "num_envs": 8, "hidden": (128, 128),
    "agent": dict(updates_per_step=4, batch_size=128, learning_starts=1_000, expl_noise_decay_steps=8_000, n_step=3),
    "iterations_per_call": 250, "eval.episodes": 200,
}


@pytest.fixture(scope="module")
def random_policy_success():
    trainer = make_train(make_config("test", **LEARN))
    keys = jax.random.split(jax.random.PRNGKey(trainer.config.eval.seed), 200)
    policy = baselines.make("random", trainer.env, None)[0]
    episodes = jax.jit(lambda: run_episodes(trainer.env, policy, keys, policy_key=jax.random.PRNGKey(5)))()
    return summarize(jax.device_get(episodes))["success_rate"]


@pytest.mark.slow
def test_short_training_beats_a_random_policy(random_policy_success):
    # irm_td3: TD3's update with the bonus on top (the bonus-free agents train in
    # test_every_algorithm_trains; learning the task is shown once, with the whole method)
    trainer = make_train(make_config("test", **LEARN, algo="irm_td3"))
    state, _ = jax.jit(trainer.train)(jax.random.PRNGKey(0))
    trained = summarize(jax.device_get(make_evaluate(trainer, make_test_set(trainer))(state)))
    assert trained["success_rate"] > random_policy_success + 0.15, (trained, random_policy_success)


def read_final(run_dir, config):
    trainer = make_train(config)
    template = jax.eval_shape(trainer.init, jax.random.PRNGKey(config.seed))
    checkpointer = Checkpointer(run_dir)
    step, state = checkpointer.latest_step(), checkpointer.restore(template)
    checkpointer.close()
    return step, state


def tensorboard_steps(tb_dir):
    """(event files, {tag: [steps]}) of a TensorBoard folder, read record by record (TFRecord:
    length, its crc, the Event proto, its crc)."""
    from tensorboardX.proto import event_pb2

    files, steps = sorted(tb_dir.glob("events.out.tfevents.*")), {}
    for path in files:
        data, at = path.read_bytes(), 0
        while at < len(data):
            length = int.from_bytes(data[at : at + 8], "little")
            event = event_pb2.Event.FromString(data[at + 12 : at + 12 + length])
            at += 12 + length + 4
            for value in event.summary.value:
                steps.setdefault(value.tag, []).append(event.step)
    return files, steps


@pytest.mark.slow
def test_resume_after_a_kill_between_checkpoints_logs_each_call_once(tiny_run, tmp_path, monkeypatch):
    full_dir, config = tiny_run  # the same run, not killed

    saves = {"n": 0}
    original = Checkpointer.save

    def dying_save(self, step, state):
        saves["n"] += 1
        if saves["n"] == 2:
            raise KeyboardInterrupt  # killed after logging the second call, before its checkpoint
        original(self, step, state)

    monkeypatch.setattr(Checkpointer, "save", dying_save)
    with pytest.raises(KeyboardInterrupt):
        run(config, out=tmp_path / "killed", progress=False)
    monkeypatch.setattr(Checkpointer, "save", original)
    run_dir = tmp_path / "killed" / run_name(config)
    assert Checkpointer(run_dir).latest_step() == 1  # one interval lost at most
    assert len((run_dir / "metrics.csv").read_text().strip().splitlines()) == 3  # both calls logged, one not saved
    with pytest.raises(ConfigError, match="pass --resume"):
        run(config, out=tmp_path / "killed", progress=False)
    resumed = run(config, out=tmp_path / "killed", resume=True, progress=False).summary

    full = json.loads((full_dir / "summary.json").read_text())
    assert resumed["env_steps"] == full["env_steps"] == config.total_env_steps
    step_a, state_a = read_final(full_dir, config)
    step_b, state_b = read_final(run_dir, config)
    assert step_a == step_b
    for a, b in zip(jax.tree.leaves(final_params(state_a)), jax.tree.leaves(final_params(state_b))):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))  # same seed, same result
    # the log reads as one run: one row per call, steps rising, the clock never going back
    with open(run_dir / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["env_steps"]) for r in rows] == [800, 1600] == [int(r["env_steps"]) for r in csv.DictReader(open(full_dir / "metrics.csv"))]
    assert float(rows[1]["time/wall_s"]) >= float(rows[0]["time/wall_s"])
    files, steps = tensorboard_steps(run_dir / "tb")
    assert len(files) == 1 and steps["train/success_rate"] == [800, 1600]
    assert json.loads((run_dir / "summary.json").read_text())["env_steps"] == config.total_env_steps


@pytest.mark.slow
def test_a_second_identical_run_compiles_nothing(tiny_run, tmp_path):
    # two processes, as two commands would be, sharing one cache folder: the first is the
    # session's tiny run, which left every program it built in the tests' cache (whether it
    # compiled them or found them there from an earlier session); the second is the same
    # run as a command in a process of its own
    first_dir, _ = tiny_run
    cache = jax.config.jax_compilation_cache_dir
    command = [sys.executable, "-m", "irm_nav.train", *TINY_RUN_WORDS, f"CACHE={cache}", f"OUT={tmp_path}", f"RUN={first_dir.name}"]
    done = subprocess.run(command, capture_output=True, text=True, env={**os.environ, "JAX_PLATFORMS": "cpu"}, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    first = json.loads((first_dir / "summary.json").read_text())["compile"]
    second = json.loads((tmp_path / first_dir.name / "summary.json").read_text())["compile"]
    assert first["cache"] == second["cache"] == cache and second["programs"] > 10
    assert second["compiled"] == 0 and second["from_cache"] == second["programs"]  # every program came from the cache


@pytest.mark.slow
def test_divergence_names_the_module_and_keeps_the_last_good_checkpoint(tmp_path):
    # updates start in the second call; an absurd critic step size then blows the critic up
    config = tiny_run_config(**{"agent.critic_lr": 1e38})
    with pytest.raises(TrainingDiverged, match="critic") as error:
        run(config, out=tmp_path, progress=False)
    assert "call 2" in str(error.value)
    step, state = read_final(tmp_path / run_name(config), config)
    assert step == 1
    assert all(np.isfinite(np.asarray(x)).all() for x in jax.tree.leaves(state.learner.critic))
