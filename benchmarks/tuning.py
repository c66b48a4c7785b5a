"""Each method's own input conditioning: issue 31's tuning rule applied to ``paper_tuning``.

    python benchmarks/tuning.py --records benchmarks/records --doc docs/results/fair_baselines.md

Reads the finished runs of ``paper_tuning`` (each method of :data:`suites.TUNED_METHODS` under
each conditioning of :data:`suites.CONDITIONINGS` on :data:`suites.TUNING_GAMES`; the default
conditioning's cells are ``paper_27``'s and ``paper_a2c``'s runs) and prints, then writes
between the ``<!-- suite:tuning_choice -->`` markers of ``--doc``:

1. each method's mean final training return under each conditioning over its runs, and the
   conditioning :func:`choose` takes (the rule fixed before the runs finished: the highest
   mean, replacing the default only when at least :data:`MARGIN` higher);
2. DCRL against each baseline on these games, every method at the default and every method at
   its own choice: rliable's paired differences (runs within games, and games and runs) and
   ``P(DCRL > baseline)``;
3. each conditioning as one setting for every method: the mean over the methods, and the
   largest shortfall of any method from its own best.

A method is chosen for only when each of its conditionings has every run (games x seeds).

Then the confirmation on the games the choice was not made on (:func:`confirm`, between the
``<!-- suite:tuning_confirm -->`` markers): on ``paper_27``'s games outside the tuning's, each
changed method at its choice (``paper_27_tuned``) against itself at the default
(``paper_27``), and DCRL against each baseline, both at the default and both at their choices.
Reads runs only; trains nothing.
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

from records import load_cells, restore
from report import Cells, common_seeds, compare, estimate_text, split_doc
from suites import (
    CONDITIONINGS,
    DEFAULT_VIEW,
    PAPER_27_METHODS,
    SUITES,
    TUNED,
    TUNED_METHODS,
    TUNING_GAMES,
)

SUITE = "paper_tuning"
#: the suites of the confirmation: every method at its choice, and every method at the default
CONFIRM, AT_DEFAULT = "paper_27_tuned", "paper_27"
#: the recipes' conditioning, the one a choice has to beat
DEFAULT = "scale_layer"
#: how much higher a conditioning's mean must be to replace the default (issue 31's rule)
MARGIN = 0.02
#: the method the comparisons are made against
TARGET = "dcrl"


def choose(means: dict[str, float], default: str = DEFAULT, margin: float = MARGIN) -> str:
    """The rule: the conditioning with the highest mean, if at least ``margin`` above the
    default's, else the default.

    Examples:
        >>> choose({"scale_layer": 0.50, "raw_layer": 0.51})
        'scale_layer'
        >>> choose({"scale_layer": 0.50, "raw_layer": 0.53, "scale_none": 0.52})
        'raw_layer'
    """
    best = max(means, key=lambda c: (means[c], c == default))
    return best if means[best] - means[default] >= margin - 1e-12 else default


def means_of(cells: Cells, games, method: str, seeds) -> dict[str, tuple[float, int]]:
    """conditioning -> (mean final training return over the finished runs, how many)."""
    out = {}
    for c in CONDITIONINGS:
        values = [
            r.summary["train_return"]
            for g in games
            for r in cells[g, f"{method}-{c}"]
            if r.seed in seeds
        ]
        out[c] = (statistics.fmean(values) if values else float("nan"), len(values))
    return out


def choices(cells: Cells, games, seeds, means=None) -> dict[str, str | None]:
    """method -> its conditioning by :func:`choose`, None while some of its runs are missing.

    ``means``: each method's :func:`means_of`, if already computed.
    """
    full = len(games) * len(seeds)
    means = means or {m: means_of(cells, games, m, seeds) for m in TUNED_METHODS}
    return {
        m: choose({c: v for c, (v, _) in means[m].items()})
        if all(n == full for _, n in means[m].values())
        else None
        for m in TUNED_METHODS
    }


def _renamed(cells: Cells, games, pick: dict[str, str]) -> Cells:
    """The cells of each method at conditioning ``pick[method]``, under the method's name."""
    return {(g, m): cells[g, f"{m}-{c}"] for g in games for m, c in pick.items()}


