"""Evaluate a trained actor without the privileged state."""

from __future__ import annotations

import math

import torch
from torchrl.envs import ExplorationType, set_exploration_type

from torchrl_dcrl.envs import RemovePrivilegedState, make_env
from torchrl_dcrl.modules import recurrent_primers

__all__ = ["deployment_env", "evaluate", "load_trained_actor"]


def load_trained_actor(run_dir: str):
    """The actor of a run's checkpoint, ready to deploy: ``(actor, config, checkpoint)``.

    Oracle Guiding's keep-probability is set to 0, so the actor never reads the state.

    Raises:
        CheckpointError: no readable checkpoint in ``run_dir``, or one that does not fit its
            own config.
    """
    from torchrl_dcrl.modules import set_keep_probability
    from torchrl_dcrl.training.agent import build_agent
    from torchrl_dcrl.training.checkpoint import CheckpointError, load_checkpoint
    from torchrl_dcrl.training.config import TrainConfig

    state = load_checkpoint(run_dir)
    config = TrainConfig(**state["config"])
    agent = build_agent(config)
    try:
        agent.loss.load_state_dict(state["loss"])
    except RuntimeError as err:
        raise CheckpointError(
            f"the checkpoint in {run_dir} does not fit its config ({err})"
        ) from err
    if agent.guided:
        set_keep_probability(agent.actor, 0.0)
    return agent.actor.eval(), config, state


def deployment_env(actor: torch.nn.Module, env_id: str, *, num_envs: int, seed: int, **env_kwargs):
    """Envs as the deployed ``actor`` meets them: no ``state``, and the actor's recurrent states."""
    env = make_env(env_id, num_envs=num_envs, seed=seed, **env_kwargs)
    env.append_transform(RemovePrivilegedState())
    env.append_transform(recurrent_primers(actor))
    return env


@torch.no_grad()
def evaluate(
    actor: torch.nn.Module,
    env_id: str,
    *,
    episodes: int,
    num_envs: int = 16,
    seed: int = 0,
    deterministic: bool = False,
    **env_kwargs,
) -> dict[str, float]:
    """Run ``episodes`` episodes of ``actor`` on envs that hold no ``state``.

    The envs get :class:`~torchrl_dcrl.envs.RemovePrivilegedState`, so the evaluation also
    proves the actor never reads the state. Actions are sampled from the policy (its mode with
    ``deterministic=True``). An episode is a success when its return is positive (MiniGrid's
    reward is positive exactly when the goal is reached).

    Returns:
        ``{"eval_return", "eval_return_std", "eval_success_rate", "eval_length", "episodes"}``.
    """
    if episodes <= 0:
        return {
            "eval_return": math.nan,
            "eval_return_std": math.nan,
            "eval_success_rate": math.nan,
            "eval_length": math.nan,
            "episodes": 0,
        }
    env = deployment_env(actor, env_id, num_envs=min(num_envs, episodes), seed=seed, **env_kwargs)
    returns, lengths = [], []
    mode = ExplorationType.DETERMINISTIC if deterministic else ExplorationType.RANDOM
    td = env.reset()
    with set_exploration_type(mode):
        while len(returns) < episodes:
            td = actor(td)
            out, td = env.step_and_maybe_reset(td)
            done = out["next", "done"].squeeze(-1)
            returns += out["next", "episode_reward"][done].flatten().tolist()
            lengths += out["next", "step_count"][done].flatten().tolist()
    env.close()
    returns, lengths = torch.tensor(returns[:episodes]), torch.tensor(lengths[:episodes])
    return {
        "eval_return": returns.mean().item(),
        "eval_return_std": returns.std(correction=0).item(),
        "eval_success_rate": (returns > 0).float().mean().item(),
        "eval_length": lengths.float().mean().item(),
        "episodes": len(returns),
    }
