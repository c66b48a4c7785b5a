"""DCRL's losses: actor and two critics trained from the dual advantage (PPO or A2C).

:class:`DualCriticPPOLoss` and :class:`DualCriticA2CLoss` follow TorchRL's ``ClipPPOLoss`` and
``A2CLoss`` (their option names, ``loss_critic``, ``out_keys``); :class:`DualCriticLoss`, the
class both derive from, takes ``objective="ppo"|"a2c"`` and keeps one loss term per critic
(``loss_critic_oracle``, ``loss_critic_standard``), the names this library's recipes log.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Literal

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import ProbabilisticTensorDictSequential, TensorDictModuleBase
from tensordict.utils import NestedKey
from torchrl.objectives import LossModule
from torchrl.objectives.utils import distance_loss

from torchrl_dcrl.keys import STATE_KEY
from torchrl_dcrl.modules.shared import SharedTrunk
from torchrl_dcrl.objectives.functional import check_unit_interval
from torchrl_dcrl.objectives.schedules import BetaSchedule
from torchrl_dcrl.objectives.value import (
    CRITICS,
    TORCHRL_KEY_ALIASES,
    DualGAE,
    main_critic,
    recurrent_state_keys,
    with_torchrl_names,
)

__all__ = ["DualCriticA2CLoss", "DualCriticLoss", "DualCriticPPOLoss"]

OBJECTIVES = ("ppo", "a2c")
CRITIC_LOSSES = ("l1", "l2", "smooth_l1")


def explained_variance(prediction: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """``1 - Var[target - prediction] / Var[target]`` over all entries (1 is a perfect critic)."""
    eps = torch.finfo(target.dtype).eps
    return 1 - (target - prediction).var(correction=0) / (target.var(correction=0) + eps)


def _critic_weights(
    weights: Mapping[str, float],
    oracle: TensorDictModuleBase | None,
    standard: TensorDictModuleBase | None,
) -> dict[str, float]:
    """``critic_coeff`` given as a mapping: one weight >= 0 per critic the loss has."""
    present = [c for c, net in zip(CRITICS, (oracle, standard), strict=True) if net is not None]
    for critic, weight in weights.items():
        if critic not in present:
            raise ValueError(
                f"critic_coeff names the critic {critic!r}, but the loss's critics are "
                f"{present} (one of {list(CRITICS)} with a network)"
            )
        try:
            value = None if isinstance(weight, bool) else float(weight)
        except (TypeError, ValueError):
            value = None
        if value is None or not (math.isfinite(value) and value >= 0):
            raise ValueError(
                f"critic_coeff[{critic!r}] must be a finite float >= 0, got {weight!r}"
            )
    missing = [c for c in present if c not in weights]
    if missing:
        raise ValueError(
            f"critic_coeff as a mapping needs a weight for every critic: {missing[0]!r} has none"
        )
    return {c: float(weights[c]) for c in present}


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
    reach only the actor and each critic term only its own critic; where networks share a
    trunk (:mod:`torchrl_dcrl.modules.shared`: the same module in both critic slots, or a
    critic on the actor's trunk), every term that reads the trunk reaches it, and the shared
    module runs once in the loss's pass (a DualGAE the loss runs, when the batch has no
    advantage yet, is a pass of its own, without grad). The networks are held as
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
        clip_epsilon: PPO's ratio clip, a float or an asymmetric ``(low, high)`` pair (the
            ratio is kept in ``[1 - low, 1 + high]``; then the buffers are
            ``clip_epsilon_low`` and ``clip_epsilon_high``), as ``ClipPPOLoss`` takes it.
        entropy_bonus: add the entropy term ``loss_entropy`` (``ClipPPOLoss``'s option).
        entropy_coeff: weight of the entropy bonus.
        critic_coeff: weight of each critic's loss; None is the default, 0.5 (the paper's
            value coefficient; TorchRL's default is 1.0). A mapping ``{critic: weight}`` with
            one entry per critic of the loss (``"oracle"``, ``"standard"``) weights each on
            its own, as ``ClipPPOLoss`` takes a mapping of ``entropy_coeff`` per action head;
            the buffer ``critic_coeff`` is then 1.0, a factor on every critic's weight that a
            scheduler may still change. Where the critics share a trunk, the weights set the
            two losses' mix in the trunk's gradient.
        loss_critic_type: ``"l2"`` (the paper's squared error; TorchRL's default is
            ``"smooth_l1"``), ``"l1"`` or ``"smooth_l1"``.
        clip_value: PPO's value clipping, as ``ClipPPOLoss``'s float ``clip_value``: each
            critic's new value is kept within ``clip_value`` of the value the estimator
            computed for the batch, and the larger of the clipped and unclipped errors is
            taken; ``value_clip_fraction_<critic>`` reports the clipped share. None: off.
        functional: must be False. The networks are plain submodules; to compute with other
            parameters, put them in place with ``params.to_module(loss)``.
        device: where the coefficient buffers live (the networks stay where they are).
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
            state: the privileged state, which the critics may read and the actor must not
                (checked when the loss is built and by ``set_keys``). Defaults to ``"state"``.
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
        state: NestedKey = STATE_KEY

    default_keys = _AcceptedKeys
    default_value_estimator = DualGAE
    _schedulable_buffers = frozenset(
        {"entropy_coeff", "critic_coeff", "clip_epsilon", "clip_epsilon_low", "clip_epsilon_high"}
    )
    #: False: one loss term per critic (``loss_critic_oracle``, ``loss_critic_standard``);
    #: True (TorchRL's layout): their sum ``loss_critic``, each critic's beside it, detached,
    #: as ``critic_loss_oracle`` and ``critic_loss_standard``
    torchrl_critic_terms = False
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
        clip_epsilon: float | tuple[float, float] = 0.2,
        entropy_bonus: bool = True,
        entropy_coeff: float = 0.01,
        critic_coeff: float | Mapping[str, float] | None = 0.5,
        loss_critic_type: str = "l2",
        normalize_advantage: bool = False,
        reduction: str = "mean",
        min_sequence_length: int = 2,
        samples_mc_entropy: int = 1,
        clip_value: float | None = None,
        functional: bool = False,
        device: torch.device | str | None = None,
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
        if functional:
            raise ValueError(
                "DualCriticLoss(functional=True) is not supported: the networks are plain "
                "submodules called with their own parameters; to compute with others, put "
                "them in place with params.to_module(loss) (tensordict's TensorDict.to_module)"
            )
        asymmetric = isinstance(clip_epsilon, (tuple, list))
        bounds = tuple(clip_epsilon) if asymmetric else (clip_epsilon,)
        if len(bounds) not in (1, 2) or not all(
            isinstance(b, (int, float)) and b > 0 for b in bounds
        ):
            raise ValueError(
                f"clip_epsilon must be a float > 0 or a (low, high) pair, got {clip_epsilon}"
            )
        if asymmetric and bounds[0] >= 1:
            raise ValueError(f"clip_epsilon's low bound must be < 1, got {bounds[0]}")
        if critic_coeff is None:
            critic_coeff = 0.5
        critic_weights = None
        if isinstance(critic_coeff, Mapping):
            critic_weights, critic_coeff = (
                _critic_weights(critic_coeff, oracle_critic_network, standard_critic_network),
                1.0,
            )
        if clip_value is not None and (isinstance(clip_value, bool) or not clip_value > 0):
            raise ValueError(f"clip_value must be a float > 0 or None, got {clip_value!r}")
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
        self.entropy_bonus = bool(entropy_bonus)
        self.clip_value = clip_value
        self._asymmetric_clip = asymmetric
        if asymmetric:
            self.register_coeff_buffer("clip_epsilon_low", float(bounds[0]))
            self.register_coeff_buffer("clip_epsilon_high", float(bounds[1]))
        else:
            self.register_coeff_buffer("clip_epsilon", clip_epsilon)
        self.register_coeff_buffer("entropy_coeff", entropy_coeff)
        self.register_coeff_buffer("critic_coeff", critic_coeff)
        #: each critic's own weight, a factor beside ``critic_coeff`` (None: 1 for each)
        self.critic_weights = critic_weights
        if device is not None:
            for name, buffer in list(self.named_buffers(recurse=False)):
                setattr(self, name, buffer.to(device))
        self._out_keys = None
        self._check_actor_reads_no_state()

    def _check_actor_reads_no_state(self) -> None:
        """The actor must not read the privileged state (``set_keys(state=...)`` names it)."""
        state = self.tensor_keys.state
        # Oracle Guiding's actor reads the state by design, through a mask that decays to 0
        guided = any(
            getattr(m, "reads_state_by_design", False) for m in self.actor_network.modules()
        )
        if state in self.actor_network.in_keys and not guided:
            raise ValueError(
                f"the actor reads the privileged state {state!r} (its in_keys are "
                f"{self.actor_network.in_keys}): a DCRL actor must act from the history alone; "
                "build it without the state (torchrl_dcrl.modules.observation_keys(env) leaves "
                "it out), or name the state's real key with set_keys(state=...)"
            )

    def set_keys(self, **kwargs: NestedKey) -> DualCriticLoss:
        """Rename entries (forwarded to the value estimator); TorchRL's names are accepted.

        ``value`` and ``value_target`` (``ClipPPOLoss``'s) rename the standard critic's entries,
        the oracle critic's where it is the only one; ``state`` names the privileged state,
        which the actor is checked not to read.

        Raises:
            ValueError: an unknown key, or an actor that reads the state newly named.
        """
        critic = main_critic(self.critics)
        kwargs = with_torchrl_names(kwargs, self.critics)
        fields = list(self._AcceptedKeys.__dataclass_fields__)
        unknown = [k for k in kwargs if k not in fields]
        if unknown:  # TorchRL's own message prints every dataclass field in full
            raise ValueError(
                f"{type(self).__name__}.set_keys: {unknown} are not its keys; they are {fields} "
                f"(and TorchRL's {list(TORCHRL_KEY_ALIASES)} for the {critic} critic)"
            )
        super().set_keys(**kwargs)
        self._check_actor_reads_no_state()
        return self

    def _clip_bounds(self) -> tuple[torch.Tensor, torch.Tensor]:
        """The log-ratio's bounds: ``log(1 - eps_low)`` and ``log(1 + eps_high)``."""
        if self._asymmetric_clip:
            return torch.log1p(-self.clip_epsilon_low), torch.log1p(self.clip_epsilon_high)
        return torch.log1p(-self.clip_epsilon), torch.log1p(self.clip_epsilon)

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
        """The loss terms and diagnostics ``forward`` returns (settable, as TorchRL's losses').

        ``select_out_keys(*keys)`` (tensordict's) keeps only those in the output.
        """
        if self._out_keys is not None:
            return self._out_keys
        out = ["loss_objective"]
        if self.entropy_bonus:
            out.append("loss_entropy")
        out += ["entropy", "beta_applied_fraction", "beta_mean"]
        if len(self.critics) == 2:
            out.append("beta")
        if self.torchrl_critic_terms:
            out.append("loss_critic")
        for critic in self.critics:
            term = "critic_loss" if self.torchrl_critic_terms else "loss_critic"
            out += [f"{term}_{critic}", f"explained_variance_{critic}"]
            if self.clip_value is not None:
                out.append(f"value_clip_fraction_{critic}")
        if self.objective == "ppo":
            out += ["clip_fraction", "kl_approx"]
        return out

    @out_keys.setter
    def out_keys(self, values: list[str] | None) -> None:
        self._out_keys = None if values is None else list(values)

    def make_value_estimator(self, value_type=None, **hyperparams) -> DualCriticLoss:
        """Build the value estimator: a :class:`DualGAE` over this loss's critics by default.

        Args:
            value_type: None or ``DualGAE`` to build a DualGAE from ``hyperparams`` (defaults:
                ``gamma=0.99, lmbda=0.95`` and the loss's ``beta`` and ``clip_beta``), or a
                ready :class:`DualGAE` instance. TorchRL's one-critic estimators
                (``ValueEstimators.GAE``, ``"gae"``, ``GAE``, ``TDLambda``, ...) are refused:
                they would train one critic of two.
            **hyperparams: passed to :class:`DualGAE`.

        Returns:
            self.

        Raises:
            ValueError: a value type other than DualGAE, named with the fix.
        """
        if isinstance(value_type, DualGAE):
            self._value_estimator = value_type
        elif value_type in (None, DualGAE):
            hyperparams = {
                "gamma": 0.99,
                "lmbda": 0.95,
                "beta": self._beta,
                "clip_beta": self.clip_beta,
                **hyperparams,
            }
            self._value_estimator = DualGAE.for_loss(self, **hyperparams)
        else:
            name = getattr(value_type, "name", None) or getattr(value_type, "__name__", None)
            name = name or type(value_type).__name__
            raise ValueError(
                f"{type(self).__name__} computes its advantage with DualGAE (each critic's GAE "
                f"and the dual advantage), got {name!r}: TorchRL's one-critic estimators "
                "(ValueEstimators.GAE, 'gae', GAE, TDLambda) would leave one critic without its "
                "target. Use make_value_estimator(DualGAE, gamma=..., lmbda=...), or "
                "make_value_estimator(gamma=..., lmbda=...), or pass a DualGAE instance"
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

    def _critic_values(
        self, tensordict: TensorDictBase, actor_out: TensorDictBase
    ) -> dict[str, torch.Tensor]:
        """Each critic's value of the batch, with grad; a network shared by critics runs once.

        A :class:`~torchrl_dcrl.modules.SharedTrunk` on the actor's trunk runs only its heads,
        on the trunk's features that the actor's pass wrote into ``actor_out``: the trunk then
        runs once for the policy and every value, and each loss's gradient reaches it.
        """
        outputs: dict[int, TensorDictBase] = {}
        values = {}
        for critic in self.critics:
            network = self.critic_network(critic)
            value_key = getattr(self.tensor_keys, f"{critic}_value")
            out = outputs.get(id(network))
            if out is None:
                features = getattr(network, "features_key", None)
                if (
                    isinstance(network, SharedTrunk)
                    and network.shares_trunk_with(self.actor_network)
                    and features in actor_out.keys()
                ):
                    inputs = tensordict.select(*network.heads.in_keys, strict=False)
                    inputs.set(features, actor_out.get(features))
                    out = network.heads(inputs)
                else:
                    out = network(tensordict.select(*network.in_keys, strict=False))
                outputs[id(network)] = out
            value = out.get(value_key, None)
            if value is None:
                raise KeyError(
                    f"the {critic} critic does not write {value_key!r}; its out_keys are "
                    f"{network.out_keys}"
                )
            values[critic] = value
        return values

    def _critic_loss(
        self, critic: str, value: torch.Tensor, tensordict: TensorDictBase
    ) -> tuple[torch.Tensor, ...]:
        keys = self.tensor_keys
        value_key = getattr(keys, f"{critic}_value")
        target_key = getattr(keys, f"{critic}_value_target")
        target = tensordict.get(target_key, None)
        if target is None:
            raise KeyError(
                f"the {critic} critic's target {target_key!r} is missing: run a DualGAE on the "
                "batch first, or drop the advantage key so that the loss runs it"
            )
        target = target.detach()
        loss = distance_loss(target, value, self.loss_critic_type)
        clip_fraction = None
        if self.clip_value is not None:
            old = tensordict.get(value_key, None)
            if old is None:
                raise KeyError(
                    f"clip_value needs the {critic} critic's value of the batch under "
                    f"{value_key!r} (DualGAE writes it when it runs the critic)"
                )
            old = old.detach()
            moved = value - old
            clipped = old + moved.clamp(-self.clip_value, self.clip_value)
            loss = torch.maximum(loss, distance_loss(target, clipped, self.loss_critic_type))
            clip_fraction = (moved.detach().abs() > self.clip_value).float().mean()
        loss = self.critic_coeff * loss
        if self.critic_weights is not None:
            loss = self.critic_weights[critic] * loss
        return loss, explained_variance(value.detach(), target), clip_fraction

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
        if len(shape) == 1 and shape[0] >= self.min_sequence_length:
            raise ValueError(
                f"DualCriticLoss: batch_size {shape} is flat, but the {', '.join(recurrent)} are "
                "recurrent and need [B, T] minibatches of whole slices. A TorchRL SliceSampler "
                "returns its slices flattened, one after another: reshape the sample before "
                "the loss, sample.reshape(-1, slice_len) (the sampler's slice_len, with "
                "strict_length=True so that every slice is whole). Frames drawn from "
                "batch.reshape(-1) are no sequences at all: sample slices instead (a "
                "TensorDictReplayBuffer over batch.reshape(-1, T), as "
                "torchrl_dcrl.training.slice_buffer does)"
            )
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
                    "torchrl_dcrl.modules.RecordRecurrentStates(oracle_critic, standard_critic, "
                    "actor=actor)"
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
            clipped_log_weight = log_weight.clamp(*self._clip_bounds())
            gain = torch.minimum(log_weight.exp() * advantage, clipped_log_weight.exp() * advantage)
            out["loss_objective"] = -gain
            with torch.no_grad():
                out["clip_fraction"] = (clipped_log_weight != log_weight).float().mean()
                out["kl_approx"] = (-log_weight).mean()
        else:
            out["loss_objective"] = -(log_prob * advantage)

        entropy = self.entropy(dist).unsqueeze(-1)
        if self.entropy_bonus:
            out["loss_entropy"] = -self.entropy_coeff * entropy
        out["entropy"] = entropy.detach().mean()
        beta = tensordict.get(keys.dual_beta, None)
        if beta is not None:
            out["beta_applied_fraction"] = (beta > 0).float().mean()
            out["beta_mean"] = beta.float().mean()
        base = getattr(getattr(self, "_value_estimator", None), "beta", None)
        if isinstance(base, torch.Tensor) and len(self.critics) == 2:
            out["beta"] = base.detach().float().clone()  # the base beta in use, before the clip
        critic_losses = {}
        for critic, value in self._critic_values(tensordict, actor_in).items():
            loss, ev, clip_fraction = self._critic_loss(critic, value, tensordict)
            critic_losses[critic] = loss
            out[f"explained_variance_{critic}"] = ev
            if clip_fraction is not None:
                out[f"value_clip_fraction_{critic}"] = clip_fraction
        if self.torchrl_critic_terms:
            out["loss_critic"] = sum(critic_losses.values())
            for critic, loss in critic_losses.items():
                reduced = self._reduce_loss(loss, tensordict).detach()
                out[f"critic_loss_{critic}"] = reduced.squeeze(-1) if reduced.ndim else reduced
        else:
            for critic, loss in critic_losses.items():
                out[f"loss_critic_{critic}"] = loss

        out = out.named_apply(
            lambda name, value: (
                self._reduce_loss(value, tensordict).squeeze(-1)
                if name.startswith("loss_")
                else value
            )
        )
        if self._out_keys is not None:
            out = out.select(*self._out_keys, strict=False)
        return out


_EXAMPLE_DATA = """
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from tensordict.nn import TensorDictModule
        >>> from torch import nn
        >>> from torchrl.modules import OneHotCategorical, ProbabilisticActor
        >>> actor = ProbabilisticActor(
        ...     TensorDictModule(nn.Linear(3, 2), ["observation"], ["logits"]),
        ...     in_keys=["logits"], distribution_class=OneHotCategorical, return_log_prob=True)
        >>> oracle = TensorDictModule(nn.Linear(5, 1), ["state"], ["oracle_value"])
        >>> standard = TensorDictModule(nn.Linear(3, 1), ["observation"], ["standard_value"])
        >>> B, T = 4, 8
        >>> data = TensorDict({"observation": torch.randn(B, T, 3), "state": torch.randn(B, T, 5),
        ...     "next": {"observation": torch.randn(B, T, 3), "state": torch.randn(B, T, 5),
        ...              "reward": torch.randn(B, T, 1),
        ...              "done": torch.zeros(B, T, 1, dtype=torch.bool),
        ...              "terminated": torch.zeros(B, T, 1, dtype=torch.bool)}}, [B, T])
        >>> with torch.no_grad():
        ...     data = actor(data)"""


class _OneObjectiveLoss(DualCriticLoss):
    """A dual-critic loss with its objective fixed and TorchRL's ``loss_critic`` layout."""

    torchrl_critic_terms = True
    #: the objective of :class:`DualCriticLoss` this class fixes
    _objective = "ppo"

    def __init__(
        self,
        actor_network: ProbabilisticTensorDictSequential,
        oracle_critic_network: TensorDictModuleBase | None = None,
        standard_critic_network: TensorDictModuleBase | None = None,
        **kwargs: object,
    ) -> None:
        if "objective" in kwargs:
            raise TypeError(
                f"{type(self).__name__} takes no objective (it is {self._objective.upper()}): "
                "use DualCriticLoss(objective=...)"
            )
        super().__init__(
            actor_network,
            oracle_critic_network,
            standard_critic_network,
            objective=self._objective,
            **kwargs,
        )


class DualCriticPPOLoss(_OneObjectiveLoss):
    """DCRL with PPO's clipped surrogate, in the shape of TorchRL's ``ClipPPOLoss``.

    ``L = -min(r A_dual, clip(r, 1 - eps, 1 + eps) A_dual) - c_ent H(pi) + loss_critic`` with
    ``loss_critic = c_v (L_orc + L_std)``, each critic regressing on its own lambda-return and
    the dual advantage ``A_dual = (1 - beta_t) A_orc + beta_t A_std`` (eq. 3-7 of
    docs/algorithm.md) from a :class:`~torchrl_dcrl.DualGAE` run on the batch when
    ``advantage`` is absent. The output holds ``loss_objective``, ``loss_entropy`` and
    ``loss_critic`` (sum the ``loss_*`` terms to train, as with ``ClipPPOLoss``), each
    critic's term beside them detached (``critic_loss_oracle``, ``critic_loss_standard``),
    and diagnostics (``entropy``, ``clip_fraction``, ``kl_approx``,
    ``explained_variance_<critic>``, ``beta_applied_fraction``, ``beta_mean``).

    Where it differs from ``ClipPPOLoss``, on purpose: the defaults are the paper's
    (``loss_critic_type="l2"``, ``critic_coeff=0.5``; TorchRL's are ``"smooth_l1"`` and 1.0);
    the networks are plain submodules (``functional=False`` only: put other parameters in
    place with ``params.to_module(loss)``); the next values at episode starts and
    truncations of recurrent critics are bootstrapped from the memory recorded after each
    step (:func:`~torchrl_dcrl.objectives.value.critic_values`), where TorchRL's
    ``GAE.for_recurrent`` outside recurrent mode is off at the ``is_init`` steps; the loss
    compiles as one graph (``torch.compile(fullgraph=True)``) for feed-forward networks.
    Every other option has ``ClipPPOLoss``'s name and meaning; see :class:`DualCriticLoss`
    for each.

    Reference: Li, Zhao, Wei, Xing, Xiang, "Dual Critic Reinforcement Learning under Partial
    Observability", NeurIPS 2024.

    Args:
        actor_network: a probabilistic actor (``get_dist``) that reads no privileged state.
        oracle_critic_network: ``V(h, s)`` (or ``V(s)``) writing ``oracle_value``, or None.
        standard_critic_network: ``V(h)`` writing ``standard_value``, or None.

    Keyword Args:
        beta (float or BetaSchedule): weight of the standard advantage, 0.5 (0 is UAAC).
        clip_beta (bool): DCRL's clip (``beta_t = 0`` where ``A_std <= 0``).
        clip_epsilon (float or (float, float)): the ratio clip, 0.2.
        entropy_bonus (bool): add ``loss_entropy``.
        entropy_coeff (float): 0.01.
        critic_coeff (float, mapping or None): 0.5 (None: the same); a mapping
            ``{"oracle": w, "standard": w}`` weights each critic on its own.
        loss_critic_type (str): ``"l2"``, ``"l1"`` or ``"smooth_l1"``.
        normalize_advantage (bool): standardize the dual advantage over the batch.
        clip_value (float or None): PPO's value clip per critic.
        reduction (str): ``"mean"``, ``"sum"`` or ``"none"``.
        functional (bool): must be False.
        device: where the coefficient buffers live.
        min_sequence_length (int): the shortest ``T`` a batch of recurrent networks may have.
        samples_mc_entropy (int): samples of the entropy estimate where it has no closed form.

    Examples:{example}
        >>> loss = DualCriticPPOLoss(actor, oracle, standard, beta=0.5)
        >>> out = loss(data)
        >>> sorted(k for k in out.keys() if k.startswith("loss_"))
        ['loss_critic', 'loss_entropy', 'loss_objective']
        >>> sum(v for k, v in out.items() if k.startswith("loss_")).backward()
        >>> _ = loss.select_out_keys("loss_objective", "loss_critic")
        >>> sorted(loss(data).keys())
        ['loss_critic', 'loss_objective']
    """

    _objective = "ppo"


class DualCriticA2CLoss(_OneObjectiveLoss):
    """DCRL with the A2C policy gradient, in the shape of TorchRL's ``A2CLoss``.

    ``L = -A_dual log pi(a | h) - c_ent H(pi) + loss_critic``, ``loss_critic = c_v (L_orc +
    L_std)`` (eq. 6 of docs/algorithm.md), the paper's A2C; everything else as
    :class:`DualCriticPPOLoss` (``clip_epsilon`` is not used). The output holds
    ``loss_objective``, ``loss_entropy``, ``loss_critic``, each critic's term beside them
    detached, and diagnostics.

    Reference: Li, Zhao, Wei, Xing, Xiang, "Dual Critic Reinforcement Learning under Partial
    Observability", NeurIPS 2024.

    Args:
        actor_network: a probabilistic actor (``get_dist``) that reads no privileged state.
        oracle_critic_network: ``V(h, s)`` (or ``V(s)``) writing ``oracle_value``, or None.
        standard_critic_network: ``V(h)`` writing ``standard_value``, or None.

    Keyword Args:
        beta, clip_beta, entropy_bonus, entropy_coeff, critic_coeff, loss_critic_type,
        normalize_advantage, clip_value, reduction, functional, device, min_sequence_length,
        samples_mc_entropy: as :class:`DualCriticPPOLoss`.

    Examples:{example}
        >>> loss = DualCriticA2CLoss(actor, oracle, standard, entropy_bonus=False)
        >>> sorted(k for k in loss(data).keys() if k.startswith("loss_"))
        ['loss_critic', 'loss_objective']
    """

    _objective = "a2c"


DualCriticPPOLoss.__doc__ = DualCriticPPOLoss.__doc__.replace("{example}", _EXAMPLE_DATA)
DualCriticA2CLoss.__doc__ = DualCriticA2CLoss.__doc__.replace("{example}", _EXAMPLE_DATA)
