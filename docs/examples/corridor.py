"""Bring your own POMDP: a T-maze whose goal side is shown only at the first step.

The agent walks a corridor of ``length`` cells to a junction, then turns left or right; the
turn towards the goal pays 1, the other 0, and either ends the episode. The goal side is in
the observation at the first step only, so the actor must remember it; the privileged
``state`` (goal side and position) is what the critics may read during training. A
memoryless policy scores 0.5 at best.

    python docs/examples/corridor.py      # trains DCRL on it, then evaluates without the state
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from torchrl.envs import TransformedEnv

from torchrl_dcrl.envs import batched_privileged_env

FORWARD, LEFT, RIGHT = 0, 1, 2


class TMaze(gym.Env):
    """Observation ``[cue left, cue right, at the junction]``; state ``[goal left, position]``."""

    def __init__(self, length: int = 3, max_steps: int = 12) -> None:
        self.length, self.max_steps = length, max_steps
        self.observation_space = gym.spaces.Dict(
            observation=gym.spaces.Box(0.0, 1.0, (3,), np.float32),
            goal=gym.spaces.Box(0.0, 1.0, (2,), np.float32),
        )
        self.action_space = gym.spaces.Discrete(3)

    def _obs(self, first: bool) -> dict[str, np.ndarray]:
        cue = [self.goal_left, 1.0 - self.goal_left] if first else [0.0, 0.0]
        at_junction = float(self.position == self.length)
        return {
            "observation": np.array([*cue, at_junction], np.float32),
            "goal": np.array([self.goal_left, self.position / self.length], np.float32),
        }

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.goal_left = float(self.np_random.integers(2))
        self.position, self.steps = 0, 0
        return self._obs(first=True), {}

    def step(self, action):
        self.steps += 1
        reward, terminated = 0.0, False
        if self.position < self.length:
            self.position += int(action) == FORWARD
        elif int(action) in (LEFT, RIGHT):  # the turn at the junction ends the episode
            terminated = True
            reward = float((int(action) == LEFT) == bool(self.goal_left))
        truncated = not terminated and self.steps >= self.max_steps
        return self._obs(first=False), reward, terminated, truncated, {}


def make_tmaze(num_envs: int, seed: int) -> TransformedEnv:
    """``num_envs`` T-mazes with ``state`` (moved from the ``goal`` entry) and the bookkeeping."""
    return batched_privileged_env(TMaze, num_envs, "goal", seed=seed, device="cpu")


def main(total_frames: int = 8192, log_dir: str = "runs/tmaze") -> dict:
    from torchrl_dcrl.training import TrainConfig, evaluate, load_trained_actor, ppo_defaults, train

    config = TrainConfig(
        **ppo_defaults(num_envs=8, steps_per_env=32, sequence_length=8, minibatch_size=64),
        algo="dcrl",
        total_frames=total_frames,
        log_dir=log_dir,
        eval_episodes=0,  # evaluated below, through evaluate(env=...)
        threads=1,
    )
    summary = train(config, env=make_tmaze)
    actor, _, _ = load_trained_actor(log_dir, env=make_tmaze)
    deployed = evaluate(actor, env=make_tmaze, episodes=200, seed=123)
    print(
        f"T-maze, DCRL PPO, {summary['frames']} frames: train return "
        f"{summary['train_return']:.2f}; deployed without the state: "
        f"{deployed['eval_return']:.2f} over {deployed['episodes']} episodes"
    )
    return {"summary": summary, "deployed": deployed}


if __name__ == "__main__":
    main()
