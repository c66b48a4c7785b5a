"""Schedules of DCRL's beta: constant, linear or cosine in frames, and an adaptive rule.

A schedule gives the base weight ``beta`` of the standard advantage for each batch; DCRL's
clipping rule (eq. 3, ``beta_t = beta`` where ``A_std_t > 0``, else 0) still applies on top.
Pass one as ``beta`` to :class:`~torchrl_dcrl.DualGAE` or :class:`~torchrl_dcrl.DualCriticLoss`
and tell the estimator the frame count with ``DualGAE.set_frames`` before each batch. Every
schedule is an ``nn.Module`` whose state (the adaptive rule's running moments) is saved with the
loss's ``state_dict``.

The adaptive rule (docs/algorithm.md, "An adaptive beta"): ``A_orc`` and ``A_std`` are two
estimates of the same advantage, ``X = A + e_x`` and ``Y = A + e_y``. The convex combination
``(1 - b) X + b Y`` has the smallest variance at

    ``b* = Cov(X, X - Y) / Var(X - Y)``

(set the derivative of ``(1-b)^2 Var X + b^2 Var Y + 2 b (1-b) Cov(X, Y)`` to zero). The common
part ``A`` cancels from ``X - Y``, so the batch's spread of true advantages does not bias the
estimate (when ``A`` is uncorrelated with the errors), and the weight is the regression slope of
``X`` on ``X - Y``.
"""

from __future__ import annotations

import math

import torch
from torch import nn

__all__ = ["AdaptiveBeta", "BetaSchedule", "ConstantBeta", "CosineBeta", "LinearBeta"]


def _check(name: str, value: float) -> float:
    value = float(value)
    if not 0.0 <= value <= 1.0:
        raise ValueError(f"{name} must lie in [0, 1], got {value}")
    return value


class BetaSchedule(nn.Module):
    """The base beta for a batch, from the frame count and (optionally) its advantages.

    Subclasses implement :meth:`forward`; ``value`` holds the last beta returned.
    """

    def __init__(self, initial: float) -> None:
        super().__init__()
        self.register_buffer("value", torch.tensor(_check("beta", initial), dtype=torch.float64))

    def forward(
        self, frames: int, oracle_advantage: torch.Tensor, standard_advantage: torch.Tensor
    ) -> float:
        """Return the base beta in [0, 1] for a batch collected up to ``frames``."""
        raise NotImplementedError

    def __call__(self, frames, oracle_advantage=None, standard_advantage=None) -> float:
        """The beta for this batch, also kept in ``value``."""
        beta = float(super().__call__(int(frames), oracle_advantage, standard_advantage))
        self.value.fill_(beta)
        return beta


class ConstantBeta(BetaSchedule):
    """The paper's rule: the same beta throughout.

    Examples:
        >>> ConstantBeta(0.5)(10_000)
        0.5
    """

    def __init__(self, beta: float = 0.5) -> None:
        super().__init__(beta)
        self.beta = float(beta)

    def forward(self, frames, oracle_advantage, standard_advantage) -> float:
        """``beta``."""
        return self.beta


class LinearBeta(BetaSchedule):
    """From ``start`` to ``end`` linearly over ``frames`` frames, then ``end``.

    Examples:
        >>> schedule = LinearBeta(0.0, 0.8, frames=1000)
        >>> [schedule(f) for f in (0, 250, 1000, 5000)]
        [0.0, 0.2, 0.8, 0.8]
    """

    def __init__(self, start: float, end: float, frames: int) -> None:
        start, end = _check("start", start), _check("end", end)
        if frames < 1:
            raise ValueError(f"frames must be >= 1, got {frames}")
        super().__init__(start)
        self.start, self.end, self.frames = start, end, frames

    def _progress(self, frames: int) -> float:
        return min(1.0, max(0.0, frames / self.frames))

    def forward(self, frames, oracle_advantage, standard_advantage) -> float:
        """``start + (end - start) * min(1, frames / total)``."""
        return self.start + (self.end - self.start) * self._progress(frames)


class CosineBeta(LinearBeta):
    """From ``start`` to ``end`` along a half cosine over ``frames`` frames, then ``end``.

    Examples:
        >>> schedule = CosineBeta(0.0, 1.0, frames=1000)
        >>> [round(schedule(f), 3) for f in (0, 250, 500, 1000)]
        [0.0, 0.146, 0.5, 1.0]
    """

    def forward(self, frames, oracle_advantage, standard_advantage) -> float:
        """``end + (start - end) * (1 + cos(pi * min(1, frames / total))) / 2``."""
        progress = self._progress(frames)
        return self.end + (self.start - self.end) * 0.5 * (1 + math.cos(math.pi * progress))


class AdaptiveBeta(BetaSchedule):
    """The minimum-variance weight of the two advantage estimates, clipped to ``[low, high]``.

    Per batch it measures, over every step, the covariance of ``X = A_orc`` with
    ``D = A_orc - A_std`` and the variance of ``D``, smooths both with an exponential moving
    average (``momentum``; the first batch is taken as it is), and returns
    ``clip(Cov(X, D) / Var(D), low, high)``. When ``Var(D)`` is zero (the two estimates agree)
    the previous beta is kept.

    Args:
        low: smallest beta returned.
        high: largest beta returned.
        momentum: weight of the past in the moving averages, in [0, 1).
        initial: beta before the first batch.

    Examples:
        >>> import torch
        >>> torch.manual_seed(0)  # doctest: +ELLIPSIS
        <torch._C.Generator object at ...>
        >>> a = torch.randn(10_000)
        >>> a_orc = a + 0.5 * torch.randn(10_000)   # error variance 0.25
        >>> a_std = a + 1.0 * torch.randn(10_000)   # error variance 1: weight 0.25 / 1.25
        >>> round(AdaptiveBeta(momentum=0.0)(0, a_orc, a_std), 1)
        0.2
    """

    def __init__(
        self, low: float = 0.0, high: float = 1.0, momentum: float = 0.9, initial: float = 0.5
    ) -> None:
        low, high = _check("low", low), _check("high", high)
        super().__init__(initial)
        self.low, self.high = low, high
        if low > high:
            raise ValueError(f"low {low} must not exceed high {high}")
        if not 0.0 <= momentum < 1.0:
            raise ValueError(f"momentum must lie in [0, 1), got {momentum}")
        self.momentum = float(momentum)
        self.register_buffer("cov", torch.zeros((), dtype=torch.float64))
        self.register_buffer("var", torch.zeros((), dtype=torch.float64))
        self.register_buffer("batches", torch.zeros((), dtype=torch.int64))

    @torch.no_grad()
    def forward(self, frames, oracle_advantage, standard_advantage) -> float:
        """``clip(EMA Cov(X, X - Y) / EMA Var(X - Y), low, high)`` with ``X = A_orc``."""
        if oracle_advantage is None or standard_advantage is None:
            raise ValueError("AdaptiveBeta needs the batch's oracle and standard advantages")
        x = oracle_advantage.detach().double().flatten()
        d = x - standard_advantage.detach().double().flatten()
        if x.numel() < 2:
            return float(self.value)
        x, d = x - x.mean(), d - d.mean()
        cov, var = (x * d).mean(), (d * d).mean()
        keep = self.momentum if self.batches > 0 else 0.0
        self.cov.mul_(keep).add_((1 - keep) * cov)
        self.var.mul_(keep).add_((1 - keep) * var)
        self.batches += 1
        if float(self.var) <= 1e-12:
            return float(self.value)
        return min(self.high, max(self.low, float(self.cov / self.var)))
