"""The verdict across suites: is DCRL better than, level with or worse than each baseline?

    python benchmarks/verdict.py --records benchmarks/records --doc docs/results.md

For each suite of :data:`VERDICT` and each baseline in it, over the (game, seed) pairs both
finished (the seeds both finished on every game): the probability of improvement
``P(DCRL > baseline)`` of the final training return, the mean difference DCRL minus the
baseline with rliable's 95 % interval, games and runs resampled, the same with runs resampled
within games only, and the difference in learning speed. **One rule for every row**
(issue 40): the verdict reads ``P(DCRL > baseline)`` with **games and runs** resampled
(``aggregate.improvement_across_games``: how far it holds for games like these), better or
worse where its interval excludes 0.5 under each of ``aggregate.BOOTSTRAP_SEEDS``
(``aggregate.stable_verdict``; a verdict the seeds disagree on is "level (unstable)"), drawn
at :data:`MIN_P_SEEDS` seeds or more. It is the one statistic every suite has: a suite whose
tasks' returns have scales of their own (continuous control, ``report.one_scale``) has no
mean difference over its tasks, and its difference columns are empty. rliable's ``P`` with
runs resampled within games only (what holds for these games under other seeds) is printed
beside it. A tuned suite is judged on the games its tuning did not choose on
(:data:`LEFT_OUT`). Writes
the table between ``<!-- verdict -->`` markers of ``--doc`` and the figure of every suite's
``P(DCRL > baseline)`` next to it (``results/overview.png``). Reads the committed records
only; trains nothing.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from aggregate import BOOTSTRAP_SEEDS, improvement_across_games, stable_verdict
from records import load_cells, restore
from report import common_seeds, compare, one_scale, score_matrix, split_doc
from suites import DEFAULT_VIEW, SUITES, TUNING_GAMES

#: suite -> how the verdict table names it: the suites whose comparison a reader decides on
VERDICT = {
    "paper_27": "MiniGrid, paper's A2C protocol, 27 games",
    "paper_27_tuned": "MiniGrid, paper's A2C protocol, each method at its own conditioning, "
    "paper_27's games it was not chosen on",
    "paper_a2c": "MiniGrid, paper's A2C protocol, 8 games",
    "a2c": "MiniGrid, A2C, heading observed, 8 games",
    "paper_ppo": "MiniGrid, PPO 5e5 frames, 4 games",
    "miniworld": "MiniWorld, PPO, 4 tasks",
    "popgym": "POPGym, PPO 1e6 frames, 6 envs",
    "control": "MuJoCo and Pendulum, -P/-V, PPO 1e6 frames, 3 tasks",
}
TARGET = "dcrl"
#: seeds a verdict from ``P(DCRL > baseline)`` needs: at two, rliable's bootstrap of two runs
#: per method collapses to a point wherever the four pairs of a task agree
MIN_P_SEEDS = 3
#: suite -> games its verdict leaves out: a tuned suite is judged on the games the tuning did
#: not choose on
LEFT_OUT = {"paper_27_tuned": TUNING_GAMES}


def rows(out: Path, records: Path | None, suites=VERDICT, without=()) -> list[dict]:
    """One row per (suite, baseline): what :func:`report.compare` finds, with names.

    ``without``: games left out of every suite (how much of a difference do they carry?).
    """
    found = []
    for suite in suites:
        defaults, frames, games, methods = SUITES[suite]
        games = [g for g in games if g not in without and g not in LEFT_OUT.get(suite, ())]
        names = [m for m in methods if not m.startswith(TARGET)]  # the baselines, not variants
        if records:
            restore(records, out, suite, games, list(methods), frames, DEFAULT_VIEW)
        cells = load_cells(out, suite, games, list(methods), frames, DEFAULT_VIEW)
        for other in names:
            result = compare(cells, games, TARGET, other, suite, frames)
            if result["seeds"] >= 2:
                seeds = common_seeds(cells, games, [TARGET, other])
                x, y = (
                    score_matrix(cells, games, m, seeds, lambda r: r.summary["train_return"])
                    for m in (TARGET, other)
                )
                draws = [improvement_across_games(x, y, seed) for seed in BOOTSTRAP_SEEDS]
                found.append(
                    {
                        "suite": suite,
                        "baseline": other,
                        "one_scale": one_scale(games),
                        "improvements": draws,
                        **result,
                    }
                )
    return found


def verdict_of(row: dict) -> str:
    """A row's verdict: ``P(DCRL > baseline)``, games and runs resampled, against 0.5 at every
    bootstrap seed of ``row["improvements"]`` (``aggregate.stable_verdict``), the same rule
    for every suite; ``-`` below :data:`MIN_P_SEEDS` seeds.

    Examples:
        >>> from aggregate import Estimate
        >>> p = Estimate(0.9, 0.6, 1.0, "runs within games, per method")
        >>> edge = Estimate(0.6, 0.49, 0.7, "runs within games, per method")
        >>> verdict_of({"improvements": [p, p], "seeds": 3})
        'better'
        >>> verdict_of({"improvements": [p, edge], "seeds": 3})
        'level (unstable)'
        >>> verdict_of({"improvements": [p], "seeds": 2})
        '-'
    """
    if row["seeds"] < MIN_P_SEEDS:
        return "-"
    return stable_verdict(row["improvements"], 0.5)


def table(found: list[dict]) -> str:
    """The verdict table, markdown."""
    lines = [
        "| suite | baseline | seeds x games | verdict | P(DCRL > baseline), games and runs "
        f"resampled | its lower ends over bootstrap seeds {BOOTSTRAP_SEEDS[0]}-"
        f"{BOOTSTRAP_SEEDS[-1]} | P(DCRL > baseline), runs within games | DCRL minus baseline, "
        "training return, games and runs resampled | the same, runs resampled within games | "
        "learning speed difference, games and runs |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for row in found:
        within, across = row["differences"]["training return"]
        speed = row["differences"]["learning speed"][1]
        texts = (
            (across.text(), within.text(), speed.text())
            if row["one_scale"]
            else ("- (each task its own scale)", "-", "-")
        )
        lows = [e.low for e in row["improvements"]]
        lines.append(
            f"| {VERDICT.get(row['suite'], row['suite'])} (`{row['suite']}`) | {row['baseline']} "
            f"| {row['seeds']} x {row['games']} | **{verdict_of(row)}** | "
            f"{row['improvements'][0].text(3, False)} | {min(lows):.3f}-{max(lows):.3f} | "
            f"{row['improvement'].text(3, False)} | {texts[0]} | {texts[1]} | {texts[2]} |"
        )
    return "\n".join(lines) + "\n"


#: the methods of the cost table, in its column order (what DCRL costs against the baselines
#: of the paper; the memoryless baseline of ``control`` is on its own page's frames/s table)
COST_METHODS = ("recurrent", "aac", "uaac", "oracle_guiding", "dcrl")


def cost(out: Path, suites=VERDICT) -> str:
    """Each method's median frames/s over its runs in each suite (as the runs' summaries
    record them, two runs at a time on this machine), and DCRL's as a share of the recurrent
    baseline's; the table of docs/results.md's wall-time question."""
    import statistics

    lines = [
        "| suite | " + " | ".join(COST_METHODS) + " | DCRL / recurrent |",
        "|---" * (len(COST_METHODS) + 2) + "|",
    ]
    # a tuned suite's DCRL runs are another suite's, trained on another day: its frames/s
    # would compare across sessions (the machine's speed drifts about 2x between days)
    for suite in (s for s in suites if s not in LEFT_OUT):
        _, frames, games, methods = SUITES[suite]
        cells = load_cells(out, suite, games, list(methods), frames, DEFAULT_VIEW)
        medians = {}
        for m in COST_METHODS:
            fps = [r.fps for g in games for r in cells.get((g, m), []) if r.fps is not None]
            medians[m] = statistics.median(fps) if fps else None
        text = [f"{medians[m]:,.0f}" if medians[m] else "-" for m in COST_METHODS]
        ratio = (
            f"{medians['dcrl'] / medians['recurrent']:.2f}"
            if medians["dcrl"] and medians["recurrent"]
            else "-"
        )
        lines.append(f"| `{suite}` | " + " | ".join(text) + f" | {ratio} |")
    return "\n".join(lines) + "\n"


def figure(found: list[dict], path: Path) -> None:
    """Every suite's ``P(DCRL > baseline)`` with its 95 % interval, one row per pair."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 0.32 * len(found) + 1.2), dpi=100)
    labels = []
    for i, row in enumerate(found):
        p = row["improvements"][0]
        verdict = verdict_of(row)
        color = {"better": "tab:green", "worse": "tab:red"}.get(verdict, "tab:gray")
        ax.plot([p.low, p.high], [i, i], color=color, linewidth=4, alpha=0.6)
        ax.plot([p.value], [i], "o", color="black", markersize=4)
        labels.append(f"{row['suite']}: vs {row['baseline']}")
    ax.axvline(0.5, color="black", linewidth=0.8, linestyle="--")
    ax.set_yticks(range(len(found)), labels, fontsize=8)
    ax.invert_yaxis()
    ax.set_xlim(0, 1)
    ax.set_xlabel("P(DCRL > baseline): a DCRL run beats a baseline run on the same game")
    ax.set_title(
        "95 % intervals, games and runs resampled (bootstrap seed 0); colour: the verdict "
        "on this P\n(green better, grey level, red worse: the interval above, across or "
        "below 0.5 at each of 5 bootstrap seeds)",
        fontsize=8,
    )
    ax.grid(axis="x", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def update_doc(doc: Path, text: str, png: Path, costs: str) -> None:
    """Put the verdict between the doc's ``<!-- suite:verdict -->`` markers, the costs between
    its ``<!-- suite:cost -->`` markers."""
    head, tail = split_doc(doc, "verdict")
    doc.write_text(f"{head}\n{text.strip()}\n\n![P(DCRL > baseline) per suite]({png})\n{tail}")
    head, tail = split_doc(doc, "cost")
    doc.write_text(f"{head}\n{costs.strip()}\n{tail}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="runs/suites")
    parser.add_argument("--records", default="", metavar="DIR")
    parser.add_argument("--doc", default="", metavar="MD")
    parser.add_argument("--suites", default="", help="comma-separated (default: every one)")
    parser.add_argument(
        "--without", default="", help="comma-separated games to leave out (printed only)"
    )
    args = parser.parse_args()
    suites = args.suites.split(",") if args.suites else list(VERDICT)
    without = args.without.split(",") if args.without else []
    if without and args.doc:
        parser.error("--without prints only: the results page holds every game")
    if args.doc:
        split_doc(Path(args.doc), "verdict")
        split_doc(Path(args.doc), "cost")
    found = rows(Path(args.out), Path(args.records) if args.records else None, suites, without)
    text, costs = table(found), cost(Path(args.out), suites)
    print(text)
    print(costs)
    if args.doc:
        doc = Path(args.doc)
        (doc.parent / "results").mkdir(exist_ok=True)
        figure(found, doc.parent / "results" / "overview.png")
        update_doc(doc, text, Path("results") / "overview.png", costs)


if __name__ == "__main__":
    main()
