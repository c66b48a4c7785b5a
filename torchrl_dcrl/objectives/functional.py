"""The DCRL equations on plain tensors.

Every function here is pure: tensors in, tensors out, no modules, no TensorDict. The equation
numbers refer to ``docs/algorithm.md``.

Shapes and conventions are those of :func:`torchrl.objectives.value.functional.
generalized_advantage_estimate`: every tensor is ``[*B, T, *F]`` with time at ``time_dim``
(default ``-2``); ``done`` cuts the GAE trace, ``terminated`` stops bootstrapping, so a step
that is done but not terminated (a truncation) still bootstraps from its next value.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import torch
from torch.compiler import is_dynamo_compiling
from torchrl.objectives.value.functional import (
    generalized_advantage_estimate as _loop_gae,
)
from torchrl.objectives.value.functional import (
    vec_generalized_advantage_estimate as _vec_gae,
)

__all__ = [
    "DualAdvantage",
    "dual_advantage",
    "dual_beta",
    "dual_generalized_advantage_estimate",
    "dual_value",
    "generalized_advantage_estimate",
]

Scalar = float | torch.Tensor


class DualAdvantage(NamedTuple):
    """What :func:`dual_generalized_advantage_estimate` returns, each ``[*B, T, *F]``.

    Attributes:
        advantage: the dual advantage ``A_dual`` (eq. 4), the policy-gradient weight.
        oracle_advantage: ``A_orc``, the GAE of the oracle critic ``V(h, s)`` (eq. 2).
        standard_advantage: ``A_std``, the GAE of the standard critic ``V(h)`` (eq. 2).
        oracle_value_target: ``G_orc = V(h, s) + A_orc``, the oracle critic's regression
            target (eq. 5).
        standard_value_target: ``G_std = V(h) + A_std`` (eq. 5).
        beta: the per-step weight ``beta_t`` actually applied to ``A_std`` (eq. 3).
    """

    advantage: torch.Tensor
    oracle_advantage: torch.Tensor
    standard_advantage: torch.Tensor
    oracle_value_target: torch.Tensor
    standard_value_target: torch.Tensor
    beta: torch.Tensor


def check_unit_interval(name: str, value: Scalar) -> None:
    """Raise ``ValueError`` naming ``name`` unless every entry of ``value`` lies in [0, 1]."""
    if isinstance(value, torch.Tensor):
        if value.numel() == 0:
            raise ValueError(f"{name} must not be empty")
        lo, hi = float(value.min()), float(value.max())
    else:
        try:
            lo = hi = float(value)
        except (TypeError, ValueError):
            raise TypeError(f"{name} must be a float or a tensor, got {value!r}") from None
    if not (0.0 <= lo and hi <= 1.0) or math.isnan(lo) or math.isnan(hi):
        shown = value if not isinstance(value, torch.Tensor) else f"a tensor in [{lo}, {hi}]"
        raise ValueError(f"{name} must lie in [0, 1], got {shown}")


def check_inputs(time_dim: int, **tensors: torch.Tensor | None) -> None:
    """Validate GAE inputs: one shape (that of ``reward``), bool masks, finite numbers.

    The finiteness check reads the values, which ``torch.compile`` cannot trace without a graph
    break; while dynamo traces it is left out (the shapes and dtypes are still checked), so a
    compiled loss that runs its estimator stays one graph.
    """
    shape = tensors["reward"].shape
    for name, tensor in tensors.items():
        if tensor is None:
            continue
        if not isinstance(tensor, torch.Tensor):
            raise TypeError(f"{name} must be a torch.Tensor, got {type(tensor).__name__}")
        if tensor.shape != shape:
            raise ValueError(
                f"{name} has shape {tuple(tensor.shape)} but reward has shape {tuple(shape)}: "
                "all inputs must share one [*B, T, *F] shape"
            )
        if name in ("done", "terminated"):
            if tensor.dtype is not torch.bool:
                raise TypeError(f"{name} must be a bool tensor, got {tensor.dtype}")
        elif not is_dynamo_compiling() and not torch.isfinite(tensor).all():
            raise ValueError(f"{name} holds NaN or infinite entries")
    if len(shape) < 2 or not -len(shape) <= time_dim < len(shape):
        raise ValueError(
            f"time_dim={time_dim} does not fit inputs of shape {tuple(shape)}: inputs must be "
            "[*B, T, *F] with at least a time and a feature dimension"
        )


def generalized_advantage_estimate(
    gamma: Scalar,
    lmbda: Scalar,
    value: torch.Tensor,
    next_value: torch.Tensor,
    reward: torch.Tensor,
    done: torch.Tensor,
    terminated: torch.Tensor | None = None,
    *,
    time_dim: int = -2,
    vectorized: bool = True,
) -> tuple[torch.Tensor, torch.Tensor]:
    """GAE of one critic (eq. 1-2): returns ``(advantage, value_target)``.

    Dispatches to TorchRL's vectorized kernel (about 3.5x faster on ``[16, 128]``) and falls
    back to its loop kernel where the vectorized one does not hold: at ``gamma * lmbda == 0``
    it returns zeros instead of the TD error, it does not take per-step gamma or lambda
    tensors, and under ``torch.compile`` it returns wrong numbers (TorchRL 0.15: off by up to
    2.0 on a ``[3, 12]`` batch whatever the backend, ``aot_eager`` included), so a compiled
    call always takes the loop kernel, as TorchRL's own ``GAE`` does (``vectorized`` is off
    while ``is_dynamo_compiling()``). Both kernels multiply gamma by an integer mask, which
    turns a Python float into a float32 tensor; gamma and lambda are therefore cast to the
    values' dtype first, so that float64 inputs are computed in float64 throughout.

    Args:
        gamma: discount in [0, 1].
        lmbda: GAE lambda in [0, 1].
        value: ``V(x_t)``.
        next_value: ``V(x_{t+1})``, the value of the observation that followed step t (for a
            truncated step, the final observation, not the reset one).
        reward: ``r_t``.
        done: end of trajectory after step t (cuts the trace).
        terminated: end of the episode after step t (stops bootstrapping); ``done`` if None.
        time_dim: the time dimension.
        vectorized: allow the vectorized kernel (False: always the loop kernel).

    Examples:
        >>> import torch
        >>> v, r = torch.zeros(1, 3, 1), torch.ones(1, 3, 1)
        >>> done = torch.tensor([False, False, True]).view(1, 3, 1)
        >>> adv, target = generalized_advantage_estimate(1.0, 1.0, v, v, r, done)
        >>> adv.flatten().tolist()
        [3.0, 2.0, 1.0]
    """
    if terminated is None:
        terminated = done
    gamma = torch.as_tensor(gamma, dtype=value.dtype, device=value.device)
    lmbda = torch.as_tensor(lmbda, dtype=value.dtype, device=value.device)
    if is_dynamo_compiling() or not vectorized:
        kernel = _loop_gae
    else:
        gl = gamma * lmbda
        degenerate = float(gl.min()) == 0.0
        kernel = _loop_gae if degenerate or gl.numel() > 1 else _vec_gae
    return kernel(gamma, lmbda, value, next_value, reward, done, terminated, time_dim=time_dim)


def dual_beta(
    beta: Scalar, standard_advantage: torch.Tensor, clip_beta: bool = True
) -> torch.Tensor:
    """The per-step weight of the standard advantage (eq. 3).

    ``beta_t = beta if A_std_t > 0 else 0`` with the clip, ``beta_t = beta`` without it.

    Examples:
        >>> import torch
        >>> dual_beta(0.5, torch.tensor([[-1.0], [2.0]])).flatten().tolist()
        [0.0, 0.5]
    """
    beta = torch.as_tensor(beta, dtype=standard_advantage.dtype, device=standard_advantage.device)
    if clip_beta:
        return torch.where(standard_advantage > 0, beta, torch.zeros_like(beta))
    return beta.expand_as(standard_advantage)


def dual_advantage(
    oracle_advantage: torch.Tensor,
    standard_advantage: torch.Tensor,
    beta: Scalar,
    clip_beta: bool = True,
) -> tuple[torch.Tensor, torch.Tensor]:
    """DCRL's dual advantage from the two critics' advantages (eq. 3-4): ``(A_dual, beta_t)``.

        ``beta_t = beta if A_std_t > 0 else 0``                              (eq. 3)
        ``A_dual_t = (1 - beta_t) * A_orc_t + beta_t * A_std_t``            (eq. 4)

    Without the clip ``beta_t = beta`` everywhere. ``beta = 0`` is UAAC's advantage exactly.

    Args:
        oracle_advantage: ``A_orc``, the GAE of ``V(h, s)``.
        standard_advantage: ``A_std``, the GAE of ``V(h)``.
        beta: the base weight in [0, 1], a float or a tensor broadcastable to the advantages.
        clip_beta: apply the clipping rule of eq. 3.

    Examples:
        >>> import torch
        >>> a_orc, a_std = torch.tensor([[1.0], [1.0]]), torch.tensor([[-1.0], [3.0]])
        >>> advantage, beta_t = dual_advantage(a_orc, a_std, 0.5)
        >>> advantage.flatten().tolist(), beta_t.flatten().tolist()
        ([1.0, 2.0], [0.0, 0.5])
    """
    beta_t = dual_beta(beta, standard_advantage, clip_beta)
    return (1 - beta_t) * oracle_advantage + beta_t * standard_advantage, beta_t


def dual_value(
    oracle_value: torch.Tensor, standard_value: torch.Tensor, beta: Scalar
) -> torch.Tensor:
    """The dual value ``V_dual(h, s) = (1 - beta) V(h, s) + beta V(h)`` (eq. 8).

    Without the clip, the dual advantage is the GAE of this value; its spread over ``s | h`` is
    ``(1 - beta)`` times that of the oracle critic (T2).

    Examples:
        >>> import torch
        >>> dual_value(torch.tensor([2.0]), torch.tensor([4.0]), 0.25).item()
        2.5
    """
    return (1 - beta) * oracle_value + beta * standard_value


def dual_generalized_advantage_estimate(
    gamma: Scalar,
    lmbda: Scalar,
    beta: Scalar,
    oracle_value: torch.Tensor,
    next_oracle_value: torch.Tensor,
    standard_value: torch.Tensor,
    next_standard_value: torch.Tensor,
    reward: torch.Tensor,
    done: torch.Tensor,
    terminated: torch.Tensor | None = None,
    *,
    clip_beta: bool = True,
    time_dim: int = -2,
) -> DualAdvantage:
    """The dual advantage of DCRL from an oracle critic ``V(h, s)`` and a standard critic ``V(h)``.

    Each critic gets its own GAE over the same steps (eq. 2); the policy is weighted by

        ``A_dual_t = (1 - beta_t) * A_orc_t + beta_t * A_std_t``            (eq. 4)

    with ``beta_t`` from :func:`dual_beta` (eq. 3), as :func:`dual_advantage` mixes them.
    ``beta = 0`` is UAAC exactly; without the clip, ``A_dual`` is the GAE of
    ``V_dual = (1 - beta) V(h, s) + beta V(h)`` (GAE is linear in the values). Each critic
    regresses on its own lambda-return (eq. 5). A schedule of beta
    (:mod:`~torchrl_dcrl.objectives.schedules`) is applied by :class:`~torchrl_dcrl.DualGAE`,
    which computes the same two GAEs and calls :func:`dual_advantage` with the schedule's value.

    Args:
        gamma: discount in [0, 1].
        lmbda: GAE lambda in [0, 1].
        beta: weight of the standard critic in [0, 1]; a float or a tensor broadcastable to
            the inputs (e.g. one beta per environment).
        oracle_value: ``V(h_t, s_t)``.
        next_oracle_value: ``V(h_{t+1}, s_{t+1})``.
        standard_value: ``V(h_t)``.
        next_standard_value: ``V(h_{t+1})``.
        reward: ``r_t``.
        done: trajectory ended after step t (terminated or truncated).
        terminated: episode terminated after step t; defaults to ``done``.
        clip_beta: apply the clipping rule of eq. 3 (DCRL); ``False`` gives the constant-beta
            ablation.
        time_dim: the time dimension of every input.

    Returns:
        A :class:`DualAdvantage`.

    Raises:
        ValueError: an argument out of [0, 1], mismatched shapes or NaN/inf inputs; the
            message names the argument.
        TypeError: ``done``/``terminated`` not boolean.

    Examples:
        >>> import torch
        >>> r = torch.tensor([[[1.0], [1.0]]])
        >>> done = torch.tensor([[[False], [True]]])
        >>> v_orc, v_std = torch.zeros(1, 2, 1), torch.full((1, 2, 1), 5.0)
        >>> out = dual_generalized_advantage_estimate(
        ...     1.0, 1.0, 0.5, v_orc, v_orc, v_std, v_std, r, done)
        >>> out.oracle_advantage.flatten().tolist(), out.standard_advantage.flatten().tolist()
        ([2.0, 1.0], [-3.0, -4.0])
        >>> out.beta.flatten().tolist()  # A_std < 0: the clip keeps the oracle advantage only
        [0.0, 0.0]
        >>> out.advantage.flatten().tolist()
        [2.0, 1.0]
    """
    check_unit_interval("gamma", gamma)
    check_unit_interval("lmbda", lmbda)
    check_unit_interval("beta", beta)
    check_inputs(
        time_dim,
        reward=reward,
        oracle_value=oracle_value,
        next_oracle_value=next_oracle_value,
        standard_value=standard_value,
        next_standard_value=next_standard_value,
        done=done,
        terminated=terminated,
    )
    oracle_advantage, oracle_value_target = generalized_advantage_estimate(
        gamma, lmbda, oracle_value, next_oracle_value, reward, done, terminated, time_dim=time_dim
    )
    standard_advantage, standard_value_target = generalized_advantage_estimate(
        gamma,
        lmbda,
        standard_value,
        next_standard_value,
        reward,
        done,
        terminated,
        time_dim=time_dim,
    )
    advantage, beta_t = dual_advantage(oracle_advantage, standard_advantage, beta, clip_beta)
    return DualAdvantage(
        advantage=advantage,
        oracle_advantage=oracle_advantage,
        standard_advantage=standard_advantage,
        oracle_value_target=oracle_value_target,
        standard_value_target=standard_value_target,
        beta=beta_t,
    )
