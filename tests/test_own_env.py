"""A user's own env and own agent: trained through the library, misuse refused by name."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import pytest
import torch
from torchrl.collectors import Collector
from torchrl.envs import Compose, GymWrapper, TransformedEnv
from torchrl.objectives.utils import ValueEstimators
from torchrl.objectives.value import GAE

from torchrl_dcrl import DualCriticLoss, DualGAE
from torchrl_dcrl.envs import EnvError, PrivilegedState, make_env
from torchrl_dcrl.modules import (
    RecordRecurrentStates,
    make_actor,
    make_history_critic,
    make_oracle_critic,
    observation_keys,
    recurrent_primers,
)
from torchrl_dcrl.training import ConfigError, TrainConfig, evaluate, ppo_defaults, train

EXAMPLES = Path(__file__).parents[1] / "docs" / "examples"


def _example(name: str):
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def tmaze():
    return _example("corridor")


def test_a_custom_pomdp_trains_through_train_and_deploys_through_evaluate(tmaze, tmp_path):
    out = tmaze.main(total_frames=12_288, log_dir=str(tmp_path / "run"))
    summary, deployed = out["summary"], out["deployed"]
    assert summary["config"]["env"] == "custom:make_tmaze"
    # a memoryless policy scores at most 0.5: above it, the actor remembers the first cue
    assert summary["train_return"] > 0.9
    assert deployed["episodes"] == 200 and deployed["eval_return"] > 0.9
    assert (tmp_path / "run" / "checkpoint.pt").is_file()


def test_a_random_actor_scores_about_half_on_the_tmaze(tmaze):
    # the reference the trained figure is read against: guessing at the junction
    env = tmaze.make_tmaze(1, 0)
    actor = make_actor(env.observation_spec, env.action_spec, observation_keys(env))
    result = evaluate(actor, env=tmaze.make_tmaze, episodes=300, seed=5)
    assert 0.2 < result["eval_return"] < 0.6


def test_train_refuses_an_env_instance_and_names_the_factory_to_pass(tmaze, tmp_path):
    config = TrainConfig(**ppo_defaults(), total_frames=256, log_dir=str(tmp_path))
    with pytest.raises(TypeError, match="env=lambda num_envs, seed"):
        train(config, env=tmaze.make_tmaze(16, 0))


def _bare_tmaze(tmaze, with_state: bool):
    """The T-maze without InitTracker/StepCounter/RewardSum (and, optionally, no state)."""

    def factory(num_envs, seed):
        import gymnasium as gym

        vector = gym.vector.SyncVectorEnv(
            [tmaze.TMaze] * num_envs, autoreset_mode=gym.vector.AutoresetMode.DISABLED
        )
        transforms = [PrivilegedState("goal")] if with_state else []
        return TransformedEnv(GymWrapper(vector), Compose(*transforms))

    return factory


def test_a_custom_env_missing_pieces_fails_before_training_with_every_fix_named(tmaze, tmp_path):
    config = TrainConfig(**ppo_defaults(), total_frames=256, log_dir=str(tmp_path / "a"))
    with pytest.raises(EnvError) as err:
        train(config, env=_bare_tmaze(tmaze, with_state=True))
    message = str(err.value)
    for fix in ("InitTracker()", "RewardSum()", "StepCounter()"):
        assert fix in message
    assert "PrivilegedState" not in message  # the state is there
    assert not (tmp_path / "a" / "metrics").exists()  # nothing trained
    with pytest.raises(EnvError, match="'state'.*PrivilegedState"):
        train(config, env=_bare_tmaze(tmaze, with_state=False))
    # the recurrent baseline reads no state: only the bookkeeping is asked for
    with pytest.raises(EnvError) as err:
        train(
            TrainConfig(**ppo_defaults(), algo="recurrent", log_dir=str(tmp_path / "b")),
            env=_bare_tmaze(tmaze, with_state=False),
        )
    assert "PrivilegedState" not in str(err.value) and "InitTracker()" in str(err.value)


def test_evaluate_takes_an_env_instance_and_leaves_it_as_it_was(tmaze):
    env = tmaze.make_tmaze(4, 0)
    transforms = len(env.transform)
    actor = make_actor(env.observation_spec, env.action_spec, observation_keys(env))
    for _ in range(2):  # twice: nothing accumulates on the instance
        assert evaluate(actor, env=env, episodes=8)["episodes"] == 8
    assert len(env.transform) == transforms and "state" in env.observation_spec.keys()
    assert not env.is_closed
    with pytest.raises(TypeError, match="exactly one"):
        evaluate(actor, "MiniGrid-Empty-5x5-v0", env=env, episodes=1)


def _dcrl(primed: bool = True):
    torch.manual_seed(0)
    env = make_env("MiniGrid-DoorKey-5x5-v0", num_envs=4, agent_view_size=3, seed=0)
    keys = observation_keys(env)
    actor = make_actor(env.observation_spec, env.action_spec, keys)
    oracle = make_oracle_critic(env.observation_spec, keys)
    standard = make_history_critic(env.observation_spec, keys)
    if primed:
        env.append_transform(recurrent_primers(actor))
    loss = DualCriticLoss(actor, oracle, standard)
    loss.make_value_estimator(gamma=0.99, lmbda=0.95)
    collector = Collector(env, actor, frames_per_batch=4 * 16, total_frames=-1)
    batch = next(iter(collector))
    collector.shutdown()
    return loss, RecordRecurrentStates(oracle, standard), batch


def test_flat_minibatches_of_frames_raise_and_whole_slices_run():
    loss, record, batch = _dcrl()
    batch = record(batch)
    with torch.no_grad():
        loss.value_estimator(batch)
    with pytest.raises(ValueError, match=r"batch_size \[16\].*whole slices.*SliceSampler"):
        loss(batch.reshape(-1)[torch.randperm(64)[:16]])  # TorchRL's PPO-tutorial minibatch
    with pytest.raises(ValueError, match=r"batch_size \[64, 1\]"):
        loss(batch.reshape(-1, 1))
    out = loss(batch.reshape(-1, 4))  # [16 slices, 4 steps]
    # at the collection parameters, on sequences, the ratio is exactly 1
    assert abs(float(out["kl_approx"])) < 1e-5
    single_steps = DualCriticLoss(
        loss.actor_network, loss.oracle_critic_network, loss.standard_critic_network,
        min_sequence_length=1,
    )  # fmt: skip
    assert math.isfinite(float(single_steps(batch.reshape(-1, 1))["loss_objective"]))


def test_a_batch_collected_without_the_actors_primer_raises_naming_the_fix():
    loss, record, batch = _dcrl(primed=False)
    batch = record(batch)
    with pytest.raises(KeyError, match=r"actor_h.*recurrent_primers\(actor\)"):
        loss(batch)


def test_a_batch_without_the_critics_states_raises_naming_record_recurrent_states():
    loss, _, batch = _dcrl()
    with pytest.raises(KeyError, match="RecordRecurrentStates"):
        loss.value_estimator(batch)
    with pytest.raises(KeyError, match="RecordRecurrentStates"):
        loss(batch)
    without_init = batch.exclude("is_init")
    with pytest.raises(KeyError, match=r"InitTracker\(\)"):
        loss(without_init)


def test_dual_gae_refuses_a_flattened_batch_of_recurrent_critics():
    loss, record, batch = _dcrl()
    with pytest.raises(ValueError, match=r"DualGAE: batch_size \[64\].*\[envs, T\]"):
        loss.value_estimator(record(batch).reshape(-1))


def test_torchrl_one_critic_estimators_are_refused_by_name_and_dual_gae_is_built():
    loss, _, _ = _dcrl()
    loss.make_value_estimator(DualGAE, gamma=0.9, lmbda=0.8)
    assert isinstance(loss.value_estimator, DualGAE) and loss.value_estimator.gamma == 0.9
    loss.make_value_estimator(gamma=0.8, lmbda=0.8)
    assert loss.value_estimator.gamma == pytest.approx(0.8)
    # no silent alias: TorchRL's one-critic estimators would leave one critic untrained
    for value_type in (ValueEstimators.GAE, ValueEstimators.TD0, "gae", GAE):
        with pytest.raises(ValueError, match=r"one-critic estimators.*make_value_estimator"):
            loss.make_value_estimator(value_type)
    with pytest.raises(ValueError, match="'GAE'"):
        loss.make_value_estimator(GAE(gamma=0.9, lmbda=0.9, value_network=None))


def test_recipe_defaults_compose_with_overrides():
    config = TrainConfig(**ppo_defaults(steps_per_env=32, lr=3e-4), env="MiniGrid-Empty-5x5-v0")
    assert (config.steps_per_env, config.lr, config.epochs) == (32, 3e-4, 4)
    with pytest.raises(ConfigError, match="'step_per_env': did you mean 'steps_per_env'"):
        ppo_defaults(step_per_env=32)


def test_summary_json_is_valid_json_and_the_console_names_only_what_was_written(tmp_path, capsys):
    import json

    from torchrl_dcrl.training import a2c_defaults, main

    log_dir = tmp_path / "run"
    argv = ["--env", "MiniGrid-DoorKey-5x5-v0", "--total-frames", "128", "--eval-episodes", "0",
            "--log-dir", str(log_dir), "--no-progress", "--threads", "1"]  # fmt: skip
    assert main(a2c_defaults(), argv, prog="a2c_dcrl.py") == 0  # 8 steps: no episode ends
    text = (log_dir / "summary.json").read_text()
    summary = json.loads(text, parse_constant=lambda c: pytest.fail(f"{c} in summary.json"))
    assert summary["train_return"] is None and summary["eval_return"] is None
    out = capsys.readouterr().out
    assert "no episode ended" in out and "not evaluated (--eval-episodes 0)" in out
    assert "learning_curve.png" not in out and not (log_dir / "learning_curve.png").exists()
    assert "summary.json" in out


def test_an_unknown_env_id_suggests_the_closest_ids():
    with pytest.raises(ValueError, match=r"did you mean 'MiniGrid-DoorKey-5x5-v0'"):
        make_env("MiniGrid-DoorKey-5x5", num_envs=1)
    with pytest.raises(ValueError, match=r"did you mean 'MiniGrid-DoorKey-5x5-v0'.*train\(config"):
        make_env("DoorKey-5x5-v0", num_envs=1)


def test_help_says_what_the_recipe_does_groups_every_flag_and_ends_with_examples():
    import dataclasses
    import subprocess
    import sys

    from torchrl_dcrl.training.config import FLAG_GROUPS, settings

    # every setting names one of the sections (and only settings are flags)
    assert all(f.metadata["group"] in FLAG_GROUPS for f in settings())
    assert {f.name for f in dataclasses.fields(TrainConfig)} - {f.name for f in settings()} == {
        "given"
    }
    root = Path(__file__).parents[1]
    out = subprocess.run(
        [sys.executable, "recipes/ppo_dcrl.py", "--help"],
        capture_output=True, text=True, cwd=root, check=True,
    ).stdout  # fmt: skip
    lines = out.splitlines()
    assert lines[0].startswith("usage: ppo_dcrl.py") and lines[2].startswith("Train the actor")
    for title in FLAG_GROUPS:
        assert out.count(f"\n{title}:\n") == 1  # one section each, holding all its flags
    assert out.rstrip().splitlines()[-1].startswith("  python recipes/ppo_dcrl.py --resume")
