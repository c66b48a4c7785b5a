"""Small networks and a hand-rolled rollout shared by the objective tests."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.modules import LSTMModule, OneHotCategorical, ProbabilisticActor

sys.path.insert(0, str(Path(__file__).parent))

OBS, STATE, HIDDEN, ACTIONS = 3, 5, 8, 4

#: torch threads of every test: one per xdist worker (two workers share the two cores), else
#: torch's default; a test that trains may set its run's own count, the fixture below undoes it
THREADS = 1 if os.environ.get("PYTEST_XDIST_WORKER") else torch.get_num_threads()
torch.set_num_threads(THREADS)  # the package's doctests too (this conftest's fixtures miss them)


@pytest.fixture(autouse=True)
def _torch_threads():
    """Each test starts at :data:`THREADS` (training sets ``torch.set_num_threads`` for good)."""
    torch.set_num_threads(THREADS)
    yield
    torch.set_num_threads(THREADS)


class Concat(nn.Module):
    """A value head on the concatenation of its inputs (the oracle critic's h and s)."""

    def __init__(self, in_features: int, out_features: int = 1):
        super().__init__()
        self.linear = nn.Linear(in_features, out_features)

    def forward(self, *xs):
        return self.linear(torch.cat(xs, -1))


def lstm_critic(tag: str, value_key: str, with_state: bool) -> TensorDictSequential:
    """``V(h)`` (with_state=False) or ``V(h, s)``: an LSTM over observations, then a head."""
    lstm = LSTMModule(
        input_size=OBS,
        hidden_size=HIDDEN,
        in_keys=["observation", f"h_{tag}", f"c_{tag}"],
        out_keys=[f"feat_{tag}", ("next", f"h_{tag}"), ("next", f"c_{tag}")],
    )
    head_in = [f"feat_{tag}", "state"] if with_state else [f"feat_{tag}"]
    head = TensorDictModule(Concat(HIDDEN + STATE * with_state), head_in, [value_key])
    return TensorDictSequential(lstm, head)


def lstm_actor() -> ProbabilisticActor:
    lstm = LSTMModule(
        input_size=OBS,
        hidden_size=HIDDEN,
        in_keys=["observation", "h_actor", "c_actor"],
        out_keys=["feat_actor", ("next", "h_actor"), ("next", "c_actor")],
    )
    logits = TensorDictModule(nn.Linear(HIDDEN, ACTIONS), ["feat_actor"], ["logits"])
    return ProbabilisticActor(
        TensorDictSequential(lstm, logits),
        in_keys=["logits"],
        distribution_class=OneHotCategorical,
        return_log_prob=True,
    )


def mlp_actor() -> ProbabilisticActor:
    return ProbabilisticActor(
        TensorDictModule(nn.Linear(OBS, ACTIONS), ["observation"], ["logits"]),
        in_keys=["logits"],
        distribution_class=OneHotCategorical,
        return_log_prob=True,
    )


def mlp_critic(value_key: str, with_state: bool) -> TensorDictModule:
    keys = ["observation", "state"] if with_state else ["observation"]
    return TensorDictModule(Concat(OBS + STATE * with_state), keys, [value_key])


def _lstm_of(network):
    return next(m for m in network.modules() if isinstance(m, LSTMModule)).lstm


def hand_rollout(critics: dict, B: int = 3, T: int = 12, seed: int = 0, p_end: float = 0.25):
    """A ``[B, T]`` batch as a collector with the critics in its policy would record it.

    Each recurrent critic is stepped with ``torch.nn.LSTM`` directly (one call per step, its
    memory zeroed at episode starts), not through TorchRL's module. Episodes end inside the
    batch by termination and by truncation; after a truncation the ``"next"`` observation is
    the final one and the following root observation is a fresh reset.

    Args:
        critics: ``{tag: (network, value_key, with_state)}``.

    Returns:
        ``(data, expected)``: the tensordict, and ``{value_key: (value, next_value)}``
        computed in the loop.
    """
    g = torch.Generator().manual_seed(seed)
    rand = lambda *shape: torch.randn(*shape, generator=g)  # noqa: E731
    data = {
        "observation": torch.zeros(B, T, OBS),
        "state": torch.zeros(B, T, STATE),
        "is_init": torch.zeros(B, T, 1, dtype=torch.bool),
        "next": {
            "observation": torch.zeros(B, T, OBS),
            "state": torch.zeros(B, T, STATE),
            "reward": rand(B, T, 1),
            "done": torch.zeros(B, T, 1, dtype=torch.bool),
            "terminated": torch.zeros(B, T, 1, dtype=torch.bool),
            "is_init": torch.zeros(B, T, 1, dtype=torch.bool),  # InitTracker's value on step
        },
    }
    expected = {}
    for tag, (_, value_key, _) in critics.items():
        for where in (data, data["next"]):
            where[f"h_{tag}"] = torch.zeros(B, T, 1, HIDDEN)
            where[f"c_{tag}"] = torch.zeros(B, T, 1, HIDDEN)
        expected[value_key] = (torch.zeros(B, T, 1), torch.zeros(B, T, 1))
    ends = torch.rand(B, T, generator=g) < p_end
    truncations = torch.rand(B, T, generator=g) < 0.5
    with torch.no_grad():
        for b in range(B):
            obs, state, is_init = rand(OBS), rand(STATE), True
            memory = {tag: (torch.zeros(1, 1, HIDDEN),) * 2 for tag in critics}
            for t in range(T):
                next_obs, next_state = rand(OBS), rand(STATE)
                done, terminated = bool(ends[b, t]), bool(ends[b, t] and not truncations[b, t])
                data["observation"][b, t], data["state"][b, t] = obs, state
                data["is_init"][b, t] = is_init
                nxt = data["next"]
                nxt["observation"][b, t], nxt["state"][b, t] = next_obs, next_state
                nxt["done"][b, t], nxt["terminated"][b, t] = done, terminated
                for tag, (network, value_key, with_state) in critics.items():
                    lstm, head = _lstm_of(network), network[-1].module
                    h, c = memory[tag]
                    data[f"h_{tag}"][b, t, 0], data[f"c_{tag}"][b, t, 0] = h[0, 0], c[0, 0]
                    feat, (h, c) = lstm(obs.view(1, 1, OBS), (h, c))
                    nxt[f"h_{tag}"][b, t, 0], nxt[f"c_{tag}"][b, t, 0] = h[0, 0], c[0, 0]
                    extra = (state,) if with_state else ()
                    expected[value_key][0][b, t] = head(feat[0, 0], *extra)
                    next_feat, _ = lstm(next_obs.view(1, 1, OBS), (h, c))
                    extra = (next_state,) if with_state else ()
                    expected[value_key][1][b, t] = head(next_feat[0, 0], *extra)
                    memory[tag] = (h, c)
                if done:
                    obs, state, is_init = rand(OBS), rand(STATE), True
                    memory = {tag: (torch.zeros(1, 1, HIDDEN),) * 2 for tag in critics}
                else:
                    obs, state, is_init = next_obs, next_state, False
    assert data["is_init"][:, 1:].any(), "the batch must hold episode starts inside sequences"
    assert (data["next"]["done"] & ~data["next"]["terminated"]).any(), "and truncations"
    return TensorDict(data, batch_size=[B, T]), expected
