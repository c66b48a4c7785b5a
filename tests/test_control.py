"""Continuous control: the squashed Gaussian actor, the POMDP tasks, their normalization."""

import importlib.util
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.data import Bounded, Composite, Unbounded
from torchrl.envs import ExplorationType, set_exploration_type

from torchrl_dcrl import DualCriticLoss
from torchrl_dcrl.envs import make_env
from torchrl_dcrl.envs.control import (
    ControlStatistics,
    control_ids,
    initial_statistics,
    make_control_env,
)
from torchrl_dcrl.modules import (
    RecordRecurrentStates,
    make_actor,
    make_history_critic,
    make_oracle_critic,
)
from torchrl_dcrl.training import TrainConfig, train
from torchrl_dcrl.training.checkpoint import load_checkpoint
from torchrl_dcrl.training.defaults import control_defaults

ROOT = Path(__file__).parents[1]
MUJOCO = all(importlib.util.find_spec(m) is not None for m in ("mujoco", "imageio"))
LOW, HIGH = torch.tensor([-2.0, 0.0]), torch.tensor([0.5, 3.0])  # asymmetric bounds
SPEC = Composite(observation=Unbounded((3,)), state=Unbounded((5,)))
ACTIONS = Bounded(LOW, HIGH, (2,))


def _dist(actor, n=6, seed=0):
    torch.manual_seed(seed)
    td = TensorDict(
        observation=torch.randn(n, 3),
        is_init=torch.ones(n, 1, dtype=torch.bool),
        actor_h=torch.zeros(n, 1, 64),
        actor_c=torch.zeros(n, 1, 64),
        batch_size=[n],
    )
    with torch.no_grad():
        for p in actor.parameters():  # a trained-looking actor: means away from 0
            p.add_(0.3 * torch.randn_like(p))
    td = actor.module[0](td)
    return actor.get_dist(td), td


def test_the_continuous_actor_is_a_tanh_gaussian_whose_log_prob_is_the_change_of_variables():
    actor = make_actor(SPEC, ACTIONS)
    dist, td = _dist(actor)
    loc, scale = td["loc"], td["scale"]
    mid, half = (HIGH + LOW) / 2, (HIGH - LOW) / 2
    action = dist.sample()
    # by hand: a = mid + half * tanh(u), u ~ N(loc, scale); log p(a) = log N(u) - log |da/du|
    u = torch.atanh(((action - mid) / half).clamp(-1 + 1e-6, 1 - 1e-6))
    by_hand = torch.distributions.Normal(loc, scale).log_prob(u) - torch.log(
        half * (1 - torch.tanh(u) ** 2)
    )
    torch.testing.assert_close(dist.log_prob(action), by_hand.sum(-1), atol=2e-3, rtol=1e-4)


def test_the_losss_entropy_of_a_squashed_gaussian_is_the_monte_carlo_estimate():
    actor = make_actor(SPEC, ACTIONS)
    dist, td = _dist(actor, n=3)
    loss = DualCriticLoss(actor, None, make_history_critic(SPEC), samples_mc_entropy=20_000)
    estimate = loss.entropy(dist)
    # by hand: H = H(N(loc, scale)) + E[log |da/du|], u ~ N(loc, scale) (independent samples)
    normal = torch.distributions.Normal(td["loc"], td["scale"])
    u = normal.sample((20_000,))
    mid, half = (HIGH + LOW) / 2, (HIGH - LOW) / 2
    jacobian = torch.log(half * (1 - torch.tanh(u) ** 2)).mean(0)
    by_hand = (normal.entropy() + jacobian).sum(-1)
    torch.testing.assert_close(estimate, by_hand, atol=0.05, rtol=0.02)
    assert estimate.requires_grad  # the estimate's gradient reaches the actor
    assert mid.shape == (2,)


