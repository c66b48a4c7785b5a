"""``make_env``: one entry point over the env suites, dispatching on the id's prefix."""

from __future__ import annotations

import difflib
import importlib
from typing import Any

from torchrl.envs import TransformedEnv

__all__ = [
    "CONTROL_PREFIXES",
    "MINIGRID_PREFIXES",
    "SUITES",
    "control_task",
    "make_env",
    "success_threshold",
]

#: the id prefixes of the grid worlds: MiniGrid's games and BabyAI's levels, which are MiniGrid
#: envs with the same codes and actions (their text mission is dropped: no network reads it, so
#: only a level whose mission is fixed, such as ``BabyAI-GoToRedBallGrey-v0``, can be learned)
MINIGRID_PREFIXES = ("MiniGrid-", "BabyAI-")
#: id prefix -> (module, builder): the suites ``make_env`` knows.
SUITES = {
    "MiniGrid-": ("torchrl_dcrl.envs.minigrid", "make_minigrid_env"),
    "BabyAI-": ("torchrl_dcrl.envs.minigrid", "make_minigrid_env"),
    "MiniWorld-": ("torchrl_dcrl.envs.miniworld", "make_miniworld_env"),
    "popgym-": ("torchrl_dcrl.envs.popgym", "make_popgym_env"),
    # the Tiger POMDP, its listening accuracy in the id (Tiger-0.6-v0)
    "Tiger-": ("torchrl_dcrl.envs.tiger", "make_tiger_env"),
    # continuous control with half the observation hidden (-P positions, -V velocities)
    **{
        f"{task}-": ("torchrl_dcrl.envs.control", "make_control_env")
        for task in ("HalfCheetah", "Hopper", "Walker2d", "Ant", "Pendulum")
    },
}


def make_env(env_id: str, **kwargs: Any) -> TransformedEnv:
    """Build a privileged-state env from any supported suite, by id.

    Every env it returns has ``observation`` (what the policy may read), ``state`` (the
    privileged state, for the critics only), ``is_init``, ``episode_reward`` and
    ``step_count``, batched over ``num_envs``.

    Args:
        env_id: ``MiniGrid-*``, ``MiniWorld-*``, ``popgym-*``, or a continuous-control POMDP
            (``HalfCheetah-P-v5``, ``Pendulum-V-v1``, ...: :mod:`~torchrl_dcrl.envs.control`).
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
    for prefix, (module, builder) in SUITES.items():
        if env_id.startswith(prefix):
            return getattr(importlib.import_module(module), builder)(env_id, **kwargs)
    close = difflib.get_close_matches(env_id, _registered_ids(), n=3, cutoff=0.6)
    hint = f"did you mean {', '.join(map(repr, close))}? " if close else ""
    raise ValueError(
        f"unknown env id {env_id!r}: {hint}the suites here are {list(SUITES)} (id prefixes); "
        "to train on another simulator, pass a factory: train(config, env=...) "
        "(docs/envs.md, 'Bring your own environment')"
    )


#: the id prefixes of the continuous-control tasks: a score to maximize, no goal to reach
CONTROL_PREFIXES = tuple(p for p, (m, _) in SUITES.items() if m.endswith(".control"))


def control_task(env_id: str) -> bool:
    """Whether ``env_id`` is a continuous-control task (:mod:`~torchrl_dcrl.envs.control`)."""
    return env_id.startswith(CONTROL_PREFIXES)


def success_threshold(env_id: str) -> float | None:
    """The return above which an episode of ``env_id`` counts as a success; None if none does.

    MiniGrid and MiniWorld pay a positive reward exactly when the goal is reached, so a
    success is a positive return; an env of your own is read the same way. POPGym's envs have
    no goal: their return is a score normalized to [-1, 1] (Morad et al., 2023), so they have
    no success rate; nor have the continuous-control tasks, whose return is a score too.

    Examples:
        >>> success_threshold("MiniGrid-DoorKey-5x5-v0")
        0.0
        >>> print(success_threshold("popgym-AutoencodeEasy-v0"))
        None
    """
    return None if env_id.startswith(("popgym-", *CONTROL_PREFIXES)) else 0.0


def _registered_ids() -> list[str]:
    """The ids of the suites that are installed (MiniWorld's are left out: it opens a display)."""
    import gymnasium as gym

    for module in ("minigrid", "popgym"):
        try:
            importlib.import_module(module)
        except ImportError:
            pass
    return [k for k in gym.registry if k.startswith(tuple(SUITES))]
