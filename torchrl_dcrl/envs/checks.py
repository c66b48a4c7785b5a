"""What the training loop needs from an env, checked up front with the fix in the message."""

from __future__ import annotations

import difflib

from torch import nn
from torchrl.envs import EnvBase
from torchrl.modules.utils import get_primers_from_module

from torchrl_dcrl.keys import STATE_KEY, observation_keys_of, privileged_state_keys

__all__ = ["EnvError", "check_env", "missing_primers", "unknown_id"]

#: bookkeeping entry (:data:`~torchrl_dcrl.keys.BOOKKEEPING_KEYS`) -> the TorchRL transform that
#: writes it, and why the loop reads it
BOOKKEEPING = {
    "is_init": ("InitTracker()", "the recurrent networks reset their memory where it is True"),
    "episode_reward": ("RewardSum()", "the logged episode returns"),
    "step_count": ("StepCounter()", "the logged episode lengths"),
}


class EnvError(ValueError):
    """An env the training loop cannot use; the message names what is missing and the fix."""


def missing_primers(env: EnvBase, policy: nn.Module) -> list[str]:
    """The recurrent-state entries of ``policy`` that ``env``'s specs do not provide.

    ``policy``'s recurrent states are those its TorchRL recurrent modules ask a
    ``TensorDictPrimer`` for (what ``torchrl_dcrl.modules.recurrent_primers`` gives the env).
    """
    primer = get_primers_from_module(policy, warn=False)
    if primer is None:
        return []
    have = set(env.observation_spec.keys(True, True))
    return [str(k) for k in primer.primers.keys(True, True) if k not in have]


def check_env(
    env: EnvBase,
    *,
    needs_state: bool = True,
    num_envs: int | None = None,
    policy: nn.Module | None = None,
    name: str = "the env",
) -> EnvBase:
    """Check that ``env`` has what the loop reads; raise one error listing every fix.

    The loop needs a batched TorchRL env (``batch_size == [num_envs]``) with at least one
    observation the policy may read, a privileged state when a critic reads it (``state``, or
    its ``PrivilegedState``'s ``state_key``: :func:`~torchrl_dcrl.keys.privileged_state_keys`),
    ``is_init``, ``episode_reward`` and ``step_count`` (the transforms
    :func:`~torchrl_dcrl.envs.make_env` adds), and, when ``policy`` is given, the primers of
    its recurrent states.

    Args:
        env: the env to check.
        needs_state: whether a network reads the privileged state.
        num_envs: the batch size the env must have, if known.
        policy: the policy that will act in it (its recurrent states must be primed).
        name: how the message names the env.

    Returns:
        ``env``, unchanged.

    Raises:
        TypeError: ``env`` is not a TorchRL env.
        EnvError: anything else, all of it in one message.

    Examples:
        >>> from torchrl_dcrl.envs import make_env
        >>> env = check_env(make_env("MiniGrid-Empty-5x5-v0", num_envs=2), num_envs=2)
    """
    if not isinstance(env, EnvBase):
        raise TypeError(
            f"{name} is a {type(env).__name__}, not a TorchRL env: wrap a gymnasium env with "
            "torchrl.envs.GymWrapper and the transforms of docs/envs.md"
        )
    problems = []
    if len(env.batch_size) != 1 or (num_envs is not None and env.batch_size[0] != num_envs):
        want = f"[{num_envs}]" if num_envs is not None else "[num_envs]"
        problems.append(
            f"batch_size is {list(env.batch_size)}, expected {want} (a vector env: "
            "gymnasium.vector.SyncVectorEnv in a GymWrapper)"
        )
    keys = set(env.observation_spec.keys(True, True))
    privileged = privileged_state_keys(env)
    if not observation_keys_of(env.observation_spec, privileged):
        problems.append(
            f"no observation the policy may read (its entries: {sorted(map(str, keys))})"
        )
    if needs_state and not privileged:
        problems.append(
            f"no {STATE_KEY!r} entry for the critics: add torchrl_dcrl.envs.PrivilegedState(...) "
            "to its transforms (docs/envs.md, 'Bring your own environment')"
        )
    for key, (transform, why) in BOOKKEEPING.items():
        if key not in keys:
            problems.append(
                f"no {key!r} entry ({why}): add torchrl.envs.{transform} to its transforms"
            )
    if policy is not None:
        missing = missing_primers(env, policy)
        if missing:
            problems.append(
                f"no primer for the policy's recurrent states {missing}: "
                "env.append_transform(torchrl_dcrl.modules.recurrent_primers(policy)); without it "
                "the LSTM forgets its state at every step"
            )
    if problems:
        raise EnvError(f"{name}: " + "; ".join(problems))
    return env


def unknown_id(suite: str, env_id: str, known: list[str]) -> ValueError:
    """The error for an id ``suite`` does not register: the closest ids, not all of them."""
    close = difflib.get_close_matches(env_id, known, n=3, cutoff=0.6)
    hint = f"did you mean {', '.join(map(repr, close))}?" if close else "no id is close to it"
    return ValueError(
        f"unknown {suite} id {env_id!r}: {hint} ({len(known)} {suite} ids registered)"
    )
