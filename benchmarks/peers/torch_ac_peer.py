"""torch-ac (the base of rl-starter-files and of the DCRL authors' code) on MiniGrid.

    python benchmarks/peers/torch_ac_peer.py --algo ppo --frames 30000

One shared actor-critic, as in rl-starter-files: the MiniGrid CNN (2x2 convs 16/32/64, one
max-pool), an LSTM memory, 64-unit tanh heads. Prints one JSON line: frames/s (after a warm-up
update) and the mean return of the last episodes.
"""

import argparse
import json
import time

import gymnasium as gym
import minigrid  # noqa: F401
import numpy as np
import torch
import torch_ac
from torch import nn
from torch.distributions import Categorical


class ACModel(nn.Module, torch_ac.RecurrentACModel):
    def __init__(self, obs_space, n_actions, memory_size=64):
        super().__init__()
        n, m = obs_space["image"].shape[:2]
        self.image_conv = nn.Sequential(
            nn.Conv2d(3, 16, 2), nn.ReLU(), nn.MaxPool2d(2),
            nn.Conv2d(16, 32, 2), nn.ReLU(), nn.Conv2d(32, 64, 2), nn.ReLU(),
        )  # fmt: skip
        self.embedding_size = ((n - 1) // 2 - 2) * ((m - 1) // 2 - 2) * 64
        self.memory_rnn = nn.LSTMCell(self.embedding_size, memory_size)
        self.actor = nn.Sequential(nn.Linear(memory_size, 64), nn.Tanh(), nn.Linear(64, n_actions))
        self.critic = nn.Sequential(nn.Linear(memory_size, 64), nn.Tanh(), nn.Linear(64, 1))
        self._memory = memory_size

    @property
    def memory_size(self):
        return 2 * self._memory

    def forward(self, obs, memory):
        x = self.image_conv(obs.image.permute(0, 3, 1, 2)).reshape(obs.image.shape[0], -1)
        hidden = (memory[:, : self._memory], memory[:, self._memory :])
        hidden = self.memory_rnn(x, hidden)
        embedding, memory = hidden[0], torch.cat(hidden, dim=1)
        dist = Categorical(logits=self.actor(embedding))
        return dist, self.critic(embedding).squeeze(1), memory


def preprocess(obss, device=None):
    image = torch.tensor(np.array([o["image"] for o in obss]), dtype=torch.float, device=device)
    return torch_ac.DictList({"image": image})


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--algo", choices=["ppo", "a2c"], default="ppo")
    parser.add_argument("--env", default="MiniGrid-DoorKey-5x5-v0")
    parser.add_argument("--num-envs", type=int, default=16)
    parser.add_argument("--frames", type=int, default=30_000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.manual_seed(args.seed)
    envs = [gym.make(args.env) for _ in range(args.num_envs)]
    for i, env in enumerate(envs):
        env.reset(seed=args.seed + i)
    model = ACModel(envs[0].observation_space, envs[0].action_space.n)
    if args.algo == "ppo":  # rl-starter-files' PPO defaults
        algo = torch_ac.PPOAlgo(envs, model, num_frames_per_proc=128, discount=0.99, lr=1e-3,
                                gae_lambda=0.95, entropy_coef=0.01, value_loss_coef=0.5,
                                max_grad_norm=0.5, recurrence=4, adam_eps=1e-8, clip_eps=0.2,
                                epochs=4, batch_size=256, preprocess_obss=preprocess)  # fmt: skip
    else:  # the DCRL authors' A2C settings
        algo = torch_ac.A2CAlgo(envs, model, num_frames_per_proc=8, discount=0.99, lr=1e-3,
                                gae_lambda=1.0, entropy_coef=0.01, value_loss_coef=0.5,
                                max_grad_norm=0.5, recurrence=4, rmsprop_alpha=0.99,
                                rmsprop_eps=1e-8, preprocess_obss=preprocess)  # fmt: skip
    exps, logs = algo.collect_experiences()  # warm-up update, not timed
    algo.update_parameters(exps)
    frames, returns = 0, []
    start = time.perf_counter()
    while frames < args.frames:
        exps, logs = algo.collect_experiences()
        algo.update_parameters(exps)
        frames += logs["num_frames"]
        returns += logs["return_per_episode"]
    fps = frames / (time.perf_counter() - start)
    print(json.dumps({"fps": fps, "frames": frames, "return": float(np.mean(returns[-100:]))}))


if __name__ == "__main__":
    main()
