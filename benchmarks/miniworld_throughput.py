"""MiniWorld training frames/s per method and collector: what sizes the MiniWorld suite.

    python benchmarks/miniworld_throughput.py [--frames 8192] [--rounds 2] [--obs-size 30x40]

PPO recipe defaults (16 envs x 128 steps) on MiniWorld-WallGap-v0 with the overhead view as the
oracle critic's state, for the recurrent actor-critic, UAAC and DCRL, each with the collectors
that can use this machine's two cores:

- ``single``: one process on one thread; the suite runs two of them side by side (one per core),
- ``pair``: two ``single`` runs at once, as the suite runs them; their frames/s are summed,
- ``async``: one collector process beside the learner, one thread each,
- ``multi``: two collector worker processes of 8 envs each beside the learner.

Every run is its own process, the contenders alternate over rounds (A B C A B C ...) so that a
drifting machine hits all of them, and start-up is excluded (the recipes time training only).
Time it on a quiet machine: nothing else running, not even niced.
"""

from __future__ import annotations

import argparse
import statistics
from concurrent.futures import ThreadPoolExecutor

from throughput import recipe_fps

ENV = "MiniWorld-WallGap-v0"
COLLECTORS = {
    "single": ("--threads", "1"),
    "async": ("--collector", "async", "--threads", "1"),
    "multi": ("--collector", "multi", "--num-workers", "2", "--threads", "1"),
}


def run(algo: str, collector: str, frames: int, seed: int, obs_size: str, state: str) -> dict:
    """One contender's figures; ``pair`` runs two single-thread runs at once and sums them."""
    flags = ["--algo", algo, "--env", ENV, "--total-frames", str(frames), "--seed", str(seed),
             "--obs-size", obs_size, "--miniworld-state", state,
             "--trunks", "separate"]  # fmt: skip
    if collector != "pair":
        return recipe_fps("ppo_dcrl", *flags, *COLLECTORS[collector])
    with ThreadPoolExecutor(2) as pool:
        both = list(pool.map(lambda _: recipe_fps("ppo_dcrl", *flags, "--threads", "1"), (0, 1)))
    return {
        "fps": sum(r["fps"] for r in both),
        "return": statistics.mean(r["return"] for r in both),
        "wall": max(r["wall"] for r in both),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=8192, help="timed frames per run")
    parser.add_argument("--rounds", type=int, default=2, help="runs of each contender")
    parser.add_argument("--obs-size", default="30x40", help="observation HxW (MiniWorld: 60x80)")
    parser.add_argument("--miniworld-state", default="top_view", choices=("top_view", "vector"))
    parser.add_argument("--algos", default="recurrent,uaac,dcrl")
    parser.add_argument("--collectors", default="single,pair,async,multi")
    args = parser.parse_args()
    contenders = [(a, c) for a in args.algos.split(",") for c in args.collectors.split(",")]
    unknown = {c for _, c in contenders} - {*COLLECTORS, "pair"}
    if unknown:
        parser.error(f"unknown --collectors {sorted(unknown)}: choose single, pair, async, multi")
    print(f"{ENV}, {args.obs_size} pixels, state {args.miniworld_state}, 16 envs, "
          f"{args.frames} frames per run, {args.rounds} rounds")  # fmt: skip
    results: dict[tuple[str, str], list[dict]] = {c: [] for c in contenders}
    for round_ in range(args.rounds):
        for algo, collector in contenders:
            r = run(algo, collector, args.frames, round_, args.obs_size, args.miniworld_state)
            results[algo, collector].append(r)
            print(f"  round {round_ + 1}  {algo:10s} {collector:7s} {r['fps']:6.0f} fps  "
                  f"{r['wall']:6.1f} s", flush=True)  # fmt: skip
    print("\nmedian training frames/s (pair: the two runs summed), median whole-process seconds")
    print("| method | " + " | ".join(args.collectors.split(",")) + " |")
    print("|---|" + "---|" * len(args.collectors.split(",")))
    for algo in args.algos.split(","):
        cells = []
        for collector in args.collectors.split(","):
            rs = results[algo, collector]
            cells.append(f"{statistics.median(r['fps'] for r in rs):.0f} "
                         f"({statistics.median(r['wall'] for r in rs):.0f} s)")  # fmt: skip
        print(f"| {algo} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
