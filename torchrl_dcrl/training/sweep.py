"""Experiment sweeps on Ray: a grid of (env, algo, seed, overrides), each one a recipe run.

Every run is a Ray task that calls :func:`~torchrl_dcrl.training.train` in a fresh worker
process with its own log dir (``<out>/<env>/<algo>[/<overrides>]/seed<k>``). Results are
gathered into ``<out>/results.csv`` and ``<out>/results.json`` as runs finish. A run whose
``summary.json`` exists is not run again, and a run killed mid-way resumes from its last
checkpoint, so a killed sweep loses at most ``--checkpoint-every`` updates per run in flight.
A run that raises is reported with its error and retried once (from its checkpoint).
"""

from __future__ import annotations

import csv
import dataclasses
import itertools
import json
import math
import time
import traceback
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import torch

from torchrl_dcrl.training.config import (
    ConfigError,
    TrainConfig,
    flag,
    identity_fields,
    parse_value,
    settings,
)
from torchrl_dcrl.training.distributed import init_ray
from torchrl_dcrl.training.faults import Interrupted
from torchrl_dcrl.training.loop import train
from torchrl_dcrl.training.plotting import read_scalar
from torchrl_dcrl.training.summary import read_summary

__all__ = ["SweepRun", "finished_otherwise", "make_grid", "parse_overrides", "run_sweep"]

#: What a row takes from the run's summary.json.
SUMMARY_KEYS = ("frames", "wall_s", "fps", "train_return", "eval_return", "eval_success_rate")
#: The columns of results.csv (results.json also holds the per-checkpoint returns and errors).
COLUMNS = ["env", "algo", "seed", "overrides", "status", "attempts", *SUMMARY_KEYS, "error",
           "log_dir"]  # fmt: skip


@dataclass(frozen=True)
class SweepRun:
    """One cell of a sweep: a method on an env with one seed and optional overrides.

    Examples:
        >>> run = SweepRun("MiniGrid-DoorKey-5x5-v0", "dcrl", 0, (("beta", 0.2),))
        >>> run.name
        'MiniGrid-DoorKey-5x5-v0/dcrl/beta=0.2/seed0'
    """

    env: str
    algo: str
    seed: int
    overrides: tuple[tuple[str, Any], ...] = ()
    label: str = field(default="", compare=False)
    prefix: str = field(default="", compare=False)

    @property
    def overrides_text(self) -> str:
        """The overrides as ``name=value`` pairs joined by commas (empty if none)."""
        return ",".join(f"{k}={v}" for k, v in self.overrides)

    @property
    def name(self) -> str:
        """The run's path below the sweep's output dir (below ``prefix`` if given)."""
        method = self.label or self.algo
        if self.overrides and not self.label:
            method += "/" + self.overrides_text
        return "/".join(filter(None, (self.prefix, self.env, method, f"seed{self.seed}")))

    def config(self, base: dict[str, Any], out: Path) -> TrainConfig:
        """The run's validated :class:`TrainConfig`: ``base``, then the cell, then overrides."""
        values = {**base, "env": self.env, "algo": self.algo, "seed": self.seed}
        values.update(dict(self.overrides))
        values.update(log_dir=str(out / self.name), progress=False)
        try:
            return TrainConfig(**values).validate()
        except ConfigError as err:
            raise ConfigError(f"{self.name}: {err}") from err


def parse_overrides(items: Iterable[str]) -> dict[str, list[Any]]:
    """``["beta=0.2,0.5", "lr=3e-4"]`` -> ``{"beta": [0.2, 0.5], "lr": [0.0003]}``.

    Names are config fields (``agent_view_size`` or ``agent-view-size``); values are typed by
    the field. A bad name or value raises :class:`ConfigError` naming it.

    Examples:
        >>> parse_overrides(["beta=0.2,0.5", "agent-view-size=5"])
        {'beta': [0.2, 0.5], 'agent_view_size': [5]}
    """
    out: dict[str, list[Any]] = {}
    for item in items:
        if "=" not in item:
            raise ConfigError(f"an override is name=value[,value...], got {item!r}")
        name, values = item.split("=", 1)
        name = name.strip().lstrip("-").replace("-", "_")
        out[name] = [parse_value(name, v.strip()) for v in values.split(",") if v.strip()]
        if not out[name]:
            raise ConfigError(f"override {name!r} has no value")
    return out


