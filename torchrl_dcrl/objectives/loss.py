"""``DualCriticLoss``: actor and two critics trained from the dual advantage (PPO or A2C)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import ProbabilisticTensorDictSequential, TensorDictModuleBase
from tensordict.utils import NestedKey
from torchrl.objectives import LossModule
from torchrl.objectives.utils import ValueEstimators, distance_loss
from torchrl.objectives.value import ValueEstimatorBase

from torchrl_dcrl.objectives.functional import check_unit_interval
from torchrl_dcrl.objectives.schedules import BetaSchedule
from torchrl_dcrl.objectives.value import CRITICS, DualGAE, recurrent_state_keys

__all__ = ["DualCriticLoss"]

OBJECTIVES = ("ppo", "a2c")
CRITIC_LOSSES = ("l1", "l2", "smooth_l1")


def explained_variance(prediction: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """``1 - Var[target - prediction] / Var[target]`` over all entries (1 is a perfect critic)."""
    eps = torch.finfo(target.dtype).eps
    return 1 - (target - prediction).var(correction=0) / (target.var(correction=0) + eps)


class DualCriticLoss(LossModule):
    """The DCRL loss: a policy term on the dual advantage plus one regression per critic.

    ``L = L_policy(A_dual) - c_ent H(pi) + c_v (L_orc + L_std)`` (eq. 6-7 of docs/algorithm.md),
    where ``L_policy`` is PPO's clipped surrogate (``objective="ppo"``) or the A2C policy
    gradient (``objective="a2c"``), each critic regresses on its own lambda-return, and the
    advantage comes from a :class:`~torchrl_dcrl.DualGAE` run on the batch when it is not
    already there. The output holds ``loss_objective``, ``loss_entropy``,
    ``loss_critic_oracle`` and ``loss_critic_standard`` (sum them to train) and diagnostics:
    ``entropy``, ``beta_applied_fraction`` (steps whose ``A_std`` passed the clip), ``beta_mean``,
    ``explained_variance_<critic>``, and for PPO ``clip_fraction`` and ``kl_approx``.

    Either critic may be None, for the single-critic baselines: recurrent actor-critic
    (standard ``V(h)`` only), UAAC (oracle ``V(h, s)`` only), asymmetric AC (oracle slot holding
    ``V(s)``). The loss then trains that critic alone on its plain GAE.

    Gradients: the advantage and the targets are detached, so the policy and entropy terms
    reach only the actor and each critic term only its own critic. The networks are held as
    ordinary submodules (not TorchRL's functional parameters): ``loss.parameters()`` is what an
    optimizer needs. As every TorchRL loss in 0.15, ``forward`` runs in recurrent mode, so LSTM
    networks process ``[B, T]`` sequences from their stored initial state, resetting at
    ``is_init``.

    Args:
        actor_network: a probabilistic actor (``get_dist``), e.g. a ``ProbabilisticActor``.
        oracle_critic_network: the critic writing ``oracle_value``, or None.
        standard_critic_network: the critic writing ``standard_value``, or None.
        beta: weight of the standard advantage in [0, 1] (0.5 in the paper; 0 is UAAC).
        clip_beta: DCRL's clipping rule; ``False`` is the constant-beta ablation.
        objective: ``"ppo"`` or ``"a2c"``.
        clip_epsilon: PPO's ratio clip.
        entropy_coeff: weight of the entropy bonus.
        critic_coeff: weight of each critic's loss.
        loss_critic_type: ``"l2"``, ``"l1"`` or ``"smooth_l1"``.
        normalize_advantage: standardize the dual advantage over the batch.
        reduction: ``"mean"``, ``"sum"`` or ``"none"`` for the ``loss_*`` terms.
        min_sequence_length: with recurrent networks, the shortest time dimension a batch may
            have; a ``[N]`` batch of single frames, or a shorter one, raises (the LSTMs would
            restart from their stored states at every frame). 1 allows one-step slices.
        samples_mc_entropy: for a policy whose entropy has no closed form (``TanhNormal``,
            continuous actions), the reparameterized samples of its Monte-Carlo estimate
            ``-E[log pi(a | h)]``, as TorchRL's PPO losses estimate it.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from tensordict.nn import TensorDictModule
        >>> from torch import nn
        >>> from torchrl.modules import OneHotCategorical, ProbabilisticActor
        >>> from torchrl_dcrl import DualCriticLoss
        >>> actor = ProbabilisticActor(
        ...     TensorDictModule(nn.Linear(3, 2), ["observation"], ["logits"]),
        ...     in_keys=["logits"], distribution_class=OneHotCategorical, return_log_prob=True)
        >>> oracle = TensorDictModule(nn.Linear(5, 1), ["state"], ["oracle_value"])
        >>> standard = TensorDictModule(nn.Linear(3, 1), ["observation"], ["standard_value"])
        >>> loss = DualCriticLoss(actor, oracle, standard, beta=0.5)
        >>> B, T = 4, 8
        >>> data = TensorDict({"observation": torch.randn(B, T, 3), "state": torch.randn(B, T, 5),
        ...     "next": {"observation": torch.randn(B, T, 3), "state": torch.randn(B, T, 5),
        ...              "reward": torch.randn(B, T, 1),
        ...              "done": torch.zeros(B, T, 1, dtype=torch.bool),
        ...              "terminated": torch.zeros(B, T, 1, dtype=torch.bool)}}, [B, T])
        >>> with torch.no_grad():
        ...     data = actor(data)
        >>> out = loss(data)
        >>> total = sum(v for k, v in out.items() if k.startswith("loss_"))
        >>> total.backward()
        >>> sorted(k for k in out.keys() if k.startswith("loss_"))
        ['loss_critic_oracle', 'loss_critic_standard', 'loss_entropy', 'loss_objective']
    """

    @dataclass
    class _AcceptedKeys:
        """Tensordict keys of :class:`DualCriticLoss`, renameable with ``set_keys``.

        Attributes:
            advantage: the dual advantage; computed by the value estimator when absent.
                Defaults to ``"advantage"``.
            oracle_advantage: the oracle critic's GAE. Defaults to ``"oracle_advantage"``.
            standard_advantage: the standard critic's GAE. Defaults to ``"standard_advantage"``.
            oracle_value: written by the oracle critic. Defaults to ``"oracle_value"``.
            standard_value: written by the standard critic. Defaults to ``"standard_value"``.
            oracle_value_target: the oracle critic's regression target.
                Defaults to ``"oracle_value_target"``.
            standard_value_target: the standard critic's regression target.
                Defaults to ``"standard_value_target"``.
            dual_beta: the per-step beta written by the estimator. Defaults to ``"dual_beta"``.
            action: the action taken. Defaults to ``"action"``.
            sample_log_prob: the log-probability of the action when it was taken (PPO).
                Defaults to ``"action_log_prob"``.
            reward: read under ``"next"``. Defaults to ``"reward"``.
            done: read under ``"next"``. Defaults to ``"done"``.
            terminated: read under ``"next"``. Defaults to ``"terminated"``.
        """

        advantage: NestedKey = "advantage"
        oracle_advantage: NestedKey = "oracle_advantage"
        standard_advantage: NestedKey = "standard_advantage"
        oracle_value: NestedKey = "oracle_value"
        standard_value: NestedKey = "standard_value"
        oracle_value_target: NestedKey = "oracle_value_target"
        standard_value_target: NestedKey = "standard_value_target"
        dual_beta: NestedKey = "dual_beta"
        action: NestedKey = "action"
        sample_log_prob: NestedKey = "action_log_prob"
        reward: NestedKey = "reward"
        done: NestedKey = "done"
        terminated: NestedKey = "terminated"

    default_keys = _AcceptedKeys
    default_value_estimator = DualGAE
    _schedulable_buffers = frozenset({"entropy_coeff", "critic_coeff", "clip_epsilon"})
    # Keys shared with DualGAE, forwarded to it by set_keys.
    _estimator_keys = tuple(DualGAE._AcceptedKeys.__dataclass_fields__)

    def __init__(
        self,
        actor_network: ProbabilisticTensorDictSequential,
        oracle_critic_network: TensorDictModuleBase | None = None,
        standard_critic_network: TensorDictModuleBase | None = None,
        *,
        beta: float | BetaSchedule = 0.5,
        clip_beta: bool = True,
        objective: Literal["ppo", "a2c"] = "ppo",
        clip_epsilon: float = 0.2,
        entropy_coeff: float = 0.01,
        critic_coeff: float = 0.5,
        loss_critic_type: str = "l2",
        normalize_advantage: bool = False,
        reduction: str = "mean",
        min_sequence_length: int = 2,
        samples_mc_entropy: int = 1,
    ) -> None:
        if actor_network is None or not hasattr(actor_network, "get_dist"):
            raise TypeError(
                "actor_network must be a probabilistic TensorDict module with get_dist (e.g. a "
                f"ProbabilisticActor), got {type(actor_network).__name__}"
            )
        if oracle_critic_network is None and standard_critic_network is None:
            raise ValueError("DualCriticLoss needs at least one critic network")
        if objective not in OBJECTIVES:
            raise ValueError(f"objective must be one of {OBJECTIVES}, got {objective!r}")
        if loss_critic_type not in CRITIC_LOSSES:
            raise ValueError(
                f"loss_critic_type must be one of {CRITIC_LOSSES}, got {loss_critic_type!r}"
            )
        if reduction not in ("mean", "sum", "none"):
            raise ValueError(f"reduction must be 'mean', 'sum' or 'none', got {reduction!r}")
        if not isinstance(beta, BetaSchedule):
            check_unit_interval("beta", beta)
        if not clip_epsilon > 0:
            raise ValueError(f"clip_epsilon must be > 0, got {clip_epsilon}")
        if min_sequence_length < 1:
            raise ValueError(f"min_sequence_length must be >= 1, got {min_sequence_length}")
        if samples_mc_entropy < 1:
            raise ValueError(f"samples_mc_entropy must be >= 1, got {samples_mc_entropy}")
        super().__init__()
        self.min_sequence_length = min_sequence_length
        self.samples_mc_entropy = samples_mc_entropy
        self.actor_network = actor_network
        self.oracle_critic_network = oracle_critic_network
        self.standard_critic_network = standard_critic_network
        self.critics = tuple(c for c in CRITICS if self.critic_network(c) is not None)
        # what each recurrent network reads of its state (checked on every batch, found once)
        self._recurrent_states = {
            name if name == "actor" else f"{name} critic": recurrent_state_keys(network)
            for name, network in self.networks.items()
        }
        self.objective = objective
        self.loss_critic_type = loss_critic_type
        self.normalize_advantage = normalize_advantage
        self.reduction = reduction
        self._beta = beta
        self.clip_beta = clip_beta
        self.register_coeff_buffer("clip_epsilon", clip_epsilon)
        self.register_coeff_buffer("entropy_coeff", entropy_coeff)
        self.register_coeff_buffer("critic_coeff", critic_coeff)

    @property
    def functional(self) -> bool:
        """False: the networks are plain submodules, called with their own parameters."""
        return False

    def critic_network(self, critic: str) -> TensorDictModuleBase | None:
        """The network of ``critic`` (``"oracle"`` or ``"standard"``), or None."""
        return getattr(self, f"{critic}_critic_network")

    @property
    def networks(self) -> dict[str, TensorDictModuleBase]:
        """The networks this loss trains by role: ``"actor"``, then each critic it has.

        The names are those of the loss terms and diagnostics (``loss_critic_oracle``):
        ``"oracle"`` for ``V(h, s)`` (or ``V(s)``), ``"standard"`` for ``V(h)``.
        """
        return {"actor": self.actor_network, **{c: self.critic_network(c) for c in self.critics}}

    @property
    def in_keys(self) -> list[NestedKey]:
        """What the loss reads, its value estimator's inputs included."""
        keys = self.tensor_keys
        in_keys = list(self.actor_network.in_keys) + [keys.action]
        if self.objective == "ppo":
            in_keys.append(keys.sample_log_prob)
        for critic in self.critics:
            in_keys += list(self.critic_network(critic).in_keys)
        in_keys += self.value_estimator.in_keys
        return list(dict.fromkeys(in_keys))

    @property
    def out_keys(self) -> list[str]:
        """The loss terms and diagnostics ``forward`` returns."""
        out = ["loss_objective", "loss_entropy", "entropy", "beta_applied_fraction", "beta_mean"]
        if len(self.critics) == 2:
            out.append("beta")
        for critic in self.critics:
            out += [f"loss_critic_{critic}", f"explained_variance_{critic}"]
        if self.objective == "ppo":
            out += ["clip_fraction", "kl_approx"]
        return out

    def make_value_estimator(self, value_type=None, **hyperparams) -> DualCriticLoss:
        """Build the value estimator: a :class:`DualGAE` over this loss's critics by default.

        Args:
            value_type: None, ``DualGAE`` or ``ValueEstimators.GAE`` (TorchRL's name, an alias
                here) to build a DualGAE from ``hyperparams`` (defaults:
                ``gamma=0.99, lmbda=0.95`` and the loss's ``beta`` and ``clip_beta``), or a
                ready :class:`~torchrl.objectives.value.ValueEstimatorBase` instance.
            **hyperparams: passed to :class:`DualGAE`.

        Returns:
            self.
        """
        if isinstance(value_type, ValueEstimatorBase):
            self._value_estimator = value_type
        elif value_type in (None, DualGAE, ValueEstimators.GAE):  # GAE: what a TorchRL user types
            hyperparams = {
                "gamma": 0.99,
                "lmbda": 0.95,
                "beta": self._beta,
                "clip_beta": self.clip_beta,
                **hyperparams,
            }
            self._value_estimator = DualGAE.for_loss(self, **hyperparams)
        else:
            raise ValueError(
                "DualCriticLoss supports DualGAE (or ValueEstimators.GAE, its alias) or an "
                f"estimator instance, got {value_type!r}"
            )
        self.value_type = type(self._value_estimator)
        self._forward_value_estimator_keys()
        return self

    def _forward_value_estimator_keys(self, **kwargs) -> None:
        estimator = getattr(self, "_value_estimator", None)
        if estimator is not None:
            fields = estimator._AcceptedKeys.__dataclass_fields__
            estimator.set_keys(
                **{k: getattr(self.tensor_keys, k) for k in self._estimator_keys if k in fields}
            )

    def _critic_loss(self, critic: str, tensordict: TensorDictBase) -> tuple[torch.Tensor, ...]:
        keys = self.tensor_keys
        network = self.critic_network(critic)
        value_key = getattr(keys, f"{critic}_value")
        target_key = getattr(keys, f"{critic}_value_target")
        target = tensordict.get(target_key, None)
        if target is None:
            raise KeyError(
                f"the {critic} critic's target {target_key!r} is missing: run a DualGAE on the "
                "batch first, or drop the advantage key so that the loss runs it"
            )
        value = network(tensordict.select(*network.in_keys, strict=False)).get(value_key, None)
        if value is None:
            raise KeyError(
                f"the {critic} critic does not write {value_key!r}; its out_keys are "
                f"{network.out_keys}"
            )
        target = target.detach()
        loss = self.critic_coeff * distance_loss(target, value, self.loss_critic_type)
        return loss, explained_variance(value.detach(), target)

    def entropy(self, dist: torch.distributions.Distribution) -> torch.Tensor:
        """The policy's entropy per step: closed form where ``dist`` has one, else estimated.

        The estimate is ``-mean log pi(a)`` over ``samples_mc_entropy`` reparameterized
        samples, so its gradient reaches the actor alone, as the closed form's does.
        """
        try:
            return dist.entropy()
        except NotImplementedError:
            sample = dist.rsample((self.samples_mc_entropy,))
            return -dist.log_prob(sample).mean(0)

    def _check_sequences(self, tensordict: TensorDictBase) -> None:
        """Recurrent networks need ``[B, T]`` sequences with every recurrent state recorded."""
        states = self._recurrent_states
        recurrent = [name for name, keys in states.items() if keys]
        if not recurrent:
            return
        shape = list(tensordict.batch_size)
        if len(shape) < 2 or shape[-1] < self.min_sequence_length:
            raise ValueError(
                f"DualCriticLoss: batch_size {shape} is not [B, T] sequences of at least "
                f"{self.min_sequence_length} steps, but the {', '.join(recurrent)} are recurrent: "
                "on single frames each LSTM restarts from its stored state at every frame and "
                "learns no memory. Take minibatches of whole slices (a TensorDictReplayBuffer "
                "over batch.reshape(-1, T), as torchrl_dcrl.training.slice_buffer does), not "
                "batch.reshape(-1)[idx]; min_sequence_length=1 allows one-step slices"
            )
        present = set(tensordict.keys(True))
        if "is_init" not in present:
            raise KeyError(
                "DualCriticLoss: the batch has no 'is_init', which the recurrent networks reset "
                "on: add torchrl.envs.InitTracker() to the env's transforms"
            )
        for name, keys in states.items():
            missing = [k for k in keys if k not in present]
            if not missing:
                continue
            if name == "actor":
                fix = (
                    "the env that collected it lacks the actor's TensorDictPrimer: "
                    "env.append_transform(torchrl_dcrl.modules.recurrent_primers(actor)) (or "
                    "Collector(..., auto_register_policy_transforms=True)); without it the actor "
                    "acted with no memory"
                )
            else:
                fix = (
                    "record the critics' states on each collected batch with "
                    "torchrl_dcrl.modules.RecordRecurrentStates(oracle_critic, standard_critic)"
                )
            raise KeyError(f"DualCriticLoss: the batch has no {missing} for the {name}; {fix}")

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Compute the loss terms and diagnostics on a ``[*B, T]`` batch.

        Args:
            tensordict: collector output holding the actor's and critics' inputs, the action
                and (for PPO) its log-probability; the advantage and targets are computed when
                the advantage key is absent.

        Returns:
            A TensorDict of scalars (with ``reduction="none"``, per-step loss terms).
        """
        keys = self.tensor_keys
        self._check_sequences(tensordict)
        tensordict = tensordict.clone(False)
        if tensordict.get(keys.advantage, None) is None:
            self.value_estimator(tensordict)
        advantage = tensordict.get(keys.advantage).detach()
        if self.normalize_advantage and advantage.numel() > 1:
            advantage = (advantage - advantage.mean()) / advantage.std().clamp_min(1e-8)

        action = tensordict.get(keys.action, None)
        if action is None:
            raise KeyError(f"the action key {keys.action!r} is missing from the input tensordict")
        actor_in = tensordict.select(*self.actor_network.in_keys, strict=False)
        dist = self.actor_network.get_dist(actor_in)
        log_prob = dist.log_prob(action)
        if log_prob.shape != advantage.shape[:-1]:
            raise ValueError(
                f"the policy's log-probability has shape {tuple(log_prob.shape)} but the advantage "
                f"{keys.advantage!r} has shape {tuple(advantage.shape)}; expected [*B, T] and "
                "[*B, T, 1]"
            )
        log_prob = log_prob.unsqueeze(-1)

        out = TensorDict()
        if self.objective == "ppo":
            prev_log_prob = tensordict.get(keys.sample_log_prob, None)
            if prev_log_prob is None:
                raise KeyError(
                    f"PPO needs the log-probability of the taken action under "
                    f"{keys.sample_log_prob!r}; the actor writes it with return_log_prob=True"
                )
            log_weight = log_prob - prev_log_prob.detach().reshape(log_prob.shape)
            bounds = (torch.log1p(-self.clip_epsilon), torch.log1p(self.clip_epsilon))
            clipped_log_weight = log_weight.clamp(*bounds)
            gain = torch.minimum(log_weight.exp() * advantage, clipped_log_weight.exp() * advantage)
            out["loss_objective"] = -gain
            with torch.no_grad():
                out["clip_fraction"] = (clipped_log_weight != log_weight).float().mean()
                out["kl_approx"] = (-log_weight).mean()
        else:
            out["loss_objective"] = -(log_prob * advantage)

        entropy = self.entropy(dist).unsqueeze(-1)
        out["loss_entropy"] = -self.entropy_coeff * entropy
        out["entropy"] = entropy.detach().mean()
        beta = tensordict.get(keys.dual_beta, None)
        if beta is not None:
            out["beta_applied_fraction"] = (beta > 0).float().mean()
            out["beta_mean"] = beta.float().mean()
        base = getattr(getattr(self, "_value_estimator", None), "beta", None)
        if isinstance(base, torch.Tensor) and len(self.critics) == 2:
            out["beta"] = base.detach().float().clone()  # the base beta in use, before the clip
        for critic in self.critics:
            loss, ev = self._critic_loss(critic, tensordict)
            out[f"loss_critic_{critic}"] = loss
            out[f"explained_variance_{critic}"] = ev

        return out.named_apply(
            lambda name, value: (
                self._reduce_loss(value, tensordict).squeeze(-1)
                if name.startswith("loss_")
                else value
            )
        )
