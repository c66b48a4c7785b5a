"""DCRL objectives: the dual-advantage equations, the DualGAE estimator and the DualCriticLoss."""

from torchrl_dcrl.objectives.functional import (
    DualAdvantage,
    dual_beta,
    dual_generalized_advantage_estimate,
    generalized_advantage_estimate,
)
from torchrl_dcrl.objectives.loss import DualCriticA2CLoss, DualCriticLoss, DualCriticPPOLoss
from torchrl_dcrl.objectives.schedules import (
    AdaptiveBeta,
    BetaSchedule,
    ConstantBeta,
    CosineBeta,
    LinearBeta,
)
from torchrl_dcrl.objectives.value import CRITICS, DualGAE, critic_values

__all__ = [
    "CRITICS",
    "AdaptiveBeta",
    "BetaSchedule",
    "ConstantBeta",
    "CosineBeta",
    "LinearBeta",
    "DualAdvantage",
    "DualCriticA2CLoss",
    "DualCriticLoss",
    "DualCriticPPOLoss",
    "DualGAE",
    "critic_values",
    "dual_beta",
    "dual_generalized_advantage_estimate",
    "generalized_advantage_estimate",
]
