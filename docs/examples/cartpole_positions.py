"""Bring your own env: CartPole observing positions only, the full state privileged."""

import gymnasium as gym
import numpy as np
import torch
from torchrl.data import Unbounded
from torchrl.envs import Compose, GymWrapper, InitTracker, RewardSum, TransformedEnv

from torchrl_dcrl.envs import PrivilegedState


class PositionsOnly(gym.ObservationWrapper):
    def __init__(self, env):
        super().__init__(env)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (2,), np.float32)

    def observation(self, observation):
        return observation[[0, 2]].astype(np.float32)  # cart position, pole angle


def make_cartpole(num_envs: int = 8) -> TransformedEnv:
    vector = gym.vector.SyncVectorEnv(
        [lambda: PositionsOnly(gym.make("CartPole-v1"))] * num_envs,
        autoreset_mode=gym.vector.AutoresetMode.DISABLED,
    )
    return TransformedEnv(
        GymWrapper(vector),
        Compose(
            PrivilegedState(
                lambda sim: np.stack([e.unwrapped.state for e in sim.envs]),
                spec=Unbounded(shape=(4,), dtype=torch.float32),
            ),
            InitTracker(),
            RewardSum(),
        ),
    )
