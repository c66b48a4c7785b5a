"""The training loop every recipe shares: collect -> DualGAE -> DualCriticLoss -> optimizer.

``train(config)`` runs a whole experiment (train, checkpoint, evaluate without the state, write
``summary.json`` and a learning-curve PNG) and returns the summary. ``main`` is the command
line of the recipes.
"""

from __future__ import annotations

import json
import random
import sys
import time
from collections import deque
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.collectors import Collector, MultiCollector
from torchrl.weight_update import SharedMemWeightSyncScheme

from torchrl_dcrl.envs import make_env
from torchrl_dcrl.modules import LinearDecay, recurrent_primers, set_keep_probability
from torchrl_dcrl.training.agent import Agent, build_agent
from torchrl_dcrl.training.checkpoint import (
    CheckpointError,
    load_checkpoint,
    save_checkpoint,
    trim_scalars,
)
from torchrl_dcrl.training.config import (
    ConfigError,
    TrainConfig,
    _flag,
    env_kwargs,
    parse_args,
)
from torchrl_dcrl.training.evaluation import evaluate
from torchrl_dcrl.training.health import (
    HeadSaturation,
    MonteCarloReturns,
    SaturationAlarm,
    clip_grad_norms,
    network_parameters,
)
from torchrl_dcrl.training.plotting import plot_health, plot_learning_curve

__all__ = ["main", "train", "update"]

#: Config fields that define the run; a resumed run must agree on them with its checkpoint.
IDENTITY = (
    "env",
    "algo",
    "objective",
    "beta",
    "beta_schedule",
    "beta_end",
    "beta_min",
    "beta_max",
    "agent_view_size",
    "num_envs",
    "steps_per_env",
    "hidden_size",
    "grid_coding",
    "embedding_norm",
    "observation_keys",
    "seed",
    "gamma",
    "lmbda",
    "sequence_length",
)
METRICS = "metrics"  # the CSV logger's experiment name: <log_dir>/metrics/scalars/*.csv


def _make_env(config: TrainConfig, num_envs: int, seed: int, policy=None):
    env = make_env(
        config.env, num_envs=num_envs, seed=seed, device=config.device, **env_kwargs(config)
    )
    if policy is not None:
        env.append_transform(recurrent_primers(policy))
    return env


def _seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def _make_worker_env(config: TrainConfig, num_envs: int, seed: int, policy=None):
    """:func:`_make_env` run inside a Ray worker, which first seeds the worker's own RNGs.

    A Ray collector seeds its envs only; the policy samples its actions from the worker
    process's global torch RNG, unseeded otherwise, so two runs of one seed would differ.
    (TorchRL's ``MultiCollector`` seeds its worker processes itself.)
    """
    _seed_everything(seed)
    return _make_env(config, num_envs, seed, policy)


def _optimizer(config: TrainConfig, params) -> torch.optim.Optimizer:
    if config.optimizer == "rmsprop":
        return torch.optim.RMSprop(
            params, lr=config.lr, alpha=config.rmsprop_alpha, eps=config.optimizer_eps, foreach=True
        )
    # foreach: one kernel per op over all tensors (PyTorch enables it by default on GPU only)
    return torch.optim.Adam(params, lr=config.lr, eps=config.optimizer_eps, foreach=True)


def _logger(config: TrainConfig, log_dir: Path):
    from torchrl.record.loggers import CSVLogger

    if config.logger == "csv":
        return CSVLogger(exp_name=METRICS, log_dir=str(log_dir))
    try:
        if config.logger == "tensorboard":
            from torchrl.record.loggers import TensorboardLogger

            return TensorboardLogger(exp_name=METRICS, log_dir=str(log_dir))
        from torchrl.record.loggers import WandbLogger

        return WandbLogger(exp_name=log_dir.name, save_dir=str(log_dir), config=config.to_dict())
    except ImportError as err:
        package = "tensorboard" if config.logger == "tensorboard" else "wandb"
        raise ConfigError(
            f"--logger {config.logger} needs {package}: pip install {package}"
        ) from err


