"""A grid of recipe runs as Ray tasks, gathered into one results table.

    python recipes/sweep.py --envs MiniGrid-DoorKey-5x5-v0 --algos dcrl,uaac --seeds 0 \\
        --total-frames 8192
    python recipes/sweep.py --envs MiniGrid-DoorKey-6x6-v0 --algos dcrl --seeds 0,1,2 \\
        --grid beta=0.2,0.5,0.8 --set agent_view_size=3 --recipe a2c
    python recipes/sweep.py ... --address ray://head:10001   # join an existing cluster

By default a local Ray cluster starts on this machine (loopback only), one run per core. Each
run logs to <out>/<env>/<algo>[/<overrides>]/seed<k>; the table is <out>/results.csv (and
results.json, with per-checkpoint returns and errors). Rerunning the same command skips
finished runs and resumes interrupted ones from their checkpoints. Needs the [distributed]
extra (pip install 'torchrl-dcrl[distributed]').
"""

from __future__ import annotations

import argparse
import sys

from torchrl_dcrl.training import ConfigError, a2c_defaults, ppo_defaults
from torchrl_dcrl.training.cli import OneLineParser
from torchrl_dcrl.training.sweep import make_grid, parse_overrides, run_sweep


def main(argv: list[str] | None = None) -> int:
    parser = OneLineParser(
        prog="sweep.py",
        description=__doc__.splitlines()[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument("--envs", required=True, help="comma-separated env ids")
    parser.add_argument("--algos", default="dcrl", help="comma-separated methods")
    parser.add_argument("--seeds", default="0", help="comma-separated seeds")
    parser.add_argument("--recipe", choices=["ppo", "a2c"], default="ppo", help="defaults used")
    parser.add_argument("--total-frames", type=int, default=100_000)
    parser.add_argument(
        "--set", action="append", default=[], metavar="NAME=VALUE", help="override for every run"
    )
    parser.add_argument(
        "--grid", action="append", default=[], metavar="NAME=V1,V2", help="a swept dimension"
    )
    parser.add_argument("--out", default="runs/sweep")
    parser.add_argument("--address", default="", help="Ray cluster to join (default: local)")
    parser.add_argument("--cpus-per-run", type=int, default=1)
    parser.add_argument("--retries", type=int, default=1, help="retries of a failed run")
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    try:
        base = ppo_defaults() if args.recipe == "ppo" else a2c_defaults()
        fixed = parse_overrides(args.set)
        for name, values in fixed.items():
            if len(values) != 1:
                raise ConfigError(f"--set {name} takes one value (use --grid to sweep it)")
            base[name] = values[0]
        base["total_frames"] = args.total_frames
        seeds = [int(s) for s in args.seeds.split(",")]
        runs = make_grid(
            args.envs.split(","), args.algos.split(","), seeds, parse_overrides(args.grid)
        )
        rows = run_sweep(
            runs,
            base,
            args.out,
            address=args.address,
            cpus_per_run=args.cpus_per_run,
            retries=args.retries,
            progress=not args.no_progress,
        )
    except (ConfigError, ValueError) as err:
        print(f"sweep.py: error: {err}", file=sys.stderr)
        return 2
    for row in rows:
        print(
            f"{row['status']:>8}  {row['env']} {row['algo']} seed {row['seed']} "
            f"{row['overrides']}  return {row['train_return']:.3f}  eval {row['eval_return']:.3f}"
            f"  {row['fps']:.0f} fps"
        )
    return 0 if all(r["status"] == "finished" for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
