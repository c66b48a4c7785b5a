"""Dials of the privileged state's quality: noise, distractor channels, a scale, a mask.

Each dial is a TorchRL transform on the privileged state alone, for stressing a critic that
reads it (issue 40, part 3): put one after the ``PrivilegedState`` of your own simulator to see
how a method copes with a state that is noisy, padded with channels that mean nothing, on a
wrong scale, or partly missing. Every dial first conditions the state from its spec, each
channel (the last dimension) mapped to ``(x - low) / (high - low)`` in [0, 1] as the grid
encoder's ``scale`` coding does, then applies itself in those units, and hands on a
``float32`` state with an ``Unbounded`` spec. The grid encoder takes such a grid as it is (a
floating-point ``[W, H, C]`` grid of an unbounded spec is read without any conditioning of
its own, :func:`~torchrl_dcrl.modules.encoders.is_conditioned_grid`), so a dial on a grid is
never undone by the network that reads it: a scale of 10 reaches the convolutions as a scale
of 10. (A vector state goes to the vector encoder, whose ``symlog`` of unbounded entries
compresses values beyond 1.)

At its neutral level (sigma 0, width 0, factor 1, fraction 0) every dial hands on the
conditioned state unchanged, so a dial's level 0 is the default conditioning.
"""

from __future__ import annotations

import math

import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey
from torchrl.data import Composite, TensorSpec, Unbounded
from torchrl.envs import Transform

from torchrl_dcrl.keys import STATE_KEY

__all__ = ["DIALS", "StateDial", "add_state_dial", "make_dial"]

#: the dials and what their level is: Gaussian noise (sigma, in units of each channel's
#: range), distractor channels of standard normal noise (how many), a scale factor, a mask
#: (the fraction of the state's entries zeroed, the same entries for the whole run)
DIALS = ("noise", "distractors", "scale", "mask")


def _channel_bounds(spec: TensorSpec, key: NestedKey) -> tuple[torch.Tensor, torch.Tensor]:
    space = getattr(spec, "space", None)
    low, high = getattr(space, "low", None), getattr(space, "high", None)
    if low is None or high is None:
        raise ValueError(
            f"a state dial conditions {key!r} from its spec's bounds, but its spec "
            f"({type(spec).__name__}) has none: give the state a Bounded spec"
        )
    shape = spec.shape
    low = torch.as_tensor(low, dtype=torch.float64).expand(shape).reshape(-1, shape[-1]).amin(0)
    high = torch.as_tensor(high, dtype=torch.float64).expand(shape).reshape(-1, shape[-1]).amax(0)
    if not (low.abs() < 1e10).all() or not (high.abs() < 1e10).all():
        raise ValueError(
            f"a state dial conditions {key!r} from its spec's bounds, but they are not finite "
            f"(low {low.tolist()}, high {high.tolist()})"
        )
    return low.float(), (high - low).clamp_min(1e-8).float()


