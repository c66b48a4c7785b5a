"""Seconds per learner update (advantages + PPO's 32 minibatch steps) on collected batches.

    python benchmarks/update_cost.py [--algo dcrl] [--trunks separate|critics|all]
        [--compile-encoders | --compile-loss]
    python benchmarks/update_cost.py --optimizer-step    # Adam's step alone: fused vs foreach

MiniGrid DoorKey-5x5, 7x7 view, 16 envs x 128 steps, slices of 4, one torch thread: the
throughput benchmark's DCRL PPO setting. Collects 6 batches first, then times one update on
each; the first one includes any compilation. It also prints the seconds of collecting a batch
and of recording the critics' recurrent states on it (``RecordRecurrentStates``), the parts of
a training step besides the update. ``--compile-encoders`` wraps every
ObservationEncoder's forward in ``torch.compile`` (inductor, static shapes).
``--compile-loss`` wraps the whole loss's forward (the actor's and the critics' passes, the
terms; backward through the compiled graph) in ``torch.compile`` (inductor, static shapes: with
dynamic ones inductor fails on this loss), which DualGAE's
loop kernel makes equal to eager (issue 41; tests/test_torchrl_conventions.py).
``--profile`` also profiles one more update and prints its costliest operations by input shape.
``--optimizer-step`` times only Adam's step on the agent's parameters (random gradients,
3 x 200 steps), with ``fused=True`` and with ``foreach=True``.
"""

from __future__ import annotations

import argparse
import time

import torch
from torchrl.collectors import Collector

from torchrl_dcrl.modules.encoders import ObservationEncoder
from torchrl_dcrl.training import TrainConfig, build_agent, ppo_defaults
from torchrl_dcrl.training.collection import env_factory, make_primed_env
from torchrl_dcrl.training.learner import make_optimizer, slice_buffer, update


def time_optimizer_step(params: list[torch.nn.Parameter]) -> None:
    for p in params:
        p.grad = torch.randn_like(p)
    for kind in ("fused", "foreach"):
        optimizer = torch.optim.Adam(params, lr=1e-3, **{kind: True})
        for _ in range(5):
            optimizer.step()
        rounds = []
        for _ in range(3):
            start = time.perf_counter()
            for _ in range(200):
                optimizer.step()
            rounds.append((time.perf_counter() - start) / 200 * 1000)
        print(f"Adam {kind} on {len(params)} tensors: " + ", ".join(f"{r:.2f}" for r in rounds)
              + " ms a step")  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--algo", default="dcrl")
    parser.add_argument("--trunks", default="separate", choices=("separate", "critics", "all"))
    parser.add_argument("--compile-encoders", action="store_true")
    parser.add_argument("--compile-loss", action="store_true")
    parser.add_argument("--optimizer-step", action="store_true")
    parser.add_argument(
        "--profile", action="store_true", help="profile the last update: the top ops by shape"
    )
    args = parser.parse_args()
    torch.set_num_threads(1)
    config = TrainConfig(**ppo_defaults(), env="MiniGrid-DoorKey-5x5-v0", algo=args.algo,
                         trunks=args.trunks, agent_view_size=7,
                         sequence_length=4).validate()  # fmt: skip
    torch.manual_seed(0)
    agent = build_agent(config)
    if args.optimizer_step:
        time_optimizer_step(list(agent.loss.parameters()))
        return
    if args.compile_encoders:
        for module in agent.loss.modules():
            if isinstance(module, ObservationEncoder):
                module.forward = torch.compile(module.forward, dynamic=False)
    if args.compile_loss:
        agent.loss.forward = torch.compile(agent.loss.forward, dynamic=False)
    optimizer = make_optimizer(config, agent.loss.parameters())
    env = make_primed_env(env_factory(config), config.num_envs, 0, agent.policy)
    collector = Collector(env, agent.policy, frames_per_batch=config.frames_per_batch,
                          total_frames=-1)  # fmt: skip
    batches, collecting, recording = [], [], []
    start = time.perf_counter()
    for batch, _ in zip(collector, range(6), strict=False):
        collecting.append(time.perf_counter() - start)
        start = time.perf_counter()
        batches.append(agent.memory(batch))
        recording.append(time.perf_counter() - start)
        start = time.perf_counter()
    collector.shutdown()
    buffer = slice_buffer(config)
    times = []
    for batch in batches:
        start = time.perf_counter()
        update(agent, optimizer, batch, config, buffer)
        times.append(time.perf_counter() - start)
    if args.profile:
        cpu = [torch.profiler.ProfilerActivity.CPU]
        with torch.profiler.profile(activities=cpu, record_shapes=True) as prof:
            update(agent, optimizer, batches[-1], config, buffer)
        averages = prof.key_averages(group_by_input_shape=True)
        print(averages.table(sort_by="self_cpu_time_total", row_limit=12,
                             max_name_column_width=28, max_shapes_column_width=80))  # fmt: skip
    label = (
        "compiled encoders" if args.compile_encoders
        else "compiled loss" if args.compile_loss
        else "eager"
    )  # fmt: skip
    print(f"{args.algo} --trunks {args.trunks} {label}: first update {times[0]:.2f} s "
          "(compilation included), then " + ", ".join(f"{t:.2f}" for t in times[1:]) + " s; "
          f"collecting a batch {sorted(collecting[1:])[2]:.2f} s, recording the critics' "
          f"states {sorted(recording[1:])[2]:.3f} s (medians)")  # fmt: skip


if __name__ == "__main__":
    main()
