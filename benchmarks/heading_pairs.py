"""Image only against the heading observed: the same protocol's runs paired by seed.

    python benchmarks/heading_pairs.py --image OUT/paper_a2c --heading OUT/recheck

For each game and method both suites ran, the training return and the learning speed (mean
height of the training curve over the 1e5-frame budget) of the seeds both finished, and per
method the speed difference heading - image with a 95 % bootstrap interval over the pairs.
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

from suite import bootstrap_interval, curve_mean

from torchrl_dcrl.training import read_summary
from torchrl_dcrl.training.plotting import read_scalar

GAMES = ["MiniGrid-DoorKey-5x5-v0", "MiniGrid-LavaGapS5-v0"]
METHODS = ["recurrent", "aac", "uaac", "oracle_guiding", "dcrl"]


def _runs(root: Path, seeds: list[str], frames: int) -> tuple[list[float], list[float]]:
    returns, speeds = [], []
    for seed in seeds:
        returns.append(read_summary(root / seed)["train_return"])
        curve = read_scalar(root / seed / "metrics" / "scalars", "train/episode_return")
        speeds.append(curve_mean(*curve, frames))
    return returns, speeds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--image", required=True, help="the image-only suite's directory")
    parser.add_argument("--heading", required=True, help="the heading-observed suite's directory")
    parser.add_argument("--frames", type=int, default=100_000)
    args = parser.parse_args()
    diffs: dict[str, list[float]] = {m: [] for m in METHODS}
    print("| game | method | seeds | image: return, speed | heading: return, speed |")
    print("|---|---|---|---|---|")
    for game in GAMES:
        for method in METHODS:
            image, heading = Path(args.image) / game / method, Path(args.heading) / game / method
            seeds = sorted(
                p.parent.name
                for p in image.glob("seed*/summary.json")
                if (heading / p.parent.name / "summary.json").is_file()
            )
            if not seeds:
                continue
            ra, sa = _runs(image, seeds, args.frames)
            rb, sb = _runs(heading, seeds, args.frames)
            diffs[method] += [b - a for a, b in zip(sa, sb, strict=True)]
            print(
                f"| {game.removeprefix('MiniGrid-')} | {method} | {len(seeds)} | "
                f"{statistics.fmean(ra):.2f}, {statistics.fmean(sa):.2f} | "
                f"{statistics.fmean(rb):.2f}, {statistics.fmean(sb):.2f} |"
            )
    for method, values in diffs.items():
        if values:
            low, high = bootstrap_interval(values)
            print(
                f"{method}: speed, heading - image, {len(values)} pairs: "
                f"{statistics.fmean(values):+.3f} [{low:+.3f}, {high:+.3f}]"
            )


if __name__ == "__main__":
    main()
