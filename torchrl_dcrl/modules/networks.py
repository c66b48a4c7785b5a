"""The recurrent actor and the critics of DCRL and its baselines, as TensorDict modules.

Every network has its own encoder and, where it reads the history, its own LSTM whose state
lives under ``<name>_h`` / ``<name>_c`` (and ``("next", <name>_h)`` after each step): nothing
is shared, as in the authors' code. Put the actor and the critics together in the collector's
policy (:func:`collector_policy`) so that all their recurrent states are recorded at every
step; :func:`recurrent_primers` gives the env the matching ``TensorDictPrimer``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import torch
from tensordict.nn import (
    AddStateIndependentNormalScale,
    TensorDictModule,
    TensorDictModuleBase,
    TensorDictSequential,
)
from tensordict.utils import NestedKey, unravel_key
from torch import nn
from torch.distributions import Categorical
from torchrl.data import Categorical as CategoricalSpec
from torchrl.data import Composite, OneHot, TensorSpec
from torchrl.envs import EnvBase
from torchrl.modules import (
    LSTMModule,
    OneHotCategorical,
    ProbabilisticActor,
    TanhNormal,
)
from torchrl.modules.utils import get_primers_from_module

from torchrl_dcrl.keys import STATE_KEY, observation_keys_of, privileged_state_keys
from torchrl_dcrl.modules.encoders import ObservationEncoder, orthogonal_init

__all__ = [
    "Concat",
    "collector_policy",
    "make_actor",
    "make_history_critic",
    "make_oracle_critic",
    "make_state_critic",
    "observation_keys",
    "recurrent_primers",
    "value_head",
]


def observation_keys(env: EnvBase) -> list[str]:
    """The keys the policy may read: the env's observations minus the state and bookkeeping.

    The state is every privileged entry of the env, whatever its name
    (:func:`torchrl_dcrl.keys.privileged_state_keys`: a ``PrivilegedState(...,
    state_key="priv")`` leaves out ``"priv"``). Bookkeeping is ``is_init``, ``step_count``,
    ``episode_reward`` and the recurrent states this library's networks add through primers
    (keys ending in ``_h`` or ``_c``): :func:`torchrl_dcrl.keys.observation_keys_of`.

    Raises:
        ValueError: the env has no such entry.
    """
    keys = observation_keys_of(env.observation_spec, privileged_state_keys(env))
    if not keys:
        raise ValueError(f"the env has no observation entries: {list(env.observation_spec.keys())}")
    return keys


def input_specs(spec: Composite, keys: Sequence[str]) -> dict[str, TensorSpec]:
    """``{key: spec}`` of each of ``keys`` in ``spec``, without the env's batch dimensions.

    Raises:
        KeyError: a key is not in ``spec`` (named, with the spec's entries).
    """
    batch = len(spec.shape)
    out = {}
    for key in keys:
        if key not in spec.keys(True, True):
            raise KeyError(f"{key!r} is not in the env's observation spec {list(spec.keys())}")
        leaf = spec[key]
        out[key] = leaf[(0,) * batch] if batch else leaf
    return out


def state_encoder(
    observation_spec: Composite,
    embedding: int,
    encoder: Mapping[str, Any] | None = None,
    state_key: NestedKey = STATE_KEY,
) -> ObservationEncoder:
    """The encoder of the privileged state ``state_key`` (no recurrence), ``encoder``'s options."""
    return ObservationEncoder(
        input_specs(observation_spec, [state_key]), embedding, **(encoder or {})
    )


def refuse_privileged(
    observation_keys: Sequence[NestedKey], privileged_keys: Sequence[NestedKey], network: str
) -> None:
    """Raise if a network that must not read the state has a privileged key among its inputs.

    Args:
        observation_keys: what the network would read.
        privileged_keys: the env's privileged entries
            (:func:`~torchrl_dcrl.keys.privileged_state_keys`).
        network: how the message names the network.

    Raises:
        ValueError: one of ``observation_keys`` is privileged (named, with the fix).

    Examples:
        >>> refuse_privileged(["observation"], ["priv"], "the actor")
        >>> try:
        ...     refuse_privileged(["observation", "priv"], ["priv"], "the actor")
        ... except ValueError as err:
        ...     print(str(err).split(":")[0])
        the actor must not read the privileged state 'priv' (privileged_keys=['priv'])
    """
    if isinstance(privileged_keys, str):
        privileged_keys = [privileged_keys]
    privileged = {unravel_key(k) for k in privileged_keys}
    leaked = [k for k in observation_keys if unravel_key(k) in privileged]
    if leaked:
        raise ValueError(
            f"{network} must not read the privileged state {leaked[0]!r} (privileged_keys="
            f"{list(privileged_keys)}): deployed, it is not there; leave it out of "
            "observation_keys (observation_keys(env) gives the keys a policy may read)"
        )


class Concat(nn.Module):
    """Apply ``module`` to the concatenation of the inputs along the last dimension."""

    def __init__(self, module: nn.Module) -> None:
        super().__init__()
        self.module = module

    def forward(self, *inputs: torch.Tensor) -> torch.Tensor:
        """``module(cat(inputs, -1))``."""
        return self.module(torch.cat(inputs, -1))


def value_head(in_features: int, hidden: int = 64, out_features: int = 1, gain: float = 1.0):
    """``Linear -> Tanh -> Linear``: DCRL's heads (64 tanh units), orthogonally initialized."""
    head = nn.Sequential(nn.Linear(in_features, hidden), nn.Tanh(), nn.Linear(hidden, out_features))
    orthogonal_init(head[0], math.sqrt(2))
    orthogonal_init(head[2], gain)
    return head


class _LSTMOnItsKeys(LSTMModule):
    """TorchRL's ``LSTMModule``, handed only its own entries.

    ``LSTMModule`` reshapes the whole tensordict it is given; inside a policy that is every env
    entry and every network's state. On its own keys one step costs 0.78 ms instead of 1.05 ms
    (16 envs, hidden 64, measured here).
    """

    def forward(self, tensordict):
        """Step (or, in recurrent mode, run) the LSTM on its own entries of ``tensordict``."""
        out = super().forward(tensordict.select(*self.in_keys, strict=False))
        return tensordict.update(out.select(*self.out_keys))


#: What a network remembers of the history: an LSTM, or nothing (the memoryless baseline).
MEMORIES = ("lstm", "none")


def history_modules(
    name: str,
    specs: dict,
    embedding: int,
    hidden: int,
    encoder: Mapping[str, Any] | None = None,
    memory: str = "lstm",
) -> list[TensorDictModuleBase]:
    """A network's memory of the history: its own encoder of ``specs``, then its own LSTM.

    The encoder writes ``<name>_embedding``; the LSTM keeps its state under ``<name>_h`` and
    ``<name>_c`` and writes ``<name>_features``. With ``memory="none"`` a ``Linear -> Tanh``
    of the same width (features in [-1, 1], as the LSTM's) replaces the LSTM: the network
    then reads the current observation only, the memoryless baseline of the same size.

    Raises:
        ValueError: an unknown ``memory``.
    """
    if memory not in MEMORIES:
        raise ValueError(f"memory must be one of {MEMORIES}, got {memory!r}")
    embed = TensorDictModule(
        ObservationEncoder(specs, embedding, **(encoder or {})),
        in_keys=list(specs),
        out_keys=[f"{name}_embedding"],
    )
    if memory == "none":
        features = orthogonal_init(nn.Sequential(nn.Linear(embedding, hidden), nn.Tanh()))
        return [embed, TensorDictModule(features, [f"{name}_embedding"], [f"{name}_features"])]
    lstm = _LSTMOnItsKeys(
        input_size=embedding,
        hidden_size=hidden,
        in_keys=[f"{name}_embedding", f"{name}_h", f"{name}_c"],
        out_keys=[f"{name}_features", ("next", f"{name}_h"), ("next", f"{name}_c")],
    )
    orthogonal_init(lstm.lstm)
    return [embed, lstm]


def make_actor(
    observation_spec: Composite,
    action_spec: TensorSpec,
    observation_keys: Sequence[str] = ("observation",),
    *,
    embedding: int = 64,
    hidden: int = 64,
    name: str = "actor",
    encoder: Mapping[str, Any] | None = None,
    memory: str = "lstm",
    privileged_keys: Sequence[NestedKey] = (STATE_KEY,),
) -> ProbabilisticActor:
    """The actor ``pi(a | h)``: encoder -> LSTM -> policy head -> action distribution.

    The distribution follows the action spec (:func:`policy_head`): categorical for discrete
    actions, a ``TanhNormal`` squashed to the bounds for continuous ones.

    Args:
        observation_spec: the env's observation spec (batched or not).
        action_spec: a ``OneHot`` or ``Categorical`` spec, or a bounded continuous one.
        observation_keys: the observation entries the actor reads.
        embedding: encoder output size.
        hidden: LSTM size.
        name: prefix of the actor's keys (``<name>_h``, ``<name>_features``).
        encoder: options of its :class:`~torchrl_dcrl.modules.ObservationEncoder`
            (``grid_coding``, ``embedding_norm``); the same for every network here.
        memory: ``"lstm"``, or ``"none"`` for the memoryless baseline (:func:`history_modules`).
        privileged_keys: the env's privileged state entries, which the actor refuses to read:
            ``privileged_state_keys(env)`` (:func:`~torchrl_dcrl.keys.privileged_state_keys`).
            Defaults to ``("state",)``.

    Returns:
        A ``ProbabilisticActor`` writing ``action``, ``action_log_prob`` and the
        distribution's parameters (``logits``; ``loc`` and ``scale``).

    Raises:
        ValueError: one of ``observation_keys`` is a privileged key.

    Examples:
        >>> import torch
        >>> from torchrl.data import Bounded, Composite, OneHot
        >>> spec = Composite(observation=Bounded(0, 10, (3, 3, 3), dtype=torch.uint8))
        >>> actor = make_actor(spec, OneHot(7))
        >>> sorted(k for k in actor.in_keys)
        ['actor_c', 'actor_h', 'is_init', 'observation']
    """
    refuse_privileged(observation_keys, privileged_keys, "the actor")
    specs = input_specs(observation_spec, observation_keys)
    module, keys = policy_head(action_spec, hidden)
    head = TensorDictModule(module, [f"{name}_features"], keys)
    return policy_actor(
        [*history_modules(name, specs, embedding, hidden, encoder, memory), head], action_spec
    )


def is_continuous(action_spec: TensorSpec) -> bool:
    """Whether ``action_spec`` holds continuous actions (a floating-point spec)."""
    return action_spec.dtype.is_floating_point


def policy_head(action_spec: TensorSpec, in_features: int) -> tuple[nn.Module, list[str]]:
    """The head that maps an actor's features to its distribution's parameters, and their keys.

    Discrete actions: DCRL's head (64 tanh units, the last layer at gain 0.01) writing
    ``logits``. Continuous actions: the same head writing the mean ``loc`` of a Gaussian and a
    state-independent ``scale`` (a learned log-standard deviation per action, starting at 1:
    TensorDict's ``AddStateIndependentNormalScale``, as TorchRL's PPO MuJoCo example builds it).

    Examples:
        >>> import torch
        >>> from torchrl.data import Bounded
        >>> head, keys = policy_head(Bounded(-1.0, 1.0, (3,)), 16)
        >>> loc, scale = head(torch.zeros(2, 16))
        >>> keys, loc.shape, scale[0].tolist()
        (['loc', 'scale'], torch.Size([2, 3]), [1.0, 1.0, 1.0])
    """
    if is_continuous(action_spec):
        actions = action_spec.shape[-1]
        head = nn.Sequential(
            value_head(in_features, 64, actions, gain=0.01),
            AddStateIndependentNormalScale(actions, scale_lb=1e-4),
        )
        return head, ["loc", "scale"]
    n_actions = discrete_actions(action_spec)[0]
    return value_head(in_features, 64, n_actions, gain=0.01), ["logits"]


def policy_actor(modules: Sequence[TensorDictModuleBase], action_spec: TensorSpec):
    """``modules`` that write a head's parameters, as a ``ProbabilisticActor`` over the spec.

    Discrete: a categorical over ``logits``. Continuous: TorchRL's ``TanhNormal`` over ``loc``
    and ``scale``, squashed to the spec's bounds; its entropy has no closed form, so the loss
    estimates it by sampling. Deterministic acting (``ExplorationType.DETERMINISTIC``, the
    deployed actor) takes the Gaussian's mean through the squash.
    """
    spec = _unbatched(action_spec)
    if is_continuous(action_spec):
        return ProbabilisticActor(
            TensorDictSequential(*modules),
            in_keys=["loc", "scale"],
            distribution_class=TanhNormal,
            distribution_kwargs={"low": spec.space.low, "high": spec.space.high, "tanh_loc": False},
            spec=spec,
            return_log_prob=True,
        )
    return ProbabilisticActor(
        TensorDictSequential(*modules),
        in_keys=["logits"],
        distribution_class=discrete_actions(action_spec)[1],
        spec=spec,
        return_log_prob=True,
    )


def _unbatched(spec: TensorSpec) -> TensorSpec:
    event = 1 if isinstance(spec, OneHot) or is_continuous(spec) else 0
    batch = spec.ndim - event
    return spec[(0,) * batch] if batch else spec


def discrete_actions(action_spec: TensorSpec):
    """``(number of actions, distribution class)`` of a ``OneHot`` or ``Categorical`` spec.

    Raises:
        TypeError: any other spec.
    """
    if isinstance(action_spec, OneHot):
        return action_spec.shape[-1], OneHotCategorical
    if isinstance(action_spec, CategoricalSpec):
        return action_spec.n, Categorical
    raise TypeError(
        f"discrete actions need a OneHot or Categorical spec, got {type(action_spec).__name__}"
    )


def make_history_critic(
    observation_spec: Composite,
    observation_keys: Sequence[str] = ("observation",),
    *,
    value_key: str = "standard_value",
    embedding: int = 64,
    hidden: int = 64,
    name: str = "standard",
    encoder: Mapping[str, Any] | None = None,
    memory: str = "lstm",
    privileged_keys: Sequence[NestedKey] = (STATE_KEY,),
) -> TensorDictSequential:
    """The standard critic ``V(h)``: its own encoder -> LSTM -> value head.

    With ``memory="none"`` it is ``V(o)`` of the memoryless baseline (:func:`history_modules`).
    Like the actor it reads the history alone: it refuses ``privileged_keys`` (the env's
    ``privileged_state_keys(env)``; ``("state",)`` by default) among ``observation_keys``.

    Raises:
        ValueError: one of ``observation_keys`` is a privileged key.

    Examples:
        >>> import torch
        >>> from torchrl.data import Bounded, Composite
        >>> spec = Composite(observation=Bounded(0, 10, (3, 3, 3), dtype=torch.uint8))
        >>> make_history_critic(spec).out_keys[-1]
        'standard_value'
    """
    refuse_privileged(observation_keys, privileged_keys, "the standard critic V(h)")
    specs = input_specs(observation_spec, observation_keys)
    head = TensorDictModule(value_head(hidden), [f"{name}_features"], [value_key])
    history = history_modules(name, specs, embedding, hidden, encoder, memory)
    return TensorDictSequential(*history, head)


def make_oracle_critic(
    observation_spec: Composite,
    observation_keys: Sequence[str] = ("observation",),
    *,
    value_key: str = "oracle_value",
    embedding: int = 64,
    hidden: int = 64,
    name: str = "oracle",
    encoder: Mapping[str, Any] | None = None,
    memory: str = "lstm",
    state_key: NestedKey = STATE_KEY,
) -> TensorDictSequential:
    """The oracle critic ``V(h, s)``: history features and state features, then a value head.

    Its own encoder and LSTM read the observations; a state encoder (no recurrence on the
    state) reads ``state_key`` (``"state"``; an env's is ``privileged_state_keys(env)``); the
    two embeddings are concatenated.

    Examples:
        >>> import torch
        >>> from torchrl.data import Bounded, Composite
        >>> spec = Composite(observation=Bounded(0, 10, (3, 3, 3), dtype=torch.uint8),
        ...                  state=Bounded(0, 10, (5, 5, 3), dtype=torch.uint8))
        >>> "state" in make_oracle_critic(spec).in_keys
        True
    """
    specs = input_specs(observation_spec, observation_keys)
    # built in this order (state encoder, head, then the history) so that a seed initializes
    # every weight as it did before oracle_head existed: tests/test_behaviour.py pins the
    # recipes' logged scalars, and the suites' records were trained with this order
    head = oracle_head(
        observation_spec, f"{name}_features", value_key, embedding=embedding, hidden=hidden,
        name=name, encoder=encoder, state_key=state_key,
    )  # fmt: skip
    history = history_modules(name, specs, embedding, hidden, encoder, memory)
    return TensorDictSequential(*history, *head)


def oracle_head(
    observation_spec: Composite,
    features_key: NestedKey,
    value_key: NestedKey = "oracle_value",
    *,
    embedding: int = 64,
    hidden: int = 64,
    name: str = "oracle",
    encoder: Mapping[str, Any] | None = None,
    state_key: NestedKey = STATE_KEY,
) -> list[TensorDictModule]:
    """What ``V(h, s)`` adds to a history's features: a state embedding, then the value head.

    The state encoder (no recurrence) reads ``state_key`` and writes
    ``<name>_state_embedding``; the head reads ``features_key`` beside it and writes
    ``value_key``. :func:`make_oracle_critic` puts it after its own history, the shared
    layouts (:mod:`torchrl_dcrl.modules.shared`) after a shared trunk's.
    """
    state = TensorDictModule(
        state_encoder(observation_spec, embedding, encoder, state_key),
        [state_key],
        [f"{name}_state_embedding"],
    )
    head = TensorDictModule(
        Concat(value_head(hidden + embedding)),
        [features_key, f"{name}_state_embedding"],
        [value_key],
    )
    return [state, head]


def make_state_critic(
    observation_spec: Composite,
    *,
    value_key: str = "oracle_value",
    embedding: int = 64,
    name: str = "state_critic",
    encoder: Mapping[str, Any] | None = None,
    state_key: NestedKey = STATE_KEY,
) -> TensorDictSequential:
    """The state critic ``V(s)`` of asymmetric actor-critic: state encoder -> value head.

    It reads ``state_key`` alone (``"state"``; an env's is ``privileged_state_keys(env)``) and
    has no memory. In asymmetric AC it fills the oracle slot (``value_key="oracle_value"``);
    in DCRL's state-version ablation the standard slot (``value_key="standard_value"``).

    Examples:
        >>> import torch
        >>> from torchrl.data import Bounded, Composite
        >>> spec = Composite(state=Bounded(0, 10, (5, 5, 3), dtype=torch.uint8))
        >>> make_state_critic(spec).in_keys
        ['state']
    """
    embed = TensorDictModule(
        state_encoder(observation_spec, embedding, encoder, state_key),
        [state_key],
        [f"{name}_embedding"],
    )
    head = TensorDictModule(value_head(embedding), [f"{name}_embedding"], [value_key])
    return TensorDictSequential(embed, head)


def critic_memory(critic: TensorDictModuleBase) -> TensorDictSequential | None:
    """The part of a critic that carries its memory: its modules up to its LSTM, or None.

    It shares the critic's parameters. Run while acting, it records the critic's recurrent
    state at every step; the state encoder and the value head are left out, since
    :class:`~torchrl_dcrl.DualGAE` recomputes every value from the recorded states.
    """
    modules = list(critic.module) if isinstance(critic, TensorDictSequential) else [critic]
    last = max((i for i, m in enumerate(modules) if _is_recurrent(m)), default=None)
    return None if last is None else TensorDictSequential(*modules[: last + 1])


def _is_recurrent(module: nn.Module) -> bool:
    return any(isinstance(m, LSTMModule) for m in module.modules())


def collector_policy(actor: TensorDictModuleBase, *critics: TensorDictModuleBase | None):
    """The policy to collect with: the actor and the memory of every recurrent critic.

    Running the critics' encoders and LSTMs while acting records all their recurrent states at
    each step, which DualGAE and the losses start from (:func:`critic_memory`).

    Examples:
        >>> import torch
        >>> from torchrl.data import Bounded, Composite, OneHot
        >>> spec = Composite(observation=Bounded(0, 10, (3, 3, 3), dtype=torch.uint8))
        >>> policy = collector_policy(make_actor(spec, OneHot(7)), make_history_critic(spec), None)
        >>> ("next", "standard_h") in policy.out_keys
        True
    """
    acting = {id(m) for m in actor.modules()}
    memories = []
    for memory in (critic_memory(c) for c in critics if c is not None):
        # a critic on the actor's trunk is recorded by the actor; a trunk of two critics once
        if memory is not None and id(memory.module[-1]) not in acting:
            acting.update(id(m) for m in memory.modules())
            memories.append(memory)
    policy = TensorDictSequential(actor, *memories)
    # keep actions, log-probs, masks and recurrent states; drop the intermediate embeddings,
    # which the collector would otherwise copy into every batch
    kept = [k for k in policy.out_keys if not str(k).endswith(("_embedding", "_features"))]
    return TensorDictSequential(actor, *memories, selected_out_keys=kept)


def recurrent_primers(module: nn.Module):
    """The ``TensorDictPrimer`` that gives an env every recurrent state of ``module``."""
    return get_primers_from_module(module, warn=False)