def test_actions_stay_within_the_bounds_and_the_deterministic_one_is_the_squashed_mean():
    actor = make_actor(SPEC, ACTIONS)
    dist, td = _dist(actor, n=64)
    samples = dist.sample((200,))
    assert ((samples >= LOW) & (samples <= HIGH)).all()
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        out = actor(td.select("observation", "is_init", "actor_h", "actor_c"))
    mid, half = (HIGH + LOW) / 2, (HIGH - LOW) / 2
    torch.testing.assert_close(out["action"], mid + half * torch.tanh(td["loc"]))


def test_continuous_gradients_reach_only_their_own_network():
    torch.manual_seed(0)
    actor = make_actor(SPEC, ACTIONS, hidden=16, embedding=16)
    oracle = make_oracle_critic(SPEC, hidden=16, embedding=16)
    standard = make_history_critic(SPEC, hidden=16, embedding=16)
    loss = DualCriticLoss(actor, oracle, standard, entropy_coeff=0.1)
    B, T = 4, 6
    keys = lambda d: {  # noqa: E731
        "observation": torch.randn(B, T, 3), "state": torch.randn(B, T, 5),
        "is_init": torch.zeros(B, T, 1, dtype=torch.bool), **d,
    }  # fmt: skip
    data = TensorDict(
        {**keys({}), "next": keys({"reward": torch.randn(B, T, 1),
                                   "done": torch.zeros(B, T, 1, dtype=torch.bool),
                                   "terminated": torch.zeros(B, T, 1, dtype=torch.bool)})},
        [B, T],
    )  # fmt: skip
    data["is_init"][:, 0] = True
    for name in ("actor", "oracle", "standard"):
        data[f"{name}_h"] = torch.zeros(B, T, 1, 16)
        data[f"{name}_c"] = torch.zeros(B, T, 1, 16)
    with torch.no_grad():
        data = actor(data)
    data = RecordRecurrentStates(oracle, standard)(data)
    out = loss(data)
    nets = {"actor": actor, "oracle": oracle, "standard": standard}
    terms = {"actor": ("loss_objective", "loss_entropy"), "oracle": ("loss_critic_oracle",),
             "standard": ("loss_critic_standard",)}  # fmt: skip
    for owner, names in terms.items():
        loss.zero_grad()
        sum(out[n] for n in names).backward(retain_graph=True)
        for name, net in nets.items():
            grads = [p.grad for p in net.parameters() if p.grad is not None and p.grad.any()]
            assert bool(grads) == (name == owner), (names, name)


@pytest.mark.parametrize("env_id", [i for i in control_ids() if MUJOCO or "Pendulum" in i])
def test_a_pomdp_task_hides_exactly_its_half_and_the_state_holds_everything(env_id):
    from gymnasium.envs.classic_control import PendulumEnv

    from torchrl_dcrl.envs.control import _make_single  # the task's gymnasium env, tested here

    env = _make_single(env_id)
    obs, _ = env.reset(seed=3)
    for _ in range(5):
        obs, *_ = env.step(env.action_space.sample())
    full, seen = obs["full_observation"], obs["observation"]
    base = env.unwrapped
    if isinstance(base, PendulumEnv):
        theta, velocity = base.state
        expected = [math.cos(theta), math.sin(theta)] if "-P-" in env_id else [velocity]
        np.testing.assert_allclose(seen, expected, rtol=1e-5)
    else:  # MuJoCo: positions (without the root's x[, y]) or velocities
        excluded = base.data.qpos.size - (full.size - base.data.qvel.size)
        velocity = base.data.qvel
        if env_id.startswith(("Hopper", "Walker2d")):  # these clip their velocities to +-10
            velocity = np.clip(velocity, -10, 10)
        expected = base.data.qpos[excluded:] if "-P-" in env_id else velocity
        np.testing.assert_allclose(seen, expected, rtol=1e-5, atol=1e-6)
    partner = env_id.replace("-P-", "-V-") if "-P-" in env_id else env_id.replace("-V-", "-P-")
    other = _make_single(partner).observation_space["observation"].shape[0]
    assert seen.size + other == full.size  # the two halves make up the whole observation


