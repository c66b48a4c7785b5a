"""The entry names every layer agrees on: the state, the bookkeeping, the recurrent states.

The bottom of the package: ``envs`` (which write these entries) and ``modules`` (which read
them) import this module and not each other.
"""

from __future__ import annotations

from tensordict.utils import NestedKey
from torchrl.data import Composite

__all__ = [
    "BOOKKEEPING_KEYS",
    "NOT_OBSERVATIONS",
    "RECURRENT_STATE_SUFFIXES",
    "STATE_KEY",
    "is_recurrent_state",
    "observation_keys_of",
]

#: The privileged state, next to the observations: training reads it, deployment never does.
STATE_KEY = "state"
#: Entries TorchRL's transforms add for the loop's bookkeeping: where episodes start
#: (``InitTracker``), their length (``StepCounter``) and return (``RewardSum``).
BOOKKEEPING_KEYS = ("is_init", "step_count", "episode_reward")
#: Entries of an env's observation spec that no policy reads as an observation.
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


def observation_keys_of(spec: Composite) -> list[NestedKey]:
    """The entries of an observation spec a policy may read: neither state nor bookkeeping.

    Examples:
        >>> import torch
        >>> from torchrl.data import Bounded, Composite, Unbounded
        >>> spec = Composite(observation=Bounded(0, 10, (3, 3, 3), dtype=torch.uint8),
        ...                  state=Unbounded((5,)), is_init=Unbounded((1,)),
        ...                  actor_h=Unbounded((4,)))
        >>> observation_keys_of(spec)
        ['observation']
    """
    return [
        key
        for key in spec.keys(True, True)
        if key not in NOT_OBSERVATIONS and not is_recurrent_state(key)
    ]
