"""The reproduction suites: every (game, method, seed) run, then tables and learning curves.

    python benchmarks/suite.py --suite a2c                 # all 8 games x 5 methods x 3 seeds
    python benchmarks/suite.py --suite a2c --games MiniGrid-DoorKey-5x5-v0 --seeds 0,1
    python benchmarks/suite.py --suite ablation
    python benchmarks/suite.py --suite a2c --report-only   # tables and curves from finished runs

Runs go one after another in this process, seed by seed (so a partial suite covers every game);
each writes its own log dir ``<out>/<suite>/<game>/<method>/seed<k>``, and a run whose
``summary.json`` exists is skipped, so a killed suite loses only the run in progress. Several
suite processes may share one ``--out``: each claims a run before starting it (a claim whose
process is gone is taken over), so ``--threads 1`` in one process per core fills the machine. The
report, ``<out>/<suite>/results.md`` and ``curves.png``, gives per game and averaged the mean
training return of the last 100 episodes at the budget and the evaluation return without the
state, each as mean +- standard error over seeds.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import traceback
from pathlib import Path

from tqdm import tqdm

from torchrl_dcrl.training import TrainConfig, a2c_defaults, ppo_defaults, train
from torchrl_dcrl.training.plotting import read_scalar

A2C_GAMES = [
    "MiniGrid-Empty-Random-6x6-v0",
    "MiniGrid-DoorKey-5x5-v0",
    "MiniGrid-DoorKey-6x6-v0",
    "MiniGrid-LavaGapS5-v0",
    "MiniGrid-SimpleCrossingS9N1-v0",
    "MiniGrid-KeyCorridorS3R1-v0",
    "MiniGrid-MemoryS7-v0",
    "MiniGrid-Unlock-v0",
]
PPO_GAMES = [
    "MiniGrid-DoorKey-6x6-v0",
    "MiniGrid-KeyCorridorS3R1-v0",
    "MiniGrid-SimpleCrossingS9N1-v0",
    "MiniGrid-MemoryS7-v0",
]
BETAS = {"beta1-5": 0.2, "beta1-3": 1 / 3, "beta1-2": 0.5, "beta2-3": 2 / 3, "beta4-5": 0.8}

#: suite -> (recipe defaults, frames, games, {method name: config overrides})
SUITES = {
    "a2c": (
        a2c_defaults,
        100_000,
        A2C_GAMES,
        {
            **{a: {"algo": a} for a in ("recurrent", "aac", "uaac", "oracle_guiding", "dcrl")},
            # issue 7: the adaptive beta against the constant 1/2 of "dcrl", same seeds/frames
            "dcrl_adaptive": {"algo": "dcrl", "beta_schedule": "adaptive"},
        },
    ),
    "ppo": (
        ppo_defaults,
        500_000,
        PPO_GAMES,
        {a: {"algo": a} for a in ("recurrent", "uaac", "dcrl")},
    ),
    "ablation": (
        a2c_defaults,
        100_000,
        ["MiniGrid-DoorKey-5x5-v0", "MiniGrid-Unlock-v0"],
        {
            **{n: {"algo": "dcrl", "beta": b} for n, b in BETAS.items()},
            "dcrl_noclip": {"algo": "dcrl_noclip"},
            "dcrl_state": {"algo": "dcrl_state"},
            "dcrl_adaptive": {"algo": "dcrl", "beta_schedule": "adaptive"},
        },
    ),
}


def mean_se(values: list[float]) -> tuple[float, float]:
    """Mean and standard error of the mean (0 for one value)."""
    values = [v for v in values if not math.isnan(v)]
    if not values:
        return math.nan, math.nan
    se = statistics.stdev(values) / math.sqrt(len(values)) if len(values) > 1 else 0.0
    return statistics.fmean(values), se


def _claim(log_dir: Path) -> bool:
    """Claim a run for this process; False if another live process holds it."""
    log_dir.mkdir(parents=True, exist_ok=True)
    claim = log_dir / "claim.pid"
    for _ in range(2):
        try:
            fd = os.open(claim, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            try:
                pid = int(claim.read_text() or 0)
                os.kill(pid, 0)  # alive: someone else runs it
                return pid == os.getpid()
            except (ValueError, ProcessLookupError, FileNotFoundError):
                claim.unlink(missing_ok=True)  # a killed process's claim
                continue
        os.write(fd, str(os.getpid()).encode())
        os.close(fd)
        return True
    return False


def run_all(suite: str, games, methods, seeds, frames, out: Path, view: int) -> list[str]:
    defaults, _, _, overrides = SUITES[suite]
    jobs = [(g, m, s) for s in seeds for g in games for m in methods]
    failures = []
    for game, method, seed in tqdm(jobs, desc=f"suite {suite}", unit="run"):
        log_dir = out / suite / game / method / f"seed{seed}"
        if (log_dir / "summary.json").is_file() or not _claim(log_dir):
            continue
        config = TrainConfig(
            **{
                **defaults(),
                **overrides[method],
                "env": game,
                "seed": seed,
                "total_frames": frames,
                "agent_view_size": view,
                "log_dir": str(log_dir),
                "progress": False,
            }
        )
        try:
            train(config.validate())
        except Exception:  # report and go on: one broken run must not stop the suite
            failures.append(f"{game} {method} seed {seed}:\n{traceback.format_exc()}")
        finally:
            (log_dir / "claim.pid").unlink(missing_ok=True)
    return failures


def report(suite: str, games, methods, out: Path) -> str:
    rows, curves = {}, {}
    for game in games:
        for method in methods:
            summaries = [
                json.loads(p.read_text())
                for p in sorted((out / suite / game / method).glob("seed*/summary.json"))
            ]
            rows[game, method] = (
                mean_se([s["train_return"] for s in summaries]),
                mean_se([s["eval_return"] for s in summaries]),
                len(summaries),
            )
            curves[game, method] = [
                read_scalar(p.parent / "metrics" / "scalars", "train/episode_return")
                for p in (out / suite / game / method).glob("seed*/summary.json")
            ]
    fmt = lambda ms: "-" if math.isnan(ms[0]) else f"{ms[0]:.2f} +- {ms[1]:.2f}"  # noqa: E731
    lines = [
        f"### Suite `{suite}`: training return (last 100 episodes) / eval return "
        "without the state, mean +- s.e. over seeds",
        "",
        "| game | " + " | ".join(methods) + " |",
        "|---" * (len(methods) + 1) + "|",
    ]
    for game in games:
        cells = [
            f"{fmt(rows[game, m][0])} / {fmt(rows[game, m][1])} (n={rows[game, m][2]})"
            for m in methods
        ]
        lines.append(f"| {game.removeprefix('MiniGrid-')} | " + " | ".join(cells) + " |")
    average = []
    for m in methods:
        per_game = [rows[g, m][0][0] for g in games if not math.isnan(rows[g, m][0][0])]
        average.append(
            f"{statistics.fmean(per_game):.2f} ({len(per_game)} games)" if per_game else "-"
        )
    lines.append("| **mean over games (train)** | " + " | ".join(average) + " |")
    table = "\n".join(lines) + "\n"
    (out / suite).mkdir(parents=True, exist_ok=True)
    (out / suite / "results.md").write_text(table)
    _plot(curves, games, methods, out / suite / "curves.png", suite)
    return table


def _plot(curves, games, methods, path: Path, suite: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    cols = min(4, len(games))
    rows = math.ceil(len(games) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 3 * rows), squeeze=False, dpi=100)
    for ax, game in zip(axes.flat, games, strict=False):
        for method in methods:
            runs = [c for c in curves[game, method] if c[0]]
            if not runs:
                continue
            grid = np.linspace(0, min(r[0][-1] for r in runs), 50)
            ys = np.array([np.interp(grid, r[0], r[1]) for r in runs])
            mean = ys.mean(0)
            se = ys.std(0, ddof=1) / np.sqrt(len(ys)) if len(ys) > 1 else np.zeros_like(mean)
            ax.plot(grid, mean, label=method)
            ax.fill_between(grid, mean - se, mean + se, alpha=0.2)
        ax.set_title(game.removeprefix("MiniGrid-"), fontsize=9)
        ax.set_xlabel("frames")
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(games) :]:
        ax.axis("off")
    axes.flat[0].set_ylabel("training return")
    axes.flat[0].legend(fontsize=7)
    fig.suptitle(f"suite {suite}: mean +- s.e. over seeds")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--suite", choices=list(SUITES), default="a2c")
    parser.add_argument("--games", default="", help="comma-separated ids (default: the suite's)")
    parser.add_argument("--methods", default="", help="comma-separated (default: the suite's)")
    parser.add_argument("--seeds", default="0,1,2")
    parser.add_argument("--frames", type=int, default=0, help="override the suite's budget")
    parser.add_argument("--agent-view-size", type=int, default=3)
    parser.add_argument("--out", default="runs/suites")
    parser.add_argument("--report-only", action="store_true")
    parser.add_argument(
        "--threads", type=int, default=0, help="torch threads (default: torch's choice)"
    )
    args = parser.parse_args()
    if args.threads:
        import torch

        torch.set_num_threads(args.threads)
    _, frames, games, overrides = SUITES[args.suite]
    games = args.games.split(",") if args.games else games
    methods = args.methods.split(",") if args.methods else list(overrides)
    unknown = [m for m in methods if m not in overrides]
    if unknown:
        parser.error(f"unknown methods {unknown} for suite {args.suite}: {list(overrides)}")
    seeds = [int(s) for s in args.seeds.split(",")]
    out = Path(args.out)
    if not args.report_only:
        failures = run_all(
            args.suite, games, methods, seeds, args.frames or frames, out, args.agent_view_size
        )
        for failure in failures:
            print(f"FAILED {failure}")
    print(report(args.suite, games, methods, out))
    print(f"written: {out / args.suite / 'results.md'} and curves.png")


if __name__ == "__main__":
    main()
