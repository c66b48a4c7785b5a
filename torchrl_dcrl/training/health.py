"""Training health: per-network gradient clipping, head saturation, critics against MC returns.

Three things a reward curve hides (docs/training.md, "Training health"):

- one network's gradient shrinking another's step under a single global clip: the actor and
  each critic are clipped on their own (:func:`clip_grad_norms`);
- tanh heads whose units sit in their flat tails and so pass almost no gradient
  (:class:`HeadSaturation`);
- a critic that agrees with its own bootstrapped targets but not with what happened: its
  explained variance against the Monte-Carlo return of finished episodes
  (:class:`MonteCarloReturns`).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable, Mapping

import numpy as np
import torch
from torch import nn

__all__ = [
    "HEALTH_METRICS",
    "SATURATION_THRESHOLD",
    "HealthMonitor",
    "HeadSaturation",
    "MonteCarloReturns",
    "SaturationAlarm",
    "EntropyAlarm",
    "clip_grad_norms",
    "network_parameters",
    "parameter_groups",
    "saturation_heads",
    "tanh_heads",
]

#: A tanh unit counts as saturated where ``|pre-activation| > 2`` (its slope is below 0.071).
SATURATION_THRESHOLD = 2.0


def network_parameters(loss: nn.Module) -> dict[str, list[nn.Parameter]]:
    """The trainable parameters of each of a DualCriticLoss's ``networks``; each appears once."""
    return {
        name: [p for p in net.parameters() if p.requires_grad]
        for name, net in loss.networks.items()
    }


def parameter_groups(loss: nn.Module) -> dict[str, list[nn.Parameter]]:
    """The groups a per-network clip acts on: networks that share parameters are one group.

    Separate networks are a group each (``actor``, ``oracle``, ``standard``). Where networks
    share a trunk (:mod:`torchrl_dcrl.modules.shared`) a parameter can be clipped only once,
    so the networks that share any parameter form one group, named by their roles joined with
    ``_``: ``oracle_standard`` for ``--trunks critics``, ``actor_oracle_standard`` for ``all``
    (one clip over everything, as torch-ac clips its shared network).

    Examples:
        >>> from torch import nn
        >>> class Loss(nn.Module):
        ...     def __init__(self):
        ...         super().__init__()
        ...         shared = nn.Linear(2, 2)
        ...         self.networks = {"actor": nn.Linear(2, 2), "oracle": shared,
        ...                          "standard": shared}
        >>> {name: len(params) for name, params in parameter_groups(Loss()).items()}
        {'actor': 2, 'oracle_standard': 2}
    """
    groups: list[tuple[list[str], dict[int, nn.Parameter]]] = []
    for name, params in network_parameters(loss).items():
        own = {id(p): p for p in params}
        merged = [g for g in groups if own.keys() & g[1].keys()]
        for group in merged:
            groups.remove(group)
            name_list, members = group
            own.update(members)
        names = [n for group in merged for n in group[0]] + [name]
        groups.append((names, own))
    roles = list(network_parameters(loss))
    out = {}
    for names, members in groups:
        key = "_".join(sorted(names, key=roles.index))
        out[key] = list(members.values())
    return out


def saturation_heads(loss: nn.Module) -> dict[str, nn.Module]:
    """``{role: module}`` whose tanh heads :class:`HeadSaturation` watches for each network.

    A network of its own is watched whole; a critic on a shared trunk
    (:class:`~torchrl_dcrl.modules.SharedTrunk`) by its own head only, so ``oracle`` and
    ``standard`` stay two readings when the critics are one module.
    """
    from torchrl_dcrl.modules.shared import SharedTrunk

    out = {}
    for role, network in loss.networks.items():
        if isinstance(network, SharedTrunk) and role != "actor":
            value_key = getattr(loss.tensor_keys, f"{role}_value")
            out[role] = network.head(value_key)
        else:
            out[role] = network
    return out


def clip_grad_norms(
    groups: Mapping[str, list[nn.Parameter]], max_norm: float, per_network: bool = True
) -> dict[str, float]:
    """Clip gradients and return each network's gradient norm before clipping.

    With ``per_network`` each group is clipped to ``max_norm`` on its own, so a large critic
    gradient never scales down the actor's step; otherwise one clip over all groups together
    (what ``torch.nn.utils.clip_grad_norm_(loss.parameters(), ...)`` does).

    Returns:
        ``{name: norm}`` per group and ``"total"``, the norm over all of them (all before
        clipping).
    """
    limit = max_norm if per_network else math.inf  # math.inf: measure without clipping
    norms = {
        name: float(torch.nn.utils.clip_grad_norm_(params, limit)) if params else 0.0
        for name, params in groups.items()
    }
    total = math.sqrt(sum(n * n for n in norms.values()))
    if not per_network:
        every = [p for params in groups.values() for p in params]
        torch.nn.utils.clip_grads_with_norm_(every, max_norm, torch.tensor(total))
    return {**norms, "total": total}


