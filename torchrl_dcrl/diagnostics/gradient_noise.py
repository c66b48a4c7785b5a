"""How noisy the actor's gradient is under each advantage a two-critic run can form (T2, measured).

DCRL's case against UAAC (T2) is variance: the dual advantage mixes ``V(h)`` into the oracle
critic's, so the part of ``V(h, s)`` that varies over the states of one history reaches the
actor ``(1 - beta)`` times as strongly. Whether that makes the actor's gradient any less noisy
on a given env is an empirical question, because the spread over ``s | h`` is one source of
noise among several (the rewards, the actions sampled, the critics' errors) and is zero on an
env whose state is a function of its history.

:func:`advantage_gradient_noise` answers it for a trained run with both critics. It plays the
run's actor, forms the three advantages from the run's own critics on the same frames (the
oracle's: UAAC's advantage; the standard critic's: the recurrent baseline's; the dual one:
DCRL's), and for each computes the actor's gradient on every minibatch, exactly as the run's
update would take its first step (same minibatches, same advantage standardization, PPO ratio
1). Only the advantage differs between the three, so their :class:`GradientNoise` compare the
estimators and nothing else.
"""

from __future__ import annotations

import copy
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import torch
from tensordict import TensorDictBase

from torchrl_dcrl.diagnostics.variance import load_two_critic_run
from torchrl_dcrl.training.collection import collect_batches
from torchrl_dcrl.training.health import network_parameters
from torchrl_dcrl.training.learner import minibatches, slice_buffer

__all__ = [
    "ADVANTAGES",
    "AdvantageNoise",
    "GradientNoise",
    "actor_gradients",
    "advantage_gradient_noise",
    "snr_difference",
]

ADVANTAGES = ("oracle", "dual", "standard")
"""The advantages compared: UAAC's (oracle critic), DCRL's (dual), the recurrent baseline's."""


@dataclass
class GradientNoise:
    """Minibatch gradients of one estimator: their mean, spread and signal-to-noise ratio.

    ``noise`` is the unbiased ``E||g - E g||^2`` over minibatches, ``signal`` the unbiased
    ``||E g||^2`` (``||mean||^2 - noise / count``), so a pure-noise estimator has a signal near
    zero however few minibatches there are.

    Examples:
        >>> noise = GradientNoise.of(torch.tensor([[1.0, 0.0], [3.0, 0.0]]))
        >>> noise.mean.tolist(), noise.noise, noise.signal, noise.snr
        ([2.0, 0.0], 2.0, 3.0, 1.5)
    """

    mean: torch.Tensor
    noise: float
    count: int

    @classmethod
    def of(cls, gradients: torch.Tensor) -> GradientNoise:
        """From ``[minibatches, parameters]`` gradients (at least two minibatches)."""
        if gradients.ndim != 2 or gradients.shape[0] < 2:
            raise ValueError(
                f"need [minibatches >= 2, parameters] gradients, got shape {tuple(gradients.shape)}"
            )
        gradients = gradients.double()
        mean = gradients.mean(0)
        noise = float(((gradients - mean) ** 2).sum(1).sum() / (gradients.shape[0] - 1))
        return cls(mean, noise, gradients.shape[0])

    @property
    def signal(self) -> float:
        """Unbiased ``||E g||^2``."""
        return float(self.mean @ self.mean) - self.noise / self.count

    @property
    def snr(self) -> float:
        """``signal / noise``: above 1 when one minibatch's gradient points the mean's way."""
        return self.signal / self.noise if self.noise > 0 else float("inf")

    def cosine(self, other: GradientNoise) -> float:
        """Cosine between the two estimators' mean gradients."""
        return float(
            self.mean @ other.mean / (self.mean.norm() * other.mean.norm()).clamp_min(1e-30)
        )


def snr_difference(
    a: torch.Tensor, b: torch.Tensor, *, resamples: int = 500, seed: int = 0
) -> tuple[float, float, float]:
    """SNR of ``a`` minus SNR of ``b``, paired minibatch gradients, and its 95 % bootstrap interval.

    Row ``i`` of both is the same minibatch, so the minibatches are resampled together.

    Returns:
        ``(difference, low, high)``.

    Examples:
        >>> g = torch.tensor([[1.0, 0.0], [3.0, 0.0], [2.0, 1.0]])
        >>> snr_difference(g, g, resamples=20)
        (0.0, 0.0, 0.0)
    """
    if a.shape != b.shape:
        raise ValueError(
            f"paired gradients need one shape, got {tuple(a.shape)} and {tuple(b.shape)}"
        )
    generator = torch.Generator().manual_seed(seed)
    count = a.shape[0]
    draws = []
    for _ in range(resamples):
        rows = torch.randint(count, (count,), generator=generator)
        if len(set(rows.tolist())) > 1:  # a draw of one minibatch repeated has no spread
            draws.append(GradientNoise.of(a[rows]).snr - GradientNoise.of(b[rows]).snr)
    low, high = torch.tensor(draws, dtype=torch.float64).quantile(
        torch.tensor([0.025, 0.975], dtype=torch.float64)
    )
    return GradientNoise.of(a).snr - GradientNoise.of(b).snr, float(low), float(high)


