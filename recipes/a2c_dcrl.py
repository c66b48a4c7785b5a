"""Recurrent A2C with DCRL or any baseline of the paper (the paper's curves use A2C).

    python recipes/a2c_dcrl.py                        # DCRL on DoorKey-5x5, 3x3 view
    python recipes/a2c_dcrl.py --algo recurrent --total-frames 100000
    python recipes/a2c_dcrl.py --help

The loop lives in torchrl_dcrl.training; this script only sets A2C's defaults.
"""

import sys

from torchrl_dcrl.training import a2c_defaults, main

DEFAULTS = {
    **a2c_defaults(),
    "env": "MiniGrid-DoorKey-5x5-v0",
    "agent_view_size": 3,
    "algo": "dcrl",
    "total_frames": 100_000,
    "log_dir": "runs/a2c_dcrl",
}

EXAMPLES = """\
  python recipes/a2c_dcrl.py                                  # the paper's A2C protocol
  python recipes/a2c_dcrl.py --algo recurrent --observation-keys observation   # image only
  python recipes/a2c_dcrl.py --resume runs/a2c_dcrl           # continue a stopped run
"""

if __name__ == "__main__":
    sys.exit(main(DEFAULTS, prog="a2c_dcrl.py", examples=EXAMPLES))
