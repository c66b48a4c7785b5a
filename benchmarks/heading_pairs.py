"""Image only against the heading observed: the same protocol's runs paired by game and seed.

    python benchmarks/heading_pairs.py --image OUT/paper_a2c --heading OUT/a2c --seeds 0,1,2

``paper_a2c`` and ``a2c`` are the same A2C protocol (1e5 frames, 3x3 view, same games, methods
and seeds) except that ``a2c``'s networks also read the agent's heading. For each method, over
the (game, seed) pairs both suites finished: the mean training return of each, and the
differences heading - image in training return and in learning speed (the mean height of the
training curve over the budget) with a 95 % bootstrap interval over the pairs; then per game,
each method's training return image -> heading.
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

from curves import bootstrap_interval
from records import finished_runs, read_run
from suites import A2C_GAMES, A2C_METHODS


def _run(summary: Path, frames: int) -> tuple[float, float]:
    """A finished run's (training return, learning speed)."""
    run = read_run(summary, frames)
    return run["train_return"], run["speed"]


def pairs(image: Path, heading: Path, games, methods, frames: int, seeds=None) -> dict:
    """``{(game, method): [((return, speed) image, (return, speed) heading), ...]}``.

    One entry per seed that both ``image/<game>/<method>`` and ``heading/<game>/<method>``
    finished (and that is in ``seeds`` if given), in seed order.
    """
    out = {}
    for game in games:
        for method in methods:
            a = {p.parent.name: p for p in finished_runs(image / game / method, seeds)}
            b = {p.parent.name: p for p in finished_runs(heading / game / method, seeds)}
            both = sorted(set(a) & set(b), key=lambda name: int(name.removeprefix("seed")))
            if both:
                out[game, method] = [(_run(a[s], frames), _run(b[s], frames)) for s in both]
    return out


def _interval(values: list[float]) -> str:
    low, high = bootstrap_interval(values)
    return f"{statistics.fmean(values):+.3f} [{low:+.3f}, {high:+.3f}]"


def tables(found: dict, games, methods) -> str:
    """The per-method summary and the per-game table of :func:`pairs`' result, as markdown."""
    lines = [
        "| method | (game, seed) pairs | image only: return | heading: return "
        "| return, heading - image | learning speed, heading - image |",
        "|---|---|---|---|---|---|",
    ]
    for method in methods:
        cells = [p for g in games for p in found.get((g, method), [])]
        if not cells:
            continue
        image_r = [a[0] for a, _ in cells]
        heading_r = [b[0] for _, b in cells]
        lines.append(
            f"| `{method}` | {len(cells)} | {statistics.fmean(image_r):.2f} | "
            f"{statistics.fmean(heading_r):.2f} | "
            f"{_interval([b - a for a, b in zip(image_r, heading_r, strict=True)])} | "
            f"{_interval([b[1] - a[1] for a, b in cells])} |"
        )
    lines += [
        "",
        "Training return, image only -> heading observed, mean over the paired seeds:",
        "",
        "| game | " + " | ".join(f"`{m}`" for m in methods) + " |",
        "|---|" + "---|" * len(methods),
    ]
    for game in games:
        row = []
        for method in methods:
            cells = found.get((game, method))
            row.append(
                f"{statistics.fmean(a[0] for a, _ in cells):.2f} -> "
                f"{statistics.fmean(b[0] for _, b in cells):.2f}"
                if cells
                else "-"
            )
        lines.append(f"| {game.removeprefix('MiniGrid-')} | " + " | ".join(row) + " |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--image", required=True, help="the image-only suite's directory")
    parser.add_argument("--heading", required=True, help="the heading-observed suite's directory")
    parser.add_argument("--frames", type=int, default=100_000)
    parser.add_argument("--games", type=lambda s: s.split(","), default=A2C_GAMES)
    parser.add_argument("--methods", type=lambda s: s.split(","), default=list(A2C_METHODS))
    parser.add_argument(
        "--seeds",
        type=lambda s: [int(x) for x in s.split(",")],
        default=None,
        help="comma-separated seeds to pair (default: every seed both finished)",
    )
    args = parser.parse_args()
    for root in (args.image, args.heading):
        if not Path(root).is_dir():
            parser.error(f"no suite directory {root}")
    found = pairs(
        Path(args.image), Path(args.heading), args.games, args.methods, args.frames, args.seeds
    )
    if not found:
        parser.error(f"no (game, method, seed) finished in both {args.image} and {args.heading}")
    print(tables(found, args.games, args.methods))


if __name__ == "__main__":
    main()
