"""torchrl-dcrl: Dual Critic Reinforcement Learning (NeurIPS 2024) as TorchRL components."""

from torchrl_dcrl.objectives import DualCriticLoss, DualGAE

__version__ = "0.1.0"
__all__ = ["DualCriticLoss", "DualGAE", "__version__"]
