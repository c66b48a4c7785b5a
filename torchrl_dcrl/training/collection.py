"""Collection: the envs a run builds, the TorchRL collector, and batches with critic states.

The loop builds envs from a factory (:func:`env_factory`: ``config.env`` by id, or the user's
own), one per collector worker, for the final evaluation and again on resume. The collector
(:func:`make_collector`: TorchRL's ``Collector``, ``MultiCollector`` or ``RayCollector``, by
``config.collector``) runs the actor alone; :func:`collect_batches` then records every
recurrent critic's state into each ``[envs, T]`` batch.
"""

from __future__ import annotations

import random
from collections.abc import Callable, Iterator
from functools import partial
from typing import Any

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.collectors import Collector, MultiCollector
from torchrl.envs import EnvBase
from torchrl.weight_update import SharedMemWeightSyncScheme

from torchrl_dcrl.envs import check_env, make_env
from torchrl_dcrl.envs.dials import add_state_dial
from torchrl_dcrl.modules import recurrent_primers
from torchrl_dcrl.training.agent import Agent
from torchrl_dcrl.training.config import TrainConfig, env_kwargs
from torchrl_dcrl.training.distributed import init_ray
from torchrl_dcrl.training.faults import check_workers

__all__ = [
    "EnvFactory",
    "as_sequences",
    "collect_batches",
    "env_factory",
    "factory_name",
    "make_collector",
    "make_primed_env",
    "seed_everything",
]

#: ``factory(num_envs=..., seed=...)`` -> a batched TorchRL env with ``observation``/``state``.
EnvFactory = Callable[..., EnvBase]


def _suite_env(env_id: str, device: str, kwargs: dict[str, Any], *, num_envs: int, seed: int):
    return make_env(env_id, num_envs=num_envs, seed=seed, device=device, **kwargs)


def factory_name(factory: EnvFactory) -> str:
    """How a user's env factory is named in messages and in ``config.env`` (``custom:<name>``)."""
    return getattr(factory, "__name__", type(factory).__name__)


def _user_env(factory: EnvFactory, needs_state: bool, *, num_envs: int, seed: int) -> EnvBase:
    env = factory(num_envs=num_envs, seed=seed)
    return check_env(
        env, needs_state=needs_state, num_envs=num_envs,
        name=f"the env of {factory_name(factory)}(num_envs={num_envs}, seed={seed})",
    )  # fmt: skip


def env_factory(
    config: TrainConfig, env: EnvFactory | None = None, statistics: dict | None = None
) -> EnvFactory:
    """How the loop builds its envs: from ``config.env`` by id, or from the user's factory.

    The loop builds envs for the collector (one per worker), for the final evaluation and
    again on resume, each with its own seed and size, so it takes a factory, called as
    ``env(num_envs=..., seed=...)``; every env it returns is checked with
    :func:`~torchrl_dcrl.envs.check_env`. ``statistics``: a continuous-control run's
    normalization (:func:`~torchrl_dcrl.envs.control.initial_statistics`), the same for every
    env of the run.

    Raises:
        TypeError: ``env`` is an env instance, or not callable.
    """
    if env is None:
        factory = partial(_suite_env, config.env, config.device, env_kwargs(config, statistics))
    elif isinstance(env, EnvBase) or not callable(env):
        raise TypeError(
            f"env must be a factory, got a {type(env).__name__}: the loop builds its envs "
            "itself (collection, evaluation, resume), so pass "
            "env=lambda num_envs, seed: make_my_env(num_envs, seed) (docs/envs.md)"
        )
    else:
        factory = partial(_user_env, env, needs_state=config.algo != "recurrent")
    if config.state_dial:
        return partial(_dialed_env, factory, config.state_dial)
    return factory


def _dialed_env(factory: EnvFactory, dial: str, *, num_envs: int, seed: int) -> EnvBase:
    """An env of ``factory`` with ``dial`` (``"noise=0.3"``) on its privileged state."""
    return add_state_dial(factory(num_envs=num_envs, seed=seed), dial, seed)


