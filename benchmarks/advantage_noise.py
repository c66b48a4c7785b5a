"""Is DCRL's actor gradient less noisy than UAAC's on these runs? (T2, measured on trained runs)

    python benchmarks/advantage_noise.py RUN_DIR [RUN_DIR ...] [--batches 8] [--seed 0]

Each RUN_DIR is a run with both critics (``--algo dcrl``). On the same frames, played by the
run's actor, the actor's gradient is taken on every minibatch under each advantage the run's
critics form: the oracle critic's (UAAC's estimator), the dual one (DCRL's) and the standard
critic's (the recurrent baseline's); torchrl_dcrl/diagnostics/gradient_noise.py. Prints one row
per run: each estimator's signal-to-noise ratio (unbiased ``||E g||^2 / E||g - E g||^2`` over
minibatches), the dual one's minus the oracle's with a 95 % bootstrap interval over minibatches
(T2 predicts above 0 where the state varies given the history), the dual estimator's noise over
the oracle's (near 1 by construction when the run standardizes its advantages: then the SNR is
what differs), the cosine between their mean gradients, the correlation of the two critics'
advantages and the share of frames where the clip lets beta act. Measure a run mid-training:
at convergence ``E g`` is near 0 under every estimator.
"""

from __future__ import annotations

import argparse
import logging

import torch

from torchrl_dcrl.diagnostics import advantage_gradient_noise
from torchrl_dcrl.diagnostics.gradient_noise import TABLE_HEADER


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dirs", nargs="+", help="runs with both critics")
    parser.add_argument("--batches", type=int, default=8, help="batches collected per run")
    parser.add_argument("--seed", type=int, default=0, help="seed of the envs played")
    parser.add_argument("--threads", type=int, default=1, help="torch threads")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    # TorchRL logs to stdout at INFO (a storage's allocation, once per minibatch buffer): keep the
    # table clean enough to redirect into a file
    logging.getLogger("torchrl").setLevel(logging.WARNING)
    print(TABLE_HEADER, flush=True)
    for run_dir in args.run_dirs:
        torch.manual_seed(args.seed)
        result = advantage_gradient_noise(run_dir, batches=args.batches, seed=args.seed)
        print(result.table_row(run_dir), flush=True)


if __name__ == "__main__":
    main()
