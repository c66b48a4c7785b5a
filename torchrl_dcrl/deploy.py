"""A deployable actor: the trained policy alone, exported with ``torch.export``.

Deployment needs only ``pi(a | h)``: no critic and no state. :func:`export_actor` turns a
trained actor (from :func:`~torchrl_dcrl.modules.make_actor`, or the Oracle Guiding actor once
its keep-probability is 0; recurrent or memoryless; discrete or continuous actions) into one
pure tensor function of a single step,

    ``(*observations, h, c, is_init) -> (parameters, action, next_h, next_c)``

where ``parameters`` are the logits (discrete) or the Gaussian's mean (continuous) and
``action`` is the greedy action: the most likely one, or the mean through the squash to the
action bounds (what ``ExplorationType.DETERMINISTIC`` plays). A run trained on normalized
observations (continuous control, :mod:`~torchrl_dcrl.envs.control`) exports its
normalization too, so the deployed actor reads the env's raw observations.

with a dynamic batch size, exports it with ``torch.export`` and saves it as one ``.pt2`` file
(the observation keys, the recurrent-state shape and the action format ride along as metadata).
:func:`load_actor` gives back a :class:`DeployedActor` that needs neither TorchRL nor this
library's networks at run time: it keeps the recurrent state itself and acts on observations
alone, from tensors or from a TensorDict (which need not hold a ``state`` entry).
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.modules import LSTMModule, OneHotCategorical, TanhNormal

from torchrl_dcrl.modules.oracle_guiding import OracleGuidance

__all__ = ["ActorStep", "DeployedActor", "export_actor", "load_actor"]

_META = "torchrl_dcrl.json"


def _parts(actor: nn.Module) -> tuple[TensorDictModule, nn.Module, nn.Module]:
    sequence = actor.module[0] if hasattr(actor, "module") else actor
    while isinstance(sequence, TensorDictSequential) and len(sequence.module) == 1:
        sequence = sequence.module[0]
    modules = list(sequence.module) if isinstance(sequence, TensorDictSequential) else []
    if len(modules) == 2 and isinstance(modules[0], TensorDictSequential):
        modules = [*modules[0].module, modules[1]]  # a ProbabilisticActor's inner sequence
    if len(modules) != 3 or not isinstance(modules[1], (LSTMModule, TensorDictModule)):
        raise TypeError(
            "export_actor expects an actor of make_actor or make_oracle_guiding_actor "
            "(encoder -> LSTM or memoryless features -> head); got modules "
            f"{[type(m).__name__ for m in modules] or type(actor).__name__}"
        )
    return modules[0], modules[1], modules[2]


def _squash(actor: nn.Module) -> tuple[torch.Tensor, torch.Tensor] | None:
    """``(mid, half)`` of a continuous actor's action bounds, None for a discrete actor."""
    for module in actor.modules():
        kwargs = getattr(module, "distribution_kwargs", None)
        if getattr(module, "distribution_class", None) is TanhNormal and kwargs:
            low = torch.as_tensor(kwargs["low"], dtype=torch.float32)
            high = torch.as_tensor(kwargs["high"], dtype=torch.float32)
            return (high + low) / 2, (high - low) / 2
    return None


