"""The learner: the optimizer, PPO's slices of a batch, and one update with per-network clips."""

from __future__ import annotations

import math
from collections.abc import Iterator

import torch
from tensordict import TensorDictBase
from torchrl.data import LazyTensorStorage, SamplerWithoutReplacement, TensorDictReplayBuffer

from torchrl_dcrl.training.agent import Agent
from torchrl_dcrl.training.config import TrainConfig
from torchrl_dcrl.training.faults import NonFiniteError
from torchrl_dcrl.training.health import (
    HeadSaturation,
    clip_grad_norms,
    parameter_groups,
    saturation_heads,
)

__all__ = ["make_optimizer", "minibatches", "slice_buffer", "update"]


def make_optimizer(config: TrainConfig, params) -> torch.optim.Optimizer:
    """``config.optimizer`` over ``params``: RMSprop (the authors' A2C) or fused Adam (PPO)."""
    if config.optimizer == "rmsprop":
        return torch.optim.RMSprop(
            params, lr=config.lr, alpha=config.rmsprop_alpha, eps=config.optimizer_eps, foreach=True
        )
    # fused: one kernel for the whole step over all tensors (on the CPU too, since PyTorch 2.4);
    # DCRL PPO's 64 tensors: 0.46-0.47 ms a step, 1.36-1.60 with foreach (update_cost.py)
    return torch.optim.Adam(params, lr=config.lr, eps=config.optimizer_eps, fused=True)


def slice_buffer(config: TrainConfig) -> TensorDictReplayBuffer:
    """The replay buffer PPO's minibatches come from: one batch of slices, without replacement.

    Minibatches hold ``minibatch_size // sequence_length`` slices; one buffer serves every
    update of a run (TorchRL logs each new storage's initialization).
    """
    return TensorDictReplayBuffer(
        storage=LazyTensorStorage(config.frames_per_batch // config.sequence_length),
        sampler=SamplerWithoutReplacement(),
        batch_size=max(1, config.minibatch_size // config.sequence_length),
    )


def minibatches(
    batch: TensorDictBase, config: TrainConfig, buffer: TensorDictReplayBuffer | None = None
) -> Iterator[TensorDictBase]:
    """The minibatches of one update, in order: A2C the whole batch; PPO ``epochs`` passes.

    PPO cuts the ``[envs, T]`` batch into slices of ``sequence_length`` steps (each starts from
    the recurrent states recorded at its first step), puts them in a TorchRL replay buffer
    (:func:`slice_buffer`: ``LazyTensorStorage``, ``SamplerWithoutReplacement``; ``buffer`` is
    emptied and reused if given) and draws each epoch's shuffled minibatches of whole slices
    from it, as TorchRL's PPO examples do. Every slice appears once per epoch.
    """
    if config.objective == "a2c":
        yield batch
        return
    envs, steps = batch.shape
    length = config.sequence_length
    slices = batch.reshape(envs, steps // length, length).reshape(-1, length)
    if buffer is None:
        buffer = slice_buffer(config)
    buffer.empty()
    buffer.extend(slices)
    for _ in range(config.epochs):
        yield from buffer


def update(
    agent: Agent,
    optimizer: torch.optim.Optimizer,
    batch: TensorDictBase,
    config: TrainConfig,
    buffer: TensorDictReplayBuffer | None = None,
) -> dict[str, float]:
    """One update on a fresh ``[envs, T]`` batch: advantages once, then the optimizer steps.

    The advantages are computed with the parameters the update starts from; then one
    optimizer step per minibatch of :func:`minibatches`. Each network's gradient is clipped on
    its own (``config.grad_clip``; networks that share a trunk are clipped as one group,
    :func:`~torchrl_dcrl.training.health.parameter_groups`); the metrics hold each group's
    norm before clipping (``grad_norm_<network>``) and the share of saturated units in each
    network's tanh head (``saturation_<network>``, docs/training.md).

    Returns:
        The mean of every loss term and diagnostic over the optimizer steps.

    Raises:
        NonFiniteError: a loss term, a gradient or (after the steps) a parameter is not
            finite; the message names which.
    """
    loss = agent.loss
    with torch.no_grad():
        loss.value_estimator(batch)  # the dual advantage, before any step
    # only what the loss reads: indexing minibatches out of every recorded entry costs time
    batch = batch.select(*loss.in_keys, *loss.value_estimator.out_keys, "is_init", strict=False)
    groups = parameter_groups(loss)  # networks that share a trunk are one group
    saturation = HeadSaturation(saturation_heads(loss))
    per_network = config.grad_clip == "per_network"
    sums: dict[str, float] = {}
    count = 0
    with saturation:
        for minibatch in minibatches(batch, config, buffer):
            out = loss(minibatch)
            terms = {k: v for k, v in out.items() if k.startswith("loss_")}
            total = sum(terms.values())
            if not torch.isfinite(total):
                bad = [
                    f"{k} = {float(v.detach())}" for k, v in terms.items() if not torch.isfinite(v)
                ]
                raise NonFiniteError(f"non-finite loss term {', '.join(bad)}")
            optimizer.zero_grad(set_to_none=True)
            total.backward()
            norms = clip_grad_norms(groups, config.max_grad_norm, per_network=per_network)
            bad = [name for name, n in norms.items() if name != "total" and not math.isfinite(n)]
            if bad:
                raise NonFiniteError(f"non-finite gradient of the {', '.join(bad)} network")
            optimizer.step()
            metrics = {key: value.item() for key, value in out.items()}
            metrics["grad_norm"] = norms.pop("total")
            metrics.update({f"grad_norm_{name}": norm for name, norm in norms.items()})
            for key, value in metrics.items():
                sums[key] = sums.get(key, 0.0) + value
            count += 1
    for name, params in groups.items():
        if not all(bool(torch.isfinite(p).all()) for p in params):
            raise NonFiniteError(f"non-finite parameters in the {name} network after the steps")
    means = {key: value / count for key, value in sums.items()}
    means.update({f"saturation_{k}": v for k, v in saturation.fractions().items()})
    return means