def tanh_heads(network: nn.Module) -> list[nn.Linear]:
    """The linear layers that feed a ``Tanh`` inside ``network`` (the heads' hidden layers)."""
    found = []
    for module in network.modules():
        if isinstance(module, nn.Sequential):
            layers = list(module)
            for before, after in zip(layers, layers[1:], strict=False):
                if isinstance(before, nn.Linear) and isinstance(after, nn.Tanh):
                    found.append(before)
    return found


class HeadSaturation:
    """Share of saturated tanh units in named networks' heads, measured by forward hooks.

    While the context is open, every forward pass through a head adds its count of units with
    ``|pre-activation| > threshold``; :meth:`fractions` gives the share per network since the
    last :meth:`fractions` call.

    Args:
        networks: ``{name: network}``; each network's tanh heads are found by
            :func:`tanh_heads` (a network without one is left out).
        threshold: the saturation threshold on the pre-activation.

    Examples:
        >>> import torch
        >>> from torch import nn
        >>> head = nn.Sequential(nn.Linear(1, 2), nn.Tanh())
        >>> with torch.no_grad():
        ...     _ = head[0].weight.copy_(torch.tensor([[1.0], [10.0]]))
        ...     _ = head[0].bias.zero_()
        >>> meter = HeadSaturation({"critic": head})
        >>> with meter:
        ...     _ = head(torch.ones(4, 1))
        >>> meter.fractions()
        {'critic': 0.5}
    """

    def __init__(
        self, networks: Mapping[str, nn.Module], threshold: float = SATURATION_THRESHOLD
    ) -> None:
        self.heads = {name: tanh_heads(net) for name, net in networks.items() if net is not None}
        self.heads = {name: heads for name, heads in self.heads.items() if heads}
        self.threshold = threshold
        self._counts = {name: [0, 0] for name in self.heads}
        self._handles: list = []

    def _hook(self, name: str):
        def record(module, inputs, output):
            with torch.no_grad():
                counts = self._counts[name]
                counts[0] += int((output.abs() > self.threshold).sum())
                counts[1] += output.numel()

        return record

    def __enter__(self) -> HeadSaturation:
        for name, heads in self.heads.items():
            self._handles += [head.register_forward_hook(self._hook(name)) for head in heads]
        return self

    def __exit__(self, *exc) -> None:
        for handle in self._handles:
            handle.remove()
        self._handles.clear()

    def fractions(self) -> dict[str, float]:
        """Saturated share per network since the last call (networks not run are left out)."""
        out = {name: hits / total for name, (hits, total) in self._counts.items() if total}
        self._counts = {name: [0, 0] for name in self.heads}
        return out


class SaturationAlarm:
    """Says once per network when its head stays saturated for ``patience`` updates in a row.

    Examples:
        >>> alarm = SaturationAlarm(share=0.5, patience=2)
        >>> alarm.update({"oracle": 0.9}, updates=1)
        []
        >>> alarm.update({"oracle": 0.9}, updates=2)
        ["the oracle network's tanh head has had > 50% saturated units for 2 updates (update 2)"]
        >>> alarm.update({"oracle": 0.9}, updates=3)
        []
    """

    def __init__(self, share: float = 0.5, patience: int = 10) -> None:
        self.share, self.patience = share, patience
        self.streak: dict[str, int] = {}
        self.longest: dict[str, int] = {}
        self.warnings: list[str] = []

    def update(self, fractions: Mapping[str, float], updates: int) -> list[str]:
        """Feed one update's saturation shares; return the warnings raised by it."""
        new = []
        for name, share in fractions.items():
            streak = self.streak.get(name, 0) + 1 if share > self.share else 0
            self.streak[name] = streak
            self.longest[name] = max(self.longest.get(name, 0), streak)
            if streak == self.patience:
                new.append(
                    f"the {name} network's tanh head has had > {self.share:.0%} saturated units "
                    f"for {self.patience} updates (update {updates})"
                )
        self.warnings += new
        return new


