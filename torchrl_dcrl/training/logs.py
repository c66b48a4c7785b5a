"""Where a run's numbers go while it trains: TorchRL's loggers, the progress bar, warnings."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np

from torchrl_dcrl.training.config import ConfigError, TrainConfig

__all__ = ["METRICS", "advance", "flush", "log_update", "make_logger", "progress_bar", "warn"]

#: the CSV logger's experiment name: a run's scalars are ``<log_dir>/metrics/scalars/*.csv``
METRICS = "metrics"


def make_logger(config: TrainConfig, log_dir: Path):
    """The ``torchrl.record.loggers`` logger of ``config.logger`` (CSV, TensorBoard, W&B).

    Raises:
        ConfigError: the logger's package is missing (named, with the install line).
    """
    from torchrl.record.loggers import CSVLogger

    if config.logger == "csv":
        return CSVLogger(exp_name=METRICS, log_dir=str(log_dir))
    try:
        if config.logger == "tensorboard":
            from torchrl.record.loggers import TensorboardLogger

            return TensorboardLogger(exp_name=METRICS, log_dir=str(log_dir))
        from torchrl.record.loggers import WandbLogger

        return WandbLogger(exp_name=log_dir.name, save_dir=str(log_dir), config=config.to_dict())
    except ImportError as err:
        package = "tensorboard" if config.logger == "tensorboard" else "wandb"
        raise ConfigError(
            f"--logger {config.logger} needs {package}: pip install {package}"
        ) from err


def log_update(
    logger, metrics: dict[str, float], frames: int, wall_s: float, returns, lengths
) -> dict[str, float]:
    """Log one update's metrics, its frames/s and the episodes that ended; return what was logged.

    Every scalar goes to ``train/<name>`` at step ``frames``.
    """
    logged = {**metrics, "fps": frames / wall_s}
    if returns:
        logged["episode_return"] = float(np.mean(returns))
        logged["episode_length"] = float(np.mean(lengths))
    for key, value in logged.items():
        logger.log_scalar(f"train/{key}", value, step=frames)
    return logged


def progress_bar(config: TrainConfig, frames: int):
    """A tqdm bar over the run's frames (from ``frames``, a resumed run's), or None."""
    if not config.progress:
        return None
    from tqdm import tqdm

    return tqdm(
        total=config.total_frames,
        initial=frames,
        unit="frames",
        dynamic_ncols=True,
        desc=f"{config.algo} {config.env}",
    )


def advance(bar, frames: int, fps: float, recent_returns) -> None:
    """Move the bar by ``frames`` and show the frames/s and the mean of the recent returns."""
    if bar is None:
        return
    bar.update(frames)
    mean = np.mean(recent_returns) if recent_returns else float("nan")
    bar.set_postfix(fps=f"{fps:.0f}", ret=f"{mean:.3f}")


def warn(message: str, bar: Any = None) -> None:
    """Print ``message`` on stderr, above the progress bar if there is one."""
    if bar is not None:
        bar.write(message, file=sys.stderr)
    else:
        print(message, file=sys.stderr)


def flush(logger) -> None:
    """Write out what the logger buffers (TensorBoard's writer; the CSV one flushes each row)."""
    writer = getattr(logger, "experiment", None)
    if callable(getattr(writer, "flush", None)):
        writer.flush()
