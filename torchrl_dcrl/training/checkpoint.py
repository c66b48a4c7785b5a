"""Checkpoints: what one holds, writing it atomically, and resuming a run from it.

A checkpoint holds the run's config, its progress (frames, updates, recent returns), every
network and the optimizer (the loss's ``state_dict`` holds all networks and a beta schedule's
state), and the RNG states of torch, numpy and Python (:func:`run_checkpoint`). A resumed run
(:func:`resume_config`) must agree with it on every identity setting and takes the others from
the flags given; :func:`restore` loads the networks, the optimizer and the RNGs back.
"""

from __future__ import annotations

import dataclasses
import os
import random
from pathlib import Path
from typing import Any

import numpy as np
import torch

from torchrl_dcrl import __version__
from torchrl_dcrl.training.config import TrainConfig, flag, identity_fields

__all__ = [
    "CHECKPOINT",
    "CheckpointError",
    "load_checkpoint",
    "restore",
    "resume_config",
    "run_checkpoint",
    "save_checkpoint",
    "trim_scalars",
]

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


def run_checkpoint(
    config: TrainConfig, progress: dict[str, Any], loss: torch.nn.Module, optimizer
) -> dict[str, Any]:
    """What :func:`save_checkpoint` writes for a run: config, progress, networks, RNG states."""
    return {
        "config": config.to_dict(),
        **progress,
        "loss": loss.state_dict(),
        "optimizer": optimizer.state_dict(),
        "rng": {
            "torch": torch.get_rng_state(),
            "numpy": np.random.get_state(),
            "python": random.getstate(),
        },
    }


def resume_config(config: TrainConfig) -> tuple[TrainConfig, dict[str, Any]]:
    """The config of the run at ``config.resume``, and its checkpoint.

    The checkpoint's config, with the settings ``config`` was given on purpose
    (``config.given``: the flags typed) laid over it; an identity setting given with another
    value than the checkpoint's is an error.

    Raises:
        CheckpointError: no readable checkpoint, or a given identity setting differs (named,
            with both values).
    """
    state = load_checkpoint(config.resume)
    stored = TrainConfig.from_record(state["config"])
    identity = identity_fields()
    # the typed identity settings over the stored ones; --trunks auto, typed, is resolved for
    # the stored run's method (the command line's config resolved it for its own --algo)
    typed = {f: getattr(config, f) for f in identity if f in config.given}
    if "trunks" in typed and getattr(config, "auto_layout", False):
        typed["trunks"] = "auto"
    asked = dataclasses.replace(stored, **typed)
    clashes = [f for f in typed if getattr(asked, f) != getattr(stored, f)]
    if clashes:
        details = ", ".join(
            f"--{flag(f)} {getattr(stored, f)!r} (got {getattr(config, f)!r})" for f in clashes
        )
        raise CheckpointError(f"{config.resume} was trained with {details}")
    for name in config.given - set(identity) - {"resume", "log_dir"}:
        setattr(stored, name, getattr(config, name))
    stored.resume, stored.log_dir = config.resume, config.resume
    return stored.validate(), state


def _network_mismatch(expected: dict[str, torch.Tensor], stored: dict[str, Any]) -> str:
    """What differs between the agent's parameters and a checkpoint's, in a few words."""
    missing = sorted(set(expected) - set(stored))
    unexpected = sorted(set(stored) - set(expected))
    shapes = [
        f"{k} {tuple(stored[k].shape)} here {tuple(v.shape)}"
        for k, v in expected.items()
        if k in stored and hasattr(stored[k], "shape") and stored[k].shape != v.shape
    ]
    parts = []
    for label, items in (("missing", missing), ("unexpected", unexpected), ("shapes", shapes)):
        if items:
            more = f" and {len(items) - 3} more" if len(items) > 3 else ""
            parts.append(f"{label}: {', '.join(items[:3])}{more}")
    return "; ".join(parts)


def restore(loss: torch.nn.Module, optimizer, state: dict[str, Any]) -> None:
    """Load a checkpoint's networks, optimizer and RNG states into a freshly built run.

    The checkpoint brings what was learned: the weights, the optimizer's moments and the RNG
    states. The settings the run was built with stay: the loss's coefficients
    (``_schedulable_buffers``: ``entropy_coeff``, ``critic_coeff``, ``clip_epsilon``) and the
    optimizer's hyperparameters (``lr``, ``eps``, ...), so a flag given on resume applies
    (:func:`resume_config` lays it over the checkpoint's config) instead of being overwritten.

    Raises:
        CheckpointError: the checkpoint's networks differ from ``loss``'s (what differs is
            named) or do not load.
    """
    differs = _network_mismatch(loss.state_dict(), state.get("loss", {}))
    if differs:
        raise CheckpointError(
            f"the checkpoint's networks differ from this agent's ({differs}); it was written by "
            f"torchrl-dcrl {state.get('package_version', 'before 0.1.0')}, this is {__version__}"
        )
    settings = {
        name: buffer.detach().clone()
        for name, buffer in loss.named_buffers()
        if name in getattr(loss, "_schedulable_buffers", ())
    }
    hyperparameters = [
        {key: value for key, value in group.items() if key != "params"}
        for group in optimizer.param_groups
    ]
    try:
        loss.load_state_dict(state["loss"])
        optimizer.load_state_dict(state["optimizer"])
    except (RuntimeError, KeyError, ValueError) as err:
        raise CheckpointError(f"the checkpoint does not fit this agent ({err})") from err
    for name, value in settings.items():
        getattr(loss, name).copy_(value)
    for group, kept in zip(optimizer.param_groups, hyperparameters, strict=True):
        group.update(kept)
    torch.set_rng_state(state["rng"]["torch"])
    np.random.set_state(state["rng"]["numpy"])
    random.setstate(state["rng"]["python"])
