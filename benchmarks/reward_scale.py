"""One-change run: a control task with its reward scale multiplied, everything else the recipe's.

    python benchmarks/reward_scale.py --factor 0.1 --env HalfCheetah-V-v5 --algo dcrl --seed 0 \
        --total-frames 1000000 --threads 1 --out runs/suites/control
    python benchmarks/inside.py runs/suites/control --games HalfCheetah-V-v5 \
        --methods dcrl,dcrl_reward0.1 --seeds 0 --after 275000 --upto 300000

A continuous-control run multiplies its rewards by 1 / the spread of random play's discounted
return (``envs/control.py``, docs/algorithm.md decision 19). A good policy's returns grow far
past that spread, and the critics' tanh heads saturate (docs/results/control.md, "Inside the
runs"). This runs ``recipes/ppo_dcrl.py`` with that scale times ``--factor`` (0.1: rewards and
value targets a tenth as large; the returns the run reports are the env's own, unscaled) into
``<out>/<env>/<name>/seed<seed>``, ``<name>`` being ``<algo>_reward<factor>`` unless given,
beside the suite's cell ``<out>/<env>/<algo>/seed<seed>``, so that ``inside.py`` compares the
two window by window. Every other flag goes to the recipe. The scale is kept in the checkpoint:
continue a stopped run with ``python recipes/ppo_dcrl.py --resume <its directory>``.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "recipes"))

import ppo_dcrl  # noqa: E402

from torchrl_dcrl.envs.control import initial_statistics  # noqa: E402
from torchrl_dcrl.envs.factory import control_task  # noqa: E402
from torchrl_dcrl.training import loop, main  # noqa: E402

#: flags the script sets itself, or that would make the run something else than its name says
OWN_FLAGS = ("--log-dir", "--resume")


def scaled_statistics(factor: float):
    """``initial_statistics`` with the reward's scale multiplied by ``factor``."""

    def measure(*args, **kwargs):
        statistics = initial_statistics(*args, **kwargs)
        return dataclasses.replace(statistics, reward_scale=statistics.reward_scale * factor)

    return measure


def run(argv: list[str]) -> int:
    """Parse the script's flags, patch the loop's measurement, train; the recipe's exit status."""
    parser = argparse.ArgumentParser(
        prog="reward_scale.py",
        description=__doc__.split("\n")[0],
        epilog="Every other flag goes to recipes/ppo_dcrl.py (see its --help).",
    )
    parser.add_argument("--factor", type=float, required=True,
                        help="the multiplier of the measured reward scale")  # fmt: skip
    parser.add_argument("--out", type=Path, required=True, help="a suite's output directory")
    parser.add_argument("--env", required=True, help="a control task, e.g. HalfCheetah-V-v5")
    parser.add_argument("--algo", default="dcrl")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--name", default=None, help="the cell's name; <algo>_reward<factor>")
    args, rest = parser.parse_known_args(argv)
    if not (math.isfinite(args.factor) and args.factor > 0):
        parser.error(f"--factor must be a positive number, got {args.factor}")
    if not control_task(args.env):
        parser.error(f"--env {args.env}: only control tasks scale their reward (docs/envs.md)")
    if own := [f for f in rest if f.split("=")[0] in OWN_FLAGS]:
        parser.error(f"{own[0]}: the script chooses the run directory (see --out and --name)")
    name = args.name or f"{args.algo}_reward{args.factor:g}"
    log_dir = args.out / args.env / name / f"seed{args.seed}"
    loop.initial_statistics = scaled_statistics(args.factor)  # the one change
    flags = ["--env", args.env, "--algo", args.algo, "--seed", str(args.seed)]
    argv = [*flags, "--log-dir", str(log_dir), *rest]
    # separate networks, as the control suite's cell it is one change beside (--trunks overrides)
    defaults = {**ppo_dcrl.DEFAULTS, "trunks": "separate"}
    return main(defaults, argv, prog="reward_scale.py", env_defaults=ppo_dcrl.env_defaults)


if __name__ == "__main__":
    sys.exit(run(sys.argv[1:]))
