"""The entry names every layer agrees on: the state, the bookkeeping, the recurrent states.

The bottom of the package: ``envs`` (which write these entries) and ``modules`` (which read
them) import this module and not each other.

The privileged state is ``"state"`` unless an env says otherwise: a transform that declares
``privileged_keys`` (``torchrl_dcrl.envs.PrivilegedState`` does, with its ``state_key``) names
the entries it writes, and :func:`privileged_state_keys` reads them off the env's transforms.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence

from tensordict.utils import NestedKey, unravel_key
from torchrl.data import Composite
from torchrl.envs import Compose, EnvBase, Transform, TransformedEnv

__all__ = [
    "BOOKKEEPING_KEYS",
    "NOT_OBSERVATIONS",
    "RECURRENT_STATE_SUFFIXES",
    "STATE_KEY",
    "is_recurrent_state",
    "observation_keys_of",
    "privileged_state_keys",
]

#: The privileged state, next to the observations: training reads it, deployment never does.
STATE_KEY = "state"
#: Entries TorchRL's transforms add for the loop's bookkeeping: where episodes start
#: (``InitTracker``), their length (``StepCounter``) and return (``RewardSum``).
BOOKKEEPING_KEYS = ("is_init", "step_count", "episode_reward")
#: Entries of an env's observation spec that no policy reads as an observation, for an env whose
#: privileged state has the default name (else: :func:`privileged_state_keys`).
NOT_OBSERVATIONS = (*BOOKKEEPING_KEYS, STATE_KEY)
#: This library's networks keep their recurrent states under ``<name>_h`` and ``<name>_c``.
RECURRENT_STATE_SUFFIXES = ("_h", "_c")


def is_recurrent_state(key: NestedKey) -> bool:
    """Whether ``key`` names a network's recurrent state (``actor_h``, ``oracle_c``, ...).

    Examples:
        >>> is_recurrent_state("actor_h"), is_recurrent_state("observation")
        (True, False)
    """
    return isinstance(key, str) and key.endswith(RECURRENT_STATE_SUFFIXES)


def observation_keys_of(
    spec: Composite, privileged_keys: Sequence[NestedKey] = (STATE_KEY,)
) -> list[NestedKey]:
    """The entries of an observation spec a policy may read: neither state nor bookkeeping.

    Args:
        spec: an env's observation spec.
        privileged_keys: the privileged state's entries, left out: an env's are
            :func:`privileged_state_keys` (``env``). Defaults to ``("state",)``.

    Examples:
        >>> import torch
        >>> from torchrl.data import Bounded, Composite, Unbounded
        >>> spec = Composite(observation=Bounded(0, 10, (3, 3, 3), dtype=torch.uint8),
        ...                  state=Unbounded((5,)), is_init=Unbounded((1,)),
        ...                  actor_h=Unbounded((4,)))
        >>> observation_keys_of(spec)
        ['observation']
        >>> spec = Composite(observation=Unbounded((3,)), priv=Unbounded((5,)))
        >>> observation_keys_of(spec, privileged_keys=["priv"])
        ['observation']
    """
    left_out = [*BOOKKEEPING_KEYS, *_unravelled(privileged_keys)]
    return [
        key
        for key in spec.keys(True, True)
        if not _under(key, left_out) and not is_recurrent_state(key)
    ]


def _transforms(env: EnvBase) -> Iterator[Transform]:
    """Every transform of ``env``'s chain: its own, inside ``Compose``, and its base envs'."""
    while isinstance(env, TransformedEnv):
        pending = [env.transform]
        while pending:
            transform = pending.pop(0)
            if isinstance(transform, Compose):
                pending = [*transform.transforms, *pending]
            else:
                yield transform
        env = env.base_env


def _unravelled(keys: NestedKey | Sequence[NestedKey]) -> list[NestedKey]:
    """``keys`` (a sequence of keys, or one string key) as unravelled keys."""
    return [unravel_key(k) for k in ([keys] if isinstance(keys, str) else keys)]


def _path(key: NestedKey) -> tuple[str, ...]:
    key = unravel_key(key)
    return (key,) if isinstance(key, str) else key


def _under(key: NestedKey, keys: Sequence[NestedKey]) -> bool:
    """Whether ``key`` is one of ``keys`` or an entry inside one of them."""
    path = _path(key)
    return any(path[: len(p)] == p for p in map(_path, keys))


def privileged_state_keys(env_or_spec: EnvBase | Composite) -> list[NestedKey]:
    """The privileged state's entries of an env (or an observation spec), in the spec's order.

    The env's transforms name them: a transform anywhere in its chain (inside ``Compose`` and
    nested ``TransformedEnv`` too) with a ``privileged_keys`` attribute (a sequence of keys)
    declares the entries it writes, as :class:`~torchrl_dcrl.envs.PrivilegedState` does with
    its ``state_key``. Those still in the observation spec are returned: after
    :class:`~torchrl_dcrl.envs.RemovePrivilegedState`, none. Where no transform declares any
    (an observation spec alone, an env that writes ``"state"`` itself, a ``ParallelEnv`` whose
    transforms live in other processes), the privileged state is ``"state"``
    (:data:`STATE_KEY`) if the spec has it. TorchRL 0.15's specs carry no metadata (each
    transform rebuilds the spec's entries from their shape, dtype and bounds), so the name
    cannot ride along in the spec itself: pass the env, or the keys it gives, onwards.

    Examples:
        >>> import gymnasium as gym
        >>> import torch
        >>> from torchrl.data import Composite, Unbounded
        >>> from torchrl.envs import GymWrapper, TransformedEnv
        >>> from torchrl_dcrl.envs import PrivilegedState
        >>> env = TransformedEnv(GymWrapper(gym.make("CartPole-v1")), PrivilegedState(
        ...     lambda sim: torch.as_tensor(sim.unwrapped.state), state_key="priv",
        ...     spec=Unbounded(shape=(4,), dtype=torch.float64)))
        >>> privileged_state_keys(env)
        ['priv']
        >>> privileged_state_keys(Composite(observation=Unbounded((3,)), state=Unbounded((5,))))
        ['state']
    """
    if isinstance(env_or_spec, EnvBase):
        spec = env_or_spec.observation_spec
        declared = [
            key
            for transform in _transforms(env_or_spec)
            if getattr(transform, "privileged_keys", None) is not None
            for key in _unravelled(transform.privileged_keys)
        ]
    else:
        spec, declared = env_or_spec, []
    wanted = set(declared) if declared else {STATE_KEY}
    return [key for key in spec.keys(True) if unravel_key(key) in wanted]
