"""Recurrent PPO with DCRL or any baseline of the paper.

    python recipes/ppo_dcrl.py                        # DCRL on DoorKey-5x5, 3x3 view
    python recipes/ppo_dcrl.py --algo uaac --env MiniGrid-Empty-Random-6x6-v0
    python recipes/ppo_dcrl.py --help

The loop lives in torchrl_dcrl.training; this script only sets PPO's defaults.
"""

import sys

from torchrl_dcrl.training import main, ppo_defaults

DEFAULTS = {
    **ppo_defaults(),
    "env": "MiniGrid-DoorKey-5x5-v0",
    "agent_view_size": 3,
    "algo": "dcrl",
    "total_frames": 100_000,
    "log_dir": "runs/ppo_dcrl",
}

EXAMPLES = """\
  python recipes/ppo_dcrl.py                                  # DCRL on DoorKey-5x5, 3x3 view
  python recipes/ppo_dcrl.py --algo uaac --env MiniGrid-Empty-Random-6x6-v0   # a baseline
  python recipes/ppo_dcrl.py --collector async --threads 1    # collect while learning
  python recipes/ppo_dcrl.py --resume runs/ppo_dcrl           # continue a stopped run
"""

if __name__ == "__main__":
    sys.exit(main(DEFAULTS, prog="ppo_dcrl.py", examples=EXAMPLES))
