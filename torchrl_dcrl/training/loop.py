"""The training loop every recipe shares: collect -> DualGAE -> DualCriticLoss -> optimizer.

``train(config)`` runs a whole experiment (train, checkpoint, evaluate without the state, write
``summary.json`` and a learning-curve PNG) and returns the summary. It reads as torch-ac's two
verbs over one :class:`Run`: :func:`collect` a batch (the critics' states recorded), then
:func:`learn` from it (advantages, then the optimizer steps); the health monitor, the logger
and the checkpoints watch each update. The parts live beside it: ``collection`` (envs and
collectors), ``learner`` (the update), ``checkpoint``, ``faults``, ``health``, ``logs``,
``summary``; ``cli`` is the recipes' command line.
"""

from __future__ import annotations

import copy
import json
import math
import signal
import time
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.data import TensorDictReplayBuffer

from torchrl_dcrl.envs import control_task, success_threshold
from torchrl_dcrl.envs.control import initial_statistics
from torchrl_dcrl.training.agent import Agent, build_agent, horizon_moves
from torchrl_dcrl.training.checkpoint import (
    CHECKPOINT,
    restore,
    resume_config,
    run_checkpoint,
    save_checkpoint,
    trim_scalars,
)
from torchrl_dcrl.training.collection import (
    EnvFactory,
    collect_batches,
    env_factory,
    factory_name,
    seed_everything,
)
from torchrl_dcrl.training.config import TrainConfig
from torchrl_dcrl.training.evaluation import evaluate
from torchrl_dcrl.training.faults import (
    Interrupted,
    NonFiniteError,
    PolicyOutputs,
    StopOnSignal,
    check_log_dir,
    guarded,
)
from torchrl_dcrl.training.health import HealthMonitor
from torchrl_dcrl.training.learner import make_optimizer, slice_buffer, update
from torchrl_dcrl.training.logs import (
    METRICS,
    advance,
    flush,
    log_update,
    make_logger,
    progress_bar,
    warn,
)
from torchrl_dcrl.training.plotting import plot_health, plot_learning_curve
from torchrl_dcrl.training.summary import machine, write_summary

__all__ = [
    "Run",
    "RunState",
    "checkpoint",
    "collect",
    "finish",
    "learn",
    "run_to_end",
    "setup",
    "train",
]


@dataclass
class RunState:
    """Where a run stands: what a checkpoint holds besides the networks and the optimizer.

    Examples:
        >>> state = RunState(frames=2048, updates=1, recent_returns=[1.0])
        >>> RunState.from_checkpoint(state.to_checkpoint()).frames
        2048
    """

    frames: int = 0
    updates: int = 0
    wall_s: float = 0.0
    recent_returns: deque = field(default_factory=deque)
    recent_lengths: deque = field(default_factory=deque)
    #: the envs' seed for this segment: ``seed + 7919 * updates`` at its start (set by setup)
    env_seed: int = 0

    def __post_init__(self) -> None:
        self.recent_returns = deque(self.recent_returns, maxlen=100)
        self.recent_lengths = deque(self.recent_lengths, maxlen=100)

    @classmethod
    def from_checkpoint(cls, state: dict[str, Any]) -> RunState:
        """The run state stored in a checkpoint (an empty dict: a fresh run)."""
        return cls(
            frames=state.get("frames", 0),
            updates=state.get("updates", 0),
            wall_s=state.get("wall_s", 0.0),
            recent_returns=state.get("recent_returns", []),
            recent_lengths=state.get("recent_lengths", []),
        )

    def to_checkpoint(self) -> dict[str, Any]:
        """The entries of a checkpoint that hold this state."""
        return {
            "frames": self.frames,
            "updates": self.updates,
            "wall_s": self.wall_s,
            "recent_returns": list(self.recent_returns),
            "recent_lengths": list(self.recent_lengths),
            "env_seed": self.env_seed,
        }

    def episodes_ended(self, batch: TensorDictBase) -> tuple[list[float], list[float]]:
        """Record the returns and lengths of the episodes that end in ``batch``; return them."""
        done = batch["next", "done"].squeeze(-1)
        returns = batch["next", "episode_reward"][done].flatten().tolist()
        lengths = batch["next", "step_count"][done].flatten().tolist()
        self.recent_returns.extend(returns)
        self.recent_lengths.extend(lengths)
        return returns, lengths


