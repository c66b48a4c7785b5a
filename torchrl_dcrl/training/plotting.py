"""The learning curve of a run, drawn from its logged metrics."""

from __future__ import annotations

from pathlib import Path

__all__ = ["plot_health", "plot_learning_curve", "read_scalar"]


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


#: The panels of ``health.png``: (title, metric prefix, y label).
HEALTH_PANELS = (
    ("gradient norm before clipping", "grad_norm_", "L2 norm"),
    ("saturated tanh units in the head", "saturation_", "share of units"),
    ("critic vs Monte-Carlo return", "mc_explained_variance_", "explained variance"),
    ("policy entropy", "entropy", "nats"),
)


def plot_health(scalars_dir: str | Path, out: str | Path, title: str) -> Path | None:
    """The training-health diagnostics against frames, one panel each; None if none logged.

    Panels: each network's gradient norm, each head's saturated share, each critic's
    explained variance against Monte-Carlo returns, the policy's entropy.
    """
    scalars = Path(scalars_dir) / "train"
    if not scalars.is_dir():
        return None
    names = sorted(p.stem for p in scalars.glob("*.csv"))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(9, 5.5), dpi=110, sharex=True)
    drawn = 0
    for ax, (panel, prefix, ylabel) in zip(axes.flat, HEALTH_PANELS, strict=True):
        for name in names:
            if name.startswith(prefix) and (prefix != "entropy" or name == "entropy"):
                steps, values = read_scalar(scalars_dir, f"train/{name}")
                label = name.removeprefix(prefix) or name
                ax.plot(steps, values, label=label, lw=1)
                drawn += 1
        if prefix == "mc_explained_variance_" and ax.lines:
            # early on the returns barely vary and the figure is hugely negative: clip the view
            ax.set_ylim(-1.0, 1.05)
            panel += " (view clipped at -1)"
        ax.set_title(panel, fontsize=9)
        ax.set_ylabel(ylabel, fontsize=8)
        ax.grid(alpha=0.3)
        if ax.lines and prefix != "entropy":
            ax.legend(fontsize=7)
    for ax in axes[-1]:
        ax.set_xlabel("frames")
    if not drawn:
        plt.close(fig)
        return None
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)
    return Path(out)
