"""``DualGAE``: DCRL's dual advantage as a TorchRL value estimator."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from tensordict.utils import NestedKey
from torch.compiler import is_dynamo_compiling
from torchrl.modules import GRUModule, LSTMModule, set_recurrent_mode
from torchrl.objectives.value import ValueEstimatorBase

from torchrl_dcrl.objectives.functional import (
    check_inputs,
    check_unit_interval,
    dual_advantage,
    generalized_advantage_estimate,
)
from torchrl_dcrl.objectives.schedules import BetaSchedule

__all__ = ["CRITICS", "TORCHRL_KEY_ALIASES", "DualGAE", "recurrent_state_keys"]

#: TorchRL's names of one critic's entries (``GAE``'s, ``ClipPPOLoss``'s), accepted by
#: ``set_keys`` of :class:`DualGAE` and of the dual-critic losses: they rename the entries of the
#: standard critic ``V(h)`` (of the oracle critic where it is the only one)
TORCHRL_KEY_ALIASES = {"value": "{critic}_value", "value_target": "{critic}_value_target"}


def main_critic(critics: Sequence[str]) -> str:
    """The critic TorchRL's one-critic names (``value``, ``value_target``) refer to."""
    return "standard" if "standard" in critics else "oracle"


def with_torchrl_names(keys: dict, critics: Sequence[str]) -> dict:
    """``keys`` with TorchRL's one-critic names renamed to the main critic's entries.

    :data:`TORCHRL_KEY_ALIASES` for :func:`main_critic`: what ``set_keys`` of the estimator and
    of the losses take.
    """
    critic = main_critic(critics)
    return {
        TORCHRL_KEY_ALIASES[k].format(critic=critic) if k in TORCHRL_KEY_ALIASES else k: value
        for k, value in keys.items()
    }


#: ``params`` not passed (a TorchRL loss always passes the keyword, None included)
_NOT_GIVEN = object()


def recurrent_state_keys(network: TensorDictModuleBase | None) -> list[NestedKey]:
    """The recurrent-state entries ``network`` reads (its LSTM/GRU modules' hidden states)."""
    if network is None:
        return []
    keys = []
    for module in network.modules():
        if isinstance(module, (LSTMModule, GRUModule)):
            keys += [k for k in module.in_keys[1:] if k != "is_init"]
    return keys


#: The two critic roles of DCRL. ``"oracle"`` is the critic that reads privileged inputs
#: (``V(h, s)`` for DCRL/UAAC, ``V(s)`` for asymmetric AC); ``"standard"`` is the critic the
#: dual advantage mixes in with weight beta (``V(h)``, or ``V(s)`` in the state-version ablation).
CRITICS = ("oracle", "standard")


def _next_key(key: NestedKey) -> tuple[str, ...]:
    return ("next", *key) if isinstance(key, tuple) else ("next", key)


def _get(tensordict: TensorDictBase, key: NestedKey, what: str) -> torch.Tensor:
    value = tensordict.get(key, None)
    if value is None:
        raise KeyError(f"{what}: key {key!r} is missing from the input tensordict")
    return value


def critic_values(
    network: TensorDictModuleBase,
    value_key: NestedKey,
    tensordict: TensorDictBase,
) -> tuple[torch.Tensor, torch.Tensor]:
    """``V(x_t)`` and ``V(x_{t+1})`` for every step, each one critic step from stored memory.

    Every value is a single step of ``network`` from the recurrent state that was recorded for
    that step while acting: the root entries hold the state before step t, and the ``"next"``
    entries hold the state after it (an LSTM module writes ``("next", <hidden key>)``). So the
    next value of a truncated step is computed on its true final observation, not on the reset
    observation that follows it in the rollout. All ``2 * B * T`` steps run as one batch. For a
    feed-forward critic this is simply the critic applied to the root and the next entries.

    Args:
        network: the critic; its ``in_keys`` must be present under the root and ``"next"``.
        value_key: where ``network`` writes its value.
        tensordict: ``[*B, T]`` data from a collector.

    Returns:
        ``(value, next_value)``, each shaped like the network's output on the batch.

    Raises:
        KeyError: an input of the critic (observation, state or recurrent state) is missing
            under the root or ``"next"``, or the network does not write ``value_key``.
    """
    return _value_pair(critic_outputs(network, tensordict, value_key), value_key, network)


