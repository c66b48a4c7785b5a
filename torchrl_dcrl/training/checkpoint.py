"""Atomic checkpoints, and trimming metrics back to a checkpoint on resume."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import torch

__all__ = ["CHECKPOINT", "CheckpointError", "load_checkpoint", "save_checkpoint", "trim_scalars"]

CHECKPOINT = "checkpoint.pt"
FORMAT = 1


class CheckpointError(RuntimeError):
    """A checkpoint that is missing, corrupted, or from another run; never a silent restart."""


def save_checkpoint(log_dir: str | Path, state: dict[str, Any]) -> Path:
    """Write ``state`` to ``log_dir/checkpoint.pt`` atomically (a temp file, then a rename).

    A kill at any moment leaves either the previous checkpoint or the new one, never half. A
    failed write (a full disk) removes the partial temp file and raises
    :class:`CheckpointError`; the previous checkpoint stays whole and loadable.
    """
    from torchrl_dcrl import __version__

    path = Path(log_dir) / CHECKPOINT
    tmp = path.with_suffix(".pt.tmp")
    try:
        torch.save({"format": FORMAT, "package_version": __version__, **state}, tmp)
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError as err:
        tmp.unlink(missing_ok=True)
        kept = "the previous checkpoint is kept" if path.is_file() else "no checkpoint was kept"
        raise CheckpointError(f"could not write {path} ({err.strerror or err}); {kept}") from err
    return path


def load_checkpoint(log_dir: str | Path) -> dict[str, Any]:
    """Read ``log_dir/checkpoint.pt``; raise :class:`CheckpointError` if absent or unreadable."""
    path = Path(log_dir) / CHECKPOINT
    if not path.is_file():
        raise CheckpointError(f"no checkpoint at {path}: nothing to resume")
    try:
        state = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as err:  # torch raises several types for a damaged file
        raise CheckpointError(f"{path} is corrupted or not a checkpoint ({err})") from err
    if not isinstance(state, dict) or "format" not in state:
        raise CheckpointError(f"{path} is not a torchrl-dcrl checkpoint")
    if state["format"] != FORMAT:
        raise CheckpointError(
            f"{path} has checkpoint format {state['format']} (torchrl-dcrl "
            f"{state.get('package_version', 'before 0.1.0')}); this version reads format {FORMAT}"
        )
    return state


def trim_scalars(scalars_dir: str | Path, max_step: int) -> None:
    """Drop the rows logged after ``max_step`` from TorchRL CSV scalar files (``step,value``).

    A killed run logged some updates after its last checkpoint; the resumed run logs them again,
    so they are removed first: the metrics continue with no duplicate and no gap.
    """
    for path in Path(scalars_dir).glob("**/*.csv"):
        rows = path.read_text().splitlines()
        kept = [row for row in rows if row and int(float(row.split(",", 1)[0])) <= max_step]
        tmp = path.with_suffix(".csv.tmp")
        tmp.write_text("".join(row + "\n" for row in kept))
        os.replace(tmp, path)
