"""The Tiger POMDP as a trainable env: how much the state reveals beyond the history, as a dial.

Two doors, a tiger behind one of them (the privileged state). Each step the agent listens,
which costs :data:`LISTEN_COST` and hears the tiger on its side with probability ``accuracy``
(else on the other), or opens a door, which ends the episode: :data:`REWARD` if the tiger is
not behind it, ``-REWARD`` if it is. An episode that has not opened a door after ``max_steps``
steps is truncated. ``accuracy`` is the dial: at 0.5 listening says nothing and the tiger's
side is all the state knows that the history does not; at 1.0 one listen tells everything.

The rewards are symmetric so that at ``accuracy`` 0.5 opening a door at once (expected 0)
beats listening (each listen costs and tells nothing), and the best number of listens grows as
the accuracy falls (:func:`optimal_listens`; docs/envs.md, "Tiger"). Ids: ``Tiger-v0`` (accuracy
0.85, the classic one) and ``Tiger-<accuracy>-v0`` (``Tiger-0.6-v0``).
"""

from __future__ import annotations

import re
from functools import cache, partial

import gymnasium as gym
import numpy as np
import torch
from torchrl.envs import TransformedEnv

from torchrl_dcrl.envs.vector import batched_privileged_env

__all__ = [
    "LISTEN",
    "LISTEN_COST",
    "REWARD",
    "TigerEnv",
    "belief",
    "make_tiger_env",
    "optimal_listens",
    "tiger_accuracy",
]

LISTEN, OPEN_LEFT, OPEN_RIGHT = 0, 1, 2
#: what a listen costs and what a door pays (or, with the tiger behind it, costs)
LISTEN_COST, REWARD = 0.05, 1.0
#: observation slots: heard the tiger on the left, on the right, nothing heard yet
HEARD_LEFT, HEARD_RIGHT, NOTHING = 0, 1, 2
_ID = re.compile(r"^Tiger-(?:(?P<accuracy>[01](?:\.\d+)?)-)?v0$")


def tiger_accuracy(env_id: str) -> float:
    """The listening accuracy an id names.

    Raises:
        ValueError: not ``Tiger-v0`` or ``Tiger-<accuracy>-v0`` with an accuracy in [0.5, 1].

    Examples:
        >>> tiger_accuracy("Tiger-v0"), tiger_accuracy("Tiger-0.6-v0")
        (0.85, 0.6)
    """
    match = _ID.match(env_id)
    if match is None:
        raise ValueError(
            f"unknown Tiger id {env_id!r}: the ids are 'Tiger-v0' (accuracy 0.85) and "
            "'Tiger-<accuracy>-v0' with an accuracy in [0.5, 1], e.g. 'Tiger-0.6-v0'"
        )
    accuracy = float(match["accuracy"]) if match["accuracy"] else 0.85
    if not 0.5 <= accuracy <= 1.0:
        raise ValueError(f"{env_id!r}: the listening accuracy must lie in [0.5, 1], got {accuracy}")
    return accuracy


class TigerEnv(gym.Env):
    """Tiger, one door-opening per episode; observation and privileged state are one-hots.

    ``observation`` (3 floats in [0, 1]): heard left, heard right, nothing heard yet (the first
    step). ``tiger`` (2 floats): the tiger's side, the privileged state.

    Args:
        accuracy: the probability that a listen hears the tiger's true side.
        max_steps: steps after which an episode that has opened no door is truncated.

    Examples:
        >>> env = TigerEnv(accuracy=1.0)
        >>> obs, _ = env.reset(seed=0)
        >>> obs["observation"].tolist()
        [0.0, 0.0, 1.0]
        >>> obs, reward, *_ = env.step(LISTEN)
        >>> bool((obs["observation"][:2] == obs["tiger"]).all()), reward  # a perfect ear
        (True, -0.05)
    """

    metadata = {"render_modes": []}

    def __init__(self, accuracy: float = 0.85, max_steps: int = 8) -> None:
        if not 0.5 <= accuracy <= 1.0:
            raise ValueError(f"accuracy must lie in [0.5, 1], got {accuracy}")
        if max_steps < 1:
            raise ValueError(f"max_steps must be >= 1, got {max_steps}")
        self.accuracy, self.max_steps = accuracy, max_steps
        self.action_space = gym.spaces.Discrete(3)
        self.observation_space = gym.spaces.Dict(
            {
                "observation": gym.spaces.Box(0.0, 1.0, (3,), np.float32),
                "tiger": gym.spaces.Box(0.0, 1.0, (2,), np.float32),
            }
        )
        self._side, self._steps = 0, 0

    def _observe(self, heard: int) -> dict:
        observation = np.zeros(3, np.float32)
        observation[heard] = 1.0
        tiger = np.zeros(2, np.float32)
        tiger[self._side] = 1.0
        return {"observation": observation, "tiger": tiger}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """A new episode: the tiger behind either door with probability 1/2."""
        super().reset(seed=seed)
        self._side, self._steps = int(self.np_random.integers(2)), 0
        return self._observe(NOTHING), {}

    def step(self, action):
        """Listen (0), open the left door (1) or the right one (2)."""
        action = int(action)
        self._steps += 1
        if action == LISTEN:
            right = self.np_random.random() < self.accuracy
            heard = self._side if right else 1 - self._side
            truncated = self._steps >= self.max_steps
            return self._observe(heard), -LISTEN_COST, False, truncated, {}
        opened = 0 if action == OPEN_LEFT else 1
        reward = -REWARD if opened == self._side else REWARD
        return self._observe(NOTHING), reward, True, False, {}


