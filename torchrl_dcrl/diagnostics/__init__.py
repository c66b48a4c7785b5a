"""Diagnostics of the paper's claims: value spreads over ``s | h`` (Fig. 9), an exact POMDP."""

from torchrl_dcrl.diagnostics.variance import (
    ValueSpread,
    minigrid_spreads,
    plot_value_violins,
    tiger_spreads,
)

__all__ = ["ValueSpread", "minigrid_spreads", "plot_value_violins", "tiger_spreads"]