def critic_outputs(
    network: TensorDictModuleBase, tensordict: TensorDictBase, value_key: NestedKey = "value"
) -> TensorDictBase:
    """``network``'s output on the root and the ``"next"`` entries, stacked (``[2, *B, T]``).

    :func:`critic_values`' one call, for a network that writes several values (a
    :class:`~torchrl_dcrl.modules.SharedTrunk`); ``value_key`` only names it in errors.
    """
    in_keys = [k for k in network.in_keys if k != "is_init"]
    missing = [k for k in in_keys if tensordict.get(k, None) is None]
    missing += [_next_key(k) for k in in_keys if tensordict.get(_next_key(k), None) is None]
    if missing:
        raise KeyError(
            f"the critic writing {value_key!r} reads {missing} which the input tensordict does "
            "not hold; recurrent critics need their hidden state recorded at every step: "
            "record them with torchrl_dcrl.modules.RecordRecurrentStates(oracle_critic, "
            "standard_critic, actor=actor) on each collected batch, or collect with "
            "collector_policy(actor, oracle_critic, standard_critic)"
        )
    root = tensordict.select(*network.in_keys, strict=False)
    following = tensordict.get("next").select(*in_keys)
    if "is_init" in network.in_keys:
        is_init = _get(tensordict, "is_init", f"the critic writing {value_key!r}")
        # The observation after step t continues the episode of step t.
        following.set("is_init", torch.zeros_like(is_init))
    with set_recurrent_mode(False):
        return network(torch.stack([root, following], 0))


def _value_pair(out: TensorDictBase, value_key: NestedKey, network: TensorDictModuleBase):
    values = out.get(value_key, None)
    if values is None:
        raise KeyError(
            f"the critic does not write {value_key!r}; its out_keys are {network.out_keys}"
        )
    return values[0], values[1]