def report(cells: Cells, games, seeds, frames: int) -> str:
    """The three tables of the module's docstring, markdown."""
    conds = list(CONDITIONINGS)
    measured = {m: means_of(cells, games, m, seeds) for m in TUNED_METHODS}
    picked = choices(cells, games, seeds, measured)
    lines = [
        f"**Each method's mean final training return under each conditioning, over "
        f"{len(games)} games x {len(seeds)} seeds (n: the runs finished); the rule's choice "
        f"in bold** (the default `{DEFAULT}` is replaced only by a mean at least {MARGIN} "
        "higher)",
        "",
        "| method | " + " | ".join(f"`{c}`" for c in conds) + " | choice |",
        "|---" * (len(conds) + 2) + "|",
    ]
    all_means = {m: {c: v for c, (v, _) in measured[m].items()} for m in TUNED_METHODS}
    for m in TUNED_METHODS:
        text = []
        for c in conds:
            value, n = measured[m][c]
            cell = f"{value:.3f} (n={n})" if n else "-"
            text.append(f"**{cell}**" if picked[m] == c else cell)
        choice = f"`{picked[m]}`" if picked[m] else "runs missing"
        lines.append(f"| {m} | " + " | ".join(text) + f" | {choice} |")

    lines += [
        "",
        f"**`{TARGET}` against each baseline on these {len(games)} games, paired over (game, "
        "seed): rliable's 95 % intervals, the resampling unit named; every method at the "
        "default, then every method at its own choice**",
        "",
        "| setting | baseline | seeds x games | training return difference, runs within games "
        "| the same, games and runs | P(`dcrl` > baseline), runs within games |",
        "|---|---|---|---|---|---|",
    ]
    settings = {"every method at `scale_layer`": {m: DEFAULT for m in TUNED_METHODS}}
    if all(picked.values()):
        settings["each method at its choice"] = dict(picked)
    for label, pick in settings.items():
        renamed = _renamed(cells, games, pick)
        for other in TUNED_METHODS:
            if other == TARGET:
                continue
            found = compare(renamed, games, TARGET, other, SUITE, frames)
            if found["seeds"] < 2:
                continue
            within, across = found["differences"]["training return"]
            lines.append(
                f"| {label} | {other} (`{pick[other]}`) | {found['seeds']} x {found['games']} | "
                f"{within.text()} | {across.text()} | {found['improvement'].text(3, False)} |"
            )

    complete = [m for m in TUNED_METHODS if picked[m]]
    if complete:
        lines += [
            "",
            "**Each conditioning as one setting for every method: the mean over the methods of "
            "their means, and the largest shortfall of any method from its own best "
            f"conditioning** ({len(complete)} methods with every run)",
            "",
            "| conditioning | mean over the methods | largest shortfall (method) |",
            "|---|---|---|",
        ]
        for c in conds:
            short = {m: max(all_means[m].values()) - all_means[m][c] for m in complete}
            worst = max(short, key=short.get)
            mean = statistics.fmean(all_means[m][c] for m in complete)
            lines.append(f"| `{c}` | {mean:.3f} | {short[worst]:.3f} ({worst}) |")
    return "\n".join(lines) + "\n"


def held_out() -> list[str]:
    """``paper_27``'s games the choice was not made on, in the tuned suite's order."""
    return [g for g in SUITES[CONFIRM].games if g not in TUNING_GAMES]


