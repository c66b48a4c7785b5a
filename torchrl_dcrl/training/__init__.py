"""The shared training loop of the recipes, importable to compose runs in Python."""

from torchrl_dcrl.training.agent import Agent, build_agent
from torchrl_dcrl.training.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from torchrl_dcrl.training.config import (
    ALGORITHMS,
    ConfigError,
    TrainConfig,
    a2c_defaults,
    env_kwargs,
    parse_args,
    ppo_defaults,
)
from torchrl_dcrl.training.evaluation import evaluate, load_trained_actor
from torchrl_dcrl.training.loop import main, read_summary, train, update

__all__ = [
    "ALGORITHMS",
    "Agent",
    "CheckpointError",
    "ConfigError",
    "TrainConfig",
    "a2c_defaults",
    "build_agent",
    "env_kwargs",
    "evaluate",
    "load_trained_actor",
    "load_checkpoint",
    "main",
    "parse_args",
    "read_summary",
    "ppo_defaults",
    "save_checkpoint",
    "train",
    "update",
]