def _collector(config: TrainConfig, agent: Agent, total_frames: int, seed: int):
    per_worker = config.num_envs // config.num_workers
    maker = _make_worker_env if config.collector == "ray" else _make_env
    makers = [
        partial(maker, config, per_worker, seed + 1000 * w, agent.policy)
        for w in range(config.num_workers)
    ]
    if config.collector == "ray":
        from torchrl.collectors.distributed import RayCollector

        from torchrl_dcrl.training.distributed import init_ray

        init_ray(config.ray_address)
        collector = RayCollector(
            makers,
            agent.policy,
            frames_per_batch=config.frames_per_batch,
            total_frames=total_frames,
            sync=True,  # one batch of every worker per update, stacked in worker order
            num_collectors=config.num_workers,
            remote_configs={"num_cpus": 1, "num_gpus": 0, "memory": 2 * 1024**3},
        )
        collector.update_policy_weights_()  # the workers start from the learner's weights
    elif config.collector == "multi":
        collector = MultiCollector(
            makers,
            agent.policy,
            frames_per_batch=config.frames_per_batch,
            total_frames=total_frames,
            sync=True,
            # workers keep their own copy, refreshed by update_policy_weights_() after each
            # update: never a mix of two weight versions inside one step
            weight_sync_schemes={"policy": SharedMemWeightSyncScheme(atomic=True)},
        )
    else:
        env = _make_env(config, config.num_envs, seed, agent.policy)
        collector = Collector(
            env, agent.policy, frames_per_batch=config.frames_per_batch, total_frames=total_frames
        )
    collector.set_seed(seed)
    return collector


def _as_sequences(batch: TensorDictBase) -> TensorDictBase:
    """``[envs, T]`` (``[workers, envs, T]`` from a MultiCollector) as ``[envs, T]``."""
    return batch.reshape(-1, batch.shape[-1])


