"""The recipes' defaults: PPO (rl-starter-files'), A2C (the DCRL authors'), continuous control.

Each returns the settings that replace :class:`~torchrl_dcrl.training.TrainConfig`'s defaults,
with ``overrides`` laid over them (an unknown name is an error naming the closest field).
"""

from __future__ import annotations

import difflib
from dataclasses import fields
from typing import Any

from torchrl_dcrl.training.config import ConfigError, TrainConfig

__all__ = ["a2c_defaults", "control_defaults", "ppo_defaults"]


def ppo_defaults(**overrides: Any) -> dict[str, Any]:
    """rl-starter-files' PPO: 16 envs x 128 steps, 4 epochs, minibatch 256, Adam 1e-3.

    Args:
        **overrides: settings that replace or extend the defaults.

    Examples:
        >>> TrainConfig(**ppo_defaults(steps_per_env=32), env="MiniGrid-Empty-5x5-v0").steps_per_env
        32
    """
    return _with(
        {
            "objective": "ppo",
            "optimizer": "adam",
            "lr": 1e-3,
            "steps_per_env": 128,
            "epochs": 4,
            "minibatch_size": 256,
            "lmbda": 0.95,
        },
        overrides,
    )


def a2c_defaults(**overrides: Any) -> dict[str, Any]:
    """The DCRL authors' A2C: 16 envs x 8 steps, RMSprop 1e-3, lambda 1.

    Args:
        **overrides: settings that replace or extend the defaults.

    Examples:
        >>> TrainConfig(**a2c_defaults(lr=7e-4), env="MiniGrid-Empty-5x5-v0").lr
        0.0007
    """
    return _with(
        {
            "objective": "a2c",
            "optimizer": "rmsprop",
            "lr": 1e-3,
            "steps_per_env": 8,
            "epochs": 1,
            "lmbda": 1.0,
            "sequence_length": 8,
        },
        overrides,
    )


def control_defaults(**overrides: Any) -> dict[str, Any]:
    """PPO for continuous control, after TorchRL's MuJoCo PPO, adapted to recurrent slices.

    TorchRL's ``sota-implementations/ppo/config_mujoco.yaml``: 2,048 frames a batch, 10
    epochs, Adam 3e-4, gamma 0.99, GAE lambda 0.95, clip 0.2, no entropy bonus, critic weight
    0.25. Here the batch is 16 envs x 128 steps, cut into slices of 16 steps for the LSTMs, and
    a minibatch holds 512 frames (32 slices) instead of 64: 40 optimizer steps an update
    instead of 320, which is what this machine's learner affords (docs/training.md,
    "Continuous control"). The advantage is standardized per minibatch (CleanRL's, SB3's).

    Args:
        **overrides: settings that replace or extend the defaults.

    Examples:
        >>> TrainConfig(**control_defaults(), env="Pendulum-P-v1").epochs
        10
    """
    return _with(
        {
            **ppo_defaults(),
            "lr": 3e-4,
            "epochs": 10,
            "minibatch_size": 512,
            "sequence_length": 16,
            "entropy_coeff": 0.0,
            "critic_coeff": 0.25,
            "normalize_advantage": True,
        },
        overrides,
    )


def _with(defaults: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    names = {f.name for f in fields(TrainConfig)}
    unknown = [k for k in overrides if k not in names]
    if unknown:
        close = difflib.get_close_matches(unknown[0], names, n=1)
        hint = f"did you mean {close[0]!r}?" if close else f"TrainConfig's fields: {sorted(names)}"
        raise ConfigError(f"unknown setting {unknown[0]!r}: {hint}")
    return {**defaults, **overrides}
