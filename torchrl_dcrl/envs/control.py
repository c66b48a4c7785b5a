"""Continuous control under partial observability: MuJoCo and Pendulum with half the state hidden.

The POMDP benchmarks of pomdp-baselines (Ni et al., ICML 2022): ``-P`` keeps the positions and
angles of the observation, ``-V`` the velocities; the privileged ``state`` is the whole
observation. For gymnasium's MuJoCo v5 tasks the observation is ``qpos`` (without the root's
x, and y for Ant) followed by ``qvel``, so ``-P`` is its first ``len(obs) - nv`` entries and
``-V`` its last ``nv`` (Ant without its contact forces, ``include_cfrc_ext_in_observation=
False``). Pendulum-v1's ``(cos, sin, angular velocity)`` gives ``Pendulum-P`` the angle alone
(cos and sin) and ``Pendulum-V`` the velocity alone.

Observations, the state and the reward are normalized with TorchRL's transforms from initial
statistics (:func:`initial_statistics`: random play, a numpy generator of its own, no torch
RNG drawn): ``ObservationNorm`` standardizes ``observation`` and ``state`` per entry,
``RewardScaling`` divides the reward by the spread of the discounted return under random play.
The statistics are fixed for the whole run, stored in its checkpoint and reused for
evaluation, resume and export (docs/algorithm.md, decision 19).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from torchrl.envs import ObservationNorm, RewardScaling, TransformedEnv

from torchrl_dcrl.envs.checks import unknown_id
from torchrl_dcrl.envs.vector import batched_privileged_env

__all__ = [
    "CONTROL_TASKS",
    "ControlStatistics",
    "PartiallyObserved",
    "control_ids",
    "initial_statistics",
    "make_control_env",
]

#: task -> (gymnasium id, its make() arguments)
CONTROL_TASKS = {
    "HalfCheetah": ("HalfCheetah-v5", {}),
    "Hopper": ("Hopper-v5", {}),
    "Walker2d": ("Walker2d-v5", {}),
    "Ant": ("Ant-v5", {"include_cfrc_ext_in_observation": False}),
    "Pendulum": ("Pendulum-v1", {}),
}
#: the full observation's entry before it becomes ``state``
_FULL = "full_observation"
#: the steps of random play the initial statistics are taken over
STATISTICS_STEPS = 10_000


def control_ids() -> list[str]:
    """Every id :func:`make_control_env` knows: ``<task>-P-v<k>`` and ``<task>-V-v<k>``."""
    return [
        f"{task}-{part}-{base.rsplit('-', 1)[1]}"
        for task, (base, _) in CONTROL_TASKS.items()
        for part in ("P", "V")
    ]


def _parse(env_id: str) -> tuple[str, dict[str, Any], str]:
    """``HalfCheetah-V-v5`` -> (``HalfCheetah-v5``, its make() arguments, ``V``)."""
    if env_id not in control_ids():
        raise unknown_id("continuous-control POMDP", env_id, control_ids())
    task, part, _ = env_id.split("-")
    base, kwargs = CONTROL_TASKS[task]
    return base, kwargs, part


def kept_entries(base: str, env: gym.Env, part: str) -> np.ndarray:
    """The indices of the observation that ``part`` (``P`` or ``V``) keeps."""
    size = env.observation_space.shape[0]
    if base.startswith("Pendulum"):
        return np.array([0, 1] if part == "P" else [2])
    velocities = env.unwrapped.model.nv  # MuJoCo: qpos (minus the root's x[, y]), then qvel
    positions = size - velocities
    return np.arange(positions) if part == "P" else np.arange(positions, size)


class PartiallyObserved(gym.ObservationWrapper):
    """A gymnasium env whose observation keeps ``kept`` entries; the whole one rides along.

    Observations become ``{"observation": obs[kept], "full_observation": obs}`` as float32,
    each a box with the original bounds (MuJoCo's are unbounded).

    Examples:
        >>> import gymnasium as gym
        >>> env = PartiallyObserved(gym.make("Pendulum-v1"), [0, 1])
        >>> obs, _ = env.reset(seed=0)
        >>> obs["observation"].shape, obs["full_observation"].shape
        ((2,), (3,))
    """

    def __init__(self, env: gym.Env, kept) -> None:
        super().__init__(env)
        self.kept = np.asarray(kept)
        space = env.observation_space
        low, high = space.low.astype(np.float32), space.high.astype(np.float32)
        self.observation_space = gym.spaces.Dict(
            {
                "observation": gym.spaces.Box(low[self.kept], high[self.kept]),
                _FULL: gym.spaces.Box(low, high),
            }
        )

    def observation(self, observation):
        """The kept entries and the whole observation, as float32."""
        observation = np.asarray(observation, dtype=np.float32)
        return {"observation": observation[self.kept], _FULL: observation}


def _make_single(env_id: str) -> gym.Env:
    base, kwargs, part = _parse(env_id)
    env = gym.make(base, **kwargs)
    return PartiallyObserved(env, kept_entries(base, env, part))


@dataclass
class ControlStatistics:
    """What normalizes a control env, measured under random play.

    Per-entry mean and spread of ``observation`` and ``state``, and the reward's scale (1 /
    the spread of the discounted return).

    Examples:
        >>> stats = ControlStatistics.from_dict(
        ...     {"observation": ([0.0], [2.0]), "state": ([1.0, 0.0], [1.0, 1.0]), "reward": 0.5})
        >>> ControlStatistics.from_dict(stats.to_dict()).reward_scale
        0.5
    """

    observation_loc: torch.Tensor
    observation_scale: torch.Tensor
    state_loc: torch.Tensor
    state_scale: torch.Tensor
    reward_scale: float

    def to_dict(self) -> dict[str, Any]:
        """Plain lists, for a checkpoint."""
        return {
            "observation": (self.observation_loc.tolist(), self.observation_scale.tolist()),
            "state": (self.state_loc.tolist(), self.state_scale.tolist()),
            "reward": float(self.reward_scale),
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ControlStatistics:
        """The statistics :meth:`to_dict` wrote."""
        as_tensor = partial(torch.tensor, dtype=torch.float32)
        return cls(
            as_tensor(data["observation"][0]),
            as_tensor(data["observation"][1]),
            as_tensor(data["state"][0]),
            as_tensor(data["state"][1]),
            float(data["reward"]),
        )


def initial_statistics(
    env_id: str, *, gamma: float, seed: int, steps: int = STATISTICS_STEPS
) -> ControlStatistics:
    """The normalization of ``env_id`` from ``steps`` steps of uniformly random actions.

    Each entry's mean and standard deviation (a floor of 1e-2 on the latter: an entry that
    random play never moves is left at its scale), and the reward's scale: 1 over the
    standard deviation of the discounted return ``R_t = r_t + gamma R_{t-1}`` (reset at
    episode ends), as Stable-Baselines3's ``VecNormalize`` scales rewards, fixed here at the
    value random play gives. The actions come from a numpy generator seeded with ``seed``:
    no torch RNG is drawn, so the networks' initialization is the same with or without it.
    """
    env = _make_single(env_id)
    rng = np.random.default_rng(seed)
    observations, fulls, returns = [], [], []
    obs, _ = env.reset(seed=seed)
    running = 0.0
    low, high = env.action_space.low, env.action_space.high
    for _ in range(steps):
        observations.append(obs["observation"])
        fulls.append(obs[_FULL])
        obs, reward, terminated, truncated, _ = env.step(rng.uniform(low, high).astype(np.float32))
        running = float(reward) + gamma * running
        returns.append(running)
        if terminated or truncated:
            obs, _ = env.reset()
            running = 0.0
    env.close()

    def loc_scale(rows) -> tuple[torch.Tensor, torch.Tensor]:
        x = torch.as_tensor(np.stack(rows), dtype=torch.float64)
        return x.mean(0).float(), x.std(0).clamp_min(1e-2).float()

    spread = float(np.std(returns))
    return ControlStatistics(*loc_scale(observations), *loc_scale(fulls), 1.0 / max(spread, 1e-2))


def make_control_env(
    env_id: str,
    *,
    num_envs: int = 16,
    seed: int = 0,
    device: torch.device | str = "cpu",
    statistics: ControlStatistics | dict | None = None,
) -> TransformedEnv:
    """A batch of a continuous-control POMDP with ``observation`` and the full ``state``.

    Args:
        env_id: one of :func:`control_ids`, e.g. ``"HalfCheetah-V-v5"`` or ``"Pendulum-P-v1"``.
        num_envs: envs in the batch.
        seed: seeds env ``i`` with ``seed + i``.
        device: device of the output tensors.
        statistics: the run's normalization (:func:`initial_statistics`, or its ``to_dict``);
            None: raw observations and rewards.

    Raises:
        ImportError: MuJoCo (or imageio, which gymnasium's MuJoCo tasks import) is not installed.
        ValueError: an unknown id (the closest ids are named).

    Examples:
        >>> env = make_control_env("Pendulum-P-v1", num_envs=2)
        >>> td = env.reset()
        >>> td["observation"].shape, td["state"].shape
        (torch.Size([2, 2]), torch.Size([2, 3]))
    """
    base, _, _ = _parse(env_id)
    if not base.startswith("Pendulum"):
        try:  # the [mujoco] extra: MuJoCo and what gymnasium's MuJoCo tasks import with it
            import imageio  # noqa: F401
            import mujoco  # noqa: F401
        except ImportError as err:
            raise ImportError(
                f"{env_id} needs MuJoCo: pip install -c constraints.txt -e '.[mujoco]' (README)"
            ) from err
    _make_single(env_id).close()  # fail here, naming the env, rather than in a vector worker
    env = batched_privileged_env(
        partial(_make_single, env_id), num_envs, _FULL, seed=seed, device=device
    )
    if statistics is not None:
        if isinstance(statistics, dict):
            statistics = ControlStatistics.from_dict(statistics)
        s = statistics
        env.append_transform(
            ObservationNorm(s.observation_loc, s.observation_scale, in_keys=["observation"],
                            standard_normal=True)
        )  # fmt: skip
        env.append_transform(
            ObservationNorm(s.state_loc, s.state_scale, in_keys=["state"], standard_normal=True)
        )
        env.append_transform(RewardScaling(0.0, s.reward_scale))
    return env
