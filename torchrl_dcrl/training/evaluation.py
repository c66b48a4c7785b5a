"""Evaluate a trained actor without the privileged state."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Literal

import torch
from torchrl.data import Categorical, OneHot
from torchrl.envs import Compose, EnvBase, ExplorationType, TransformedEnv, set_exploration_type

from torchrl_dcrl.envs import (
    RemovePrivilegedState,
    check_env,
    make_env,
    success_threshold,
)
from torchrl_dcrl.keys import privileged_state_keys
from torchrl_dcrl.modules import recurrent_primers
from torchrl_dcrl.training.agent import build_agent
from torchrl_dcrl.training.checkpoint import CheckpointError, load_checkpoint
from torchrl_dcrl.training.config import TrainConfig, env_kwargs

__all__ = ["deployment_env", "evaluate", "load_trained_actor", "run_env_kwargs", "success_text"]


def run_env_kwargs(config: TrainConfig, checkpoint: dict) -> dict:
    """``make_env``'s arguments for the envs of a trained run.

    ``env_kwargs(config)``, and a continuous-control run's normalization as its checkpoint
    holds it (the statistics the run was trained with, never new ones).
    """
    return env_kwargs(config, checkpoint.get("env_statistics"))


def load_trained_actor(run_dir: str, env: Callable[..., EnvBase] | None = None):
    """The actor of a run's checkpoint, ready to deploy: ``(actor, config, checkpoint)``.

    Oracle Guiding's keep-probability is set to 0, so the actor never reads the state.

    Args:
        run_dir: the run's log dir.
        env: the factory the run was trained with (``train(config, env=...)``), whose specs
            rebuild the networks; None for a suite's env id.

    Raises:
        CheckpointError: no readable checkpoint in ``run_dir``, or one that does not fit its
            own config.
    """
    state = load_checkpoint(run_dir)
    config = TrainConfig.from_record(state["config"])
    agent = build_agent(config, env)
    try:
        agent.loss.load_state_dict(state["loss"])
    except RuntimeError as err:
        raise CheckpointError(
            f"the checkpoint in {run_dir} does not fit its config ({err})"
        ) from err
    return agent.deploy().eval(), config, state


def deployment_env(
    actor: torch.nn.Module,
    env_id: str | None = None,
    *,
    num_envs: int,
    seed: int,
    env: EnvBase | Callable[..., EnvBase] | None = None,
    **env_kwargs,
) -> EnvBase:
    """Envs as the deployed ``actor`` meets them: no ``state``, and the actor's recurrent states.

    Every privileged entry of the env is removed, whatever its name
    (:func:`~torchrl_dcrl.keys.privileged_state_keys`: ``"state"``, or a ``PrivilegedState``'s
    ``state_key``).

    Args:
        actor: the policy that will act.
        env_id: a suite's id for :func:`~torchrl_dcrl.envs.make_env`, or None with ``env``.
        num_envs: envs stepped in parallel (ignored for an env instance).
        seed: the envs' seed (ignored for an env instance).
        env: your own env instead: a factory called as ``env(num_envs=..., seed=...)``, or an
            env instance (wrapped in new transforms; the instance itself is not changed).
        **env_kwargs: passed to ``make_env``.

    Raises:
        TypeError: both or neither of ``env_id`` and ``env``; ``env`` is not a TorchRL env.
        EnvError: the env lacks ``is_init``, ``episode_reward`` or ``step_count``.
    """
    if (env_id is None) == (env is None):
        raise TypeError("deployment_env takes an env id or env=..., exactly one of them")
    if env is None:
        env = make_env(env_id, num_envs=num_envs, seed=seed, **env_kwargs)
    elif not isinstance(env, EnvBase):
        env = env(num_envs=num_envs, seed=seed)
    check_env(env, needs_state=False, name="the evaluation env")
    # a new TransformedEnv over the same base: an env instance passed in keeps its transforms
    transforms = [RemovePrivilegedState(key) for key in privileged_state_keys(env)]
    primers = recurrent_primers(actor)
    transforms += [primers] if primers is not None else []
    return TransformedEnv(env, Compose(*transforms), auto_unwrap=True)


@torch.no_grad()
def evaluate(
    actor: torch.nn.Module,
    env_id: str | None = None,
    *,
    episodes: int,
    num_envs: int = 16,
    seed: int = 0,
    deterministic: bool = False,
    env: EnvBase | Callable[..., EnvBase] | None = None,
    success_above: float | None | Literal["suite"] = "suite",
    **env_kwargs,
) -> dict[str, float | list[float]]:
    """Run ``episodes`` episodes of ``actor`` on envs that hold no ``state``.

    The envs get :class:`~torchrl_dcrl.envs.RemovePrivilegedState`, so the evaluation also
    proves the actor never reads the state. Actions are sampled from the policy (its mode with
    ``deterministic=True``). An episode is a success when its return exceeds ``success_above``:
    by default the suite's :func:`~torchrl_dcrl.envs.success_threshold` (a positive return on
    MiniGrid, MiniWorld and your own env; POPGym has no success, and its rate is NaN).

    Args:
        actor: the trained actor.
        env_id: a suite's id, or None with ``env``.
        episodes: episodes to run.
        num_envs: envs in parallel (at most ``episodes``).
        seed: the envs' seed.
        deterministic: act with the policy's mode instead of sampling.
        env: your own env instead of ``env_id``: a factory called as
            ``env(num_envs=..., seed=...)`` or an env instance (see :func:`deployment_env`).
        success_above: the return a success exceeds; None: the env defines no success;
            ``"suite"``: ``success_threshold(env_id)`` (0.0 without ``env_id``).
        **env_kwargs: passed to ``make_env`` with ``env_id``.

    Returns:
        ``{"eval_return", "eval_return_std", "eval_success_rate", "eval_length", "episodes"}``,
        and for a discrete action space ``"eval_action_freq"``: the fraction of the steps played
        that took each action (a policy stuck on a few actions shows there; on
        Dynamic-Obstacles the agents that never step forward turn in place).

    Examples:
        >>> from torchrl_dcrl.envs import make_env
        >>> from torchrl_dcrl.modules import make_actor, observation_keys
        >>> probe = make_env("MiniGrid-Empty-5x5-v0", num_envs=1)
        >>> actor = make_actor(probe.observation_spec, probe.action_spec, observation_keys(probe))
        >>> evaluate(actor, "MiniGrid-Empty-5x5-v0", episodes=2)["episodes"]
        2
    """
    if episodes <= 0:
        return {
            "eval_return": math.nan,
            "eval_return_std": math.nan,
            "eval_success_rate": math.nan,
            "eval_length": math.nan,
            "episodes": 0,
        }  # no eval_action_freq: no step was played
    owned = not isinstance(env, EnvBase)  # an instance is the caller's, to close or reuse
    env = deployment_env(
        actor, env_id, num_envs=min(num_envs, episodes), seed=seed, env=env, **env_kwargs
    )
    returns, lengths = [], []
    spec = env.action_spec
    counts = torch.zeros(spec.space.n) if isinstance(spec, (OneHot, Categorical)) else None
    mode = ExplorationType.DETERMINISTIC if deterministic else ExplorationType.RANDOM
    td = env.reset()
    with set_exploration_type(mode):
        while len(returns) < episodes:
            td = actor(td)
            if counts is not None:
                action = td[env.action_key]
                action = action.argmax(-1) if isinstance(spec, OneHot) else action
                counts += torch.bincount(action.flatten(), minlength=len(counts))
            out, td = env.step_and_maybe_reset(td)
            done = out["next", "done"].squeeze(-1)
            returns += out["next", "episode_reward"][done].flatten().tolist()
            lengths += out["next", "step_count"][done].flatten().tolist()
    if owned:
        env.close()
    returns, lengths = torch.tensor(returns[:episodes]), torch.tensor(lengths[:episodes])
    if success_above == "suite":
        success_above = success_threshold(env_id) if env_id else 0.0
    return {
        "eval_return": returns.mean().item(),
        "eval_return_std": returns.std(correction=0).item(),
        "eval_success_rate": math.nan
        if success_above is None
        else (returns > success_above).float().mean().item(),
        "eval_length": lengths.float().mean().item(),
        "episodes": len(returns),
        **({} if counts is None else {"eval_action_freq": (counts / counts.sum()).tolist()}),
    }


def success_text(rate: float) -> str:
    """``"success 85%"``, or ``"no success defined"`` for a NaN rate (POPGym has no goal).

    Examples:
        >>> success_text(0.854), success_text(float("nan"))
        ('success 85%', 'no success defined')
    """
    return "no success defined" if math.isnan(rate) else f"success {rate:.0%}"