class StateDial(Transform):
    """One dial of the privileged state's quality, at one level (the module docstring).

    Args:
        dial: ``"noise"``, ``"distractors"``, ``"scale"`` or ``"mask"`` (:data:`DIALS`).
        level: noise: sigma >= 0 in units of each channel's range; distractors: the number
            of channels >= 0 appended; scale: the factor > 0; mask: the fraction in [0, 1)
            of the state's entries zeroed.
        state_key: the privileged state's key (``"state"``; an env's is
            ``privileged_state_keys(env)``).
        seed: the seed of the dial's own random stream (noise, distractors) and of the mask.

    Raises:
        ValueError: an unknown dial, a level outside its range, or (when the env's specs are
            read) a state whose spec has no finite bounds.

    Examples:
        >>> import torch
        >>> from torchrl.data import Bounded, Composite
        >>> dial = StateDial("scale", 10.0)
        >>> spec = Composite(state=Bounded(0, 10, (2, 2, 3), dtype=torch.uint8))
        >>> dial.transform_observation_spec(spec)["state"].dtype
        torch.float32
        >>> from tensordict import TensorDict
        >>> td = TensorDict(state=torch.full((2, 2, 3), 5, dtype=torch.uint8))
        >>> dial(td)["state"][0, 0].tolist()
        [5.0, 5.0, 5.0]
    """

    def __init__(
        self, dial: str, level: float, *, state_key: NestedKey = STATE_KEY, seed: int = 0
    ) -> None:
        if dial not in DIALS:
            raise ValueError(f"dial must be one of {DIALS}, got {dial!r}")
        level = float(level)
        bad = {
            "noise": not level >= 0,
            "distractors": not (level >= 0 and level == int(level)),
            "scale": not level > 0,
            "mask": not 0 <= level < 1,
        }[dial]
        if bad or not math.isfinite(level):
            allowed = {"noise": "sigma >= 0", "distractors": "a whole number of channels >= 0",
                       "scale": "a factor > 0", "mask": "a fraction in [0, 1)"}[dial]  # fmt: skip
            raise ValueError(f"the {dial} dial takes {allowed}, got {level}")
        super().__init__(in_keys=[state_key], out_keys=[state_key])
        self.dial, self.level, self.state_key, self.seed = dial, level, state_key, seed
        self._generator = torch.Generator().manual_seed(seed)
        self._low: torch.Tensor | None = None
        self._span: torch.Tensor | None = None
        self._keep: torch.Tensor | None = None

    def _bounds_from(self, spec: TensorSpec) -> None:
        self._low, self._span = _channel_bounds(spec, self.state_key)
        if self.dial == "mask":
            event = spec.shape[len(spec.shape) - self._event_dims(spec) :]
            mask = torch.Generator().manual_seed(self.seed)
            self._keep = (torch.rand(event, generator=mask) >= self.level).float()

    def _event_dims(self, spec: TensorSpec) -> int:
        parent = self.parent
        batch = len(parent.batch_size) if parent is not None else 0
        return len(spec.shape) - batch

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        """The state's spec becomes ``Unbounded`` float32 (with the distractors' channels)."""
        if self.state_key not in observation_spec.keys(True, True):
            raise KeyError(
                f"no privileged state {self.state_key!r} among the env's outputs "
                f"{list(observation_spec.keys(True, True))}: put the dial after PrivilegedState"
            )
        spec = observation_spec[self.state_key]
        self._bounds_from(spec)
        shape = list(spec.shape)
        if self.dial == "distractors":
            shape[-1] += int(self.level)
        observation_spec[self.state_key] = Unbounded(
            shape=torch.Size(shape), dtype=torch.float32, device=spec.device
        )
        return observation_spec

    def _apply_transform(self, state: torch.Tensor) -> torch.Tensor:
        if self._low is None:
            raise RuntimeError(
                "the dial has not read the state's spec yet: use it in a TransformedEnv "
                "(or call transform_observation_spec on the env's observation spec first)"
            )
        x = (state.float() - self._low) / self._span  # each channel to [0, 1]
        if self.dial == "noise" and self.level > 0:
            x = x + self.level * torch.randn(x.shape, generator=self._generator)
        elif self.dial == "distractors" and self.level > 0:
            extra = torch.randn((*x.shape[:-1], int(self.level)), generator=self._generator)
            x = torch.cat([x, extra], -1)
        elif self.dial == "scale":
            x = x * self.level
        elif self.dial == "mask":
            x = x * self._keep
        return x

    def _reset(
        self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
    ) -> TensorDictBase:
        return self._call(tensordict_reset)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Apply to a tensordict outside an env (after ``transform_observation_spec``)."""
        return self._call(tensordict)


def make_dial(text: str, *, state_key: NestedKey = STATE_KEY, seed: int = 0) -> StateDial:
    """A dial from ``"<dial>=<level>"`` (``"noise=0.3"``, ``"distractors=32"``, ``"mask=0.5"``).

    Raises:
        ValueError: not of that form, or an unknown dial or a bad level (named).

    Examples:
        >>> make_dial("noise=0.3").level
        0.3
    """
    name, sep, value = text.partition("=")
    try:
        level = float(value)
    except ValueError:
        level = None
    if not sep or level is None:
        raise ValueError(
            f"a state dial is '<dial>=<level>' with the dial one of {DIALS}, got {text!r}"
        )
    return StateDial(name.strip(), level, state_key=state_key, seed=seed)


def add_state_dial(env, dial: str, seed: int = 0):
    """``env`` with the dial ``"<dial>=<level>"`` appended on its one privileged state.

    Raises:
        ValueError: the env has no privileged state, or several, or the dial is bad.
    """
    from torchrl_dcrl.keys import privileged_state_keys

    keys = privileged_state_keys(env)
    if len(keys) != 1:
        raise ValueError(
            f"the state dial {dial!r} needs one privileged state in the env, found {keys}"
        )
    env.append_transform(make_dial(dial, state_key=keys[0], seed=seed))
    return env
