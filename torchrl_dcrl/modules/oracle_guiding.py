"""The Oracle Guiding actor (Suphx, Li et al. 2020): the state enters through a decaying mask."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from tensordict.utils import NestedKey
from torch import nn
from torchrl.data import Composite, TensorSpec
from torchrl.modules import ProbabilisticActor  # noqa: F401  (the return type)
from torchrl.modules.tensordict_module.rnn import recurrent_mode

from torchrl_dcrl.keys import STATE_KEY
from torchrl_dcrl.modules.networks import (
    history_modules,
    input_specs,
    policy_actor,
    policy_head,
    refuse_privileged,
    state_encoder,
)

__all__ = ["LinearDecay", "OracleGuidance", "make_oracle_guiding_actor", "set_keep_probability"]


class LinearDecay:
    """Keep-probability schedule: 1 at frame 0, linearly to 0 at ``decay_frames``, then 0.

    Examples:
        >>> schedule = LinearDecay(100)
        >>> schedule(0), schedule(50), schedule(150)
        (1.0, 0.5, 0.0)
    """

    def __init__(self, decay_frames: int) -> None:
        if decay_frames <= 0:
            raise ValueError(f"decay_frames must be > 0, got {decay_frames}")
        self.decay_frames = decay_frames

    def __call__(self, frames: int) -> float:
        """The keep-probability after ``frames`` frames."""
        return max(0.0, 1.0 - frames / self.decay_frames)


class OracleGuidance(TensorDictModuleBase):
    """The policy's parameters from the history features and the state features through a mask.

    ``logits = head(cat(f_h, m * g(s)))`` with ``m ~ Bernoulli(keep_probability)`` per feature
    (a Gaussian's ``loc`` and ``scale`` instead of ``logits`` for continuous actions).
    While acting (not in recurrent mode) a fresh mask is drawn at each step and recorded under
    ``mask_key``; in training (recurrent mode, as in every TorchRL loss) the recorded mask is
    reused, so PPO's ratio compares the same policy. Where the mask is all zeros (always, once
    the keep-probability is 0) the state is not read at all: a deployment env without
    ``"state"`` works.

    Args:
        features_key: the history features (the actor's LSTM output).
        state_encoder: embeds the state.
        head: maps ``cat(history features, masked state features)`` to the parameters.
        state_features: size of the state embedding.
        state_key: the privileged state. Defaults to ``"state"``.
        mask_key: where the mask is recorded. Defaults to ``"oracle_mask"``.
        out_keys: where the head's outputs go. Defaults to ``("logits",)``.
    """

    #: the actor reads the state by design (through a mask whose keep-probability decays to 0):
    #: the dual-critic losses' check that the actor reads no state exempts a module saying so
    reads_state_by_design = True

    def __init__(
        self,
        features_key: str,
        state_encoder: nn.Module,
        head: nn.Module,
        state_features: int,
        *,
        state_key: NestedKey = STATE_KEY,
        mask_key: str = "oracle_mask",
        out_keys: Sequence[str] = ("logits",),
    ) -> None:
        super().__init__()
        self.in_keys = [features_key, state_key, mask_key]
        self.parameter_keys = list(out_keys)
        self.out_keys = [*self.parameter_keys, mask_key]
        self.features_key, self.state_key, self.mask_key = features_key, state_key, mask_key
        self.state_encoder = state_encoder
        self.head = head
        self.state_features = state_features
        self.register_buffer("keep_probability", torch.tensor(1.0))

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Write ``logits`` (and the mask) into ``tensordict``."""
        features = tensordict.get(self.features_key)
        shape = (*features.shape[:-1], self.state_features)
        mask = tensordict.get(self.mask_key, None) if recurrent_mode() else None
        if mask is None:
            p = self.keep_probability.to(features.dtype)
            mask = torch.bernoulli(p.expand(shape)) if p > 0 else features.new_zeros(shape)
        if mask.any():
            state = tensordict.get(self.state_key, None)
            if state is None:
                raise KeyError(
                    f"Oracle guiding reads {self.state_key!r} while its keep-probability is "
                    f"{float(self.keep_probability)}; deploy it only once the probability is 0"
                )
            state_features = self.state_encoder(state) * mask
        else:
            state_features = mask  # all zeros: the state is not read
        out = self.head(torch.cat([features, state_features], -1))
        for key, value in zip(self.parameter_keys, out if isinstance(out, tuple) else (out,),
                              strict=True):  # fmt: skip
            tensordict.set(key, value)
        tensordict.set(self.mask_key, mask)
        return tensordict


def make_oracle_guiding_actor(
    observation_spec: Composite,
    action_spec: TensorSpec,
    observation_keys: Sequence[str] = ("observation",),
    *,
    embedding: int = 64,
    hidden: int = 64,
    name: str = "actor",
    encoder: Mapping[str, Any] | None = None,
    memory: str = "lstm",
    state_key: NestedKey = STATE_KEY,
    privileged_keys: Sequence[NestedKey] | None = None,
) -> ProbabilisticActor:
    """The Oracle Guiding actor: the recurrent actor plus masked state features.

    Its head writes the distribution's parameters of the action spec, as the plain actor's
    (:func:`~torchrl_dcrl.modules.networks.policy_head`): logits, or a Gaussian's ``loc`` and
    ``scale`` for continuous actions. The state (``state_key``; an env's is
    ``privileged_state_keys(env)``) enters through the mask only: the history part refuses
    ``privileged_keys`` (by default ``[state_key]``) among ``observation_keys``, as
    :func:`~torchrl_dcrl.modules.make_actor` does.

    Set the keep-probability with :func:`set_keep_probability` (e.g. from :class:`LinearDecay`
    each update); it starts at 1.

    Raises:
        ValueError: one of ``observation_keys`` is a privileged key.

    Examples:
        >>> import torch
        >>> from torchrl.data import Bounded, Composite, OneHot
        >>> spec = Composite(observation=Bounded(0, 10, (3, 3, 3), dtype=torch.uint8),
        ...                  state=Bounded(0, 10, (5, 5, 3), dtype=torch.uint8))
        >>> actor = make_oracle_guiding_actor(spec, OneHot(7))
        >>> set_keep_probability(actor, 0.0)
    """
    privileged = [state_key] if privileged_keys is None else privileged_keys
    refuse_privileged(observation_keys, privileged, "the Oracle Guiding actor's history")
    specs = input_specs(observation_spec, observation_keys)
    # built in this order (state encoder, head, history) so that a seed draws the weights the
    # same way as before continuous actions existed (tests/test_behaviour.py)
    states = state_encoder(observation_spec, embedding, encoder, state_key)
    head, keys = policy_head(action_spec, hidden + embedding)
    guidance = OracleGuidance(
        f"{name}_features", states, head, embedding, state_key=state_key, out_keys=keys
    )
    history = history_modules(name, specs, embedding, hidden, encoder, memory)
    return policy_actor([*history, guidance], action_spec)


def set_keep_probability(actor: nn.Module, probability: float) -> None:
    """Set the keep-probability of every :class:`OracleGuidance` inside ``actor``."""
    if not 0.0 <= probability <= 1.0:
        raise ValueError(f"the keep-probability must lie in [0, 1], got {probability}")
    found = False
    for module in actor.modules():
        if isinstance(module, OracleGuidance):
            module.keep_probability.fill_(probability)
            found = True
    if not found:
        raise ValueError("the actor has no OracleGuidance module")