class ActorStep(nn.Module):
    """One step of a trained actor as a pure function of tensors (what gets exported).

    Args:
        actor: the training actor; its submodules are shared, not copied.
        normalization: ``{observation key: (loc, scale)}`` the training envs standardized
            those observations with (``ObservationNorm``, ``standard_normal=True``): the step
            then reads raw observations and standardizes them the same way.

    Examples:
        >>> import torch
        >>> from torchrl.data import Bounded, Composite, OneHot
        >>> from torchrl_dcrl.modules import make_actor
        >>> spec = Composite(observation=Bounded(0, 10, (3, 3, 3), dtype=torch.uint8))
        >>> step = ActorStep(make_actor(spec, OneHot(7)))
        >>> obs = torch.zeros(2, 3, 3, 3, dtype=torch.uint8)
        >>> h = torch.zeros(2, 1, 64)
        >>> logits, action, h, c = step(obs, h, h, torch.ones(2, dtype=torch.bool))
        >>> logits.shape, action.shape, h.shape
        (torch.Size([2, 7]), torch.Size([2]), torch.Size([2, 1, 64]))
    """

    def __init__(
        self,
        actor: nn.Module,
        normalization: Mapping[str, tuple[torch.Tensor, torch.Tensor]] | None = None,
    ) -> None:
        super().__init__()
        encoder, memory, head = _parts(actor)
        self.observation_keys = list(encoder.in_keys)
        self.encoder = encoder.module
        normalization = dict(normalization or {})
        unknown = [k for k in normalization if k not in self.observation_keys]
        if unknown:
            raise KeyError(f"normalization of {unknown[0]!r}, which the actor does not read")
        self.normalized = [k in normalization for k in self.observation_keys]
        for i, key in enumerate(self.observation_keys):
            loc, scale = normalization.get(key, (torch.zeros(()), torch.ones(())))
            self.register_buffer(f"loc_{i}", torch.as_tensor(loc, dtype=torch.float32))
            self.register_buffer(f"scale_{i}", torch.as_tensor(scale, dtype=torch.float32))
        if isinstance(memory, LSTMModule):
            self.lstm, self.features = memory.lstm, None
            self.hidden_shape = (self.lstm.num_layers, self.lstm.hidden_size)
        else:  # memoryless: the state passes through untouched
            self.lstm, self.features = None, memory.module
            self.hidden_shape = (1, 1)
        squash = _squash(actor)
        self.continuous = squash is not None
        mid, half = squash if squash is not None else (torch.zeros(()), torch.ones(()))
        self.register_buffer("action_mid", mid)
        self.register_buffer("action_half", half)
        if isinstance(head, OracleGuidance):
            if float(head.keep_probability) > 0:
                raise ValueError(
                    "the Oracle Guiding actor reads the state while its keep-probability is "
                    f"{float(head.keep_probability)}: set it to 0 before exporting"
                )
            self.head, self.zeros = head.head, head.state_features  # the state term is zero
        else:
            self.head, self.zeros = head.module, 0

    def forward(self, *inputs: torch.Tensor):
        """``(*observations, h, c, is_init) -> (parameters, action, next_h, next_c)``.

        ``h`` and ``c`` are ``[B, layers, hidden]`` (TorchRL's layout); they are reset to zero
        where ``is_init`` (``[B]`` bool) is set. ``action`` is the greedy action: the index of
        the largest logit, or ``mid + half * tanh(mean)`` for continuous actions.
        """
        *observations, h, c, is_init = inputs
        observations = [
            (o - getattr(self, f"loc_{i}")) / getattr(self, f"scale_{i}") if normalized else o
            for i, (o, normalized) in enumerate(zip(observations, self.normalized, strict=True))
        ]
        x = self.encoder(*observations)
        if self.lstm is None:
            features = self.features(x)
        else:
            keep = (~is_init.reshape(-1, 1, 1)).to(h.dtype)
            h, c = (h * keep).transpose(0, 1), (c * keep).transpose(0, 1)
            y, (h, c) = self.lstm(x.unsqueeze(1), (h.contiguous(), c.contiguous()))
            features, h, c = y[:, 0], h.transpose(0, 1), c.transpose(0, 1)
        if self.zeros:
            features = torch.cat([features, features.new_zeros(features.shape[0], self.zeros)], -1)
        out = self.head(features)
        if self.continuous:
            loc = out[0]  # (loc, scale): the mean, squashed to the bounds
            return loc, self.action_mid + self.action_half * torch.tanh(loc), h, c
        return out, out.argmax(-1), h, c


def export_actor(
    actor: nn.Module,
    path: str | Path,
    example: Mapping[str, torch.Tensor] | TensorDictBase,
    normalization: Mapping[str, tuple[torch.Tensor, torch.Tensor]] | None = None,
) -> Path:
    """Export ``actor``'s greedy policy with ``torch.export`` to ``path`` (a ``.pt2`` file).

    Args:
        actor: a trained actor (``make_actor``; Oracle Guiding at keep-probability 0).
        path: where to write.
        example: one batch of observations (e.g. ``env.reset()``): the shapes and dtypes to
            trace with; the batch size stays dynamic.
        normalization: the observations' standardization of the training envs, if any
            (:class:`ActorStep`); the exported actor then reads raw observations.

    Returns:
        ``path``.

    Raises:
        TypeError: the actor is not one of this library's recurrent actors.
        KeyError: ``example`` lacks one of the actor's observation keys (named).
    """
    step = ActorStep(actor, normalization).eval()
    missing = [k for k in step.observation_keys if k not in example.keys()]
    if missing:
        raise KeyError(f"the example has no {missing[0]!r} entry (the actor reads {missing})")
    observations = [example[k] for k in step.observation_keys]
    n = observations[0].shape[0]
    if n < 2:  # export specializes a batch of 1; trace with two rows
        observations = [torch.cat([o, o]) for o in observations]
        n = 2
    h = torch.zeros(n, *step.hidden_shape)
    args = (*observations, h, h.clone(), torch.zeros(n, dtype=torch.bool))
    batch = torch.export.Dim("batch", min=1)
    dynamic = tuple({0: batch} for _ in args)
    with torch.no_grad(), warnings.catch_warnings():
        # nn.LSTM rebuilds its flat-weight list on every call; export warns about it, and the
        # exported program is correct (tested against the training actor)
        warnings.filterwarnings("ignore", message=".*_flat_weights.*", category=UserWarning)
        program = torch.export.export(step, args, dynamic_shapes=(dynamic,))  # one *inputs
    one_hot = isinstance(_distribution(actor), type) and issubclass(
        _distribution(actor), OneHotCategorical
    )
    meta = {
        "observation_keys": step.observation_keys,
        "observation_shapes": {k: list(o.shape[1:]) for k, o in zip(step.observation_keys,
                                                                     observations, strict=True)},
        "observation_dtypes": {k: str(o.dtype) for k, o in zip(step.observation_keys,
                                                               observations, strict=True)},
        "hidden_shape": list(step.hidden_shape),
        "one_hot_actions": one_hot,
        "continuous_actions": step.continuous,
        "normalized": [k for k, n in zip(step.observation_keys, step.normalized, strict=True) if n],
    }  # fmt: skip
    path = Path(path)
    torch.export.save(program, str(path), extra_files={_META: json.dumps(meta)})
    return path


