"""torchrl-dcrl: Dual Critic Reinforcement Learning (NeurIPS 2024) as TorchRL components."""

from torchrl_dcrl.objectives import DualCriticA2CLoss, DualCriticLoss, DualCriticPPOLoss, DualGAE

__version__ = "0.1.0"
__all__ = ["DualCriticA2CLoss", "DualCriticLoss", "DualCriticPPOLoss", "DualGAE", "__version__"]
