import subprocess
import sys
from pathlib import Path

import pytest
import torch
from torchrl.envs import ExplorationType, set_exploration_type

from torchrl_dcrl.deploy import ActorStep, export_actor, load_actor
from torchrl_dcrl.envs import RemovePrivilegedState, make_env
from torchrl_dcrl.modules import (
    make_actor,
    make_oracle_guiding_actor,
    observation_keys,
    recurrent_primers,
    set_keep_probability,
)

ROOT = Path(__file__).parents[1]
ENV = "MiniGrid-DoorKey-5x5-v0"


def env_and_actor(make=make_actor, seed=0):
    torch.manual_seed(seed)
    env = make_env(ENV, num_envs=4, agent_view_size=3, seed=seed, max_episode_steps=15)
    actor = make(env.observation_spec, env.action_spec, observation_keys(env))
    with torch.no_grad():  # a trained actor's logits are far apart; the init's are within 1e-2
        for p in actor.parameters():
            p.mul_(30.0 if p.ndim > 1 and p.shape[0] == 7 else 1.0)
    env.append_transform(recurrent_primers(actor))
    return env, actor


def training_rollout(env, actor, steps=40):
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        return env.rollout(steps, actor, break_when_any_done=False)


def replay(policy, rollout):
    actions, logits = [], []
    for t in range(rollout.shape[1]):
        step = rollout[:, t].select("observation", "direction", "is_init").clone()
        out = policy(step)
        actions.append(out["action"])
        logits.append(out["logits"])
    return torch.stack(actions, 1), torch.stack(logits, 1)


@pytest.mark.parametrize("make", [make_actor, make_oracle_guiding_actor])
def test_exported_actor_acts_as_the_training_actor(make, tmp_path):
    env, actor = env_and_actor(make)
    if make is make_oracle_guiding_actor:
        set_keep_probability(actor, 0.0)
    rollout = training_rollout(env, actor)
    assert rollout["is_init"][:, 1:].any(), "episodes must restart inside the rollout"
    path = export_actor(actor, tmp_path / "actor.pt2", env.reset())
    deployed = load_actor(path)
    actions, logits = replay(deployed, rollout)
    torch.testing.assert_close(logits, rollout["logits"], atol=1e-5, rtol=1e-5)
    assert torch.equal(actions, rollout["action"].long())
    assert rollout["logits"].std((0, 1)).max() > 1e-2  # the logits vary with the history


def test_deployed_actor_runs_on_an_env_without_state_at_any_batch_size(tmp_path):
    env, actor = env_and_actor()
    path = export_actor(actor, tmp_path / "actor.pt2", env.reset())
    deployed = load_actor(path)
    deploy_env = make_env(ENV, num_envs=3, agent_view_size=3, seed=1)
    deploy_env.append_transform(RemovePrivilegedState())
    rollout = deploy_env.rollout(30, deployed, break_when_any_done=False)
    assert "state" not in rollout.keys(True) and rollout["action"].shape == (3, 30, 7)
    deployed.reset()
    obs = deploy_env.reset()
    one = deployed.act(observation=obs["observation"][:1], direction=obs["direction"][:1])
    assert one.shape == (1,)
    with pytest.raises(KeyError, match="'direction' is missing"):
        deployed.act(observation=obs["observation"])


def test_export_refuses_what_it_cannot_deploy(tmp_path):
    env, actor = env_and_actor(make_oracle_guiding_actor)
    set_keep_probability(actor, 0.5)
    with pytest.raises(ValueError, match="keep-probability is 0.5"):
        ActorStep(actor)
    with pytest.raises(TypeError, match="encoder -> LSTM or memoryless features -> head"):
        ActorStep(torch.nn.Linear(2, 2))
    env, actor = env_and_actor()
    with pytest.raises(KeyError, match="'direction'"):
        export_actor(actor, tmp_path / "a.pt2", {"observation": env.reset()["observation"]})
    program = torch.export.export(torch.nn.Linear(2, 2), (torch.zeros(1, 2),))
    torch.export.save(program, str(tmp_path / "other.pt2"))
    with pytest.raises(ValueError, match="not written by torchrl_dcrl"):
        load_actor(tmp_path / "other.pt2")


def test_export_recipe_writes_a_loadable_actor(tmp_path):
    run = tmp_path / "run"
    train = subprocess.run(
        [sys.executable, str(ROOT / "recipes" / "a2c_dcrl.py"), "--total-frames", "256",
         "--num-envs", "4", "--hidden-size", "16", "--eval-episodes", "0", "--no-progress",
         "--log-dir", str(run)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert train.returncode == 0, train.stderr
    out = tmp_path / "actor.pt2"
    result = subprocess.run(
        [sys.executable, str(ROOT / "recipes" / "export_actor.py"), str(run), "--out", str(out)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert "matches the training actor" in result.stdout
    deployed = load_actor(out)
    assert deployed.observation_keys == ["direction", "observation"]
