"""Environment steps per second for MiniGrid through this library's path, against the raw env.

    python benchmarks/env_throughput.py [--env MiniGrid-DoorKey-5x5-v0] [--num-envs 16]

Prints the median of several repeats for: MiniGrid's own vector env without the state, the
gymnasium vector env with the privileged full grid (random actions, manual partial resets),
``make_env`` stepped with TorchRL's ``step_and_maybe_reset``, and a TorchRL ``Collector`` with
a random policy.
"""

from __future__ import annotations

import argparse
import statistics
import time

import gymnasium as gym
import numpy as np
import torch
from gymnasium.vector import AutoresetMode, SyncVectorEnv
from torchrl.collectors import Collector
from torchrl.envs.utils import RandomPolicy

from torchrl_dcrl.envs import make_env
from torchrl_dcrl.envs.minigrid import make_single_minigrid


def plain(env_id: str, num_envs: int, view: int, steps: int) -> float:
    return _vector_rate(lambda: gym.make(env_id, agent_view_size=view), num_envs, steps)


def raw(env_id: str, num_envs: int, view: int, steps: int) -> float:
    return _vector_rate(lambda: make_single_minigrid(env_id, view, None), num_envs, steps)


def _vector_rate(make, num_envs: int, steps: int) -> float:
    env = SyncVectorEnv([make] * num_envs, autoreset_mode=AutoresetMode.DISABLED)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    start = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(rng.integers(0, 7, num_envs))
        done = terminated | truncated
        if done.any():
            env.reset(options={"reset_mask": done})
    return steps * num_envs / (time.perf_counter() - start)


def ours(env_id: str, num_envs: int, view: int, steps: int) -> float:
    env = make_env(env_id, num_envs=num_envs, agent_view_size=view)
    td = env.reset()
    start = time.perf_counter()
    for _ in range(steps):
        td["action"] = env.action_spec.rand()
        _, td = env.step_and_maybe_reset(td)
    return steps * num_envs / (time.perf_counter() - start)


def collector(env_id: str, num_envs: int, view: int, steps: int) -> float:
    env = make_env(env_id, num_envs=num_envs, agent_view_size=view)
    frames = steps * num_envs
    col = Collector(
        env, RandomPolicy(env.action_spec), frames_per_batch=frames // 4, total_frames=frames
    )
    start = time.perf_counter()
    for _ in col:
        pass
    col.shutdown()
    return frames / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="MiniGrid-DoorKey-5x5-v0")
    parser.add_argument("--num-envs", type=int, default=16)
    parser.add_argument("--agent-view-size", type=int, default=7)
    parser.add_argument("--steps", type=int, default=500, help="vector steps per repeat")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    torch.set_num_threads(1)
    print(
        f"{args.env}, {args.num_envs} envs, view {args.agent_view_size}, "
        f"{args.steps} vector steps x {args.repeats} repeats (median)"
    )
    results = {}
    for name, fn in [
        ("MiniGrid alone (no state)", plain),
        ("raw gymnasium vector env", raw),
        ("make_env (TorchRL)", ours),
        ("Collector, random policy", collector),
    ]:
        rates = [
            fn(args.env, args.num_envs, args.agent_view_size, args.steps)
            for _ in range(args.repeats)
        ]
        results[name] = statistics.median(rates)
        print(f"  {name:28s} {results[name]:8.0f} steps/s")
    base = results["raw gymnasium vector env"]
    print(f"  TorchRL path keeps {results['make_env (TorchRL)'] / base:.0%} of the raw rate")


if __name__ == "__main__":
    main()