def make_grid(
    envs: Sequence[str],
    algos: Sequence[str],
    seeds: Sequence[int],
    grid: dict[str, list[Any]] | None = None,
) -> list[SweepRun]:
    """Every (env, algo, override combination, seed), seeds outermost.

    Seeds go last in the nesting of the names but first in the order, so that a sweep cut
    short has one seed of every cell rather than every seed of a few.

    Examples:
        >>> [r.name for r in make_grid(["E"], ["dcrl", "uaac"], [0, 1])]
        ['E/dcrl/seed0', 'E/uaac/seed0', 'E/dcrl/seed1', 'E/uaac/seed1']
    """
    grid = grid or {}
    combos = [tuple(zip(grid, values, strict=True)) for values in itertools.product(*grid.values())]
    return [
        SweepRun(env, algo, seed, combo)
        for seed in seeds
        for env in envs
        for algo in algos
        for combo in combos
    ]


def _defining_fields() -> tuple[str, ...]:
    """The settings a finished run must share with the run asked for, to be read in its place.

    Those that define it (``identity``), its budget and its final evaluation.
    """
    return (*identity_fields(), "total_frames", "eval_episodes")


def finished_otherwise(
    runs: Sequence[SweepRun], base: dict[str, Any], out: str | Path
) -> list[str]:
    """The finished runs under ``out`` that were run otherwise than ``runs`` ask.

    Each as ``"<run>: --<flag> <stored> (asked <value>)"``, for its first differing setting.
    A finished run is read, not rerun, so a sweep asked for other settings in the same ``out``
    would silently tabulate the old runs as the new ones. The settings compared are those that
    define a run (every ``identity`` setting), its budget and its final evaluation. A setting
    the stored config lacks is not compared: the record predates it, and what the run had in
    its place cannot be read off the record (a new setting's default is not always the old
    behaviour: ``grid_coding`` came with ``scale`` where earlier runs read raw codes).

    Examples:
        >>> import tempfile
        >>> out = Path(tempfile.mkdtemp())
        >>> run = SweepRun("MiniGrid-DoorKey-5x5-v0", "dcrl", 0)
        >>> (out / run.name).mkdir(parents=True)
        >>> stored = {"env": run.env, "algo": "dcrl", "seed": 0, "beta": 0.2}
        >>> _ = (out / run.name / "summary.json").write_text(json.dumps({"config": stored}))
        >>> finished_otherwise([run], {"beta": 0.5}, out)
        ['MiniGrid-DoorKey-5x5-v0/dcrl/seed0: --beta 0.2 (asked 0.5)']
    """
    out = Path(out)
    summaries = {
        run: read_summary(path)
        for run in runs
        if (path := out / run.name / "summary.json").is_file()
    }
    return _run_otherwise({run: run.config(base, out) for run in summaries}, summaries)


def _run_otherwise(
    configs: dict[SweepRun, TrainConfig], summaries: dict[SweepRun, dict]
) -> list[str]:
    """:func:`finished_otherwise` on configs already built and summaries already read."""
    found = []
    for run, summary in summaries.items():
        stored, asked = summary.get("config", {}), configs[run]
        for name in _defining_fields():
            if name in stored and stored[name] != getattr(asked, name):
                was, value = stored[name], getattr(asked, name)
                found.append(f"{run.name}: --{flag(name)} {was!r} (asked {value!r})")
                break
    return found


def _checkpoint_returns(log_dir: Path, every_frames: int) -> list[list[float]]:
    """Mean training return between consecutive checkpoints: ``[[frames, return], ...]``."""
    steps, values = read_scalar(log_dir / "metrics" / "scalars", "train/episode_return")
    out, window, edge = [], [], every_frames
    for step, value in zip(steps, values, strict=True):
        while step > edge:
            if window:
                out.append([edge, sum(window) / len(window)])
            window, edge = [], edge + every_frames
        window.append(value)
    if window:
        out.append([steps[-1], sum(window) / len(window)])
    return out