class EntropyAlarm:
    """Says once when the policy's entropy stays near 0 for ``patience`` updates in a row.

    A policy whose entropy collapsed acts deterministically and stops exploring: with a sane
    learning rate that happens, if at all, near the end of training; long before it, the run
    has usually diverged (``--lr 1000``).

    Args:
        actions: the number of discrete actions (the entropy's maximum is ``log(actions)``),
            or None to compare the entropy itself with ``share``.
        share: the entropy, as a share of its maximum, below which it counts as collapsed.
        patience: updates in a row below it before the warning.

    Examples:
        >>> alarm = EntropyAlarm(actions=7, patience=2)
        >>> alarm.update(0.001, updates=1, frames=128, total_frames=1000)
        []
        >>> alarm.update(0.001, updates=2, frames=256, total_frames=1000)[0][:52]
        "the policy's entropy has been below 1% of its maximu"
    """

    def __init__(self, actions: int | None = None, share: float = 0.01, patience: int = 10):
        self.floor = share * (math.log(actions) if actions and actions > 1 else 1.0)
        self.share, self.patience = share, patience
        self.streak = 0
        self.warnings: list[str] = []

    def update(self, entropy: float, updates: int, frames: int, total_frames: int) -> list[str]:
        """Feed one update's mean entropy; return the warning raised by it, if any."""
        self.streak = self.streak + 1 if entropy < self.floor else 0
        if self.streak != self.patience:
            return []
        line = (
            f"the policy's entropy has been below {self.share:.0%} of its maximum for "
            f"{self.patience} updates (update {updates}, {frames} of {total_frames} frames, "
            f"entropy {entropy:.4f}): the policy has collapsed to a deterministic one, "
            "usually a diverged run (check --lr, --max-grad-norm, --entropy-coeff)"
        )
        self.warnings.append(line)
        return [line]


class MonteCarloReturns:
    """Each critic's values paired with the discounted return its episode actually produced.

    Fed every batch in order (``[envs, T]``, the same envs in the same rows), it keeps each
    env's running episode, and when an episode ends (terminated or truncated: the return is
    what the episode produced, nothing is bootstrapped) pairs every step's value
    ``V(x_t)`` with ``G_t = sum_k gamma^k r_{t+k}``. :meth:`explained_variance` is
    ``1 - Var[G - V] / Var[G]`` over the last ``window`` pairs: a critic that merely agrees with
    its own bootstrapped targets cannot score well on it. A value comes from the parameters of
    the update whose batch held that step.

    Args:
        gamma: the discount the critics are trained with.
        window: pairs kept per critic.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> mc = MonteCarloReturns(gamma=0.5)
        >>> batch = TensorDict({
        ...     "standard_value": torch.tensor([[[1.0], [2.0]]]),
        ...     ("next", "reward"): torch.tensor([[[0.0], [1.0]]]),
        ...     ("next", "done"): torch.tensor([[[False], [True]]]),
        ... }, batch_size=[1, 2])
        >>> mc.add(batch, ["standard"])
        >>> list(mc.pairs["standard"])
        [(1.0, 0.5), (2.0, 1.0)]
    """

    def __init__(self, gamma: float, window: int = 4096) -> None:
        self.gamma, self.window = gamma, window
        self.pairs: dict[str, deque] = {}
        self._open: dict[int, list[tuple[np.ndarray, float]]] = {}

    def reset(self) -> None:
        """Forget the running episodes (the envs were reset); the pairs stay."""
        self._open.clear()

    def add(self, batch, critics: Iterable[str]) -> None:
        """Add a ``[envs, T]`` batch holding ``<critic>_value`` and the next reward and done."""
        critics = list(critics)
        values = np.stack(
            [batch[f"{c}_value"].reshape(batch.shape).detach().cpu().numpy() for c in critics], -1
        )  # [envs, T, critics]
        rewards = batch["next", "reward"].reshape(batch.shape).detach().cpu().numpy()
        dones = batch["next", "done"].reshape(batch.shape).cpu().numpy()
        for critic in critics:
            self.pairs.setdefault(critic, deque(maxlen=self.window))
        for env in range(batch.shape[0]):
            episode = self._open.setdefault(env, [])
            for t in range(batch.shape[1]):
                episode.append((values[env, t], float(rewards[env, t])))
                if dones[env, t]:
                    self._close(episode, critics)
                    episode.clear()

    def _close(self, episode: list[tuple[np.ndarray, float]], critics: list[str]) -> None:
        ret, out = 0.0, []
        for value, reward in reversed(episode):
            ret = reward + self.gamma * ret
            out.append((value, ret))
        for value, ret in reversed(out):
            for i, critic in enumerate(critics):
                self.pairs[critic].append((float(value[i]), ret))

    def explained_variance(self, critic: str, min_pairs: int = 100) -> float | None:
        """``1 - Var[G - V] / Var[G]`` over the kept pairs, None with fewer than ``min_pairs``."""
        pairs = self.pairs.get(critic)
        if pairs is None or len(pairs) < min_pairs:
            return None
        values, returns = np.asarray(pairs).T
        spread = returns.var()
        return float(1 - (returns - values).var() / spread) if spread > 0 else None


