"""sb3-contrib's RecurrentPPO on MiniGrid, with the same CNN and widths as ours.

    python benchmarks/peers/sb3_peer.py --frames 30000

MiniGrid's image goes through the MiniGrid CNN (SB3's NatureCNN needs 36x36 inputs), then
SB3's LSTM (64) and 64-unit tanh heads. Prints one JSON line like the other peers.
"""

import argparse
import json
import time

import gymnasium as gym
import minigrid  # noqa: F401
import numpy as np
import torch
from minigrid.wrappers import ImgObsWrapper
from sb3_contrib import RecurrentPPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor
from torch import nn


class MiniGridCNN(BaseFeaturesExtractor):
    def __init__(self, observation_space, features_dim=64):
        super().__init__(observation_space, features_dim)
        n, m = observation_space.shape[1:]  # SB3 hands images over channel-first
        self.conv = nn.Sequential(
            nn.Conv2d(3, 16, 2), nn.ReLU(), nn.MaxPool2d(2),
            nn.Conv2d(16, 32, 2), nn.ReLU(), nn.Conv2d(32, 64, 2), nn.ReLU(), nn.Flatten(),
        )  # fmt: skip
        size = ((n - 1) // 2 - 2) * ((m - 1) // 2 - 2) * 64
        self.linear = nn.Sequential(nn.Linear(size, features_dim), nn.ReLU())

    def forward(self, obs):
        return self.linear(self.conv(obs.float()))


class Clock(BaseCallback):
    """Times the rollouts and updates after the first one (start-up excluded)."""

    def __init__(self):
        super().__init__()
        self.start, self.start_frames, self.returns = None, 0, []

    def _on_rollout_start(self):
        if self.start is None and self.num_timesteps > 0:
            self.start, self.start_frames = time.perf_counter(), self.num_timesteps

    def _on_step(self):
        for info in self.locals.get("infos", []):
            if "episode" in info:
                self.returns.append(info["episode"]["r"])
        return True


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--env", default="MiniGrid-DoorKey-5x5-v0")
    parser.add_argument("--num-envs", type=int, default=16)
    parser.add_argument("--frames", type=int, default=30_000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.manual_seed(args.seed)
    env = VecMonitor(DummyVecEnv([lambda: ImgObsWrapper(gym.make(args.env))] * args.num_envs))
    model = RecurrentPPO(
        "CnnLstmPolicy", env, n_steps=128, batch_size=256, n_epochs=4, learning_rate=1e-3,
        gamma=0.99, gae_lambda=0.95, ent_coef=0.01, vf_coef=0.5, max_grad_norm=0.5,
        clip_range=0.2, seed=args.seed, device="cpu",
        policy_kwargs={"features_extractor_class": MiniGridCNN, "lstm_hidden_size": 64,
                       "net_arch": {"pi": [64], "vf": [64]}, "activation_fn": nn.Tanh,
                       "normalize_images": False, "enable_critic_lstm": True},
    )  # fmt: skip
    clock = Clock()
    warmup = 128 * args.num_envs
    model.learn(total_timesteps=warmup + args.frames, callback=clock)
    frames = model.num_timesteps - clock.start_frames
    fps = frames / (time.perf_counter() - clock.start)
    print(
        json.dumps({"fps": fps, "frames": frames, "return": float(np.mean(clock.returns[-100:]))})
    )


if __name__ == "__main__":
    main()
