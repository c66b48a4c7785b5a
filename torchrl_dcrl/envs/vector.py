"""The batching every suite shares: a gymnasium vector env, TorchRL's wrapper, the transforms."""

from __future__ import annotations

from collections.abc import Callable

import gymnasium as gym
import torch
from gymnasium.vector import AutoresetMode, SyncVectorEnv
from tensordict.utils import NestedKey
from torchrl.envs import Compose, GymWrapper, InitTracker, RewardSum, StepCounter, TransformedEnv

from torchrl_dcrl.envs.transforms import PrivilegedState

__all__ = ["batched_privileged_env"]


def batched_privileged_env(
    make: Callable[[], gym.Env],
    num_envs: int,
    state_source: NestedKey,
    *,
    seed: int,
    device: torch.device | str,
) -> TransformedEnv:
    """``num_envs`` copies of ``make()`` in one process, with ``state`` and episode bookkeeping.

    gymnasium's ``SyncVectorEnv`` runs with autoreset disabled, so TorchRL resets the done envs
    and a truncated step keeps its final observation under ``("next", ...)``. The transforms:
    ``PrivilegedState(state_source)`` (the observation entry that holds the state becomes
    ``state``), ``InitTracker`` (``is_init``, for recurrent policies), ``StepCounter`` and
    ``RewardSum`` (``step_count`` and ``episode_reward``, for logging).

    Raises:
        ValueError: ``num_envs`` < 1.
    """
    if num_envs < 1:
        raise ValueError(f"num_envs must be >= 1, got {num_envs}")
    vector_env = SyncVectorEnv([make] * num_envs, autoreset_mode=AutoresetMode.DISABLED)
    env = TransformedEnv(
        GymWrapper(vector_env, device=device),
        Compose(PrivilegedState(state_source), InitTracker(), StepCounter(), RewardSum()),
    )
    env.set_seed(seed)
    return env
