"""One-change run: a control task with its reward scale multiplied, everything else the recipe's.

    python benchmarks/reward_scale.py 0.1 --env HalfCheetah-V-v5 --algo dcrl --seed 0 \
        --total-frames 1000000 --threads 1 --out runs/suites/control
    python benchmarks/inside.py runs/suites/control --games HalfCheetah-V-v5 \
        --methods dcrl,dcrl_reward0.1 --seeds 0 --after 275000 --upto 300000

A continuous-control run divides its rewards by the spread of random play's discounted return
(``envs/control.py``, docs/algorithm.md decision 19). A good policy's returns grow far past
that spread, and the critics' tanh heads saturate (docs/results/control.md). This runs
``recipes/ppo_dcrl.py`` with the measured scale times ``FACTOR`` (0.1: value targets a tenth
as large) into ``<out>/<env>/<algo>_reward<FACTOR>/seed<seed>``, beside the suite's own cell
``<out>/<env>/<algo>/seed<seed>``, so that ``inside.py`` compares the two window by window.
The scale is kept in the checkpoint: ``--resume`` continues with it.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "recipes"))

import ppo_dcrl  # noqa: E402

from torchrl_dcrl.envs.control import initial_statistics  # noqa: E402
from torchrl_dcrl.training import loop, main  # noqa: E402


def scaled_statistics(factor: float):
    """``initial_statistics`` with the reward's scale multiplied by ``factor``."""

    def measure(*args, **kwargs):
        statistics = initial_statistics(*args, **kwargs)
        return dataclasses.replace(statistics, reward_scale=statistics.reward_scale * factor)

    return measure


def run(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("factor", type=float, help="the multiplier of the measured reward scale")
    parser.add_argument("--out", type=Path, required=True, help="a suite's output directory")
    parser.add_argument("--env", required=True)
    parser.add_argument("--algo", default="dcrl")
    parser.add_argument("--seed", type=int, default=0)
    args, rest = parser.parse_known_args(argv)
    if args.factor <= 0:
        parser.error(f"factor must be positive, got {args.factor}")
    log_dir = args.out / args.env / f"{args.algo}_reward{args.factor:g}" / f"seed{args.seed}"
    loop.initial_statistics = scaled_statistics(args.factor)  # the one change
    flags = ["--env", args.env, "--algo", args.algo, "--seed", str(args.seed)]
    argv = [*flags, "--log-dir", str(log_dir), *rest]
    return main(ppo_dcrl.DEFAULTS, argv, prog="ppo_dcrl.py", env_defaults=ppo_dcrl.env_defaults)


if __name__ == "__main__":
    sys.exit(run(sys.argv[1:]))
