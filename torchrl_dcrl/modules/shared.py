"""Networks that share one history trunk: the two critics on one, or the actor and critics on one.

Today's layout (``trunks="separate"``) gives every network its own encoder and LSTM. Two more:

- ``"critics"``: :func:`make_dual_critic`, one trunk (encoder -> LSTM over the history) with two
  value heads, ``V(h)`` on the trunk's features and ``V(h, s)`` on the features beside a state
  embedding. One module writes both values; pass it as both critics,
  ``DualCriticLoss(actor, critics, critics)``, and the loss and :class:`~torchrl_dcrl.DualGAE`
  run it once.
- ``"all"``: :func:`make_actor_critic`, the actor's own trunk carries the value heads too (the
  layout of torch-ac's shared network, with a state embedding entering the oracle head only).
  The loss reads the trunk's features from the actor's pass and runs only the value heads, so
  the trunk runs once per minibatch. The actor is a plain ``ProbabilisticActor`` over the trunk
  and the policy head: it reads no state and exports alone.

Both are :class:`SharedTrunk` modules: a ``TensorDictSequential`` of the trunk's modules and then
each head, which knows which part is which.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import torch
from tensordict.nn import TensorDictModule, TensorDictModuleBase, TensorDictSequential
from tensordict.utils import NestedKey
from torch import nn
from torchrl.data import Composite, TensorSpec
from torchrl.modules import ProbabilisticActor

from torchrl_dcrl.keys import STATE_KEY
from torchrl_dcrl.modules.networks import (
    history_modules,
    input_specs,
    oracle_head,
    policy_actor,
    policy_head,
    refuse_privileged,
    value_head,
)

__all__ = ["TRUNKS", "SharedTrunk", "make_actor_critic", "make_dual_critic"]

#: The layouts of the networks: each its own trunk, the critics on one, everything on one.
TRUNKS = ("separate", "critics", "all")

#: The value heads a shared trunk can carry: the oracle ``V(h, s)`` and the standard ``V(h)``.
HEAD_KINDS = ("oracle", "standard")


class SharedTrunk(TensorDictSequential):
    """One trunk (the history's encoder and LSTM) and the value heads that read its features.

    Called as a module it runs the trunk, then every head, and writes each head's value. The
    losses and :class:`~torchrl_dcrl.DualGAE` run one such module once for all the values it
    writes; where its trunk is the actor's (:meth:`shares_trunk_with`), the loss runs only
    :attr:`heads` on the features of the actor's pass.

    Args:
        trunk: the modules of the trunk, in order; the last writes :attr:`features_key`.
        heads: ``{value key: head}``; each head reads :attr:`features_key` (and, for an oracle
            head, the state) and writes its value key.
        actor_trunk: the trunk is an actor's (:func:`make_actor_critic`): its recurrent states
            are the actor's, recorded while acting, and
            :class:`~torchrl_dcrl.modules.RecordRecurrentStates` must be told the actor.

    Examples:
        >>> import torch
        >>> from torchrl.data import Bounded, Composite
        >>> spec = Composite(observation=Bounded(0, 10, (3, 3, 3), dtype=torch.uint8),
        ...                  state=Bounded(0, 10, (5, 5, 3), dtype=torch.uint8))
        >>> critics = make_dual_critic(spec)
        >>> critics.value_keys, critics.features_key
        (['oracle_value', 'standard_value'], 'critics_features')
    """

    def __init__(
        self,
        trunk: Sequence[TensorDictModuleBase],
        heads: Mapping[NestedKey, TensorDictModuleBase],
        *,
        actor_trunk: bool = False,
    ) -> None:
        if not trunk or not heads:
            raise ValueError("a SharedTrunk needs trunk modules and at least one head")
        super().__init__(*trunk, *heads.values())
        self._trunk_length = len(trunk)
        #: whether the trunk is an actor's, whose recurrent states the collector records
        self.actor_trunk = actor_trunk
        self.value_keys = list(heads)
        self.features_key = trunk[-1].out_keys[0]
        # not a submodule: the same modules are already registered once, in self.module
        self.__dict__["_heads"] = TensorDictSequential(*heads.values())

    @property
    def trunk(self) -> list[TensorDictModuleBase]:
        """The trunk's modules (encoder, then LSTM or the memoryless layer)."""
        return list(self.module[: self._trunk_length])

    @property
    def heads(self) -> TensorDictSequential:
        """Every head, in order, as one module reading the features (and the state)."""
        return self.__dict__["_heads"]

    def head(self, value_key: NestedKey) -> TensorDictModuleBase:
        """The head that writes ``value_key``.

        Raises:
            KeyError: no head writes it (the message lists those that do).
        """
        if value_key not in self.value_keys:
            raise KeyError(f"no head writes {value_key!r}; the heads write {self.value_keys}")
        return self.module[self._trunk_length + self.value_keys.index(value_key)]

    def shares_trunk_with(self, network: TensorDictModuleBase | None) -> bool:
        """Whether every module of this trunk is a module of ``network`` (an actor's, say)."""
        if network is None or network is self:
            return False
        inside = {id(m) for m in network.modules()}
        return all(id(m) in inside for m in self.trunk)


class Detached(nn.Module):
    """The identity, detached: what follows it reads the input but sends no gradient back."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x.detach()


def _heads(
    kinds: Sequence[str],
    features: str,
    observation_spec: Composite,
    hidden: int,
    embedding: int,
    encoder: Mapping[str, Any] | None,
    state_key: NestedKey,
    name: str,
    detach_standard: bool = False,
) -> dict[str, TensorDictModuleBase]:
    unknown = [k for k in kinds if k not in HEAD_KINDS]
    if unknown or not kinds or len(set(kinds)) != len(kinds):
        raise ValueError(f"critics must be distinct ones of {HEAD_KINDS}, got {list(kinds)}")
    heads: dict[str, TensorDictModuleBase] = {}
    for kind in HEAD_KINDS:  # the oracle head first, as the losses list the critics
        if kind not in kinds:
            continue
        value_key = f"{kind}_value"
        if kind == "standard":  # V(h): the trunk's features alone
            head = value_head(hidden)  # drawn first either way: the same weights at one seed
            if detach_standard:  # its loss trains the head alone, not the trunk
                head = nn.Sequential(Detached(), head)
            heads[value_key] = TensorDictModule(head, [features], [value_key])
            continue
        heads[value_key] = TensorDictSequential(
            *oracle_head(
                observation_spec,
                features,
                value_key,
                embedding=embedding,
                hidden=hidden,
                name=name,
                encoder=encoder,
                state_key=state_key,
            )  # fmt: skip
        )
    return heads


def make_dual_critic(
    observation_spec: Composite,
    observation_keys: Sequence[str] = ("observation",),
    *,
    embedding: int = 64,
    hidden: int = 64,
    name: str = "critics",
    encoder: Mapping[str, Any] | None = None,
    memory: str = "lstm",
    state_key: NestedKey = STATE_KEY,
    privileged_keys: Sequence[NestedKey] = (STATE_KEY,),
    detach_standard: bool = False,
) -> SharedTrunk:
    """``V(h, s)`` and ``V(h)`` on one history trunk (``--trunks critics``).

    The trunk is the networks' usual encoder and LSTM (:func:`history_modules`), its states
    under ``<name>_h`` / ``<name>_c``; ``V(h)``'s head reads its features alone, ``V(h, s)``'s
    the features beside an embedding of ``state_key``. The state enters the oracle head only,
    so ``V(h)`` still reads the history alone, but the trunk is trained by both critics' losses;
    with ``detach_standard`` ``V(h)``'s head reads the features detached, so its loss trains the
    head alone and the trunk is ``V(h, s)``'s (a diagnosis: ``--detach-standard-head``).

    Raises:
        ValueError: one of ``observation_keys`` is a privileged key.

    Examples:
        >>> import torch
        >>> from torchrl.data import Bounded, Composite, OneHot
        >>> from torchrl_dcrl import DualCriticLoss
        >>> from torchrl_dcrl.modules import make_actor
        >>> spec = Composite(observation=Bounded(0, 10, (3, 3, 3), dtype=torch.uint8),
        ...                  state=Bounded(0, 10, (5, 5, 3), dtype=torch.uint8))
        >>> critics = make_dual_critic(spec)
        >>> loss = DualCriticLoss(make_actor(spec, OneHot(7)), critics, critics)
        >>> loss.critics
        ('oracle', 'standard')
    """
    refuse_privileged(observation_keys, privileged_keys, "the critics' shared trunk")
    specs = input_specs(observation_spec, observation_keys)
    trunk = history_modules(name, specs, embedding, hidden, encoder, memory)
    heads = _heads(
        HEAD_KINDS, f"{name}_features", observation_spec, hidden, embedding, encoder,
        state_key, name, detach_standard,
    )  # fmt: skip
    return SharedTrunk(trunk, heads)


def make_actor_critic(
    observation_spec: Composite,
    action_spec: TensorSpec,
    observation_keys: Sequence[str] = ("observation",),
    *,
    critics: Sequence[str] = HEAD_KINDS,
    embedding: int = 64,
    hidden: int = 64,
    name: str = "actor",
    encoder: Mapping[str, Any] | None = None,
    memory: str = "lstm",
    state_key: NestedKey = STATE_KEY,
    privileged_keys: Sequence[NestedKey] = (STATE_KEY,),
    detach_standard: bool = False,
) -> tuple[ProbabilisticActor, SharedTrunk]:
    """The actor and the critics on the actor's trunk (``--trunks all``).

    The actor is :func:`~torchrl_dcrl.modules.make_actor`'s: trunk, then policy head. The
    returned critic module holds the same trunk modules (not copies) and a value head for each
    of ``critics``: ``"oracle"`` ``V(h, s)`` (the state embedded and concatenated to the
    features, in that head alone) and ``"standard"`` ``V(h)``. DCRL takes both, UAAC
    ``("oracle",)``, the recurrent baseline ``("standard",)`` (torch-ac's shared network).
    The recurrent state is the actor's (``<name>_h``), recorded by the collector. With
    ``detach_standard`` ``V(h)``'s head reads the features detached: its loss trains the head
    alone, and the trunk is trained by the policy and the other critic.

    Returns:
        ``(actor, critic)``: pass the critic in each slot it fills,
        ``DualCriticLoss(actor, critic, critic)`` for DCRL.

    Raises:
        ValueError: a privileged key among ``observation_keys``, or unknown ``critics``.

    Examples:
        >>> import torch
        >>> from torchrl.data import Bounded, Composite, OneHot
        >>> spec = Composite(observation=Bounded(0, 10, (3, 3, 3), dtype=torch.uint8),
        ...                  state=Bounded(0, 10, (5, 5, 3), dtype=torch.uint8))
        >>> actor, critic = make_actor_critic(spec, OneHot(7))
        >>> critic.shares_trunk_with(actor), "state" in actor.in_keys
        (True, False)
    """
    refuse_privileged(observation_keys, privileged_keys, "the actor")
    specs = input_specs(observation_spec, observation_keys)
    trunk = history_modules(name, specs, embedding, hidden, encoder, memory)
    module, keys = policy_head(action_spec, hidden)
    actor = policy_actor(
        [*trunk, TensorDictModule(module, [f"{name}_features"], keys)], action_spec
    )
    heads = _heads(
        critics, f"{name}_features", observation_spec, hidden, embedding, encoder, state_key,
        name, detach_standard,
    )  # fmt: skip
    return actor, SharedTrunk(trunk, heads, actor_trunk=True)
