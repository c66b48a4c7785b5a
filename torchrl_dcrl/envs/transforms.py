"""TorchRL transforms that expose a privileged state next to the observation, and remove it."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey
from torchrl.data import Composite, TensorSpec
from torchrl.envs import EnvBase, ExcludeTransform, Transform

from torchrl_dcrl.keys import STATE_KEY

__all__ = ["STATE_KEY", "PrivilegedState", "RemovePrivilegedState", "simulator_of"]


def simulator_of(env: EnvBase) -> Any:
    """The simulator object a TorchRL env wraps (a ``GymWrapper``'s gymnasium env), else ``env``."""
    return getattr(env, "_env", env)


class PrivilegedState(Transform):
    """Expose the privileged (full) state of a simulator under ``"state"``, next to ``observation``.

    The state is written on reset and on every step, and the observation spec gains its entry,
    so ``check_env_specs`` passes and collectors record it like any observation. Its key
    (``state_key``) travels with the env: the transform declares it in ``privileged_keys``,
    which :func:`~torchrl_dcrl.keys.privileged_state_keys` reads off the env's transforms, so
    ``observation_keys(env)`` leaves it out and the library's critics read it. It comes from
    one of three sources:

    * a key of the env's outputs (``source="full_grid"``): an entry of the wrapped env's
      observation dict, or of its info dict once a TorchRL info-dict reader puts it in the
      tensordict (``GymWrapper.set_info_dict_reader``). The entry is moved, not copied, so the
      policy cannot read it under its old name either.
    * a callable (``source=lambda sim: ...``): called on the simulator after every reset and
      step (see :func:`simulator_of`), returning the state batched like the env. ``spec`` is
      required then (unbatched: the transform expands it to the env's batch size).

    Args:
        source: an output key of the env, or a callable on the simulator.
        state_key: where to write the state. Defaults to ``"state"``; name it otherwise when
            the env already has an observation called ``"state"``.
        spec: the state's spec (required for a callable source).

    Raises:
        KeyError: the source key is not among the env's outputs (the message lists them).
        ValueError: ``state_key`` already names another output, or a callable has no spec.

    Examples:
        >>> import gymnasium as gym
        >>> import torch
        >>> from torchrl.data import Unbounded
        >>> from torchrl.envs import GymWrapper, TransformedEnv
        >>> env = TransformedEnv(
        ...     GymWrapper(gym.make("CartPole-v1")),
        ...     PrivilegedState(lambda sim: torch.as_tensor(sim.unwrapped.state),
        ...                     spec=Unbounded(shape=(4,), dtype=torch.float64)),
        ... )
        >>> td = env.reset()
        >>> td["state"].shape
        torch.Size([4])
        >>> from torchrl_dcrl.keys import privileged_state_keys
        >>> env = TransformedEnv(
        ...     GymWrapper(gym.make("CartPole-v1")),
        ...     PrivilegedState(lambda sim: torch.as_tensor(sim.unwrapped.state), state_key="priv",
        ...                     spec=Unbounded(shape=(4,), dtype=torch.float64)),
        ... )
        >>> privileged_state_keys(env)
        ['priv']
    """

    def __init__(
        self,
        source: NestedKey | Callable[[Any], torch.Tensor],
        *,
        state_key: NestedKey = STATE_KEY,
        spec: TensorSpec | None = None,
    ) -> None:
        self._callable = callable(source)
        if self._callable and spec is None:
            raise ValueError(
                "PrivilegedState(source=<callable>) needs spec=: the state's TensorSpec"
            )
        in_keys = [] if self._callable else [source]
        super().__init__(in_keys=in_keys, out_keys=[state_key])
        self.source = source
        self.state_key = state_key
        self.state_spec = spec

    @property
    def privileged_keys(self) -> list[NestedKey]:
        """The entries this transform writes that no policy may read: ``[state_key]``."""
        return [self.state_key]

    def _write(self, tensordict: TensorDictBase) -> TensorDictBase:
        if self._callable:
            parent = self.parent
            shape = (*parent.batch_size, *self.state_spec.shape)
            state = torch.as_tensor(self.source(simulator_of(parent.base_env)))
            tensordict.set(self.state_key, state.to(self.state_spec.dtype).reshape(shape))
        elif self.source != self.state_key:
            tensordict.rename_key_(self.source, self.state_key)
        return tensordict

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        return self._write(next_tensordict)

    def _reset(
        self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
    ) -> TensorDictBase:
        return self._write(tensordict_reset)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        """Add the state's spec (moving the source's, for a key source)."""
        keys = list(observation_spec.keys(True, True))
        if self.state_key in keys and (self._callable or self.source != self.state_key):
            raise ValueError(
                f"the env already outputs {self.state_key!r}: pick another state_key or rename "
                "that output, the privileged state must not overwrite it"
            )
        if self._callable:
            batch = observation_spec.shape
            observation_spec[self.state_key] = self.state_spec.expand(
                *batch, *self.state_spec.shape
            )
        else:
            if self.source not in keys:
                raise KeyError(
                    f"no privileged state source {self.source!r} among the env's outputs {keys}"
                )
            observation_spec[self.state_key] = observation_spec[self.source]
            if self.source != self.state_key:
                del observation_spec[self.source]
        return observation_spec

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Apply to a tensordict outside an env (key sources only)."""
        if self._callable:
            raise RuntimeError(
                "a callable PrivilegedState needs its env: use it in a TransformedEnv"
            )
        return self._write(tensordict)


class RemovePrivilegedState(ExcludeTransform):
    """Remove the privileged state for deployment and evaluation.

    After it, the state is neither in the env's specs nor in its outputs, so a policy run on the
    env cannot read it: a module with ``"state"`` among its inputs fails with a ``KeyError``.
    For an env whose ``PrivilegedState`` has another ``state_key``, remove that key: each of
    ``privileged_state_keys(env)`` (:func:`~torchrl_dcrl.keys.privileged_state_keys`), as the
    library's evaluation does.

    Args:
        state_key: the key to remove. Defaults to ``"state"``.

    Examples:
        >>> import gymnasium as gym
        >>> import torch
        >>> from torchrl.data import Unbounded
        >>> from torchrl.envs import GymWrapper, TransformedEnv, Compose
        >>> env = TransformedEnv(GymWrapper(gym.make("CartPole-v1")), Compose(
        ...     PrivilegedState(lambda sim: torch.as_tensor(sim.unwrapped.state),
        ...                     spec=Unbounded(shape=(4,), dtype=torch.float64)),
        ...     RemovePrivilegedState()))
        >>> "state" in env.reset().keys()
        False
    """

    def __init__(self, state_key: NestedKey = STATE_KEY) -> None:
        super().__init__(state_key)
        self.state_key = state_key
