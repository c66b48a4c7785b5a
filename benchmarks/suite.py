"""The reproduction suites: every (game, method, seed) run, then tables and learning curves.

    python benchmarks/suite.py --suite a2c                 # all 8 games x 5 methods x 3 seeds
    python benchmarks/suite.py --suite a2c --games MiniGrid-DoorKey-5x5-v0 --seeds 0,1
    python benchmarks/suite.py --suite ablation
    python benchmarks/suite.py --suite recheck --seeds 0,1,2,3,4   # after the input fix
    python benchmarks/suite.py --suite a2c --report-only   # tables and curves from finished runs

The runs go through the sweep runner of ``recipes/sweep.py`` (``torchrl_dcrl.training.sweep``):
on a local Ray cluster, one run per core with ``--threads`` torch threads each, when Ray is
installed (the ``[distributed]`` extra), else one after another in this process. The suites
are defined in ``suites.py``, their runs' layout and records in ``records.py``, and what is
made of them in ``report.py``; this file is the command line. Seeds come
first in the order, so a partial suite covers every game. Each run writes its own log dir
``<out>/<suite>/<game>/<method>/seed<k>``; a run whose ``summary.json`` exists is skipped and an
interrupted one resumes from its checkpoint, so a killed suite loses little. With ``--records
DIR`` (the results pages' commands use ``benchmarks/records``) each finished run's summary and
training curves are also kept in DIR as the run finishes, a slim mirror of ``--out`` small
enough to commit, and restored from it into ``--out`` first: a suite survives losing its run
directories, and its tables can be re-made on a fresh clone with ``--report-only``. The report,
``<out>/<suite>/results.md`` and ``curves.png``, gives per game and averaged the mean training
return of the last 100 episodes at the budget and the evaluation return without the state, each
as mean +- standard error over seeds, the learning speed (the mean height of the training-return
curve) and, per seed, the frames the curve takes to first reach 0.8; the PPO suites also give
the return at 1e5 frames (:data:`EARLY`, the paper's other PPO column) and the POPGym suites
POPGym's MMER.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from records import keep, load_cells, restore
from report import paired, report, split_doc, update_doc
from suites import DEFAULT_VIEW, SUITES, runs_of

from torchrl_dcrl.training.sweep import finished_otherwise, run_sweep


def suite_base(suite: str, frames: int, view: int, eval_episodes: int | None = None) -> dict:
    """The config every run of ``suite`` starts from, at ``frames`` and ``view`` (and
    ``eval_episodes`` in place of the suite's final evaluation, if given).

    Every suite trains separate networks unless a cell names its layout: the suites measure
    the paper's layout, as their records were run (``--trunks auto``, the recipes' default,
    is a shared one for DCRL; docs/results/trunks.md)."""
    base = {
        "trunks": "separate",
        **SUITES[suite].defaults(),
        "total_frames": frames,
        "agent_view_size": view,
    }
    if eval_episodes is not None:
        base["eval_episodes"] = eval_episodes
    return base


def run_all(
    suite, games, methods, seeds, frames, out: Path, view: int, threads: int,
    cpus: int | None = None, records: Path | None = None, kept: list[int] | None = None,
    eval_episodes: int | None = None,
) -> list[str]:  # fmt: skip
    """Run every unfinished cell (on Ray, one run per core or ``cpus // threads`` at once, if
    installed); the failures. With ``records``, each run's record is kept as it finishes, and
    the count of records kept is appended to ``kept``; ``eval_episodes`` overrides the suite's
    final evaluation."""
    base = suite_base(suite, frames, view, eval_episodes)
    runs = runs_of(suite, games, methods, seeds, frames, view)
    kept = [] if kept is None else kept

    def on_finished() -> None:
        kept.append(keep(out, records, suite, games, methods, frames, view))

    rows = run_sweep(
        runs, base, out, cpus_per_run=max(1, threads), num_cpus=cpus, table_dir=out / suite,
        on_finished=on_finished if records else None,
    )  # fmt: skip
    return [f"{r['env']} {r['log_dir']}: {r['error']}" for r in rows if r["status"] == "failed"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--suite", choices=list(SUITES), default="a2c")
    parser.add_argument("--games", default="", help="comma-separated ids (default: the suite's)")
    parser.add_argument("--methods", default="", help="comma-separated (default: the suite's)")
    parser.add_argument(
        "--seeds",
        default="0,1,2",
        help="the seeds to run and to report (a shared cell may hold more)",
    )
    parser.add_argument("--frames", type=int, default=0, help="override the suite's budget")
    parser.add_argument(
        "--eval-episodes",
        type=int,
        default=None,
        help="override the episodes of each run's final evaluation (default: the suite's, 100): "
        "a smoke run can take a few, at the price of a noisier eval return. Like every "
        "setting that defines a run, refused where --out (or --records) holds finished runs "
        "of these cells run otherwise, which would be read, not rerun",
    )
    parser.add_argument("--agent-view-size", type=int, default=DEFAULT_VIEW)
    parser.add_argument("--out", default="runs/suites")
    parser.add_argument("--report-only", action="store_true")
    parser.add_argument(
        "--records",
        default="",
        metavar="DIR",
        help="keep each finished run's summary and curves in DIR (a slim mirror of --out, to "
        "commit) and restore from it the runs --out lacks (e.g. benchmarks/records)",
    )
    parser.add_argument(
        "--compare", default="", metavar="A,B", help="also print B - A paired by seed"
    )
    parser.add_argument("--threads", type=int, default=1, help="torch threads (and CPUs) per run")
    parser.add_argument(
        "--cpus",
        type=int,
        default=0,
        help="CPUs of the local Ray cluster (default: every core): --cpus 1 runs one run at a "
        "time and leaves the other core free",
    )
    parser.add_argument(
        "--doc",
        default="",
        metavar="MD",
        help="also write the tables into MD between its <!-- suite:NAME --> markers, and the "
        "curves and performance profiles next to it as NAME_curves.png, NAME_profiles.png "
        "(e.g. docs/results/paper_27.md)",
    )
    args = parser.parse_args()
    _, frames, games, overrides = SUITES[args.suite]
    games = args.games.split(",") if args.games else games
    methods = args.methods.split(",") if args.methods else list(overrides)
    unknown = [m for m in methods if m not in overrides]
    if unknown:
        parser.error(f"unknown methods {unknown} for suite {args.suite}: {list(overrides)}")
    seeds = [int(s) for s in args.seeds.split(",")]
    out, frames, view = Path(args.out), args.frames or frames, args.agent_view_size
    if args.compare and (len(args.compare.split(",")) != 2 or
                         not set(args.compare.split(",")) <= set(methods)):  # fmt: skip
        parser.error(f"--compare needs two of the methods {methods}, got {args.compare!r}")
    if args.doc:
        split_doc(Path(args.doc), args.suite)  # a bad --doc fails now, not after the runs
    records = Path(args.records) if args.records else None
    if records:
        if n := restore(records, out, args.suite, games, methods, frames, view):
            print(f"restored {n} finished runs from {records}")
    runs = runs_of(args.suite, games, methods, seeds, frames, view)
    if otherwise := finished_otherwise(runs, suite_base(args.suite, frames, view,
                                                        args.eval_episodes), out):  # fmt: skip
        parser.error(
            f"{len(otherwise)} finished runs in {out} were run otherwise than this suite asks, "
            f"and would be read, not rerun (first: {otherwise[0]}): pass the settings they "
            "were run with (e.g. --eval-episodes), or another --out"
        )
    kept: list[int] = []  # the records kept as runs finished, then at the end
    try:
        if not args.report_only:
            for failure in run_all(
                args.suite, games, methods, seeds, frames, out, view, args.threads,
                args.cpus or None, records, kept, args.eval_episodes,
            ):  # fmt: skip
                print(f"FAILED {failure}")
    finally:  # an interrupted suite keeps what finished too
        if records:
            kept.append(keep(out, records, args.suite, games, methods, frames, view))
            if n := sum(kept):
                print(f"kept {n} new runs in {records}")
    table = report(args.suite, games, methods, out, frames, view, seeds)
    print(table)
    if args.doc:
        update_doc(Path(args.doc), args.suite, table, out / args.suite / "curves.png")
    if args.compare:
        a, b = args.compare.split(",")
        cells = load_cells(out, args.suite, games, [a, b], frames, view, seeds)
        print(paired(args.suite, games, a, b, cells, frames))
    print(f"written: {out / args.suite / 'results.md'} and curves.png")


if __name__ == "__main__":
    main()