def _distribution(actor: nn.Module):
    for module in actor.modules():
        cls = getattr(module, "distribution_class", None)
        if cls is not None:
            return cls
    return None


class DeployedActor:
    """An exported actor that keeps its own recurrent state and acts on observations alone.

    Call :meth:`reset` (or pass ``is_init``) at episode starts. A TensorDict in, the same
    TensorDict out with ``action`` (one-hot if the actor was trained on one-hot actions) and
    ``logits`` (``loc``, the Gaussian's mean, for continuous actions); it reads only the
    observation entries (and ``is_init`` when present), raw as the env gives them.

    Examples:
        >>> import tempfile, torch
        >>> from torchrl.data import Bounded, Composite, OneHot
        >>> from torchrl_dcrl.modules import make_actor
        >>> spec = Composite(observation=Bounded(0, 10, (3, 3, 3), dtype=torch.uint8))
        >>> obs = {"observation": torch.zeros(4, 3, 3, 3, dtype=torch.uint8)}
        >>> path = tempfile.mktemp(suffix=".pt2")
        >>> policy = load_actor(export_actor(make_actor(spec, OneHot(7)), path, obs))
        >>> policy.act(observation=obs["observation"][:3]).shape
        torch.Size([3])
    """

    def __init__(self, program: torch.export.ExportedProgram, meta: dict) -> None:
        self.step = program.module()
        self.observation_keys: Sequence[str] = meta["observation_keys"]
        self.hidden_shape = tuple(meta["hidden_shape"])
        self.one_hot = bool(meta["one_hot_actions"])
        self.continuous = bool(meta.get("continuous_actions", False))
        self.n_actions: int | None = None
        self.h: torch.Tensor | None = None
        self.c: torch.Tensor | None = None

    def reset(self) -> None:
        """Forget the recurrent state: the next step starts new episodes."""
        self.h = self.c = None

    @torch.no_grad()
    def act(self, is_init: torch.Tensor | None = None, **observations: torch.Tensor):
        """The greedy action for one step of ``B`` envs: an index ``[B]``, or ``[B, dims]``."""
        missing = [k for k in self.observation_keys if k not in observations]
        if missing:
            raise KeyError(f"the deployed actor reads {list(self.observation_keys)}; "
                           f"{missing[0]!r} is missing")  # fmt: skip
        inputs = [observations[k] for k in self.observation_keys]
        n = inputs[0].shape[0]
        if self.h is None or self.h.shape[0] != n:
            self.h = torch.zeros(n, *self.hidden_shape)
            self.c = torch.zeros_like(self.h)
            is_init = torch.ones(n, dtype=torch.bool)
        if is_init is None:
            is_init = torch.zeros(n, dtype=torch.bool)
        logits, action, self.h, self.c = self.step(*inputs, self.h, self.c, is_init.reshape(n))
        self.logits = logits
        self.n_actions = logits.shape[-1]
        return action

    def __call__(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Write ``action`` and ``logits`` for the observations of ``tensordict``."""
        is_init = tensordict.get("is_init", None)
        action = self.act(
            is_init=None if is_init is None else is_init.reshape(-1),
            **{k: tensordict.get(k) for k in self.observation_keys},
        )
        if self.one_hot:
            action = torch.nn.functional.one_hot(action, self.n_actions).to(torch.long)
        tensordict.set("action", action.reshape(*tensordict.batch_size, *action.shape[1:]))
        parameters = "loc" if self.continuous else "logits"
        tensordict.set(parameters, self.logits.reshape(*tensordict.batch_size, -1))
        return tensordict


def load_actor(path: str | Path) -> DeployedActor:
    """Load an actor saved by :func:`export_actor`."""
    extra = {_META: ""}
    program = torch.export.load(str(path), extra_files=extra)
    if not extra[_META]:
        raise ValueError(f"{path} was not written by torchrl_dcrl's export_actor")
    return DeployedActor(program, json.loads(extra[_META]))