#: Metrics summarized under ``"health"`` in summary.json (docs/training.md, "Training health").
HEALTH_METRICS = ("grad_norm", "saturation_", "mc_explained_variance_", "entropy")


class HealthMonitor:
    """A run's training health: each critic against Monte-Carlo returns, the alarms, a history.

    :meth:`observe` takes each batch (with the values the update wrote) and the update's
    metrics, and returns the metrics with each critic's Monte-Carlo explained variance added,
    and the warnings this update raised (a head saturated for too long, a collapsed policy).
    :meth:`summary` is what summary.json keeps under ``"health"``.

    Args:
        gamma: the critics' discount.
        critics: the critics whose values the batches hold (``"oracle"``, ``"standard"``).
        actions: the number of discrete actions (the entropy's maximum); None for continuous
            actions, whose entropy has no floor to fall to (a narrow Gaussian's is negative),
            so no collapse is watched for.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> monitor = HealthMonitor(gamma=0.5, critics=["standard"], actions=7)
        >>> batch = TensorDict({
        ...     "standard_value": torch.tensor([[[1.0], [2.0]]]),
        ...     ("next", "reward"): torch.tensor([[[0.0], [1.0]]]),
        ...     ("next", "done"): torch.tensor([[[False], [True]]]),
        ... }, batch_size=[1, 2])
        >>> metrics, warnings = monitor.observe(
        ...     batch, {"entropy": 1.9}, updates=1, frames=2, total_frames=100)
        >>> metrics, warnings, monitor.summary()["degenerate"]
        ({'entropy': 1.9}, [], False)
    """

    def __init__(self, gamma: float, critics, actions: int | None = None) -> None:
        self.critics = tuple(critics)
        self.returns = MonteCarloReturns(gamma)
        self.saturation = SaturationAlarm()
        self.entropy = EntropyAlarm(actions) if actions else None
        #: each health metric's value at every update, in order
        self.history: dict[str, list[float]] = {}

    def reset(self) -> None:
        """The envs were reset (a new collection): forget the episodes under way."""
        self.returns.reset()

    def observe(
        self,
        batch,
        metrics: dict[str, float],
        *,
        updates: int,
        frames: int,
        total_frames: int,
    ) -> tuple[dict[str, float], list[str]]:
        """Take one update's batch and metrics; return the new metrics and the warnings.

        The new metrics are ``metrics`` and each critic's Monte-Carlo explained variance.
        """
        out = dict(metrics)
        self.returns.add(batch, self.critics)  # the values the update wrote
        for critic in self.critics:
            ev = self.returns.explained_variance(critic)
            if ev is not None:
                out[f"mc_explained_variance_{critic}"] = ev
        for key, value in out.items():
            if key.startswith(HEALTH_METRICS):
                self.history.setdefault(key, []).append(value)
        saturation = {
            k.removeprefix("saturation_"): v for k, v in out.items() if k.startswith("saturation_")
        }
        warnings = self.saturation.update(saturation, updates)
        if "entropy" in out and self.entropy is not None:
            warnings += self.entropy.update(out["entropy"], updates, frames, total_frames)
        return out, warnings

    def summary(self) -> dict:
        """What summary.json keeps under ``"health"``.

        Per health metric of this training segment its mean and its mean over the last 10 %,
        the longest saturated streaks, the warnings, and whether the run is degenerate.
        """
        out: dict = {}
        for key, values in sorted(self.history.items()):
            tail = values[-max(1, len(values) // 10) :]
            out[key] = {"mean": float(np.mean(values)), "final": float(np.mean(tail))}
        out["longest_saturated_streak"] = dict(self.saturation.longest)
        entropy = self.entropy.warnings if self.entropy is not None else []
        out["warnings"] = list(self.saturation.warnings) + list(entropy)
        # degenerate: the policy collapsed, or a head stayed saturated (docs/training.md)
        out["degenerate"] = bool(out["warnings"])
        return out
