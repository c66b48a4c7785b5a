"""Issue 40's study of when DCRL pays: the rules of docs/results/when_dcrl_pays.md, applied.

    python benchmarks/pays.py --records benchmarks/records --doc docs/results/when_dcrl_pays.md

Part 1 reads ``pays_probe`` (DCRL and UAAC, seeds 0-1, 1e5 frames on the candidates of
``suites.PAYS_CANDIDATES``) and chooses the study's games by the page's pre-registered rule
(:func:`discriminates`, :func:`study_games`); the table goes between the page's
``<!-- pays:probe -->`` markers. Nothing here trains: the runs are ``suite.py``'s.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from records import load_cells, restore
from report import split_doc
from suites import DEFAULT_VIEW, PAYS_CANDIDATES, PAYS_KNOWN, PAYS_PROBE_METHODS, SUITES

#: part 1's rule (docs/results/when_dcrl_pays.md): a game is learned when its best run scores
#: at least LEARNED; it is saturated when every run ends at or above SATURATED x the best run
LEARNED = 0.3
SATURATED = 0.8
#: the study takes at most this many probed games, by spread
MOST = 8
#: tier 2 runs on the games whose best 1e5 run reached this, below LEARNED
TIER2_FLOOR = 0.05
#: the held-out game of paper_27 that discriminated there, added to the probed ones
KNOWN = PAYS_KNOWN


def discriminates(scores: list[float]) -> dict[str, object]:
    """Part 1's rule on one game's final training returns (one per run).

    Examples:
        >>> discriminates([0.9, 0.85, 0.1, 0.2])["discriminates"]
        True
        >>> discriminates([0.95, 0.94, 0.93, 0.95])["saturated"]  # every run near the best
        True
        >>> discriminates([0.1, 0.05, 0.0, 0.02])["learned"]
        False
    """
    best, worst = max(scores), min(scores)
    learned = best >= LEARNED
    saturated = all(s >= SATURATED * best for s in scores)
    return {
        "best": best,
        "worst": worst,
        "spread": best - worst,
        "learned": learned,
        "saturated": saturated,
        "discriminates": learned and not saturated,
        "tier2": (not learned) and best >= TIER2_FLOOR,
    }


def probe_rows(out: Path, seeds=(0, 1)) -> dict[str, dict[str, object]]:
    """Each probed candidate's runs and, once all its runs are done, :func:`discriminates`.

    A candidate with some runs missing is listed with ``complete`` False and no verdict; one
    with none is left out.
    """
    suite = SUITES["pays_probe"]
    cells = load_cells(
        out, "pays_probe", PAYS_CANDIDATES, PAYS_PROBE_METHODS, suite.frames, DEFAULT_VIEW, seeds
    )
    rows = {}
    for game in PAYS_CANDIDATES:
        runs = {m: cells[game, m] for m in PAYS_PROBE_METHODS}
        scores = {m: [r.summary["train_return"] for r in rs] for m, rs in runs.items()}
        flat = [s for v in scores.values() for s in v]
        if not flat:
            continue
        complete = all(len(r) == len(seeds) for r in runs.values())
        rule = discriminates(flat) if complete else {"spread": max(flat) - min(flat)}
        rows[game] = {"scores": scores, "complete": complete, "runs": len(flat), **rule}
    return rows


def study_games(rows: dict[str, dict[str, object]]) -> list[str]:
    """The probed games that discriminate, widest spread first (at most :data:`MOST`)."""
    chosen = sorted(
        (g for g, r in rows.items() if r.get("complete", True) and r["discriminates"]),
        key=lambda g: -rows[g]["spread"],
    )
    return chosen[:MOST]


def probe_table(rows: dict[str, dict[str, object]]) -> str:
    """Part 1's generated table: each candidate's runs, its spread and the rule's verdict."""
    lines = [
        "| game | UAAC (seeds 0, 1) | DCRL (seeds 0, 1) | best | spread | learned | saturated "
        "| verdict |",
        "|---|---|---|---|---|---|---|---|",
    ]
    chosen = study_games(rows)
    for game in sorted(rows, key=lambda g: (not rows[g]["complete"], -rows[g]["spread"])):
        r = rows[game]
        runs = {m: ", ".join(f"{s:.2f}" for s in r["scores"][m]) or "-" for m in PAYS_PROBE_METHODS}
        if not r["complete"]:
            lines.append(
                f"| {game} | {runs['uaac']} | {runs['dcrl']} | - | - | - | - "
                f"| probe incomplete ({r['runs']} of {2 * len(PAYS_PROBE_METHODS)} runs) |"
            )
            continue
        verdict = (
            "**study game**" if game in chosen
            else "discriminates, beyond the 8" if r["discriminates"]
            else "tier 2 candidate" if r["tier2"]
            else "saturated" if r["saturated"] and r["learned"]
            else "not learned"
        )  # fmt: skip
        lines.append(
            f"| {game} | {runs['uaac']} | {runs['dcrl']} | {r['best']:.2f} | {r['spread']:.2f} "
            f"| {'yes' if r['learned'] else 'no'} | {'yes' if r['saturated'] else 'no'} "
            f"| {verdict} |"
        )
    missing = [g for g in PAYS_CANDIDATES if not rows.get(g, {}).get("complete")]
    found = len(chosen)
    lines += [
        "",
        f"{found} of {len(rows) - sum(not r['complete'] for r in rows.values())} fully probed "
        "candidates discriminate at 1e5 frames"
        + (f" ({len(missing)} not fully probed yet: {', '.join(missing)})" if missing else "")
        + f". The study's games: {', '.join(chosen + KNOWN) or 'none yet'}"
        + (" (DistShift1 added as the page says)." if chosen else "."),
    ]
    if found < 6 and not missing:
        tier2 = [g for g, r in rows.items() if r["tier2"]]
        lines.append(f"Fewer than 6: tier 2 (3e5 frames) on {', '.join(tier2) or 'no candidate'}.")
    return "\n".join(lines)


def update_doc(doc: Path, marker: str, text: str) -> None:
    """Put ``text`` between the ``<!-- suite:MARKER -->`` markers of ``doc``."""
    head, tail = split_doc(doc, marker)
    doc.write_text(f"{head}\n{text.strip()}\n{tail}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="runs/suites")
    parser.add_argument("--records", default="", metavar="DIR")
    parser.add_argument("--doc", default="", metavar="MD")
    args = parser.parse_args()
    out = Path(args.out)
    if args.records:
        suite = SUITES["pays_probe"]
        restore(
            Path(args.records), out, "pays_probe", PAYS_CANDIDATES, PAYS_PROBE_METHODS,
            suite.frames, DEFAULT_VIEW,
        )  # fmt: skip
    table = probe_table(probe_rows(out))
    print(table)
    if args.doc:
        update_doc(Path(args.doc), "pays_probe", table)


if __name__ == "__main__":
    main()
