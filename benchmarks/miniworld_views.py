"""What the MiniWorld networks see: the first-person view and the overhead map, at two sizes.

    python benchmarks/miniworld_views.py [--out docs/results/miniworld_views.png]

For each task of the MiniWorld suites (``suite.py``, ``MINIWORLD_GAMES``), the first
observation after ``reset`` with seed 0, as the actor reads it (``observation``), next to the
oracle critic's state (``state="top_view"``, the paper's overhead map), at the suites' 30x40
pixels and at MiniWorld's own 60x80. The figure shows what the budget's resolution keeps: at
30x40 the goal box is a few pixels of the map and the agent one or two, its heading not
resolved; at 60x80 the agent is drawn as a small arrow. Renders 16 frames; trains nothing.
"""

from __future__ import annotations

import argparse

import numpy as np
from suites import MINIWORLD_GAMES

from torchrl_dcrl.envs.miniworld import make_miniworld_env

SIZES = ((30, 40), (60, 80))


def first_frames(env_id: str, height: int, width: int) -> tuple[np.ndarray, np.ndarray]:
    """``(observation, state)`` of ``env_id`` after ``reset`` with seed 0, each ``[H, W, 3]``."""
    env = make_miniworld_env(
        env_id, num_envs=1, seed=0, state="top_view", obs_height=height, obs_width=width
    )
    try:
        td = env.reset()
        return td["observation"][0].numpy(), td["state"][0].numpy()
    finally:
        env.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="docs/results/miniworld_views.png")
    args = parser.parse_args()

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = len(MINIWORLD_GAMES)
    fig, axes = plt.subplots(rows, 2 * len(SIZES), figsize=(12, 2.3 * rows))
    for row, env_id in enumerate(MINIWORLD_GAMES):
        for col, (height, width) in enumerate(SIZES):
            obs, state = first_frames(env_id, height, width)
            for k, (image, what) in enumerate(((obs, "observation"), (state, "state"))):
                ax = axes[row, 2 * col + k]
                ax.imshow(image, interpolation="nearest")
                ax.set_xticks([])
                ax.set_yticks([])
                ax.set_title(f"{what}, {height}x{width}", fontsize=9)
            axes[row, 0].set_ylabel(env_id.removeprefix("MiniWorld-"), fontsize=10)
    fig.suptitle("MiniWorld: the actor's first-person view and the oracle's overhead map "
                 "(reset, seed 0)", fontsize=11)  # fmt: skip
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
