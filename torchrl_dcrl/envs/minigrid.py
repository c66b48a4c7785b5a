"""MiniGrid with the full grid as privileged state."""

from __future__ import annotations

from functools import partial

import gymnasium as gym
import numpy as np
import torch
from torchrl.envs import TransformedEnv

from torchrl_dcrl.envs.checks import unknown_id
from torchrl_dcrl.envs.factory import MINIGRID_PREFIXES
from torchrl_dcrl.envs.vector import batched_privileged_env

__all__ = ["MiniGridPrivileged", "code_space", "encode_full_grid", "make_minigrid_env"]

try:
    import minigrid  # noqa: F401  (registers the MiniGrid ids)
    from minigrid.core.constants import COLOR_TO_IDX, OBJECT_TO_IDX, STATE_TO_IDX
    from minigrid.minigrid_env import MiniGridEnv
except ImportError:  # pragma: no cover - reported by make_minigrid_env
    MiniGridEnv = None

_FULL_GRID = "full_grid"


def code_space(width: int, height: int) -> gym.spaces.Box:
    """The space of a MiniGrid grid of ``(object, color, state)`` codes, with their true ranges.

    MiniGrid declares its images as ``Box(0, 255)``; the codes are much smaller: object types
    0-10, colors 0-5, and in the third channel a door's state (0-2) or, in the agent's cell of
    the full grid, its direction (0-3). The encoders condition each channel from these bounds
    (docs/algorithm.md, decision 14), so they must be the real ones.
    """
    high = np.array(
        [max(OBJECT_TO_IDX.values()), max(COLOR_TO_IDX.values()), max(*STATE_TO_IDX.values(), 3)],
        dtype=np.uint8,
    )
    return gym.spaces.Box(0, np.broadcast_to(high, (width, height, 3)).copy(), dtype=np.uint8)


def encode_full_grid(env: MiniGridEnv) -> np.ndarray:
    """The full grid as MiniGrid's ``FullyObsWrapper`` encodes it, ``[width, height, 3]`` uint8.

    Each cell holds (object, color, state); the agent's cell holds (agent=10, red, direction).
    Equal to ``FullyObsWrapper(env).observation(...)["image"]`` and about 2.6x faster: one list
    comprehension over the cells and one array, instead of a numpy write per cell.
    """
    empty = (OBJECT_TO_IDX["empty"], 0, 0)
    cells = [empty if cell is None else cell.encode() for cell in env.grid.grid]
    grid = np.array(cells, dtype=np.uint8).reshape(env.height, env.width, 3).transpose(1, 0, 2)
    grid = np.ascontiguousarray(grid)
    x, y = env.agent_pos
    grid[x, y] = (OBJECT_TO_IDX["agent"], COLOR_TO_IDX["red"], env.agent_dir)
    return grid


class MiniGridPrivileged(gym.ObservationWrapper):
    """Observation dict ``{observation, direction, full_grid}``; MiniGrid's ``mission`` is dropped.

    ``observation`` is the egocentric partial view (``[view, view, 3]`` uint8), ``direction``
    the agent's heading, ``full_grid`` the full grid (:func:`encode_full_grid`), computed inside
    the (vectorized) gymnasium env so it is batched with the rest.
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        grid = self.unwrapped
        self.observation_space = gym.spaces.Dict(
            {
                "observation": code_space(*env.observation_space["image"].shape[:2]),
                "direction": env.observation_space["direction"],
                _FULL_GRID: code_space(grid.width, grid.height),
            }
        )

    def observation(self, observation: dict) -> dict:
        """Split MiniGrid's observation and add the full grid."""
        return {
            "observation": observation["image"],
            "direction": observation["direction"],
            _FULL_GRID: encode_full_grid(self.unwrapped),
        }


def make_single_minigrid(
    env_id: str, agent_view_size: int, max_episode_steps: int | None = None
) -> gym.Env:
    """One gymnasium MiniGrid env with its full grid exposed (:class:`MiniGridPrivileged`)."""
    kwargs = {"agent_view_size": agent_view_size}
    if max_episode_steps is not None:
        kwargs["max_steps"] = max_episode_steps
    return MiniGridPrivileged(gym.make(env_id, **kwargs))


def make_minigrid_env(
    env_id: str,
    *,
    num_envs: int = 16,
    agent_view_size: int = 7,
    seed: int = 0,
    device: torch.device | str = "cpu",
    max_episode_steps: int | None = None,
) -> TransformedEnv:
    """A batch of MiniGrid envs with ``observation``, ``direction`` and the privileged ``state``.

    ``observation`` is the egocentric ``agent_view_size`` view, ``direction`` the heading
    (one-hot), ``state`` the full grid encoded as MiniGrid's ``FullyObsWrapper`` does (agent
    cell included), for any grid shape. Batched by :func:`batched_privileged_env` (one
    process, autoreset disabled: the fastest correct path measured here), which adds
    ``is_init``, ``episode_reward`` and ``step_count``.

    Args:
        env_id: a registered MiniGrid or BabyAI id, e.g. ``"MiniGrid-DoorKey-5x5-v0"``,
            ``"BabyAI-GoToRedBallGrey-v0"`` (a network here reads no mission text, so only
            levels whose mission is fixed can be learned).
        num_envs: number of envs in the batch.
        agent_view_size: side of the egocentric view (odd, >= 3).
        seed: seeds env ``i`` with ``seed + i``.
        device: device of the output tensors.
        max_episode_steps: overrides MiniGrid's episode limit.

    Returns:
        A ``TransformedEnv`` of batch size ``[num_envs]``.

    Raises:
        ValueError: the id is not a MiniGrid env, or a bad ``num_envs``/``agent_view_size``.

    Examples:
        >>> env = make_minigrid_env("MiniGrid-DoorKey-5x5-v0", num_envs=2, agent_view_size=3)
        >>> td = env.reset()
        >>> td["observation"].shape, td["state"].shape
        (torch.Size([2, 3, 3, 3]), torch.Size([2, 5, 5, 3]))
    """
    if MiniGridEnv is None:
        raise ImportError(
            "MiniGrid is not installed: pip install -c constraints.txt -e '.[envs]' (README)"
        )
    if env_id not in gym.registry:
        known = sorted(k for k in gym.registry if k.startswith(MINIGRID_PREFIXES))
        raise unknown_id("MiniGrid", env_id, known)
    if not isinstance(gym.make(env_id).unwrapped, MiniGridEnv):
        raise ValueError(f"{env_id!r} is not a MiniGrid env")
    if agent_view_size < 3 or agent_view_size % 2 == 0:
        raise ValueError(f"agent_view_size must be odd and >= 3, got {agent_view_size}")
    make = partial(make_single_minigrid, env_id, agent_view_size, max_episode_steps)
    return batched_privileged_env(make, num_envs, _FULL_GRID, seed=seed, device=device)
