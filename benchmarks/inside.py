"""Look inside a suite's runs over a window of frames: what each network did, not only the return.

    python benchmarks/inside.py OUT/paper_ppo --upto 100000
    python benchmarks/inside.py OUT/popgym --games popgym-RepeatFirstEasy-v0 --seeds 0,1,2

For each (game, method) cell, over the seeds that finished, the mean over the updates logged in
``(--after, --upto]`` frames of: the policy's entropy, PPO's clip fraction and approximate KL,
each critic's explained variance of the Monte-Carlo returns of the batch (``mc_ev``: 1 is a
critic that predicts the return it will see, 0 one no better than the batch mean; ``std`` is
V(h), ``orc`` the critic that reads the state: V(h, s), or V(s) for AAC), the actor's
gradient norm (``grad shared`` where the actor shares its trunk with the critics, ``--trunks
all``: one clip group, so one norm over the actor and its critics, not the actor's alone) and
the share of saturated units in each network's tanh head; and the training
return at ``--upto`` (the curve's height there, as the suite reports; without ``--upto``, at
the run's last logged frame). A metric a method does not log (the recurrent baseline has no
oracle critic, A2C no clip fraction) is ``-``.

Reads what the training loop logs (``metrics/scalars/train/*.csv``); trains nothing.
"""

from __future__ import annotations

import argparse
import math
import statistics
from pathlib import Path

from curves import return_at
from records import INSIDE_COLUMNS as COLUMNS
from records import finished_runs

from torchrl_dcrl.envs.factory import control_task
from torchrl_dcrl.training.plotting import read_scalar


def window_mean(steps, values, after: float, upto: float) -> float:
    """The mean of the ``values`` logged at steps in ``(after, upto]``; NaN if none was."""
    inside = [v for s, v in zip(steps, values, strict=True) if after < s <= upto]
    return statistics.fmean(inside) if inside else math.nan


def cell(runs: list[Path], after: float, upto: float) -> dict[str, float]:
    """Each column's window mean, averaged over ``runs`` (their ``summary.json``), and the return.

    A column is NaN when no run logged its scalar in the window; runs that did not are left out
    of its mean.
    """
    out = {}
    for column, names in {**COLUMNS, "return": "episode_return"}.items():
        per_run = []
        for summary in runs:
            scalars = summary.parent / "metrics" / "scalars"
            for name in (names,) if isinstance(names, str) else names:  # the first one logged
                steps, values = read_scalar(scalars, f"train/{name}")
                if steps:
                    break
            if not steps:
                continue
            value = (
                return_at(steps, values, min(upto, steps[-1]))
                if column == "return"
                else window_mean(steps, values, after, upto)
            )
            if not math.isnan(value):
                per_run.append(value)
        out[column] = statistics.fmean(per_run) if per_run else math.nan
    return out


def short(game: str) -> str:
    """``game`` without its suite's prefix (``DoorKey-5x5-v0``); a control task keeps its whole
    id (``HalfCheetah-V-v5``), whose first part names the task, not a suite."""
    return game if control_task(game) else game.split("-", 1)[-1]


def table(root: Path, games, methods, after: float, upto: float, seeds=None) -> str:
    """A markdown table, a row per (game, method) cell that has a finished run."""
    columns = [*COLUMNS, "return"]
    rows = []
    for game in games:
        for method in methods:
            runs = finished_runs(root / game / method, seeds)
            if runs:
                rows.append((game, method, len(runs), cell(runs, after, upto)))
    # drop the columns no cell logged (an A2C suite has no clip fraction)
    shown = [c for c in columns if any(not math.isnan(r[3][c]) for r in rows)]
    lines = [
        "| game | method | n | " + " | ".join(shown) + " |",
        "|---|---|---|" + "---|" * len(shown),
    ]
    for game, method, n, values in rows:
        text = ["-" if math.isnan(values[c]) else f"{values[c]:.3g}" for c in shown]
        lines.append(f"| {short(game)} | {method} | {n} | " + " | ".join(text) + " |")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("root", type=Path, help="a suite's output directory: <out>/<suite>")
    parser.add_argument("--after", type=float, default=0.0, help="window start (frames)")
    parser.add_argument("--upto", type=float, default=math.inf, help="window end (frames)")
    parser.add_argument("--games", default=None, help="comma-separated; default: all there")
    parser.add_argument("--methods", default=None, help="comma-separated; default: all there")
    parser.add_argument("--seeds", default=None, help="comma-separated; default: all finished")
    args = parser.parse_args()
    if not args.root.is_dir():
        parser.error(f"no suite directory {args.root}")
    games = (
        args.games.split(",")
        if args.games
        else sorted(p.name for p in args.root.iterdir() if p.is_dir())
    )
    methods = (
        args.methods.split(",")
        if args.methods
        else sorted(
            {
                p.name
                for g in games
                if (args.root / g).is_dir()
                for p in (args.root / g).iterdir()
                if p.is_dir()
            }
        )
    )
    seeds = [int(s) for s in args.seeds.split(",")] if args.seeds else None
    end = f"{args.upto:,.0f}" if math.isfinite(args.upto) else "end"
    window = f"({args.after:,.0f}, {end}]" if args.after or math.isfinite(args.upto) else "all"
    print(f"{args.root}, frames {window}\n")
    print(table(args.root, games, methods, args.after, args.upto, seeds), end="")


if __name__ == "__main__":
    main()
