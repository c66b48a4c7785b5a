"""The trainable Tiger env, its Bayes-optimal value, and the exact spread of a policy."""

import itertools

import numpy as np
import pytest
import torch
from torchrl.data import OneHot
from torchrl.envs import check_env_specs

from torchrl_dcrl.deploy import ActorStep
from torchrl_dcrl.diagnostics.tiger_spread import actor_table, exact_spread
from torchrl_dcrl.envs import make_env
from torchrl_dcrl.envs.tiger import (
    LISTEN,
    OPEN_LEFT,
    OPEN_RIGHT,
    TigerEnv,
    belief,
    optimal_listens,
    tiger_accuracy,
)
from torchrl_dcrl.modules import make_actor, observation_keys

GAMMA = 0.99


def test_a_listen_hears_the_tiger_with_the_ids_accuracy_and_a_door_ends_the_episode():
    env = TigerEnv(accuracy=tiger_accuracy("Tiger-0.7-v0"), max_steps=10_000)
    obs, _ = env.reset(seed=0)
    heard_right = [
        bool((env.step(LISTEN)[0]["observation"][:2] == obs["tiger"]).all()) for _ in range(4000)
    ]
    assert np.mean(heard_right) == pytest.approx(0.7, abs=0.025)  # 3.5 standard errors
    for door, sign in ((OPEN_LEFT, -1), (OPEN_RIGHT, 1)):
        obs, _ = env.reset(seed=1)
        left = obs["tiger"][0] == 1.0
        _, reward, terminated, truncated, _ = env.step(door)
        assert terminated and not truncated and reward == (sign if left else -sign)


def test_an_episode_that_only_listens_is_truncated_at_max_steps():
    env = TigerEnv(accuracy=0.6, max_steps=3)
    env.reset(seed=0)
    ends = [env.step(LISTEN)[2:4] for _ in range(3)]
    assert ends == [(False, False), (False, False), (False, True)]


def test_the_batched_env_passes_torchrls_spec_check_with_the_tiger_as_state():
    env = make_env("Tiger-0.6-v0", num_envs=3, seed=2)
    check_env_specs(env)
    rollout = env.rollout(20, break_when_any_done=False)
    assert "state" in rollout.keys() and "state" not in observation_keys(env)
    assert torch.equal(rollout["state"].sum(-1), torch.ones(3, 20))
    with pytest.raises(ValueError, match=r"accuracy must lie in \[0.5, 1\], got 0.3"):
        make_env("Tiger-0.3-v0")
    with pytest.raises(ValueError, match="'Tiger-<accuracy>-v0'"):
        make_env("Tiger-loud-v0")


def _threshold_policy(k: int, max_steps: int) -> dict:
    """Listen until the sides heard differ by ``k`` (always open at the last step), then open
    the door the tiger is less likely behind."""
    table = {}
    for n in range(max_steps):
        for h in itertools.product((0, 1), repeat=n):
            d = h.count(0) - h.count(1)  # heard left minus heard right
            if abs(d) < k and n + 1 < max_steps:
                table[h] = np.array([1.0, 0.0, 0.0])
            else:  # tiger more likely left: open the right door (ties: the right door)
                table[h] = np.array([0.0, 0.0, 1.0]) if d >= 0 else np.array([0.0, 1.0, 0.0])
    return table


@pytest.mark.parametrize("accuracy", [0.5, 0.6, 0.75, 0.9, 1.0])
def test_the_bayes_optimal_value_is_the_best_threshold_policys(accuracy):
    best = max(exact_spread(_threshold_policy(k, 8), accuracy, 8, GAMMA).value for k in range(9))
    assert optimal_listens(accuracy, 8, GAMMA)[0] == pytest.approx(best, abs=1e-9)