def belief(accuracy: float, heard_left: int, heard_right: int) -> float:
    """``P(tiger left | history)``: the uniform prior updated by each listen.

    Examples:
        >>> belief(0.85, 1, 0)
        0.85
        >>> belief(0.5, 3, 0)
        0.5
    """
    if accuracy == 1.0 and heard_left and heard_right:
        raise ValueError("a perfect ear cannot hear the tiger on both sides")
    left = accuracy**heard_left * (1 - accuracy) ** heard_right
    right = (1 - accuracy) ** heard_left * accuracy**heard_right
    return left / (left + right)


@cache
def optimal_listens(accuracy: float, max_steps: int = 8, gamma: float = 0.99) -> tuple:
    """The Bayes-optimal policy's value and its listens: ``(value at the start, listens)``.

    By backward induction over the belief, which after ``k`` listens depends only on
    ``heard_left - heard_right``; ``listens`` is the number the optimal policy makes before
    it opens a door when every listen agrees (ties open at once).

    Examples:
        >>> optimal_listens(0.5)  # listening tells nothing: open at once
        (0.0, 0)
        >>> optimal_listens(1.0)[1]  # one listen tells everything
        1
    """

    @cache
    def value(left: int, right: int) -> tuple[float, bool]:
        # (a perfect ear never hears both sides: that history is unreachable, its weight 0)
        b = belief(accuracy, left, right) if accuracy < 1.0 or not (left and right) else 0.5
        opened = REWARD * abs(2 * b - 1)  # open the door the tiger is less likely behind
        if left + right + 1 >= max_steps:  # a listen here would be the last step
            return max(opened, -LISTEN_COST), opened < -LISTEN_COST
        p_left = b * accuracy + (1 - b) * (1 - accuracy)  # P(hear left)
        listen = -LISTEN_COST + gamma * (
            p_left * value(left + 1, right)[0] + (1 - p_left) * value(left, right + 1)[0]
        )
        return (listen, True) if listen > opened + 1e-12 else (opened, False)

    listens = 0
    while value(listens, 0)[1] and listens < max_steps:
        listens += 1
    return value(0, 0)[0], listens


def _make_single(accuracy: float, max_steps: int) -> gym.Env:
    return TigerEnv(accuracy, max_steps)


def make_tiger_env(
    env_id: str,
    *,
    num_envs: int = 16,
    seed: int = 0,
    device: torch.device | str = "cpu",
    max_steps: int = 8,
) -> TransformedEnv:
    """A batch of Tiger envs with ``observation`` and the tiger's side as ``state``.

    Args:
        env_id: ``Tiger-v0`` or ``Tiger-<accuracy>-v0`` (:func:`tiger_accuracy`).
        num_envs: envs in the batch.
        seed: seeds env ``i`` with ``seed + i``.
        device: device of the output tensors.
        max_steps: steps after which an episode that opened no door is truncated.

    Raises:
        ValueError: a bad id or accuracy (named).

    Examples:
        >>> env = make_tiger_env("Tiger-0.6-v0", num_envs=2)
        >>> env.reset()["state"].shape
        torch.Size([2, 2])
    """
    accuracy = tiger_accuracy(env_id)
    make = partial(_make_single, accuracy, max_steps)
    return batched_privileged_env(make, num_envs, "tiger", seed=seed, device=device)
