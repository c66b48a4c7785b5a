"""The learning curve of a run, drawn from its logged metrics."""

from __future__ import annotations

from pathlib import Path

__all__ = ["plot_learning_curve", "read_scalar"]


def read_scalar(scalars_dir: str | Path, name: str) -> tuple[list[int], list[float]]:
    """Steps and values of one TorchRL CSV scalar (``scalars/<name>.csv``)."""
    path = Path(scalars_dir) / f"{name}.csv"
    if not path.is_file():
        return [], []
    steps, values = [], []
    for row in path.read_text().splitlines():
        step, value = row.split(",", 1)
        steps.append(int(float(step)))
        values.append(float(value))
    return steps, values


def plot_learning_curve(scalars_dir: str | Path, out: str | Path, title: str) -> Path | None:
    """Training return against frames (raw and smoothed), saved as a PNG; None if no data."""
    steps, values = read_scalar(scalars_dir, "train/episode_return")
    if not steps:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    window = max(1, len(values) // 20)
    smooth = []
    for i in range(len(values)):
        recent = values[max(0, i - window + 1) : i + 1]
        smooth.append(sum(recent) / len(recent))
    fig, ax = plt.subplots(figsize=(6, 3.5), dpi=120)
    ax.plot(steps, values, alpha=0.3, label="per update")
    ax.plot(steps, smooth, label=f"mean of {window} updates")
    ax.set_xlabel("frames")
    ax.set_ylabel("training episode return")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)
    return Path(out)