def make_primed_env(factory: EnvFactory, num_envs: int, seed: int, policy=None) -> EnvBase:
    """An env of ``factory``, with the primer of ``policy``'s recurrent states if it has any."""
    env = factory(num_envs=num_envs, seed=seed)
    primer = recurrent_primers(policy) if policy is not None else None
    if primer is not None:  # a memoryless policy has no recurrent state
        env.append_transform(primer)
    return env


def seed_everything(seed: int) -> None:
    """Seed Python's, numpy's and torch's global generators."""
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def _make_process_env(factory: EnvFactory, num_envs: int, seed: int, policy=None):
    """:func:`make_primed_env` run inside a collector process, which steps with one torch thread.

    The policy acts on batches of a few envs, where more threads only add synchronization;
    the learner keeps the other core(s).
    """
    torch.set_num_threads(1)
    return make_primed_env(factory, num_envs, seed, policy)


def _make_worker_env(factory: EnvFactory, num_envs: int, seed: int, policy=None):
    """:func:`make_primed_env` run inside a Ray worker, which first seeds the worker's own RNGs.

    A Ray collector seeds its envs only; the policy samples its actions from the worker
    process's global torch RNG, unseeded otherwise, so two runs of one seed would differ.
    (TorchRL's ``MultiCollector`` seeds its worker processes itself.)
    """
    seed_everything(seed)
    return make_primed_env(factory, num_envs, seed, policy)


def make_collector(
    config: TrainConfig,
    agent: Agent,
    total_frames: int,
    seed: int,
    factory: EnvFactory | None = None,
):
    """The TorchRL collector of ``config.collector``, running ``agent.policy`` on fresh envs.

    ``single``: one ``Collector`` in this process; ``async``: one ``MultiCollector`` worker
    that collects the next batch while the learner updates; ``multi``: synchronous worker
    processes; ``ray``: a ``RayCollector``. Each worker's envs are seeded ``seed + 1000 * w``.
    """
    factory = factory or env_factory(config)
    workers = 1 if config.collector == "async" else config.num_workers
    per_worker = config.num_envs // workers
    maker = {"ray": _make_worker_env, "single": make_primed_env}.get(
        config.collector, _make_process_env
    )
    makers = [
        partial(maker, factory, per_worker, seed + 1000 * w, agent.policy) for w in range(workers)
    ]
    if config.collector == "ray":
        from torchrl.collectors.distributed import RayCollector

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
    elif config.collector in ("multi", "async"):
        collector = MultiCollector(
            makers,
            agent.policy,
            frames_per_batch=config.frames_per_batch,
            total_frames=total_frames,
            # async: the worker collects batch k + 1 while the learner updates on batch k
            sync=config.collector == "multi",
            # workers keep their own copy, refreshed by update_policy_weights_() after each
            # update: never a mix of two weight versions inside one step
            weight_sync_schemes={"policy": SharedMemWeightSyncScheme(atomic=True)},
        )
    else:
        env = make_primed_env(factory, config.num_envs, seed, agent.policy)
        collector = Collector(
            env, agent.policy, frames_per_batch=config.frames_per_batch, total_frames=total_frames
        )
    collector.set_seed(seed)
    return collector


def as_sequences(batch: TensorDictBase) -> TensorDictBase:
    """``[envs, T]`` (``[workers, envs, T]`` from a MultiCollector) as ``[envs, T]``."""
    return batch.reshape(-1, batch.shape[-1])


def collect_batches(
    config: TrainConfig,
    agent: Agent,
    frames: int,
    seed: int,
    factory: EnvFactory | None = None,
) -> Iterator[TensorDictBase]:
    """``frames`` frames as ``[envs, T]`` batches with the critics' recurrent states recorded.

    The collector's policy is the actor alone; :class:`~torchrl_dcrl.modules.RecordRecurrentStates`
    then writes every recurrent critic's state at each step (with the critics' current
    parameters), continuing from the previous batch of the same envs. After each batch is
    consumed the collector takes the agent's current weights, so the caller may update the
    agent between batches.
    """
    collector = make_collector(config, agent, frames, seed, factory)
    agent.memory.reset()  # the reseeded envs start new episodes
    try:
        for batch in collector:
            yield agent.memory(as_sequences(batch))
            check_workers(collector)  # a dead worker would leave the weight update waiting
            collector.update_policy_weights_()  # after the update the caller made on it
    finally:
        collector.shutdown()