def execute(config: dict[str, Any], threads: int) -> dict[str, Any]:
    """Run (or resume, if it has a checkpoint) one training run; what a sweep task runs."""
    torch.set_num_threads(max(1, threads))
    config = TrainConfig(**config)
    if (Path(config.log_dir) / "checkpoint.pt").is_file():
        config.resume = config.log_dir  # a killed or failed attempt continues where it stopped
        # every setting counts as given: the sweep's budget and settings win over the
        # checkpoint's, and a changed identity (seed, algo, ...) is an error, not a silent mix
        config.given = frozenset(f.name for f in settings())
    summary = train(config)
    return {k: v for k, v in summary.items() if k != "config"}


def _row(run: SweepRun, config: TrainConfig, status: str, attempts: int, summary=None, error=""):
    summary = summary or {}
    row = {
        "env": run.env,
        "algo": run.algo,
        "seed": run.seed,
        "overrides": run.overrides_text,
        "status": status,
        "attempts": attempts,
        "error": error.strip().splitlines()[-1] if error else "",
        "log_dir": config.log_dir,
    }
    for key in SUMMARY_KEYS:
        row[key] = summary.get(key, math.nan)
    log_dir = Path(config.log_dir)
    every = config.checkpoint_every * config.frames_per_batch
    row["checkpoint_returns"] = _checkpoint_returns(log_dir, every) if summary else []
    row["traceback"] = error
    return row