@dataclass
class AdvantageNoise:
    """One run's three estimators on the same frames, and how their advantages relate."""

    gradients: dict[str, GradientNoise]
    correlation: float
    """Pearson correlation of the oracle and standard advantages over all frames."""
    clip_share: float
    """Share of frames with a positive standard advantage (where the clip lets beta act)."""
    frames: int
    dual_gain: tuple[float, float, float]
    """The dual estimator's SNR minus the oracle's, and its 95 % interval (snr_difference)."""

    def table_row(self, name: str) -> str:
        """One row of :data:`TABLE_HEADER`'s table."""
        g = self.gradients
        gain, low, high = self.dual_gain
        return (
            f"| {name} | {g['oracle'].snr:.4f} | {g['dual'].snr:.4f} | {g['standard'].snr:.4f} | "
            f"{gain:+.4f} [{low:+.4f}, {high:+.4f}] | {g['dual'].noise / g['oracle'].noise:.3f} | "
            f"{g['dual'].cosine(g['oracle']):.3f} | {self.correlation:.3f} | "
            f"{self.clip_share:.2f} |"
        )


TABLE_HEADER = (
    "| run | SNR oracle (UAAC) | SNR dual (DCRL) | SNR standard | SNR dual - oracle [95 %] "
    "| noise dual / oracle | cos(dual, oracle) | corr(A_orc, A_std) | A_std > 0 |\n"
    + "|---" * 9
    + "|"
)


def actor_gradients(loss, minibatches: Iterable[TensorDictBase], advantage_key) -> torch.Tensor:
    """The actor's gradient of ``loss`` on each minibatch with ``advantage_key`` as advantage.

    Args:
        loss: a :class:`~torchrl_dcrl.objectives.DualCriticLoss`.
        minibatches: each holding what ``loss`` reads and the key ``advantage_key``.
        advantage_key: the advantage to put in the loss's advantage slot.

    Returns:
        ``[minibatches, actor parameters]``, the gradient of the loss's objective term alone.
    """
    params = network_parameters(loss)["actor"]
    rows = []
    for minibatch in minibatches:
        td = minibatch.clone(False)
        td.set(loss.tensor_keys.advantage, minibatch.get(advantage_key))
        objective = loss(td)["loss_objective"]
        grads = torch.autograd.grad(objective, params, allow_unused=True)
        flat = [
            (torch.zeros_like(p) if g is None else g).reshape(-1)
            for p, g in zip(params, grads, strict=True)
        ]
        rows.append(torch.cat(flat))
    return torch.stack(rows)


def advantage_gradient_noise(
    run_dir: str | Path, *, batches: int = 8, seed: int = 0
) -> AdvantageNoise:
    """Measure the three advantages' actor-gradient noise on a trained two-critic run.

    Plays the checkpoint's actor (sampling) for ``batches`` of the run's batches on envs seeded
    with ``seed``, computes the advantages with the run's estimator (its beta, its clip) and
    takes every batch's minibatches once, as the first epoch of an update would.

    Args:
        run_dir: a run with ``V(h)`` and ``V(h, s)`` (``--algo dcrl`` or ``dcrl_noclip``).
        batches: how many of the run's batches to collect.
        seed: the envs' seed.

    Raises:
        ValueError: the run lacks one of the critics, or ``batches`` is below 1.
    """
    if batches < 1:
        raise ValueError(f"batches must be at least 1, got {batches}")
    config, agent = load_two_critic_run(run_dir)
    loss = agent.loss
    agent.advance(config.total_frames)  # a beta schedule's end value
    keys = loss.value_estimator.tensor_keys
    slots = {
        "oracle": keys.oracle_advantage,
        "dual": keys.advantage,
        "standard": keys.standard_advantage,
    }
    one_pass = copy.copy(config)
    one_pass.epochs, one_pass.collector = 1, "single"
    rows = {kind: [] for kind in ADVANTAGES}
    oracle, standard = [], []
    buffer = slice_buffer(one_pass) if config.objective == "ppo" else None
    frames = 0
    for batch in collect_batches(one_pass, agent, batches * config.frames_per_batch, seed):
        with torch.no_grad():
            loss.value_estimator(batch)
        frames += batch.numel()
        oracle.append(batch.get(slots["oracle"]).reshape(-1))
        standard.append(batch.get(slots["standard"]).reshape(-1))
        parts = list(minibatches(batch, one_pass, buffer))
        for kind in ADVANTAGES:
            rows[kind].append(actor_gradients(loss, parts, slots[kind]))
    oracle_all, standard_all = torch.cat(oracle).double(), torch.cat(standard).double()
    correlation = float(torch.corrcoef(torch.stack([oracle_all, standard_all]))[0, 1])
    gradients = {kind: torch.cat(rows[kind]) for kind in ADVANTAGES}
    return AdvantageNoise(
        {kind: GradientNoise.of(g) for kind, g in gradients.items()},
        correlation,
        float((standard_all > 0).double().mean()),
        frames,
        snr_difference(gradients["dual"], gradients["oracle"], seed=seed),
    )
