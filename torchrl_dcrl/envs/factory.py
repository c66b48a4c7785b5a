"""``make_env``: one entry point over the env suites, dispatching on the id's prefix."""

from __future__ import annotations

from typing import Any

from torchrl.envs import TransformedEnv

__all__ = ["SUITES", "make_env"]

#: id prefix -> (module, builder): the suites ``make_env`` knows.
SUITES = {
    "MiniGrid-": ("torchrl_dcrl.envs.minigrid", "make_minigrid_env"),
    "MiniWorld-": ("torchrl_dcrl.envs.miniworld", "make_miniworld_env"),
    "popgym-": ("torchrl_dcrl.envs.popgym", "make_popgym_env"),
}


def make_env(env_id: str, **kwargs: Any) -> TransformedEnv:
    """Build a privileged-state env from any supported suite, by id.

    Every env it returns has ``observation`` (what the policy may read), ``state`` (the
    privileged state, for the critics only), ``is_init``, ``episode_reward`` and
    ``step_count``, batched over ``num_envs``.

    Args:
        env_id: ``MiniGrid-*``, ``MiniWorld-*`` or ``popgym-*``.
        **kwargs: passed to the suite's builder (``num_envs``, ``seed``, ``device``, and
            ``agent_view_size`` for MiniGrid, ``state`` for MiniWorld).

    Raises:
        ValueError: the id matches no suite (the message lists the prefixes), or the suite
            rejects it.
        TypeError: an argument the suite's builder does not take.

    Examples:
        >>> env = make_env("MiniGrid-Empty-Random-6x6-v0", num_envs=2, agent_view_size=3)
        >>> env.batch_size
        torch.Size([2])
    """
    import importlib

    for prefix, (module, builder) in SUITES.items():
        if env_id.startswith(prefix):
            return getattr(importlib.import_module(module), builder)(env_id, **kwargs)
    raise ValueError(
        f"unknown env id {env_id!r}: supported suites are {list(SUITES)} (id prefixes); "
        "for another simulator, wrap it with torchrl_dcrl.envs.PrivilegedState (docs/envs.md)"
    )