class DualGAE(ValueEstimatorBase):
    """The dual advantage of DCRL (eq. 2-5 of docs/algorithm.md) as a TorchRL value estimator.

    Runs two critics over the same ``[*B, T]`` batch, computes each one's GAE and writes the
    dual advantage ``A_dual = (1 - beta_t) A_orc + beta_t A_std`` together with each critic's
    advantage and lambda-return target. Drop-in for :class:`torchrl.objectives.value.GAE`: call
    it on collector output, read ``"advantage"``.

    Values come either from the networks (each value one critic step from the recurrent state
    recorded while acting, see :func:`critic_values`) or, when a network is ``None``, from the
    tensordict (``oracle_value`` and ``("next", "oracle_value")``, likewise for the standard
    critic). With one critic only (the single-critic baselines) the advantage is that critic's
    plain GAE and ``dual_beta`` is 1 (standard) or 0 (oracle).

    Args:
        gamma: discount in [0, 1].
        lmbda: GAE lambda in [0, 1].
        beta: weight of the standard critic in [0, 1] (``0`` is UAAC).
        clip_beta: apply DCRL's clipping rule (``beta_t = 0`` where ``A_std <= 0``).
        oracle_value_network: the critic ``V(h, s)`` (or ``V(s)``), writing ``oracle_value``.
        standard_value_network: the critic ``V(h)``, writing ``standard_value``.
        critics: which critics take part, a subset of ``("oracle", "standard")``. Defaults to
            the ones with a network, or both when neither has one (precomputed values).
        differentiable: keep gradients through the value computation (off, as in TorchRL).
        time_dim: the time dimension of the tensordict; defaults to the one named ``"time"``,
            else the last.
        device: device of the gamma/lmbda/beta buffers.

    Keyword Args (TorchRL's ``GAE`` options, each supported or refused with its reason):
        average_gae: standardize the dual advantage over the batch (``GAE``'s option; each
            critic's own advantage and target are left as they are).
        vectorized: use TorchRL's vectorized GAE kernel where it holds (default). It is off
            whatever this says while ``torch.compile`` traces (``is_dynamo_compiling()``), as in
            TorchRL's ``GAE``: under dynamo that kernel returns wrong advantages.
        skip_existing: take each critic's values from the tensordict where both its root and
            ``"next"`` entries are already there instead of running its network (``GAE``'s
            option; None or False: always run the networks that are given).
        deactivate_vmap: accepted for ``GAE``'s signature; DualGAE never uses ``vmap`` (each
            critic runs once on the root and ``"next"`` steps stacked), so it changes nothing.
        shifted: refused if True. ``GAE``'s ``shifted`` computes the next values by running the
            critic over the root sequence shifted by one step; for a recurrent critic that is
            wrong at every episode start and at truncations (the next value must come from the
            memory after step t on the final observation, :func:`critic_values`), which is why
            DualGAE computes them its own way.

    Keys (``set_keys``): inputs ``oracle_value``, ``standard_value``, ``reward``, ``done``,
    ``terminated`` (the last three read under ``"next"``); outputs ``advantage``,
    ``oracle_advantage``, ``standard_advantage``, ``oracle_value_target``,
    ``standard_value_target``, ``dual_beta``. TorchRL's one-critic names are accepted too:
    ``value`` and ``value_target`` rename the standard critic's (the oracle critic's where it
    is the only one), :data:`TORCHRL_KEY_ALIASES`.

    Used by a TorchRL loss: DualGAE runs two critics, and TorchRL's losses (``ClipPPOLoss``,
    ``A2CLoss``) own and train one; as such a loss's value estimator the other critic would
    never be trained, so a call with the ``params`` keyword of those losses raises and names
    the two supported paths: :class:`~torchrl_dcrl.DualCriticPPOLoss` /
    :class:`~torchrl_dcrl.DualCriticA2CLoss`, or DualGAE run ahead of the TorchRL loss on the
    batch with the oracle critic trained by your own term (docs/torchrl.md).

    Reference: Li, Zhao, Wei, Xing, Xiang, "Dual Critic Reinforcement Learning under Partial
    Observability", NeurIPS 2024.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl_dcrl import DualGAE
        >>> B, T = 2, 4
        >>> zeros, ones = torch.zeros(B, T, 1), torch.ones(B, T, 1)
        >>> not_done = torch.zeros(B, T, 1, dtype=torch.bool)
        >>> data = TensorDict({
        ...     "oracle_value": zeros, "standard_value": zeros,
        ...     "next": {"reward": ones, "done": not_done, "terminated": not_done,
        ...              "oracle_value": zeros, "standard_value": ones},
        ... }, batch_size=[B, T])
        >>> data = DualGAE(gamma=0.9, lmbda=0.0, beta=0.5)(data)
        >>> data["oracle_advantage"][0, 0].item(), round(data["standard_advantage"][0, 0].item(), 4)
        (1.0, 1.9)
        >>> round(data["advantage"][0, 0].item(), 4)  # (1 - 0.5) * 1.0 + 0.5 * 1.9
        1.45
    """

    @dataclass
    class _AcceptedKeys:
        """Tensordict keys of :class:`DualGAE`, renameable with ``set_keys``.

        Attributes:
            advantage: output, the dual advantage. Defaults to ``"advantage"``.
            oracle_advantage: output, the oracle critic's GAE. Defaults to ``"oracle_advantage"``.
            standard_advantage: output, the standard critic's GAE.
                Defaults to ``"standard_advantage"``.
            oracle_value: the oracle critic's value (input when precomputed, else written).
                Defaults to ``"oracle_value"``.
            standard_value: the standard critic's value. Defaults to ``"standard_value"``.
            oracle_value_target: output, the oracle critic's lambda-return.
                Defaults to ``"oracle_value_target"``.
            standard_value_target: output, the standard critic's lambda-return.
                Defaults to ``"standard_value_target"``.
            dual_beta: output, the per-step beta applied. Defaults to ``"dual_beta"``.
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
        reward: NestedKey = "reward"
        done: NestedKey = "done"
        terminated: NestedKey = "terminated"

    default_keys = _AcceptedKeys

    def __init__(
        self,
        *,
        gamma: float | torch.Tensor,
        lmbda: float | torch.Tensor,
        beta: float | torch.Tensor | BetaSchedule = 0.5,
        clip_beta: bool = True,
        oracle_value_network: TensorDictModuleBase | None = None,
        standard_value_network: TensorDictModuleBase | None = None,
        critics: Sequence[str] | None = None,
        differentiable: bool = False,
        time_dim: int | None = None,
        device: torch.device | None = None,
        average_gae: bool = False,
        vectorized: bool = True,
        skip_existing: bool | None = None,
        deactivate_vmap: bool = False,
        shifted: bool = False,
    ) -> None:
        if shifted:
            raise ValueError(
                "DualGAE(shifted=True) is not supported: shifted next values run the critic over "
                "the root sequence moved by one step, which for a recurrent critic is wrong at "
                "episode starts and truncations; DualGAE bootstraps each next value from the "
                "memory recorded after the step (critic_values). Leave shifted=False"
            )
        super().__init__(
            value_network=None,
            differentiable=differentiable,
            device=device,
            skip_existing=skip_existing,
            deactivate_vmap=deactivate_vmap,
        )
        networks = {"oracle": oracle_value_network, "standard": standard_value_network}
        if critics is None:
            critics = [c for c in CRITICS if networks[c] is not None] or list(CRITICS)
        critics = tuple(critics)
        unknown = [c for c in critics if c not in CRITICS]
        if unknown or not critics or len(set(critics)) != len(critics):
            raise ValueError(f"critics must be a non-empty subset of {CRITICS}, got {critics}")
        for name, network in networks.items():
            if network is not None and name not in critics:
                raise ValueError(f"a {name}_value_network was given but critics={critics}")
        self.critics = critics
        # Held outside the module tree, as TorchRL's estimators do: the loss owns the weights.
        self.__dict__["oracle_value_network"] = oracle_value_network
        self.__dict__["standard_value_network"] = standard_value_network
        self.schedule = beta if isinstance(beta, BetaSchedule) else None
        if self.schedule is not None:
            beta = float(self.schedule.value)
        check_unit_interval("gamma", gamma)
        check_unit_interval("lmbda", lmbda)
        check_unit_interval("beta", beta)
        for name, value in (("gamma", gamma), ("lmbda", lmbda), ("beta", beta)):
            self.register_buffer(name, torch.as_tensor(value, dtype=torch.float32, device=device))
        # not persistent: the loop sets it before every batch, and checkpoints stay loadable
        self.register_buffer(
            "frames", torch.zeros((), dtype=torch.int64, device=device), persistent=False
        )
        self.clip_beta = bool(clip_beta)
        self.time_dim = time_dim
        self.average_gae = bool(average_gae)
        self.vectorized = vectorized

    @property
    def vectorized(self) -> bool:
        """Whether the vectorized GAE kernel may be used: never while dynamo traces."""
        if is_dynamo_compiling():
            return False
        return self._vectorized

    @vectorized.setter
    def vectorized(self, value: bool) -> None:
        self._vectorized = bool(value)

    def set_keys(self, **kwargs: NestedKey) -> None:
        """Rename entries; TorchRL's ``value`` / ``value_target`` name the main critic's.

        Raises:
            KeyError: a name that is neither a key of this estimator nor a TorchRL alias.
        """
        critic = main_critic(self.critics)
        kwargs = with_torchrl_names(kwargs, self.critics)
        unknown = [k for k in kwargs if k not in self._AcceptedKeys.__dataclass_fields__]
        if unknown:
            raise KeyError(
                f"DualGAE.set_keys: {unknown} are not keys of DualGAE; its keys are "
                f"{list(self._AcceptedKeys.__dataclass_fields__)} (and TorchRL's "
                f"{list(TORCHRL_KEY_ALIASES)} for the {critic} critic)"
            )
        super().set_keys(**kwargs)

    def set_beta(self, beta: float | torch.Tensor) -> None:
        """Change beta in place (by hand; see ``beta=BetaSchedule`` for schedules).

        Raises:
            ValueError: ``beta`` outside [0, 1], or the estimator follows a schedule.
        """
        if self.schedule is not None:
            raise ValueError("this DualGAE follows a beta schedule; set_beta would be overwritten")
        check_unit_interval("beta", beta)
        self.beta.copy_(torch.as_tensor(beta))

    def set_frames(self, frames: int) -> None:
        """Tell a scheduled beta how many frames have been collected (call once per batch)."""
        if frames < 0:
            raise ValueError(f"frames must be >= 0, got {frames}")
        self.frames.fill_(int(frames))

    def current_beta(
        self, oracle_advantage: torch.Tensor, standard_advantage: torch.Tensor
    ) -> torch.Tensor:
        """The base beta for this batch: the constant one, or the schedule's (then kept).

        A schedule reads the frame count of :meth:`set_frames` and, for an adaptive rule, the
        batch's two advantages before the clip; its value is written to the ``beta`` buffer,
        which the loss logs.
        """
        if self.schedule is not None:
            beta = self.schedule(int(self.frames), oracle_advantage, standard_advantage)
            check_unit_interval("the beta schedule's value", beta)
            self.beta.fill_(beta)
        return self.beta

    @classmethod
    def for_loss(cls, loss_module, **hyperparams) -> DualGAE:
        """Build the estimator of a :class:`~torchrl_dcrl.DualCriticLoss` (TorchRL's hook)."""
        hyperparams.setdefault("oracle_value_network", loss_module.oracle_critic_network)
        hyperparams.setdefault("standard_value_network", loss_module.standard_critic_network)
        hyperparams.setdefault("critics", loss_module.critics)
        return cls(**hyperparams)

    def network(self, critic: str) -> TensorDictModuleBase | None:
        """The value network of ``critic`` (``"oracle"`` or ``"standard"``), or None."""
        return self.__dict__[f"{critic}_value_network"]

    @property
    def in_keys(self) -> list[NestedKey]:
        """What the estimator reads: rewards and flags under ``"next"``, each critic's inputs."""
        keys = self.tensor_keys
        in_keys = [_next_key(keys.reward), _next_key(keys.done), _next_key(keys.terminated)]
        for critic in self.critics:
            network = self.network(critic)
            if network is None:
                value = getattr(keys, f"{critic}_value")
                in_keys += [value, _next_key(value)]
            else:
                in_keys += list(network.in_keys)
                in_keys += [_next_key(k) for k in network.in_keys if k != "is_init"]
        return list(dict.fromkeys(in_keys))

    @property
    def out_keys(self) -> list[NestedKey]:
        """The advantages, targets and per-step beta the estimator writes."""
        keys = self.tensor_keys
        out = [keys.advantage, keys.dual_beta]
        for critic in self.critics:
            out += [getattr(keys, f"{critic}_advantage"), getattr(keys, f"{critic}_value_target")]
        return out

    def forward(
        self,
        tensordict: TensorDictBase,
        *,
        params: TensorDictBase | None = _NOT_GIVEN,
        target_params: TensorDictBase | None = _NOT_GIVEN,
        time_dim: int | None = None,
    ) -> TensorDictBase:
        """Write the dual advantage, each critic's advantage and target, and ``dual_beta``.

        Args:
            tensordict: ``[*B, T]`` collector output.
            params: the critics' parameters to compute with instead of their own, as a
                TensorDict ``{"oracle": ..., "standard": ...}`` of
                ``TensorDict.from_module(network)`` (either may be left out); each is put in
                place with ``to_module`` for the call. A TorchRL loss's own ``params`` (one
                critic's, as ``ClipPPOLoss`` passes them) are refused: see the class docstring.
            target_params: refused (DualGAE has no target networks).
            time_dim: overrides the constructor's ``time_dim``.

        Returns:
            ``tensordict``, updated in place.
        """
        self._check_params(params, target_params)
        if params is not _NOT_GIVEN and params is not None:
            return self._with_params(params, tensordict, time_dim)
        if tensordict.batch_dims < 1:
            raise ValueError("DualGAE needs a tensordict with a time dimension, got batch_size []")
        recurrent = [c for c in self.critics if recurrent_state_keys(self.network(c))]
        if recurrent and tensordict.batch_dims < 2:
            raise ValueError(
                f"DualGAE: batch_size {list(tensordict.batch_size)} has one dimension, but the "
                f"{' and '.join(recurrent)} critic(s) are recurrent: pass the collector's "
                "[envs, T] batch (one env's trajectory: batch.unsqueeze(0)); a flattened batch "
                "runs the advantages across the envs' boundaries"
            )
        time_dim = self._get_time_dim(time_dim, tensordict)
        keys = self.tensor_keys
        reward = _get(tensordict, _next_key(keys.reward), "DualGAE")
        done = _get(tensordict, _next_key(keys.done), "DualGAE")
        terminated = tensordict.get(_next_key(keys.terminated), done)
        values = {}
        outputs: dict[int, TensorDictBase] = {}  # a network shared by the critics runs once
        with torch.set_grad_enabled(self.differentiable):
            for critic in self.critics:
                value_key = getattr(keys, f"{critic}_value")
                network = self.network(critic)
                if (
                    network is not None
                    and self.skip_existing
                    and (
                        tensordict.get(value_key, None) is not None
                        and tensordict.get(_next_key(value_key), None) is not None
                    )
                ):
                    network = None  # skip_existing: the values are there
                if network is None:
                    what = f"precomputed {critic} values (no {critic}_value_network)"
                    value = _get(tensordict, value_key, what)
                    next_value = _get(tensordict, _next_key(value_key), what)
                else:
                    if id(network) not in outputs:
                        outputs[id(network)] = critic_outputs(network, tensordict, value_key)
                    value, next_value = _value_pair(outputs[id(network)], value_key, network)
                    tensordict.set(value_key, value)
                    tensordict.set(_next_key(value_key), next_value)
                values[critic] = value, next_value

            check_inputs(
                time_dim,
                reward=reward,
                **{
                    name: value
                    for c in self.critics
                    for name, value in zip(
                        (f"{c}_value", f"next_{c}_value"), values[c], strict=True
                    )
                },
                done=done,
                terminated=terminated,
            )
            # each critic's own GAE over the same steps (eq. 1-2) and its lambda-return (eq. 5)
            advantages, targets = {}, {}
            for critic in self.critics:
                advantages[critic], targets[critic] = generalized_advantage_estimate(
                    self.gamma, self.lmbda, *values[critic], reward, done, terminated,
                    time_dim=time_dim, vectorized=self.vectorized,
                )  # fmt: skip
            if len(self.critics) == 2:
                beta = self.current_beta(advantages["oracle"], advantages["standard"])
                advantage, beta = dual_advantage(
                    advantages["oracle"], advantages["standard"], beta, self.clip_beta
                )  # eq. 3-4
            else:
                (critic,) = self.critics
                advantage = advantages[critic]
                # The single-critic baselines: only V(h) is beta = 1, only V(h, s) is beta = 0.
                beta = torch.full_like(advantage, 1.0 if critic == "standard" else 0.0)
            if self.average_gae:
                advantage = (advantage - advantage.mean()) / advantage.std().clamp_min(1e-6)

        tensordict.set(keys.advantage, advantage)
        tensordict.set(keys.dual_beta, beta)
        for critic in self.critics:
            tensordict.set(getattr(keys, f"{critic}_advantage"), advantages[critic])
            tensordict.set(getattr(keys, f"{critic}_value_target"), targets[critic])
        return tensordict

    def _check_params(self, params: object, target_params: object) -> None:
        """Refuse a TorchRL loss's ``params``: it would leave one critic untrained."""
        ours = params is _NOT_GIVEN or (
            params is not None and set(params.keys()) <= set(self.critics)
        )
        if not ours:
            raise ValueError(
                "DualGAE was called as the value estimator of a TorchRL loss (it passed "
                "params=): that loss owns and trains one critic, and DualGAE's other critic "
                "would never be trained. Use torchrl_dcrl.DualCriticPPOLoss or "
                "DualCriticA2CLoss, which train both; or run DualGAE on the batch ahead of the "
                "TorchRL loss and train the oracle critic with your own term (docs/torchrl.md, "
                "'DualGAE ahead of a TorchRL loss')"
            )
        if target_params is not _NOT_GIVEN and target_params is not None:
            raise ValueError("DualGAE has no target networks: pass no target_params")

    def _with_params(
        self, params: TensorDictBase, tensordict: TensorDictBase, time_dim: int | None
    ) -> TensorDictBase:
        """:meth:`forward` with each critic's ``params`` put in place by ``to_module``."""
        given = [c for c in self.critics if c in params.keys() and self.network(c) is not None]
        if len(given) == 2 and self.network("oracle") is self.network("standard"):
            raise ValueError(
                "the oracle and standard critics are one network (a shared trunk): pass its "
                "parameters once, params=TensorDict(oracle=TensorDict.from_module(critics))"
            )
        swapped = []
        try:
            for critic in given:
                network = self.network(critic)
                own = params[critic].to_module(network, return_swap=True)
                swapped.append((own, network))
            return self.forward(tensordict, time_dim=time_dim)
        finally:  # each critic's own parameters back in place
            for own, network in reversed(swapped):
                own.to_module(network)

    def value_estimate(
        self,
        tensordict: TensorDictBase,
        target_params: TensorDictBase | None = None,
        next_value: torch.Tensor | None = None,
        *,
        critic: str | None = None,
        **kwargs: object,
    ) -> torch.Tensor:
        """The lambda-return of one critic (TorchRL's ``value_estimate``), ``tensordict`` untouched.

        Args:
            tensordict: ``[*B, T]`` data, as for :meth:`forward`.
            target_params: refused (DualGAE has no target networks).
            next_value: refused: each critic's next values come from its network or entries.
            critic: ``"oracle"`` or ``"standard"``; may be left out when there is one critic.
            **kwargs: passed to :meth:`forward` (``time_dim``).

        Raises:
            ValueError: two critics and no ``critic``, or an unsupported argument.
        """
        if next_value is not None:
            raise ValueError(
                "DualGAE.value_estimate takes no next_value: each critic's next values come "
                "from its network (or its ('next', <value key>) entry)"
            )
        if critic is None:
            if len(self.critics) != 1:
                raise ValueError(
                    f"DualGAE.value_estimate: this estimator has the critics {self.critics}, "
                    "so say whose lambda-return: critic='oracle' or critic='standard'"
                )
            (critic,) = self.critics
        if critic not in self.critics:
            raise ValueError(f"critic must be one of {self.critics}, got {critic!r}")
        self._check_params(_NOT_GIVEN, target_params)
        out = self.forward(tensordict.copy(), **kwargs)
        return out.get(getattr(self.tensor_keys, f"{critic}_value_target"))
