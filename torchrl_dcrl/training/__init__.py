"""The shared training loop of the recipes, importable to compose runs in Python.

The layers, bottom up (docs/architecture.md): ``config`` (one dataclass, its command line),
``agent`` (which networks a method trains, its schedules), ``collection`` (envs, collectors,
recorded critic states), ``learner`` (the update), ``health``, ``checkpoint``, ``faults``,
``logs`` and ``summary`` (what watches and keeps a run), ``loop`` (the run), ``cli``.
"""

from torchrl_dcrl.training.agent import Agent, build_agent
from torchrl_dcrl.training.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from torchrl_dcrl.training.cli import main, parse_args
from torchrl_dcrl.training.config import ALGORITHMS, ConfigError, TrainConfig, env_kwargs
from torchrl_dcrl.training.defaults import a2c_defaults, control_defaults, ppo_defaults
from torchrl_dcrl.training.evaluation import evaluate, load_trained_actor
from torchrl_dcrl.training.learner import update
from torchrl_dcrl.training.loop import train
from torchrl_dcrl.training.summary import read_summary

__all__ = [
    "ALGORITHMS",
    "Agent",
    "CheckpointError",
    "ConfigError",
    "TrainConfig",
    "a2c_defaults",
    "build_agent",
    "control_defaults",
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