def _write(rows: dict[SweepRun, dict], out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    ordered = list(rows.values())
    tmp = out / "results.json.tmp"
    tmp.write_text(json.dumps(ordered, indent=2, default=str) + "\n")
    tmp.replace(out / "results.json")
    tmp = out / "results.csv.tmp"
    with tmp.open("w", newline="") as f:
        writer = csv.DictWriter(f, COLUMNS, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(ordered)
    tmp.replace(out / "results.csv")


def run_sweep(
    runs: Sequence[SweepRun],
    base: dict[str, Any],
    out: str | Path,
    *,
    address: str = "",
    cpus_per_run: int = 1,
    num_cpus: int | None = None,
    retries: int = 1,
    progress: bool = True,
    table_dir: str | Path | None = None,
    on_finished: Callable[[], None] | None = None,
) -> list[dict[str, Any]]:
    """Run ``runs`` as Ray tasks (finished ones are read back, not rerun) and tabulate them.

    Without Ray installed (and no ``address``) the runs go one after another in this process.

    Args:
        runs: the cells, e.g. from :func:`make_grid`.
        base: config values every run starts from (e.g. ``ppo_defaults()``).
        out: the sweep's directory; runs log below it, the table is written in it.
        address: a Ray cluster to join; empty starts a local one sized to this machine.
        cpus_per_run: CPUs (and torch threads) each run reserves.
        num_cpus: the CPUs of the local cluster (default: this machine's cores), so that
            ``num_cpus // cpus_per_run`` runs go at once and the rest of the machine is free
            for other work; ignored when joining ``address``.
        retries: how many times a failed run is tried again.
        progress: show a progress bar over runs.
        table_dir: where ``results.csv`` and ``results.json`` go (default: ``out``).
        on_finished: called after each run ends (finished or failed), once its row is
            written: e.g. to copy the run's record somewhere that outlives ``out``.

    Returns:
        One row per run (the content of ``results.json``), in the order of ``runs``.

    Raises:
        ConfigError: a run's config is invalid (named), a finished run under ``out`` was run
            with other settings than asked (:func:`finished_otherwise`; named), or ``address``
            is given and Ray is missing.
    """
    if num_cpus is not None and num_cpus < cpus_per_run:
        raise ConfigError(
            f"num_cpus={num_cpus} has no room for one run of cpus_per_run={cpus_per_run} "
            "(benchmarks/suite.py: --cpus below --threads)"
        )
    out = Path(out)
    configs = {run: run.config(base, out) for run in runs}  # every config checked up front
    summaries = {
        run: read_summary(path)
        for run, config in configs.items()
        if (path := Path(config.log_dir) / "summary.json").is_file()
    }
    if otherwise := _run_otherwise(configs, summaries):
        raise ConfigError(
            f"{len(otherwise)} finished runs in {out} were run otherwise than asked, and would "
            f"be read, not rerun (first: {otherwise[0]}): remove them or use another out"
        )
    table_dir = Path(table_dir) if table_dir is not None else out
    rows: dict[SweepRun, dict] = {}
    todo = []
    for run, config in configs.items():
        if run in summaries:
            rows[run] = _row(run, config, "finished", 0, summaries[run])
        else:
            rows[run] = _row(run, config, "pending", 0)
            todo.append(run)
    _write(rows, table_dir)
    if not todo:
        return list(rows.values())

    from tqdm import tqdm

    start = time.perf_counter()
    here = not address and not _have_ray()
    desc = "sweep (sequential: no Ray)" if here else None
    bar = tqdm(total=len(runs), initial=len(runs) - len(todo), unit="run", disable=not progress,
               desc=desc)  # fmt: skip
    run_all = _run_here if here else partial(_run_on_ray, address=address, num_cpus=num_cpus)

    def write() -> None:
        _write(rows, table_dir)
        if on_finished is not None:
            on_finished()

    try:
        run_all(todo, configs, rows, bar, cpus_per_run=cpus_per_run, retries=retries,
                write=write)  # fmt: skip
    finally:
        bar.close()
        _write(rows, table_dir)
    failed = sum(r["status"] == "failed" for r in rows.values())
    print(
        f"sweep: {len(runs) - failed}/{len(runs)} runs finished "
        f"({len(todo)} run now, {time.perf_counter() - start:.0f} s); "
        f"table in {table_dir}/results.csv"
    )
    return list(rows.values())


def _have_ray() -> bool:
    try:
        import ray  # noqa: F401
    except ImportError:
        return False
    return True


def _finished(run: SweepRun, configs, rows, attempts: int, summary, bar) -> None:
    rows[run] = _row(run, configs[run], "finished", attempts, summary)
    bar.update(1)
    bar.set_postfix(last=f"{run.name} {summary['train_return']:.2f}")


def _failed(run: SweepRun, configs, rows, attempts: int, error: str, bar) -> None:
    rows[run] = _row(run, configs[run], "failed", attempts, error=error)
    bar.write(f"failed (attempt {attempts}): {run.name}: {rows[run]['error']}")


def _run_here(todo, configs, rows, bar, *, cpus_per_run: int, retries: int, write) -> None:
    """Run ``todo`` one after another in this process: the sweep without Ray.

    A signal stops the sweep (the run in flight checkpoints, and a rerun resumes it), as it
    stops the driver on Ray; any other failure is reported and the sweep goes on.
    """
    threads = torch.get_num_threads()
    try:
        for run in todo:
            for attempt in range(1, retries + 2):
                rows[run].update(status="running", attempts=attempt)
                try:
                    summary = execute(dataclasses.asdict(configs[run]), cpus_per_run)
                except Interrupted:
                    _failed(run, configs, rows, attempt, traceback.format_exc(), bar)
                    write()
                    raise
                except Exception:  # report and go on: one broken run must not stop the sweep
                    _failed(run, configs, rows, attempt, traceback.format_exc(), bar)
                    write()
                    continue
                _finished(run, configs, rows, attempt, summary, bar)
                write()
                break
    finally:
        torch.set_num_threads(threads)  # execute set the runs' own


def _run_on_ray(
    todo,
    configs,
    rows,
    bar,
    *,
    cpus_per_run: int,
    retries: int,
    write,
    address: str,
    num_cpus: int | None = None,
) -> None:
    """Run ``todo`` as Ray tasks, as many at once as the cluster has room for."""
    ray = init_ray(address, num_cpus)
    task = ray.remote(num_cpus=cpus_per_run, max_calls=1, max_retries=0)(execute)
    attempts = dict.fromkeys(todo, 0)
    pending: dict[Any, SweepRun] = {}

    def submit(run: SweepRun) -> None:
        attempts[run] += 1
        config = dataclasses.asdict(configs[run])
        pending[task.remote(config, cpus_per_run)] = run
        rows[run].update(status="running", attempts=attempts[run])

    try:
        for run in todo:
            submit(run)
        while pending:
            [ref], _ = ray.wait(list(pending), num_returns=1)
            run = pending.pop(ref)
            try:
                summary = ray.get(ref)
            except Exception as err:  # the task raised (or its worker died): report, retry once
                error = getattr(err, "traceback_str", None) or traceback.format_exc()
                _failed(run, configs, rows, attempts[run], error, bar)
                if attempts[run] <= retries:
                    submit(run)
            else:
                _finished(run, configs, rows, attempts[run], summary, bar)
            write()
    finally:
        for ref in pending:  # interrupted: the runs in flight resume from their checkpoints
            ray.cancel(ref, force=True)