def test_the_normalization_is_measured_without_drawing_torchs_rng_and_applied_by_transforms():
    torch.manual_seed(0)
    before = torch.rand(1)
    torch.manual_seed(0)
    stats = initial_statistics("Pendulum-P-v1", gamma=0.99, seed=1, steps=2000)
    assert torch.equal(torch.rand(1), before)  # no torch RNG drawn
    raw = make_control_env("Pendulum-P-v1", num_envs=2, seed=5)
    normalized = make_control_env("Pendulum-P-v1", num_envs=2, seed=5, statistics=stats)
    a, b = raw.rollout(20), normalized.rollout(20, break_when_any_done=False)
    torch.testing.assert_close(
        b["observation"][:, 0], (a["observation"][:, 0] - stats.observation_loc)
        / stats.observation_scale,
    )  # fmt: skip
    torch.testing.assert_close(
        b["state"][:, 0], (a["state"][:, 0] - stats.state_loc) / stats.state_scale
    )
    assert 0 < stats.reward_scale < 1  # Pendulum pays up to -16 a step


def test_the_statistics_survive_checkpoint_resume_evaluation_and_export(tmp_path):
    config = {**control_defaults(), "env": "Pendulum-P-v1", "num_envs": 4, "steps_per_env": 64,
              "minibatch_size": 128, "epochs": 1, "hidden_size": 16, "total_frames": 256,
              "eval_episodes": 2, "threads": 1, "progress": False, "checkpoint_every": 1,
              "log_dir": str(tmp_path)}  # fmt: skip
    train(TrainConfig(**config).validate())
    stored = load_checkpoint(tmp_path)["env_statistics"]
    expected = initial_statistics("Pendulum-P-v1", gamma=0.99, seed=0).to_dict()
    assert json.dumps(stored) == json.dumps(expected)  # measured once, from the run's seed
    resumed = TrainConfig(**{**config, "total_frames": 512, "resume": str(tmp_path)})
    resumed.given = frozenset({"total_frames"})
    assert train(resumed.validate())["frames"] == 512
    assert load_checkpoint(tmp_path)["env_statistics"] == stored  # kept, not measured anew
    result = subprocess.run(
        [sys.executable, "recipes/export_actor.py", str(tmp_path), "--check-steps", "30"],
        capture_output=True, text=True, timeout=600, cwd=ROOT,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr[-2000:]
    assert "fed the raw observations, which it standardizes itself" in result.stdout


def test_statistics_round_trip_through_a_checkpoint_dict():
    stats = initial_statistics("Pendulum-V-v1", gamma=0.9, seed=0, steps=500)
    again = ControlStatistics.from_dict(json.loads(json.dumps(stats.to_dict())))
    torch.testing.assert_close(again.state_scale, stats.state_scale)
    assert again.reward_scale == stats.reward_scale


def test_the_memoryless_actor_acts_on_the_current_observation_alone():
    actor = make_actor(SPEC, ACTIONS, memory="none")
    assert not [m for m in actor.modules() if isinstance(m, torch.nn.LSTM)]
    obs = torch.randn(1, 3)
    td = lambda o: TensorDict(observation=o, is_init=torch.zeros(1, 1, dtype=torch.bool),  # noqa: E731
                              batch_size=[1])  # fmt: skip
    with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
        first = actor(td(obs))["action"]
        actor(td(torch.randn(1, 3)))  # another observation in between: nothing remembered
        again = actor(td(obs))["action"]
    torch.testing.assert_close(first, again)


def test_unknown_control_ids_name_the_closest():
    with pytest.raises(ValueError, match=r"did you mean 'HalfCheetah-P-v5'"):
        make_env("HalfCheetah-P-v4", num_envs=1)


def test_make_env_routes_exactly_the_control_tasks_to_make_control_env():
    from torchrl_dcrl.envs.control import CONTROL_TASKS
    from torchrl_dcrl.envs.factory import CONTROL_PREFIXES

    # factory.py lists the tasks itself (it imports no suite module until one is asked for)
    assert {p.removesuffix("-") for p in CONTROL_PREFIXES} == set(CONTROL_TASKS)