@dataclass
class Run:
    """One training run: its settings, agent, optimizer, logger, state and health monitor."""

    config: TrainConfig
    agent: Agent
    optimizer: torch.optim.Optimizer
    log_dir: Path
    logger: Any
    state: RunState
    health: HealthMonitor
    make_env: EnvFactory
    #: a continuous-control env's normalization (kept in the checkpoint), or None
    env_statistics: dict | None = None
    progress: Any = None
    buffer: TensorDictReplayBuffer | None = None

    @property
    def remaining_frames(self) -> int:
        """Frames left to collect: the budget rounded up to whole batches."""
        per_batch = self.config.frames_per_batch
        return -(-(self.config.total_frames - self.state.frames) // per_batch) * per_batch

    def kept(self) -> str:
        """What a stopped run leaves to resume from."""
        if (self.log_dir / CHECKPOINT).is_file():
            return f"the last checkpoint is kept (--resume {self.log_dir})"
        return "no checkpoint had been written yet"


def setup(config: TrainConfig, env: EnvFactory | None = None) -> Run:
    """Everything before the first frame: config, seeds, networks, optimizer, resume state.

    Args:
        config: the run's settings (``config.resume`` continues a stopped run, taking the
            settings in ``config.given`` from ``config`` and the others from the checkpoint).
        env: a factory of the user's envs (:func:`~torchrl_dcrl.training.collection.
            env_factory`) instead of ``config.env``'s suite; ``config.env`` then only names
            the run (default: ``custom:<factory name>``).

    Raises:
        ConfigError, CheckpointError, ValueError, KeyError, ImportError: bad input, named.
        EnvError: the user's env lacks something the loop reads (the message says what).
    """
    stored: dict[str, Any] = {}
    if env is not None and not config.env:
        config = copy.copy(config)  # the caller's config stays as it was
        config.env = f"custom:{factory_name(env)}"
    if config.resume:
        config, stored = resume_config(config)
    config.validate()
    check_log_dir(Path(config.log_dir))  # before any env or network is built
    statistics = stored.get("env_statistics")
    if statistics is None and env is None and control_task(config.env):
        # a continuous-control env's normalization, fixed for the run (envs/control.py)
        statistics = initial_statistics(config.env, gamma=config.gamma, seed=config.seed).to_dict()
    factory = env_factory(config, env, statistics)
    if config.threads:
        torch.set_num_threads(config.threads)
    seed_everything(config.seed)
    agent = build_agent(config, factory)
    actions = getattr(agent.actor.spec["action"].space, "n", None)  # the entropy's maximum
    agent.loss.to(config.device)
    optimizer = make_optimizer(config, agent.loss.parameters())
    if stored:
        restore(agent.loss, optimizer, stored)
    log_dir = Path(config.log_dir)
    log_dir.mkdir(parents=True, exist_ok=True)
    state = RunState.from_checkpoint(stored)
    if stored:
        trim_scalars(log_dir / METRICS / "scalars", state.frames)
        before = TrainConfig.from_record(stored["config"])
        for line in horizon_moves(before, config, state.frames):
            warn(f"warning: {line}")
    # a resumed run reseeds its envs (their state is not checkpointed); the RNGs of torch,
    # numpy and random continue from the checkpoint
    state.env_seed = config.seed + 7919 * state.updates
    (log_dir / "config.json").write_text(json.dumps(config.to_dict(), indent=2) + "\n")
    health = HealthMonitor(config.gamma, agent.loss.critics, actions)
    return Run(config, agent, optimizer, log_dir, make_logger(config, log_dir), state, health,
               factory, env_statistics=statistics)  # fmt: skip


def collect(run: Run) -> Iterator[TensorDictBase]:
    """Collect the remaining frames batch by batch, each with the critics' states recorded.

    The collector's policy is the actor alone; :class:`~torchrl_dcrl.modules.RecordRecurrentStates`
    then writes every recurrent critic's state at each step (with the critics' current
    parameters), continuing from the previous batch of the same envs.
    """
    run.agent.advance(run.state.frames)  # a resumed run's schedules, before its first step
    run.health.reset()
    yield from collect_batches(
        run.config, run.agent, run.remaining_frames, run.state.env_seed, run.make_env
    )


def learn(run: Run, batch: TensorDictBase) -> dict[str, float]:
    """Estimate the advantages and update on ``batch``; return the update's metrics."""
    state, agent = run.state, run.agent
    state.frames += batch.numel()
    scheduled = agent.advance(state.frames)  # what a beta schedule reads, the next keep-prob.
    if run.buffer is None and run.config.objective == "ppo":
        run.buffer = slice_buffer(run.config)
    try:
        metrics = update(agent, run.optimizer, batch, run.config, run.buffer)
    except NonFiniteError as err:
        raise NonFiniteError(
            f"update {state.updates + 1} (frames {state.frames - batch.numel()}-{state.frames}): "
            f"{err}; stopped without a checkpoint of it; {run.kept()}"
        ) from None
    state.updates += 1
    return {**metrics, **scheduled}


def checkpoint(run: Run) -> None:
    """Write the run's checkpoint (atomically): networks, optimizer, run state, RNG states."""
    entries = run.state.to_checkpoint()
    if run.env_statistics is not None:  # what the run's envs are normalized with
        entries["env_statistics"] = run.env_statistics
    save_checkpoint(run.log_dir, run_checkpoint(run.config, entries, run.agent.loss, run.optimizer))


def train(config: TrainConfig, env: EnvFactory | None = None) -> dict[str, Any]:
    """Train, checkpoint, evaluate without the state, and write ``summary.json``.

    Each batch: :func:`collect` it, :func:`learn` from it, let the health monitor look at it,
    log, and every ``checkpoint_every`` updates checkpoint. A SIGTERM or SIGINT stops after
    the update with a checkpoint; any other early stop is a
    :class:`~torchrl_dcrl.training.faults.RunStopped` that says what was kept.

    Args:
        config: the run's settings (``config.resume`` continues a stopped run).
        env: your own envs instead of ``config.env``'s suite: a factory called as
            ``env(num_envs=..., seed=...)`` that returns a batched TorchRL env with the policy's
            observations, ``state`` (unless ``algo="recurrent"``), ``is_init``, ``step_count``
            and ``episode_reward`` (docs/envs.md, "Bring your own environment").

    Returns:
        The summary: ``frames``, ``wall_s``, ``fps``, ``train_return`` (mean of the last 100
        training episodes), ``eval_return``, ``eval_success_rate``, ``health``, ``config``.
    """
    return run_to_end(setup(config, env))


def run_to_end(
    run: Run, on_batch: Callable[[Run, TensorDictBase], None] | None = None
) -> dict[str, Any]:
    """:func:`train` on a :func:`setup` run: its remaining frames, then :func:`finish`.

    ``on_batch(run, batch)``, if given, sees each collected batch before its update, with the
    parameters that collected it (a probe's hook, e.g. ``benchmarks/probe_networks.py``); its
    time counts as training time.
    """
    config, state = run.config, run.state
    if run.remaining_frames > 0:
        run.progress = progress_bar(config, state.frames)
        start = time.perf_counter()
        outputs = PolicyOutputs(run.agent.actor)
        where = lambda: (state.frames, state.updates)  # noqa: E731
        try:
            with StopOnSignal() as stop, outputs:
                batches = guarded(collect(run), outputs, env=config.env, where=where,
                                  kept=run.kept)  # fmt: skip
                for batch in batches:
                    returns, lengths = state.episodes_ended(batch)
                    if on_batch is not None:
                        on_batch(run, batch)
                    metrics = learn(run, batch)
                    metrics, warnings = run.health.observe(
                        batch, metrics, updates=state.updates, frames=state.frames,
                        total_frames=config.total_frames,
                    )  # fmt: skip
                    for line in warnings:
                        warn(f"warning: {line}", run.progress)
                    now = time.perf_counter()
                    state.wall_s, start = state.wall_s + now - start, now
                    logged = log_update(run.logger, metrics, state.frames, state.wall_s, returns,
                                        lengths)  # fmt: skip
                    advance(run.progress, batch.numel(), logged["fps"], state.recent_returns)
                    if state.updates % config.checkpoint_every == 0 or stop.signum:
                        checkpoint(run)
                        start += time.perf_counter() - now  # checkpoints are not training time
                    if stop.signum:
                        name = signal.Signals(stop.signum).name
                        raise Interrupted(
                            f"{name}: stopped after update {state.updates} ({state.frames} "
                            f"frames), checkpoint written; continue with --resume {run.log_dir}",
                            stop.signum,
                        )
        finally:
            if run.progress is not None:
                run.progress.close()
            flush(run.logger)
        checkpoint(run)
    return finish(run)


def finish(run: Run) -> dict[str, Any]:
    """Evaluate the actor without the state; write ``summary.json`` and the plots."""
    config, state = run.config, run.state
    actor = run.agent.deploy()  # Oracle Guiding's mask closed: deployed without the state
    eval_start = time.perf_counter()
    results = evaluate(
        actor,
        env=run.make_env,
        episodes=config.eval_episodes,
        num_envs=config.num_envs,
        seed=config.seed + 10_000,
        success_above=success_threshold(config.env),
    )
    for key in ("eval_return", "eval_success_rate"):
        if not math.isnan(results[key]):  # no episodes, or no success defined (POPGym)
            run.logger.log_scalar(
                f"eval/{key.removeprefix('eval_')}", results[key], step=state.frames
            )
    recent, lengths = state.recent_returns, state.recent_lengths
    summary = {
        "frames": state.frames,
        "updates": state.updates,
        "wall_s": state.wall_s,
        "fps": state.frames / state.wall_s if state.wall_s else float("nan"),
        "train_return": float(np.mean(recent)) if recent else float("nan"),
        "train_length": float(np.mean(lengths)) if lengths else float("nan"),
        **results,
        "eval_s": time.perf_counter() - eval_start,
        "health": run.health.summary(),
        "machine": machine(),  # returns are exact for one processor and vector unit, not across
        "config": config.to_dict(),
    }
    write_summary(run.log_dir, summary)
    title = f"{config.algo} on {config.env}"
    scalars = run.log_dir / METRICS / "scalars"
    curve = plot_learning_curve(scalars, run.log_dir / "learning_curve.png", title)
    summary["learning_curve"] = str(curve) if curve else None
    diagnostics = plot_health(scalars, run.log_dir / "health.png", title)
    summary["health_plot"] = str(diagnostics) if diagnostics else None
    return summary