def confirm(default: Cells, tuned: Cells, games, frames: int) -> str:
    """Does each choice hold on ``games``? Two tables, markdown.

    ``default``: cells of every method at the default conditioning (``paper_27``); ``tuned``:
    cells of every method at its :data:`suites.TUNED` choice (``paper_27_tuned``). First, each
    method whose choice is not the default against itself at the default; then DCRL against
    each baseline, both at the default and then both at their choices. Every row reads the
    same seeds: those every cell of both settings finished on every game (so that a partial
    ``paper_27_tuned`` compares the two settings like for like). rliable's paired differences.
    """
    cells = {
        **{(g, f"{m}@default"): default[g, m] for g in games for m in PAPER_27_METHODS},
        **{(g, f"{m}@choice"): tuned[g, m] for g in games for m in PAPER_27_METHODS},
    }
    seeds = set(common_seeds(cells, games, sorted({m for _, m in cells})))
    cells = {key: [r for r in runs if r.seed in seeds] for key, runs in cells.items()}

    def row(a: str, b: str) -> str | None:
        found = compare(cells, games, a, b, AT_DEFAULT, frames)
        if found["seeds"] < 2:
            return None
        within, across = found["differences"]["training return"]
        speed = found["differences"]["learning speed"][1]
        return (
            f"{found['seeds']} x {found['games']} | {estimate_text(within)} | "
            f"{estimate_text(across)} | **{across.verdict if across else '-'}** | "
            f"{estimate_text(found['improvement'], sign=False)} | {estimate_text(speed)} |"
        )

    head = (
        "| seeds x games | training return difference, runs within games | the same, games "
        "and runs | verdict (games and runs) | P(first > second), runs within games | "
        "learning speed difference, games and runs |"
    )
    lines = [
        f"**Each changed method at its choice minus itself at the default `{DEFAULT}`, on the "
        f"{len(games)} games of `{AT_DEFAULT}` the choice was not made on**",
        "",
        "| method (choice) | " + head[2:],
        "|---" * 7 + "|",
    ]
    for m in PAPER_27_METHODS:
        if TUNED[m] != DEFAULT and (found := row(f"{m}@choice", f"{m}@default")):
            lines.append(f"| {m} (`{TUNED[m]}`) | {found}")
    lines += [
        "",
        f"**`{TARGET}` minus each baseline on the same {len(games)} games: both at the default, "
        "then both at their choices**",
        "",
        "| baseline | setting | " + head[2:],
        "|---" * 8 + "|",
    ]
    for m in PAPER_27_METHODS:
        if m == TARGET:
            continue
        for side in ("@default", "@choice"):
            label = (
                f"`{DEFAULT}`"
                if side == "@default"
                else f"`{TARGET}` at `{TUNED[TARGET]}`, {m} at `{TUNED[m]}`"
            )
            if found := row(f"{TARGET}{side}", f"{m}{side}"):
                lines.append(f"| {m} | {label} | {found}")
    return "\n".join(lines) + "\n"


def confirm_cells(out: Path, records: Path | None, seeds=None) -> tuple[Cells, Cells, int]:
    """The cells :func:`confirm` reads (at the default, at the choice), of ``seeds`` only if
    given, and their frames."""
    found = []
    for suite in (AT_DEFAULT, CONFIRM):
        _, frames, games, methods = SUITES[suite]
        if records:
            restore(records, out, suite, games, list(methods), frames, DEFAULT_VIEW)
        found.append(load_cells(out, suite, games, list(methods), frames, DEFAULT_VIEW, seeds))
    return found[0], found[1], frames


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="runs/suites")
    parser.add_argument("--records", default="", metavar="DIR")
    parser.add_argument("--seeds", default="0,1,2")
    parser.add_argument("--doc", default="", metavar="MD")
    args = parser.parse_args()
    defaults, frames, games, methods = SUITES[SUITE]
    out, seeds = Path(args.out), [int(s) for s in args.seeds.split(",")]
    if args.doc:
        split_doc(Path(args.doc), "tuning_choice")
        split_doc(Path(args.doc), "tuning_confirm")
    if args.records:
        restore(Path(args.records), out, SUITE, games, list(methods), frames, DEFAULT_VIEW)
    cells = load_cells(out, SUITE, games, list(methods), frames, DEFAULT_VIEW, seeds)
    text = report(cells, TUNING_GAMES, seeds, frames)
    print(text)
    records = Path(args.records) if args.records else None
    default, tuned, confirm_frames = confirm_cells(out, records, seeds)
    confirmed = confirm(default, tuned, held_out(), confirm_frames)
    print(confirmed)
    if args.doc:
        doc = Path(args.doc)
        for name, block in (("tuning_choice", text), ("tuning_confirm", confirmed)):
            head, tail = split_doc(doc, name)
            doc.write_text(f"{head}\n{block.strip()}\n{tail}")


if __name__ == "__main__":
    main()
