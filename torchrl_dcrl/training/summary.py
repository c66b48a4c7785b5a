"""A run's ``summary.json``: written once at the end, read back by the sweeps and the suites."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

__all__ = [
    "SUMMARY",
    "SUMMARY_NUMBERS",
    "json_ready",
    "machine",
    "read_summary",
    "write_summary",
]

#: the file's name in a run's log dir
SUMMARY = "summary.json"
#: summary.json's numbers that are NaN when unknown (no episode ended, no evaluation)
SUMMARY_NUMBERS = (
    "wall_s", "fps", "train_return", "train_length", "eval_return", "eval_return_std",
    "eval_success_rate", "eval_length", "eval_s",
)  # fmt: skip


def json_ready(value: Any) -> Any:
    """``value`` with every NaN or infinite float as None: summary.json stays valid JSON.

    Examples:
        >>> json_ready({"a": float("nan"), "b": [1.0, float("inf")]})
        {'a': None, 'b': [1.0, None]}
    """
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    return value


def machine() -> str:
    """What decides a run's floating-point results: the processor and torch's vector unit.

    The processor as /proc/cpuinfo names it; returns are exact for one such machine, not
    across machines.
    """
    import platform

    import torch

    model = platform.machine()
    info = Path("/proc/cpuinfo")
    if info.is_file():
        names = [x for x in info.read_text().splitlines() if x.startswith("model name")]
        model = names[0].split(":", 1)[1].strip() if names else model
    return f"{model}, {torch.backends.cpu.get_cpu_capability()}"


def write_summary(log_dir: str | Path, summary: dict[str, Any]) -> Path:
    """Write ``summary`` to ``<log_dir>/summary.json`` (unknown numbers as ``null``).

    Written to a temporary file and renamed into place, so a reader (a sweep copying finished
    runs while others finish) sees the whole summary or none: a summary's presence marks a
    run finished.
    """
    path = Path(log_dir) / SUMMARY
    partial = path.with_name(f".{SUMMARY}.partial")
    partial.write_text(json.dumps(json_ready(summary), indent=2) + "\n")
    os.replace(partial, path)
    return path


def read_summary(path: str | Path) -> dict[str, Any]:
    """A run's summary.json (or its log dir's), with the numbers written as ``null`` as NaN.

    Examples:
        >>> import json, math, tempfile
        >>> d = tempfile.mkdtemp()
        >>> _ = (Path(d) / "summary.json").write_text(json.dumps({"train_return": None}))
        >>> math.isnan(read_summary(d)["train_return"])
        True
    """
    path = Path(path)
    if path.is_dir():
        path = path / SUMMARY
    summary = json.loads(path.read_text())
    for key in SUMMARY_NUMBERS:
        if key in summary and summary[key] is None:
            summary[key] = math.nan
    return summary