def _monte_carlo(table, accuracy, max_steps, episodes, side=None, seed=0):
    rng = np.random.default_rng(seed)
    returns, lengths = [], []
    for _ in range(episodes):
        s = rng.integers(2) if side is None else side
        h, ret, discount = (), 0.0, 1.0
        while True:
            a = rng.choice(3, p=table[h])
            if a != LISTEN:
                ret += discount * (1.0 if (a == OPEN_LEFT) == (s == 1) else -1.0)
                break
            ret -= discount * 0.05
            discount *= GAMMA
            if len(h) + 1 >= max_steps:
                break
            h = (*h, s if rng.random() < accuracy else 1 - s)
        returns.append(ret)
        lengths.append(len(h) + 1)
    return np.mean(returns), np.std(returns) / np.sqrt(episodes), np.mean(lengths)


def test_the_exact_values_match_monte_carlo_returns_of_a_stochastic_policy():
    rng = np.random.default_rng(5)
    table = {  # a stochastic policy that differs from history to history
        h: rng.dirichlet([2.0, 1.0, 1.0])
        for n in range(4)
        for h in itertools.product((0, 1), repeat=n)
    }
    exact = exact_spread(table, 0.7, 4, GAMMA)
    mean, se, length = _monte_carlo(table, 0.7, 4, 20_000)
    assert exact.value == pytest.approx(mean, abs=4 * se)
    assert exact.steps == pytest.approx(length, abs=0.03)
    for side in (0, 1):
        mean, se, _ = _monte_carlo(table, 0.7, 4, 20_000, side=side, seed=side + 1)
        assert exact.start[side] == pytest.approx(mean, abs=4 * se)
    # the spread by its definition, from values computed apart: V(h, s) bottom-up over the
    # histories, the longest first; the reach of h and its belief from P(h | s) directly
    p = {(o, s): 0.7 if o == s else 0.3 for o in (0, 1) for s in (0, 1)}
    v = {}
    for h in sorted(table, key=len, reverse=True):
        for s in (0, 1):
            pi = table[h]
            future = sum(p[o, s] * v[(*h, o), s] for o in (0, 1)) if len(h) < 3 else 0.0
            door = pi[1] * (1 if s == 1 else -1) + pi[2] * (1 if s == 0 else -1)
            v[h, s] = door + pi[0] * (-0.05 + GAMMA * future)
    weighted = reached = 0.0
    for h in table:
        given = [
            0.5 * np.prod([table[h[:i]][0] * p[o, s] for i, o in enumerate(h)]) for s in (0, 1)
        ]
        b = given[0] / sum(given)
        weighted += sum(given) * b * (1 - b) * (v[h, 0] - v[h, 1]) ** 2
        reached += sum(given)
    assert exact.spread == pytest.approx(weighted / reached, rel=1e-12)
    assert exact.steps == pytest.approx(reached, rel=1e-12)
    assert belief(0.7, 2, 1) == pytest.approx(0.7)


def test_a_policy_that_listens_once_with_a_perfect_ear_has_no_spread_after_listening():
    # at the start V(h, left) = V(h, right) (listen, then open the right door): no spread;
    # after the listen the side is known: b(1 - b) = 0
    assert exact_spread(_threshold_policy(1, 8), 1.0, 8, GAMMA).spread == 0.0
    # with an ear that says nothing, opening at once leaves all of the state's variance
    assert exact_spread(_threshold_policy(0, 8), 0.5, 8, GAMMA).spread == 1.0


def test_the_table_of_an_actor_is_its_step_by_step_policy_on_each_history():
    env = make_env("Tiger-0.6-v0", num_envs=1)
    torch.manual_seed(0)
    step = ActorStep(make_actor(env.observation_spec, OneHot(3), observation_keys(env)))
    table = actor_table(step, 4)
    assert len(table) == 1 + 2 + 4 + 8
    for history in [(), (1,), (0, 1), (1, 1, 0)]:  # replayed one step at a time, batch 1
        h = c = torch.zeros(1, *step.hidden_shape)
        for t, heard in enumerate((2, *history)):
            obs = torch.nn.functional.one_hot(torch.tensor([heard]), 3).float()
            with torch.no_grad():
                logits, _, h, c = step(obs, h, c, torch.tensor([t == 0]))
        np.testing.assert_allclose(table[history], torch.softmax(logits[0], -1), rtol=1e-5)
    assert len({tuple(np.round(p, 6)) for p in table.values()}) > 1  # histories differ
