"""A deployable actor: the trained policy alone, exported with ``torch.export``.

Deployment needs only ``pi(a | h)``: no critic and no state. :func:`export_actor` turns a
trained actor (from :func:`~torchrl_dcrl.modules.make_actor`, or the Oracle Guiding actor once
its keep-probability is 0) into one pure tensor function of a single step,

    ``(*observations, h, c, is_init) -> (logits, action, next_h, next_c)``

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
from torchrl.modules import LSTMModule, OneHotCategorical

from torchrl_dcrl.modules.oracle_guiding import OracleGuidance

__all__ = ["ActorStep", "DeployedActor", "export_actor", "load_actor"]

_META = "torchrl_dcrl.json"


def _parts(actor: nn.Module) -> tuple[TensorDictModule, LSTMModule, nn.Module]:
    sequence = actor.module[0] if hasattr(actor, "module") else actor
    while isinstance(sequence, TensorDictSequential) and len(sequence.module) == 1:
        sequence = sequence.module[0]
    modules = list(sequence.module) if isinstance(sequence, TensorDictSequential) else []
    if len(modules) == 2 and isinstance(modules[0], TensorDictSequential):
        modules = [*modules[0].module, modules[1]]  # a ProbabilisticActor's inner sequence
    if len(modules) != 3 or not isinstance(modules[1], LSTMModule):
        raise TypeError(
            "export_actor expects an actor of make_actor or make_oracle_guiding_actor "
            "(encoder -> LSTM -> head); got modules "
            f"{[type(m).__name__ for m in modules] or type(actor).__name__}"
        )
    return modules[0], modules[1], modules[2]


class ActorStep(nn.Module):
    """One step of a trained actor as a pure function of tensors (what gets exported).

    Args:
        actor: the training actor; its submodules are shared, not copied.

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

    def __init__(self, actor: nn.Module) -> None:
        super().__init__()
        encoder, lstm, head = _parts(actor)
        self.observation_keys = list(encoder.in_keys)
        self.encoder = encoder.module
        self.lstm = lstm.lstm
        if isinstance(head, OracleGuidance):
            if float(head.keep_probability) > 0:
                raise ValueError(
                    "the Oracle Guiding actor reads the state while its keep-probability is "
                    f"{float(head.keep_probability)}: set it to 0 before exporting"
                )
            self.head, self.zeros = head.head, head.state_features  # the state term is zero
        else:
            self.head, self.zeros = head.module, 0
        self.hidden_shape = (self.lstm.num_layers, self.lstm.hidden_size)

    def forward(self, *inputs: torch.Tensor):
        """``(*observations, h, c, is_init) -> (logits, action, next_h, next_c)``.

        ``h`` and ``c`` are ``[B, layers, hidden]`` (TorchRL's layout); they are reset to zero
        where ``is_init`` (``[B]`` bool) is set. ``action`` is the greedy (mode) action index.
        """
        *observations, h, c, is_init = inputs
        x = self.encoder(*observations)
        keep = (~is_init.reshape(-1, 1, 1)).to(h.dtype)
        h, c = (h * keep).transpose(0, 1), (c * keep).transpose(0, 1)
        y, (h, c) = self.lstm(x.unsqueeze(1), (h.contiguous(), c.contiguous()))
        features = y[:, 0]
        if self.zeros:
            features = torch.cat([features, features.new_zeros(features.shape[0], self.zeros)], -1)
        logits = self.head(features)
        return logits, logits.argmax(-1), h.transpose(0, 1), c.transpose(0, 1)


def export_actor(
    actor: nn.Module, path: str | Path, example: Mapping[str, torch.Tensor] | TensorDictBase
) -> Path:
    """Export ``actor``'s greedy policy with ``torch.export`` to ``path`` (a ``.pt2`` file).

    Args:
        actor: a trained actor (``make_actor``; Oracle Guiding at keep-probability 0).
        path: where to write.
        example: one batch of observations (e.g. ``env.reset()``): the shapes and dtypes to
            trace with; the batch size stays dynamic.

    Returns:
        ``path``.

    Raises:
        TypeError: the actor is not one of this library's recurrent actors.
        KeyError: ``example`` lacks one of the actor's observation keys (named).
    """
    step = ActorStep(actor).eval()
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
    ``logits``; it reads only the observation entries (and ``is_init`` when present).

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
        self.n_actions: int | None = None
        self.h: torch.Tensor | None = None
        self.c: torch.Tensor | None = None

    def reset(self) -> None:
        """Forget the recurrent state: the next step starts new episodes."""
        self.h = self.c = None

    @torch.no_grad()
    def act(self, is_init: torch.Tensor | None = None, **observations: torch.Tensor):
        """The greedy action index ``[B]`` for one step of ``B`` envs."""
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
        tensordict.set("logits", self.logits.reshape(*tensordict.batch_size, -1))
        return tensordict


def load_actor(path: str | Path) -> DeployedActor:
    """Load an actor saved by :func:`export_actor`."""
    extra = {_META: ""}
    program = torch.export.load(str(path), extra_files=extra)
    if not extra[_META]:
        raise ValueError(f"{path} was not written by torchrl_dcrl's export_actor")
    return DeployedActor(program, json.loads(extra[_META]))