def update(
    agent: Agent, optimizer: torch.optim.Optimizer, batch: TensorDictBase, config: TrainConfig
) -> dict[str, float]:
    """One update on a fresh ``[envs, T]`` batch: advantages once, then the optimizer steps.

    A2C takes one step on the whole batch. PPO cuts the batch into slices of
    ``sequence_length`` steps, each starting from the recurrent states recorded while acting,
    and takes ``epochs`` passes over shuffled minibatches of slices.

    Each network's gradient is clipped on its own (``config.grad_clip``); the metrics hold
    each one's norm before clipping (``grad_norm_<network>``) and the share of saturated units
    in each network's tanh head (``saturation_<network>``, docs/training.md).

    Returns:
        The mean of every loss term and diagnostic over the optimizer steps.
    """
    loss = agent.loss
    with torch.no_grad():
        loss.value_estimator(batch)  # the dual advantage, with the parameters that collected
    # only what the loss reads: indexing minibatches out of every recorded entry costs time
    batch = batch.select(*loss.in_keys, *loss.value_estimator.out_keys, "is_init", strict=False)
    if config.objective == "a2c":
        minibatches = [[batch]]
    else:
        envs, steps = batch.shape
        length = config.sequence_length
        slices = batch.reshape(envs, steps // length, length).reshape(-1, length)
        per_minibatch = max(1, config.minibatch_size // length)
        minibatches = [
            [slices[idx] for idx in torch.randperm(len(slices)).split(per_minibatch)]
            for _ in range(config.epochs)
        ]
    groups = network_parameters(loss)
    saturation = HeadSaturation(
        {
            "actor": loss.actor_network,
            **{critic: loss.critic_network(critic) for critic in loss.critics},
        }
    )
    sums: dict[str, float] = {}
    count = 0
    with saturation:
        for epoch in minibatches:
            for minibatch in epoch:
                out = loss(minibatch)
                total = sum(v for k, v in out.items() if k.startswith("loss_"))
                optimizer.zero_grad(set_to_none=True)
                total.backward()
                norms = clip_grad_norms(
                    groups, config.max_grad_norm, per_network=config.grad_clip == "per_network"
                )
                optimizer.step()
                metrics = {key: value.item() for key, value in out.items()}
                metrics["grad_norm"] = norms.pop("total")
                metrics.update({f"grad_norm_{name}": norm for name, norm in norms.items()})
                for key, value in metrics.items():
                    sums[key] = sums.get(key, 0.0) + value
                count += 1
    means = {key: value / count for key, value in sums.items()}
    means.update({f"saturation_{k}": v for k, v in saturation.fractions().items()})
    return means


def _resume_config(config: TrainConfig) -> tuple[TrainConfig, dict[str, Any]]:
    state = load_checkpoint(config.resume)
    stored = TrainConfig(**state["config"])
    explicit = getattr(config, "explicit", set())
    clashes = [f for f in IDENTITY if f in explicit and getattr(config, f) != getattr(stored, f)]
    if clashes:
        details = ", ".join(
            f"--{_flag(f)} {getattr(stored, f)!r} (got {getattr(config, f)!r})" for f in clashes
        )
        raise CheckpointError(f"{config.resume} was trained with {details}")
    for name in explicit - set(IDENTITY) - {"resume", "log_dir"}:
        setattr(stored, name, getattr(config, name))
    stored.resume, stored.log_dir = config.resume, config.resume
    return stored.validate(), state


def _load_state(agent: Agent, optimizer, state: dict[str, Any]) -> None:
    try:
        agent.loss.load_state_dict(state["loss"])
        optimizer.load_state_dict(state["optimizer"])
    except (RuntimeError, KeyError, ValueError) as err:
        raise CheckpointError(f"the checkpoint does not fit this agent ({err})") from err
    torch.set_rng_state(state["rng"]["torch"])
    np.random.set_state(state["rng"]["numpy"])
    random.setstate(state["rng"]["python"])


def setup(config: TrainConfig) -> dict[str, Any]:
    """Everything before the first frame: config, seeds, networks, optimizer, resume state.

    Raises:
        ConfigError, CheckpointError, ValueError, KeyError, ImportError: bad input, named.
    """
    state: dict[str, Any] = {}
    if config.resume:
        config, state = _resume_config(config)
    config.validate()
    if config.threads:
        torch.set_num_threads(config.threads)
    _seed_everything(config.seed)
    agent = build_agent(config)
    agent.loss.to(config.device)
    optimizer = _optimizer(config, agent.loss.parameters())
    if state:
        _load_state(agent, optimizer, state)
    log_dir = Path(config.log_dir)
    log_dir.mkdir(parents=True, exist_ok=True)
    frames = state.get("frames", 0)
    if state:
        trim_scalars(log_dir / METRICS / "scalars", frames)
    (log_dir / "config.json").write_text(json.dumps(config.to_dict(), indent=2) + "\n")
    return {
        "config": config,
        "agent": agent,
        "optimizer": optimizer,
        "state": state,
        "log_dir": log_dir,
        "logger": _logger(config, log_dir),
    }


def train(config: TrainConfig, *, _prepared: dict[str, Any] | None = None) -> dict[str, Any]:
    """Train, checkpoint, evaluate without the state, and write ``summary.json``.

    Args:
        config: the run's settings (``config.resume`` continues a killed run).

    Returns:
        The summary: ``frames``, ``wall_s``, ``fps``, ``train_return`` (mean of the last 100
        training episodes), ``eval_return``, ``eval_success_rate``, ``config`` and more.
    """
    run = _prepared or setup(config)
    config, agent, optimizer, state = run["config"], run["agent"], run["optimizer"], run["state"]
    log_dir, logger = run["log_dir"], run["logger"]
    frames, updates = state.get("frames", 0), state.get("updates", 0)
    wall = state.get("wall_s", 0.0)
    recent = deque(state.get("recent_returns", []), maxlen=100)
    recent_lengths = deque(state.get("recent_lengths", []), maxlen=100)
    schedule = LinearDecay(max(1, int(config.guide_decay_fraction * config.total_frames)))
    returns_seen = MonteCarloReturns(config.gamma)
    alarm = SaturationAlarm()
    health: dict[str, list[float]] = {}
    # whole batches: the budget is rounded up to a multiple of the frames per batch
    remaining = -(-(config.total_frames - frames) // config.frames_per_batch)
    remaining *= config.frames_per_batch
    # a resumed run reseeds its envs (their state is not checkpointed); the RNGs of torch,
    # numpy and random continue from the checkpoint
    segment_seed = config.seed + 7919 * updates

    def checkpoint() -> None:
        save_checkpoint(
            log_dir,
            {
                "config": config.to_dict(),
                "frames": frames,
                "updates": updates,
                "wall_s": wall,
                "loss": agent.loss.state_dict(),
                "optimizer": optimizer.state_dict(),
                "recent_returns": list(recent),
                "recent_lengths": list(recent_lengths),
                "env_seed": segment_seed,
                "rng": {
                    "torch": torch.get_rng_state(),
                    "numpy": np.random.get_state(),
                    "python": random.getstate(),
                },
            },
        )

    if remaining > 0:
        if agent.guided:
            set_keep_probability(agent.actor, schedule(frames))
        collector = _collector(config, agent, remaining, segment_seed)
        agent.memory.reset()  # the reseeded envs start new episodes
        returns_seen.reset()
        progress = _progress(config, frames)
        start = time.perf_counter()
        try:
            for batch in collector:
                batch = agent.memory(_as_sequences(batch))
                frames += batch.numel()
                done = batch["next", "done"].squeeze(-1)
                returns = batch["next", "episode_reward"][done].flatten().tolist()
                lengths = batch["next", "step_count"][done].flatten().tolist()
                recent.extend(returns)
                recent_lengths.extend(lengths)
                estimator = agent.loss.value_estimator
                if hasattr(estimator, "set_frames"):
                    estimator.set_frames(frames)  # what a beta schedule reads
                metrics = update(agent, optimizer, batch, config)
                updates += 1
                returns_seen.add(batch, agent.loss.critics)  # values written by the update
                for critic in agent.loss.critics:
                    ev = returns_seen.explained_variance(critic)
                    if ev is not None:
                        metrics[f"mc_explained_variance_{critic}"] = ev
                for key, value in metrics.items():
                    if key.startswith(HEALTH_METRICS):
                        health.setdefault(key, []).append(value)
                saturation = {
                    k.removeprefix("saturation_"): v
                    for k, v in metrics.items()
                    if k.startswith("saturation_")
                }
                for line in alarm.update(saturation, updates):
                    _warn(f"warning: {line}", progress)
                if agent.guided:
                    metrics["keep_probability"] = schedule(frames)
                    set_keep_probability(agent.actor, metrics["keep_probability"])
                collector.update_policy_weights_()
                now = time.perf_counter()
                wall, start = wall + now - start, now
                metrics["fps"] = frames / wall
                if returns:
                    metrics["episode_return"] = float(np.mean(returns))
                    metrics["episode_length"] = float(np.mean(lengths))
                for key, value in metrics.items():
                    logger.log_scalar(f"train/{key}", value, step=frames)
                if updates % config.checkpoint_every == 0:
                    checkpoint()
                    start += time.perf_counter() - now  # checkpoints are not training time
                if progress is not None:
                    progress.update(batch.numel())
                    progress.set_postfix(
                        fps=f"{metrics['fps']:.0f}",
                        ret=f"{np.mean(recent) if recent else float('nan'):.3f}",
                    )
        finally:
            collector.shutdown()
            if progress is not None:
                progress.close()
        checkpoint()

    if agent.guided:
        set_keep_probability(agent.actor, 0.0)  # deployed without the state
    eval_start = time.perf_counter()
    results = evaluate(
        agent.actor,
        config.env,
        episodes=config.eval_episodes,
        num_envs=config.num_envs,
        seed=config.seed + 10_000,
        **env_kwargs(config),
    )
    for key in ("eval_return", "eval_success_rate"):
        logger.log_scalar(f"eval/{key.removeprefix('eval_')}", results[key], step=frames)
    summary = {
        "frames": frames,
        "updates": updates,
        "wall_s": wall,
        "fps": frames / wall if wall else float("nan"),
        "train_return": float(np.mean(recent)) if recent else float("nan"),
        "train_length": float(np.mean(recent_lengths)) if recent_lengths else float("nan"),
        **results,
        "eval_s": time.perf_counter() - eval_start,
        "health": _health_summary(health, alarm),
        "config": config.to_dict(),
    }
    (log_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    curve = plot_learning_curve(
        log_dir / METRICS / "scalars",
        log_dir / "learning_curve.png",
        f"{config.algo} on {config.env}",
    )
    summary["learning_curve"] = str(curve) if curve else None
    diagnostics = plot_health(
        log_dir / METRICS / "scalars", log_dir / "health.png", f"{config.algo} on {config.env}"
    )
    summary["health_plot"] = str(diagnostics) if diagnostics else None
    return summary


#: Metrics summarized under ``"health"`` in summary.json (docs/training.md, "Training health").
HEALTH_METRICS = ("grad_norm", "saturation_", "mc_explained_variance_", "entropy")


def _health_summary(health: dict[str, list[float]], alarm: SaturationAlarm) -> dict[str, Any]:
    """Per health metric of this training segment: its mean, and its mean over the last 10 %."""
    out: dict[str, Any] = {}
    for key, values in sorted(health.items()):
        tail = values[-max(1, len(values) // 10) :]
        out[key] = {"mean": float(np.mean(values)), "final": float(np.mean(tail))}
    out["longest_saturated_streak"] = dict(alarm.longest)
    out["warnings"] = list(alarm.warnings)
    return out


def _warn(message: str, progress) -> None:
    if progress is not None:
        progress.write(message, file=sys.stderr)
    else:
        print(message, file=sys.stderr)


def _progress(config: TrainConfig, frames: int):
    if not config.progress:
        return None
    from tqdm import tqdm

    return tqdm(
        total=config.total_frames,
        initial=frames,
        unit="frames",
        dynamic_ncols=True,
        desc=f"{config.algo} {config.env}",
    )


def main(defaults: dict[str, Any], argv: list[str] | None = None, prog: str | None = None) -> int:
    """Command line of the recipes: parse, train, print the summary; bad input is one line."""
    config = parse_args(argv, defaults, prog=prog)
    try:
        run = setup(config)
    except (ConfigError, CheckpointError, ValueError, KeyError, ImportError) as err:
        message = err.args[0] if isinstance(err, KeyError) and err.args else err
        print(f"{prog or 'train'}: error: {message}", file=sys.stderr)
        return 2
    summary = train(run["config"], _prepared=run)
    print(
        f"{run['config'].algo} on {run['config'].env}: {summary['frames']} frames in "
        f"{summary['wall_s']:.0f} s ({summary['fps']:.0f} fps); train return "
        f"{summary['train_return']:.3f}; eval without state: return "
        f"{summary['eval_return']:.3f}, success {summary['eval_success_rate']:.0%} "
        f"over {summary['episodes']} episodes"
    )
    print(f"logs, checkpoint, summary.json and learning_curve.png in {run['log_dir']}")
    return 0
