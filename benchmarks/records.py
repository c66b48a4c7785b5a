"""Where a suite's runs live, what a record keeps of each, and reading the runs back once.

A suite's runs are ``<out>/<suite>/<game>/<method>/seed<k>/`` (a shared cell in the suite it is
run in: :func:`suites.home`); each finished run has its ``summary.json``. A record
(``--records DIR``, benchmarks/records/README.md) is a slim mirror of that tree: the
:data:`KEPT` files of each finished run, small enough to commit, from which every report is
re-made on a fresh clone.
"""

from __future__ import annotations

import math
import shutil
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

from curves import curve_mean, return_at
from suites import home

from torchrl_dcrl.training import read_summary
from torchrl_dcrl.training.plotting import read_scalar

#: what benchmarks/inside.py shows of each cell: column -> the training scalar it averages
#: (``train/<name>``)
INSIDE_COLUMNS = {
    "entropy": "entropy",
    "clip": "clip_fraction",
    "kl": "kl_approx",
    "mc_ev std": "mc_explained_variance_standard",
    "mc_ev orc": "mc_explained_variance_oracle",
    "grad actor": "grad_norm_actor",  # no "|" in a markdown column
    # --trunks all: the actor and its critics are one clip group, so one norm over all of them
    # (health.parameter_groups names it by the roles it holds, per method)
    "grad shared": (
        "grad_norm_actor_oracle_standard",
        "grad_norm_actor_oracle",
        "grad_norm_actor_standard",
    ),
    "sat actor": "saturation_actor",
    "sat std": "saturation_standard",
    "sat orc": "saturation_oracle",
}


def _scalar_names(columns) -> list[str]:
    """Every scalar that :data:`INSIDE_COLUMNS` reads (a column may name several)."""
    return [name for names in columns for name in ((names,) if isinstance(names, str) else names)]


#: what a record keeps of a run: all that the reports read, and (from issue 18's POPGym suite
#: on) the scalars of :data:`INSIDE_COLUMNS`, so that benchmarks/inside.py can look inside a run
#: from its record alone
KEPT = (
    "summary.json",
    *(
        f"metrics/scalars/train/{name}.csv"
        for name in ("episode_return", "beta", *_scalar_names(INSIDE_COLUMNS.values()))
    ),
)


def cell_dir(out: Path, suite: str, game: str, method: str, frames: int, view: int) -> Path:
    """``<out>/<suite>/<game>/<method>``, the directory of one cell's seeds."""
    owner, label = home(suite, method, frames, view, game)
    return out / owner / game / label


def finished_runs(cell: Path, seeds=None) -> list[Path]:
    """The ``summary.json`` of each finished run in ``cell``, of ``seeds`` only if given.

    A cell shared with another suite may hold more seeds than this report asks for.
    """
    paths = sorted(cell.glob("seed*/summary.json"))
    if seeds is None:
        return paths
    wanted = set(seeds)
    return [p for p in paths if int(p.parent.name.removeprefix("seed")) in wanted]


def _run_dirs(root: Path, suite: str, games, methods, frames: int, view: int):
    """``(relative path, directory under root)`` of every seed directory of the suite's cells."""
    for game in games:
        for method in methods:
            cell = cell_dir(root, suite, game, method, frames, view)
            for run in sorted(cell.glob("seed*")):
                yield run.relative_to(root), run


def _copy_runs(src: Path, dst: Path, suite: str, games, methods, frames: int, view: int) -> int:
    """Copy the :data:`KEPT` files of every finished run under ``src`` that ``dst`` lacks.

    The summary is copied last, so a run whose summary is there is whole even after an
    interruption; a run ``dst`` already has is left as it is. Returns the count copied.
    """
    copied = 0
    for rel, run in _run_dirs(src, suite, games, methods, frames, view):
        if not (run / "summary.json").is_file() or (dst / rel / "summary.json").is_file():
            continue
        for name in KEPT[::-1]:
            if (run / name).is_file():
                (dst / rel / name).parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(run / name, dst / rel / name)
        copied += 1
    return copied


def restore(records: Path, out: Path, suite: str, games, methods, frames: int, view: int) -> int:
    """Copy into ``out`` every kept run of the suite's cells that ``out`` lacks; the count.

    A restored run has its summary, so the runner skips it and the report reads it.
    """
    return _copy_runs(records, out, suite, games, methods, frames, view)


def keep(out: Path, records: Path, suite: str, games, methods, frames: int, view: int) -> int:
    """Copy the kept files of every finished run of the suite's cells into ``records``; the count.

    A record that exists is left as it is: a run is kept once, as it finished.
    """
    return _copy_runs(out, records, suite, games, methods, frames, view)


@dataclass
class RunRecord:
    """One finished run as the reports read it: its summary and its training-return curve.

    Read once (:func:`load_cells`); the curve's statistics come from :mod:`curves`.
    """

    #: ``seed<k>``, the run directory's name
    name: str
    directory: Path
    summary: dict
    #: the logged training return: frames and values (empty if nothing was logged)
    steps: list = field(repr=False)
    values: list = field(repr=False)

    @property
    def seed(self) -> int:
        """The run's seed, from its directory name."""
        return int(self.name.removeprefix("seed"))

    @property
    def curve(self) -> tuple[list, list]:
        """``(steps, values)`` of the training return."""
        return self.steps, self.values

    @cached_property
    def beta(self) -> list[float]:
        """DCRL's logged base beta per update (empty for a method without one)."""
        return read_scalar(self.directory / "metrics" / "scalars", "train/beta")[1]

    @property
    def fps(self) -> float | None:
        """The run's whole-run frames/s, None where its summary kept no time (null or absent)."""
        fps = self.summary.get("fps")
        return fps if fps is not None and math.isfinite(fps) else None

    def speed(self, frames: int) -> float:
        """The learning speed over ``frames``: the mean height of the curve."""
        return curve_mean(self.steps, self.values, frames)


def load_run(summary: Path) -> RunRecord:
    """The :class:`RunRecord` of the run whose ``summary.json`` is ``summary``."""
    steps, values = read_scalar(summary.parent / "metrics" / "scalars", "train/episode_return")
    return RunRecord(summary.parent.name, summary.parent, read_summary(summary), steps, values)


def load_cells(
    out: Path, suite: str, games, methods, frames: int, view: int, seeds=None
) -> dict[tuple[str, str], list[RunRecord]]:
    """Every finished run of the suite's cells, read once: ``{(game, method): [run, ...]}``.

    The runs of a cell are in the order of their directory names; only ``seeds`` if given.
    """
    return {
        (game, method): [
            load_run(p)
            for p in finished_runs(cell_dir(out, suite, game, method, frames, view), seeds)
        ]
        for game in games
        for method in methods
    }


def run_values(run: RunRecord, frames: int, early: int | None = None) -> dict:
    """A run's summary with its learning ``"speed"`` over ``frames`` (and, given ``early``, its
    ``"early"`` return there, :func:`curves.return_at`)."""
    out = {**run.summary, "speed": run.speed(frames)}
    if early:
        out["early"] = return_at(*run.curve, early)
    return out


def read_run(summary: Path, frames: int, early: int | None = None) -> dict:
    """:func:`run_values` of the run whose ``summary.json`` is ``summary``."""
    return run_values(load_run(summary), frames, early)
