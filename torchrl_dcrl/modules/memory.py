"""Recording the critics' recurrent states after collection instead of while acting.

A recurrent critic's state at every step is what :class:`~torchrl_dcrl.DualGAE` and the losses
start from. Running the critic's encoder and LSTM inside the collector's policy records it, but
at one small step per env step, each paying TensorDict and dispatch overhead for 16 rows.
:class:`RecordRecurrentStates` computes the same states once per batch: the encoder on all
``B x T`` observations in one call, then the raw ``torch.nn.LSTM`` stepped through time with
the episode starts reset, starting from the states it carried over from the previous batch.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase, TensorDictSequential
from torchrl.modules import LSTMModule

from torchrl_dcrl.modules.networks import critic_memory
from torchrl_dcrl.objectives.value import recurrent_state_keys

__all__ = ["RecordRecurrentStates"]


def _split(memory: TensorDictSequential) -> tuple[list[TensorDictModuleBase], LSTMModule]:
    modules = list(memory.module)
    lstm = modules[-1]
    if not isinstance(lstm, LSTMModule):
        raise TypeError(f"a critic's memory must end with an LSTMModule, got {type(lstm).__name__}")
    return modules[:-1], lstm


class RecordRecurrentStates:
    """Write each recurrent critic's states into collected ``[*B, T]`` batches.

    For every critic with memory (:func:`~torchrl_dcrl.modules.networks.critic_memory`), it
    writes ``<name>_h``/``<name>_c`` (the state before each step, zero where ``is_init``) and
    ``("next", <name>_h)``/``("next", <name>_c)`` (after it): the entries the critics would
    have recorded inside the collector's policy, with the parameters they have when the batch
    is recorded. The final states are carried to the next call, so consecutive batches of the
    same envs (a ``Collector``'s, or a synchronous ``MultiCollector``'s, in its order)
    continue each other; :meth:`reset` forgets them. Any leading batch dimensions are taken:
    a ``MultiSyncCollector``'s ``[workers, envs, T]`` batch as well as a ``Collector``'s
    ``[envs, T]``.

    Use it as the collector's ``postproc`` (``Collector(env, actor, ...,
    postproc=RecordRecurrentStates(oracle, standard, actor=actor))``) or call it on each batch.
    Given the ``actor``, it also checks on every batch, the first one included, that the actor's
    recurrent states were recorded: a batch collected on an env without the actor's
    ``TensorDictPrimer`` was acted with no memory, and it raises naming the fix.

    Critics that share a trunk (:mod:`torchrl_dcrl.modules.shared`) are recorded once; a
    critic on the actor's own trunk is not recorded at all when ``actor`` is given, since the
    collector recorded the actor's states while acting.

    Args:
        critics: the critics (``None`` and memoryless ones are skipped).
        actor: the policy that collected the batches, whose recorded states are checked.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl.data import Bounded, Composite
        >>> from torchrl_dcrl.modules import make_history_critic
        >>> spec = Composite(observation=Bounded(0, 10, (3, 3, 3), dtype=torch.uint8))
        >>> record = RecordRecurrentStates(make_history_critic(spec))
        >>> batch = TensorDict(
        ...     observation=torch.randint(0, 10, (2, 5, 3, 3, 3), dtype=torch.uint8),
        ...     is_init=torch.zeros(2, 5, 1, dtype=torch.bool),
        ...     batch_size=[2, 5],
        ... )
        >>> record(batch)["next", "standard_h"].shape
        torch.Size([2, 5, 1, 64])
    """

    def __init__(
        self, *critics: TensorDictModuleBase | None, actor: TensorDictModuleBase | None = None
    ) -> None:
        self.actor_states = recurrent_state_keys(actor)
        on_actor = [c for c in critics if getattr(c, "actor_trunk", False)]
        if on_actor and (actor is None or not on_actor[0].shares_trunk_with(actor)):
            raise ValueError(
                "a critic on the actor's trunk (make_actor_critic) reads the actor's recurrent "
                "states, which the collector records while acting: pass that actor, "
                "RecordRecurrentStates(..., actor=actor), so that they are checked and not "
                "recorded again"
            )
        memories = [critic_memory(c) for c in critics if c is not None]
        acting = {id(m) for m in actor.modules()} if actor is not None else set()
        self.memories = []
        for before, lstm in (_split(m) for m in memories if m is not None):
            # a critic on the actor's trunk: the collector recorded its states while acting;
            # two critics on one trunk: one recording
            if id(lstm) not in acting and all(lstm is not seen for _, seen in self.memories):
                self.memories.append((before, lstm))
        self._carry: dict[int, tuple[torch.Tensor, torch.Tensor]] = {}

    @property
    def keys(self) -> list:
        """Every entry written (root and ``"next"``)."""
        out = []
        for _, lstm in self.memories:
            out += [*lstm.in_keys[1:3], *lstm.out_keys[1:3]]
        return out

    def reset(self) -> None:
        """Forget the carried states: the next batch starts from zeros (or its ``is_init``)."""
        self._carry.clear()

    def _check_actor(self, batch: TensorDictBase) -> None:
        present = set(batch.keys(True))
        missing = [k for k in self.actor_states if k not in present]
        if missing:
            raise KeyError(
                f"the batch has no {missing}: the env that collected it lacks the actor's "
                "TensorDictPrimer, so the actor acted with no memory. Add it: "
                "env.append_transform(torchrl_dcrl.modules.recurrent_primers(actor)) (in every "
                "worker's env factory), or Collector(..., auto_register_policy_transforms=True)"
            )

    @torch.no_grad()
    def __call__(self, batch: TensorDictBase) -> TensorDictBase:
        """Record the states into ``batch`` (``[*B, T]``, time last) in place and return it."""
        if batch.ndim < 2:
            raise ValueError(
                f"expected a [*envs, time] batch, got batch_size {list(batch.batch_size)}: "
                "record the states on the collector's batch, before it is flattened or sampled "
                "(one env's trajectory: batch.unsqueeze(0))"
            )
        self._check_actor(batch)
        if "is_init" not in batch.keys():
            raise KeyError("the batch has no 'is_init' entry: add an InitTracker to the env")
        if batch.ndim > 2:  # [workers, envs, T]: one row per env, in a stable order
            flat = batch.reshape(-1, batch.shape[-1])
            self(flat)
            for key in self.keys:
                batch.set(key, flat.get(key).reshape(*batch.shape, *flat.get(key).shape[2:]))
            return batch
        starts = batch["is_init"].reshape(batch.shape)
        envs, steps = batch.shape
        for i, (before, module) in enumerate(self.memories):
            inputs = {k for m in before for k in m.in_keys}
            features = batch.select(*inputs, strict=False)
            for m in before:
                features = m(features)
            x = features[module.in_keys[0]]
            lstm = module.lstm
            layers = lstm.num_layers
            h, c = self._carry.get(i, (None, None))
            if h is None or h.shape[1] != envs:
                h = x.new_zeros(layers, envs, lstm.hidden_size)
                c = torch.zeros_like(h)
            keep = (~starts).to(x.dtype).T[..., None]  # [T, B, 1]: 0 where an episode starts
            hs, cs, hn, cn = [], [], [], []
            for t in range(steps):
                h, c = h * keep[t], c * keep[t]
                hs.append(h)
                cs.append(c)
                _, (h, c) = lstm(x[:, t : t + 1], (h, c))
                hn.append(h)
                cn.append(c)
            self._carry[i] = (h, c)
            # [T, layers, B, H] -> [B, T, layers, H], TorchRL's layout of recurrent states
            as_entry = lambda states: torch.stack(states).permute(2, 0, 1, 3)  # noqa: E731
            h_key, c_key = module.in_keys[1:3]
            next_h_key, next_c_key = module.out_keys[1:3]
            batch.set(h_key, as_entry(hs))
            batch.set(c_key, as_entry(cs))
            batch.set(next_h_key, as_entry(hn))
            batch.set(next_c_key, as_entry(cn))
        return batch
