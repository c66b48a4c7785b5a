"""Issue 42's learning study: each shared-trunk layout against the same method's separate
networks, by the rule docs/results/trunks.md pre-registered.

    python benchmarks/trunks.py --records benchmarks/records --doc docs/results/trunks.md

For each suite of :data:`STUDY` (``suites.trunks_*``: paper_a2c's protocol and games, popgym's,
Hopper-P) and each layout of ``suites.TRUNK_LAYOUTS`` (DCRL with ``critics``, DCRL with
``all``, UAAC with ``all``), over the (game, seed) pairs both cells finished:
``P(layout > separate)`` of the final training return with games and runs resampled
(``aggregate.improvement_across_games``; with one task, the runs only) at each of
``aggregate.BOOTSTRAP_SEEDS``, its verdict by ``aggregate.stable_verdict`` against 0.5, and
where the games share a scale the mean difference (games and runs resampled). The separate
cells are the suites' own runs (``suites.SHARED``). The table goes between the page's
``<!-- suite:trunks_learning -->`` markers. Nothing here trains: the runs are ``suite.py``'s;
``--todo`` prints the arguments of every run the study still lacks, in the page's run order
(:func:`todo`).

    python benchmarks/trunks.py --records benchmarks/records --todo
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from aggregate import BOOTSTRAP_SEEDS, improvement_across_games, stable_verdict, unpaired_difference
from pays import SPLIT, incomplete, not_drawn, one_change_block
from records import cell_dir, load_cells, restore
from report import common_seeds, one_scale, reader_parser, score_matrix, split_doc, write_block
from scipy.stats import binomtest, fisher_exact
from suites import (
    DEFAULT_VIEW,
    SUITES,
    TRUNK_BETA0,
    TRUNK_CANDIDATES,
    TRUNK_CONTROL_ONE_CHANGE,
    TRUNK_CONTROL_RERUN,
    TRUNK_DETACH_SEEDS,
    TRUNK_DETACHED,
    TRUNK_FRESH_SEEDS,
    TRUNK_HOMES,
    TRUNK_LAYOUTS,
    TRUNK_ONE_CHANGE,
    TRUNK_WITHOUT,
)
from throughput import medians

#: suite -> how the table names it
STUDY = {
    "trunks_a2c": "MiniGrid, paper's A2C protocol, 8 games",
    "trunks_popgym": "POPGym, PPO 1e6 frames, 6 envs",
    "trunks_control": "Hopper-P, PPO 1e6 frames",
    "trunks_pays": "MiniGrid and BabyAI, the study games of when_dcrl_pays.md, A2C 1e5 frames",
}
#: a verdict needs this many seeds of both cells (as verdict.py's MIN_P_SEEDS)
MIN_SEEDS = 3
#: suite -> the seeds the page's commands run (docs/results/trunks.md, "Learning")
SEEDS = {
    "trunks_a2c": range(5),
    "trunks_popgym": range(3),
    "trunks_control": range(3),
    "trunks_pays": range(3),
    "trunks_doorkey": TRUNK_FRESH_SEEDS,
    "trunks_control_one_change": range(3),
    "trunks_doorkey_detach": TRUNK_DETACH_SEEDS,
    "trunks_control_rerun": range(3),
    "trunks_a2c_detached": range(5),
    "trunks_pays_detached": range(3),
    "trunks_pays_halved": range(3),
    "trunks_a2c_halved": range(5),
    "trunks_control_detached": range(3),
    "trunks_popgym_candidates": range(3),
}
#: what ``--todo`` lists, in order: the study's suites, then the seed count on DoorKey-5x5, the
#: one change on Hopper-P, the third on DoorKey-5x5, the Hopper-P change's machine control, the
#: detached layout's confirmation and the two candidates where they were not found
TODO = (*STUDY, "trunks_doorkey", "trunks_control_one_change", "trunks_doorkey_detach",
        "trunks_control_rerun", "trunks_pays_detached", "trunks_a2c_detached",
        "trunks_pays_halved", "trunks_a2c_halved", "trunks_control_detached",
        "trunks_popgym_candidates")  # fmt: skip
#: the detached layout's confirmation: suite -> the games it was not found on (all of them but
#: the one change's game)
DETACHED_SUITES = {
    "trunks_pays_detached": "MiniGrid and BabyAI, the study games of when_dcrl_pays.md",
    "trunks_a2c_detached": "MiniGrid, paper's A2C protocol, the 7 games besides DoorKey-5x5",
}


#: the two candidates of the page's "Two candidates": each one's layout without its change, and
#: for each suite of :data:`STUDY` the suite its runs live in (of ``suites.TRUNK_HOMES``, the one
#: whose methods hold it)
CANDIDATES = {
    candidate: (
        TRUNK_WITHOUT[candidate],
        {home: suite for suite, home in TRUNK_HOMES.items() if candidate in SUITES[suite].methods},
    )
    for candidate in TRUNK_CANDIDATES
}
#: the suites "Two candidates" reads each candidate on (its others were read before it)
CANDIDATE_READS = {
    TRUNK_CONTROL_ONE_CHANGE: ("trunks_pays", "trunks_a2c", "trunks_popgym"),
    TRUNK_DETACHED: ("trunks_control", "trunks_popgym"),
}


def separate_of(layout: str) -> str:
    """The separate-networks cell a layout (or a candidate) is judged against: its method's own.

    Examples:
        >>> separate_of("dcrl-all")
        'dcrl'
        >>> separate_of("dcrl-all-detached")
        'dcrl'
    """
    return {**TRUNK_LAYOUTS, **TRUNK_CANDIDATES}[layout]["algo"]


def rows(out: Path, records: Path | None, suites=STUDY) -> list[dict]:
    """One row per (suite, layout), then per (suite, candidate) of :data:`CANDIDATES`, read
    from the suite its runs live in: over both cells' common seeds, or, for a layout with runs
    on some games only, how many (``"ran"``); a layout with no run is left out."""
    found = []
    for suite in suites:
        games = SUITES[suite].games
        cells = _suite_cells(out, records, suite)
        living = {}  # the suite each candidate's runs on these games live in -> the candidates
        for candidate, (_, homes) in CANDIDATES.items():
            if suite in homes:
                living.setdefault(homes[suite], []).append(candidate)
        for home, candidates in living.items():
            cells |= _suite_cells(out, records, home, candidates)
        for layout in (*TRUNK_LAYOUTS, *CANDIDATES):
            if (games[0], layout) not in cells:  # a candidate with no home in this suite
                continue
            separate = separate_of(layout)
            seeds = common_seeds(cells, games, [layout, separate])
            ran = sum(bool(cells[g, layout]) for g in games)
            if not seeds:
                if ran:  # runs on some games only: listed, not judged
                    found.append(
                        {"suite": suite, "layout": layout, "separate": separate, "seeds": 0,
                         "games": len(games), "ran": ran}
                    )  # fmt: skip
                continue
            x, y = (
                score_matrix(cells, games, m, seeds, lambda r: r.summary["train_return"])
                for m in (layout, separate)
            )
            row = {"suite": suite, "layout": layout, "separate": separate, "seeds": len(seeds)}
            row["games"] = len(games)
            if len(seeds) >= 2:
                row["p"] = _p_at_every_seed(x, y)
                row["difference"] = unpaired_difference(x, y) if one_scale(games) else None
            found.append(row)
    return found


def todo(out: Path, suites=TODO) -> list[str]:
    """``suite.py`` arguments, one run a line, for every run the study lacks under ``out``.

    Suite by suite in :data:`TODO`'s order, then seeds first (as ``suite.py`` orders a
    suite, so that a queue cut short covers every game), each of the suite's methods: the
    layouts and the separate cells they are judged against. A separate cell shared with
    another suite is looked for where it lives (``records.cell_dir``), and listed under this
    suite's name, as ``suite.py`` takes it, unless an earlier suite listed that run already.
    """
    lines, listed = [], set()
    for suite in suites:
        _, frames, games, methods = SUITES[suite]
        for seed in SEEDS[suite]:
            for game in games:
                for method in methods:
                    run = cell_dir(out, suite, game, method, frames, DEFAULT_VIEW) / f"seed{seed}"
                    if not (run / "summary.json").is_file() and run not in listed:
                        listed.add(run)
                        lines.append(
                            f"--suite {suite} --games {game} --methods {method} --seeds {seed}"
                        )
    return lines


#: the one change's game and the cell it is judged against (docs/results/trunks.md)
ONE_CHANGE_GAME, ONE_CHANGE_AGAINST = "MiniGrid-DoorKey-5x5-v0", "dcrl-all"


def _game_cells(out: Path, records: Path | None, where) -> dict:
    """The runs on :data:`ONE_CHANGE_GAME` of each ``(suite, keys)`` of ``where`` (restored
    from ``records`` first, if given)."""
    cells = {}
    for suite, keys in where:
        frames = SUITES[suite].frames
        if records:
            restore(records, out, suite, [ONE_CHANGE_GAME], keys, frames, DEFAULT_VIEW)
        cells |= load_cells(out, suite, [ONE_CHANGE_GAME], keys, frames, DEFAULT_VIEW)
    return cells


def one_change_cells(out: Path, records: Path | None = None) -> dict:
    """The one changes' runs: ``trunks_a2c``'s DCRL `all` and ``trunks_one_change``'s cells on
    :data:`ONE_CHANGE_GAME` (restored from ``records`` first, if given)."""
    where = [("trunks_a2c", [ONE_CHANGE_AGAINST]),
             ("trunks_one_change", [TRUNK_ONE_CHANGE, TRUNK_BETA0])]  # fmt: skip
    return _game_cells(out, records, where)


def _against_dcrl_all(cells, key: str, reading: str, columns: tuple[str, str, str], rule):
    """``key``'s cell minus DCRL `all`'s on :data:`ONE_CHANGE_GAME` (``pays.one_change_block``),
    then ``rule(verdict, how many of key's seeds learn)``, the page's sentence."""
    return one_change_block(
        cells, f"{reading}'s", [ONE_CHANGE_AGAINST, key], ONE_CHANGE_GAME,
        f"**{reading} on {ONE_CHANGE_GAME}** (DCRL `all`, A2C 1e5 frames; seeds 0-4; the "
        "interval resamples the runs, seeds paired)",
        columns, lambda verdict, runs: rule(verdict, int((runs >= SPLIT).sum())),
    )  # fmt: skip


def one_change_reading(cells) -> str:
    """The page's first one change on DoorKey-5x5: DCRL `all` at ``critic_coeff`` 0.25 minus
    at 0.5 (:func:`_against_dcrl_all`); the value losses' weight **carries the failure** when
    the difference is "better"."""
    return _against_dcrl_all(
        cells, TRUNK_ONE_CHANGE, "The one change",
        ("`critic_coeff` 0.5", "`critic_coeff` 0.25", "0.25 minus 0.5"),
        lambda verdict, _: "**The value losses' weight carries the failure here**"
        if verdict == "better" else
        "**The value losses' weight is not shown to carry the failure here**",
    )  # fmt: skip


def beta0_reading(cells) -> str:
    """The page's second one change on DoorKey-5x5: DCRL `all` at ``beta`` 0 minus at 1/2
    (:func:`_against_dcrl_all`). ``V(h)``'s part of the advantage **carries the failure** when
    the difference is "better" and at least 3 of 5 seeds learn at ``beta`` 0; the ``V(h)``
    head's loss on the trunk does when at most 1 of 5 learns; otherwise neither is shown."""

    def rule(verdict: str, learn: int) -> str:
        if verdict == "better" and learn >= 3:
            return "**`V(h)`'s part of the advantage carries the failure here**"
        if learn <= 1:
            return "**The `V(h)` head's loss on the shared trunk carries the failure here**"
        return "**Neither `V(h)`'s part of the advantage nor its head is shown to carry it**"

    return _against_dcrl_all(
        cells, TRUNK_BETA0, "The second one change",
        ("`beta` 1/2", "`beta` 0", "0 minus 1/2"), rule,
    )  # fmt: skip


#: the seed count's cells (suite ``trunks_doorkey``) -> the suite that holds their seeds 0-4
DOORKEY_EARLIER = {
    "dcrl-all": "trunks_a2c", "uaac-all": "trunks_a2c", TRUNK_BETA0: "trunks_one_change",
}  # fmt: skip
#: the seed count's family-wise level: its two tests, Holm's step-down
DOORKEY_ALPHA = 0.05
#: the seed count's tests: name -> (what it asks, the cell that should learn more often, the other)
DOORKEY_TESTS = {
    "A": ("the `V(h)` head's loss (UAAC `all` learns more often than `beta` 0)", "uaac-all",
          TRUNK_BETA0),
    "B": ("`V(h)`'s part of the advantage (`beta` 0 learns more often than 1/2)", TRUNK_BETA0,
          "dcrl-all"),
}  # fmt: skip


def doorkey_cells(out: Path, records: Path | None = None) -> tuple[dict, dict]:
    """The seed count's runs on :data:`ONE_CHANGE_GAME`: ``trunks_doorkey``'s cells (the fresh
    seeds), and the same three cells' runs in the suites of :data:`DOORKEY_EARLIER` (seeds 0-4,
    read by the earlier readings), each restored from ``records`` first, if given."""
    fresh = _game_cells(out, records, [("trunks_doorkey", list(DOORKEY_EARLIER))])
    earlier = _game_cells(out, records, [(suite, [key]) for key, suite in DOORKEY_EARLIER.items()])
    return fresh, earlier


def holm(pvalues: dict[str, float], alpha: float = DOORKEY_ALPHA) -> dict[str, bool]:
    """Holm's step-down: which hypotheses are rejected at family-wise level ``alpha``.

    Examples:
        >>> holm({"a": 0.02, "b": 0.04})
        {'a': True, 'b': True}
        >>> holm({"a": 0.03, "b": 0.04})
        {'a': False, 'b': False}
        >>> holm({"a": 0.01, "b": 0.2})
        {'a': True, 'b': False}
    """
    rejected, going = {}, True
    for i, (name, p) in enumerate(sorted(pvalues.items(), key=lambda item: item[1])):
        going = going and p < alpha / (len(pvalues) - i)
        rejected[name] = going
    return {name: rejected[name] for name in pvalues}


def fisher_greater(a: int, b: int, n: int) -> float:
    """One-sided Fisher exact p that ``a`` of ``n`` seeds learn more often than ``b`` of ``n``.

    Examples:
        >>> round(fisher_greater(5, 0, 20), 4)
        0.0236
    """
    return float(fisher_exact([[a, n - a], [b, n - b]], alternative="greater").pvalue)


def doorkey_reading(fresh: dict, earlier: dict) -> str:
    """The page's seed count on DoorKey-5x5, at the fresh seeds :data:`TRUNK_FRESH_SEEDS`.

    A seed learns when its final training return is at least :data:`pays.SPLIT` (a run with
    none does not). Test A: UAAC `all` learns more often than DCRL `all` at ``beta`` 0 (they
    differ in the `V(h)` head and its loss); test B: DCRL `all` at ``beta`` 0 learns more often
    than at 1/2 (they differ only in `V(h)`'s part of the actor's advantage). Each is a
    one-sided Fisher exact test on the counts, unpaired, the two taken together by Holm at
    :data:`DOORKEY_ALPHA`. A test not rejected whose first cell learns too rarely for any
    count of the other to reject says so. Each rate has its Wilson interval; seeds before the
    fresh ones (the earlier readings') are shown apart and take no part.
    """
    game, keys, seeds = ONE_CHANGE_GAME, list(DOORKEY_EARLIER), TRUNK_FRESH_SEEDS
    if lacking := incomplete(fresh, {game: seeds}, keys):
        return not_drawn("The seed count's", lacking)
    what = {
        "dcrl-all": "DCRL `all`, `beta` 1/2",
        TRUNK_BETA0: "DCRL `all`, `beta` 0: UAAC's advantage, the `V(h)` head on the trunk",
        "uaac-all": "UAAC `all`: UAAC's advantage, no `V(h)` head",
    }
    learn: dict[str, int] = {}
    lines = [
        f"**The seed count on {game}** (A2C 1e5 frames; seeds {seeds[0]}-{seeds[-1]}, fresh; "
        f"a seed learns when its final training return is at least {SPLIT}):",
        "",
        f"| cell | | learns, seeds {seeds[0]}-{seeds[-1]} | its 95 % Wilson interval | "
        f"mean final training return | seeds 0-{seeds[0] - 1} (the earlier readings; not "
        "tested) |",
        "|---|---|---|---|---|---|",
    ]
    missing = 0
    for key in keys:
        runs = np.array([r.summary["train_return"] for r in fresh[game, key] if r.seed in seeds])
        missing += int(np.isnan(runs).sum())
        learn[key] = k = int((runs >= SPLIT).sum())  # NaN is not >= SPLIT: not learning
        interval = binomtest(k, len(runs)).proportion_ci(0.95, method="wilson")
        old = [r.summary["train_return"] for r in earlier.get((game, key), []) if r.seed < seeds[0]]
        before = f"{sum(v >= SPLIT for v in old)}/{len(old)}" if old else "-"
        lines.append(
            f"| `{key}` | {what[key]} | {k}/{len(runs)} | [{interval.low:.2f}, "
            f"{interval.high:.2f}] | {np.nanmean(runs):.3f} | {before} |"
        )
    n = len(seeds)

    greater = lambda a, b: fisher_greater(a, b, n)  # noqa: E731

    pvalues = {t: greater(learn[more], learn[less]) for t, (_, more, less) in DOORKEY_TESTS.items()}
    rejected = holm(pvalues)
    tests = []
    for name, (asks, more, _) in DOORKEY_TESTS.items():
        said = "rejects" if rejected[name] else "does not reject"
        if not rejected[name] and greater(learn[more], 0) >= DOORKEY_ALPHA:
            said += f" (`{more}` learns on {learn[more]} of {n}: it could not have rejected)"
        tests.append(f"Test {name}, {asks}: one-sided Fisher p = {pvalues[name]:.3f}; Holm {said}.")
    if missing:
        tests.append(f"{missing} of the runs ended with no training return (not learning).")
    lines += ["", " ".join(tests), ""]
    if rejected["A"] and rejected["B"]:
        verdict = "**Both the `V(h)` head's loss and `V(h)`'s part of the advantage lower it**"
    elif rejected["A"]:
        verdict = "**The `V(h)` head's loss on the shared trunk lowers the rate**"
    elif rejected["B"]:
        verdict = "**`V(h)`'s part of the actor's advantage lowers the rate**"
    else:
        verdict = f"**Neither is shown to lower the rate at {n} seeds**"
    lines.append(f"{verdict} (the page's rule at Holm's {DOORKEY_ALPHA}).")
    return "\n".join(lines)


def detach_reading(cells, earlier: dict) -> str:
    """The page's third one change on DoorKey-5x5, at :data:`suites.TRUNK_DETACH_SEEDS`: test C,
    DCRL `all` with ``V(h)``'s head detached learns more often than DCRL `all`, a one-sided
    Fisher exact test on the counts at :data:`DOORKEY_ALPHA` (a run with no return does not
    learn), each rate with its Wilson interval; UAAC `all`'s rate at the seed count's seeds
    (``earlier``, the ``trunks_doorkey`` cells) is shown beside them, not tested."""
    game, seeds, keys = ONE_CHANGE_GAME, TRUNK_DETACH_SEEDS, [TRUNK_DETACHED, "dcrl-all"]
    cells = {(game, k): cells.get((game, k), []) for k in keys}
    if lacking := incomplete(cells, {game: seeds}, keys):
        return not_drawn("The third one change's", lacking)
    what = {TRUNK_DETACHED: "DCRL `all`, `V(h)`'s head detached", "dcrl-all": "DCRL `all`"}
    lines = [
        f"**The third one change on {game}** (A2C 1e5 frames; seeds {seeds[0]}-{seeds[-1]}, "
        f"fresh; a seed learns when its final training return is at least {SPLIT}):",
        "",
        f"| cell | | learns, seeds {seeds[0]}-{seeds[-1]} | its 95 % Wilson interval | mean "
        "final training return |",
        "|---|---|---|---|---|",
    ]
    learn = {}
    for key in keys:
        by_seed = {r.seed: r.summary["train_return"] for r in cells[game, key] if r.seed in seeds}
        runs = np.array(list(by_seed.values()))  # one run a seed, whatever the list repeats
        learn[key] = k = int((runs >= SPLIT).sum())  # NaN is not >= SPLIT: not learning
        interval = binomtest(k, len(runs)).proportion_ci(0.95, method="wilson")
        lines.append(
            f"| `{key}` | {what[key]} | {k}/{len(runs)} | [{interval.low:.2f}, "
            f"{interval.high:.2f}] | {np.nanmean(runs):.3f} |"
        )
    uaac = [r.summary["train_return"] for r in earlier.get((game, "uaac-all"), [])
            if r.seed in TRUNK_FRESH_SEEDS]  # fmt: skip
    if uaac:
        fresh = f"{TRUNK_FRESH_SEEDS[0]}-{TRUNK_FRESH_SEEDS[-1]}"
        lines.append(
            f"| `uaac-all` | UAAC `all`, seeds {fresh} (the seed count's; not tested) | "
            f"{sum(v >= SPLIT for v in uaac)}/{len(uaac)} | - | {np.nanmean(uaac):.3f} |"
        )
    n = len(seeds)  # each cell has one run of each of these seeds (incomplete() checked)

    greater = lambda a, b: fisher_greater(a, b, n)  # noqa: E731

    k = learn[TRUNK_DETACHED]
    p = greater(k, learn["dcrl-all"])
    said = "rejects" if p < DOORKEY_ALPHA else "does not reject"
    if p >= DOORKEY_ALPHA and greater(k, 0) >= DOORKEY_ALPHA:
        said += f" (`{TRUNK_DETACHED}` learns on {k} of {n}: it could not have rejected)"
    verdict = (
        "**`V(h)`'s gradient on the shared trunk lowers the rate**"
        if p < DOORKEY_ALPHA
        else f"**`V(h)`'s gradient is not shown to lower the rate at {n} seeds**"
    )
    test = (
        f"Test C, the detached head learns more often: one-sided Fisher p = {p:.2g}; at "
        f"{DOORKEY_ALPHA} it {said}."
    )
    return "\n".join([*lines, "", test, "", f"{verdict} (the page's rule)."])


def detach_cells(out: Path, records: Path | None = None) -> tuple[dict, dict]:
    """The third one change's runs (``trunks_doorkey_detach``) and the seed count's
    (``trunks_doorkey``, for UAAC `all`'s rate), each restored from ``records`` first."""
    return (
        _game_cells(out, records, [("trunks_doorkey_detach", ["dcrl-all", TRUNK_DETACHED])]),
        _game_cells(out, records, [("trunks_doorkey", ["uaac-all"])]),
    )


def detached_reading(out: Path, records: Path | None = None) -> str:
    """The detached layout's confirmation: on each suite of :data:`DETACHED_SUITES`, over the
    games it was not found on (all but :data:`ONE_CHANGE_GAME`) and the seeds every cell
    finished, ``P(detached > separate DCRL)`` and ``P(detached > DCRL `all`)`` of the final
    training return, games and runs resampled, each with its verdict against 0.5 under every
    bootstrap seed (:func:`verdict_of`). The layout **holds** where its verdict against separate
    networks is level or better on both suites, and **does not hold** where it is worse on
    either; until both are drawn, what lacks is said. :data:`ONE_CHANGE_GAME`, where it was
    found, is shown apart and not read."""
    keys, lines, against = [TRUNK_DETACHED, "dcrl", "dcrl-all"], [], {}
    header = (
        "| suite | games x seeds | P(detached > separate) | verdict | P(detached > `all`) | "
        "verdict |"
    )
    lacking_suites = []
    found_game = None
    for suite, name in DETACHED_SUITES.items():
        games = SUITES[suite].games
        read = [g for g in games if g != ONE_CHANGE_GAME]
        seeds, cells, found = _read_suite(out, records, suite, keys, read)
        if found is None:
            lacking_suites.append(_lacking(suite, seeds))
            continue
        row = f"| {name} (`{suite}`) | {len(read)} x {len(seeds)}"
        for other, (p, verdict) in found.items():
            against[suite, other] = verdict
            row += f" | {p[0].text(3, False)} | **{verdict}**"
        lines.append(row + " |")
        if ONE_CHANGE_GAME in games:
            runs = {
                k: [r.summary["train_return"] for r in cells[ONE_CHANGE_GAME, k] if r.seed in seeds]
                for k in keys
            }
            found_game = ", ".join(
                f"`{k}` {sum(v >= SPLIT for v in runs[k])}/{len(seeds)}" for k in keys
            )
    waiting = f"The detached layout's reading not yet drawn: {', '.join(lacking_suites)}."
    if not lines:
        return waiting
    verdicts = [against[suite, "dcrl"] for suite in DETACHED_SUITES if (suite, "dcrl") in against]
    if "worse" in verdicts:
        rule = "**The detached layout does not hold against separate networks**"
    else:
        rule = "**The detached layout holds: level or better than separate networks on both**"
    text = [
        "**The detached layout on games it was not found on** (DCRL `all`, `V(h)`'s head "
        "detached; A2C 1e5 frames; final training return; games and runs resampled):",
        "", header, "|---|---|---|---|---|---|", *lines, "",
    ]  # fmt: skip
    if found_game:
        text += [
            f"On {ONE_CHANGE_GAME}, where it was found (not read): seeds learning {found_game}.",
            "",
        ]
    if lacking_suites and "worse" not in verdicts:  # "holds" needs every suite; "not" needs one
        return "\n".join([*text, waiting])
    return "\n".join([*text, f"{rule} (the page's rule)."])


def _against(cells, games, cell: str, others, seeds) -> dict[str, tuple[list, str]]:
    """``other -> (P(cell > other) at every bootstrap seed, its verdict)`` of the final
    training return over ``games`` and ``seeds``, games and runs resampled."""
    value = lambda r: r.summary["train_return"]  # noqa: E731
    x = score_matrix(cells, games, cell, seeds, value)
    return {
        other: _p_and_verdict(x, score_matrix(cells, games, other, seeds, value), len(seeds))
        for other in others
    }


def _read_suite(out: Path, records: Path | None, suite: str, keys: list[str], games=None):
    """``(seeds, cells, found)``: the seeds of :data:`SEEDS` every cell of ``keys`` finished on
    ``suite``, its cells, and ``keys[0]`` against each other key on ``games`` (all, if not given;
    :func:`_against`), or ``None`` while a cell lacks one of those seeds (:func:`_lacking`)."""
    cells = _suite_cells(out, records, suite, keys)
    seeds = [s for s in common_seeds(cells, SUITES[suite].games, keys) if s in SEEDS[suite]]
    if len(seeds) < len(SEEDS[suite]):
        return seeds, cells, None
    return seeds, cells, _against(cells, games or SUITES[suite].games, keys[0], keys[1:], seeds)


def _lacking(suite: str, seeds: list) -> str:
    """How far ``suite``'s reading is from drawn: its finished seeds of :data:`SEEDS`."""
    return f"`{suite}` ({len(seeds)} of {len(SEEDS[suite])} seeds)"


def candidates_reading(out: Path, records: Path | None = None) -> str:
    """The page's "Two candidates": each candidate of :data:`CANDIDATES` on each suite of
    :data:`CANDIDATE_READS`, over all its games and the seeds every cell finished (of
    :data:`SEEDS`), ``P(candidate > separate DCRL)`` and ``P(candidate > its layout without the
    change)``, games and runs resampled (one task: the runs), each with its verdict against 0.5
    under every bootstrap seed. A candidate **holds** on a suite where its verdict against
    separate networks is level or better and **does not hold** where it is worse; a suite
    whose cells lack seeds is said to be not yet drawn."""
    lines, said = [], []
    for candidate, suites in CANDIDATE_READS.items():
        without, homes = CANDIDATES[candidate]
        holds, fails, lacking = [], [], []
        for home in suites:
            suite = homes[home]
            seeds, _, found = _read_suite(out, records, suite, [candidate, "dcrl", without])
            if found is None:
                lacking.append(_lacking(suite, seeds))
                continue
            games = SUITES[suite].games
            (holds if found["dcrl"][1] != "worse" else fails).append(f"`{suite}`")
            lines.append(
                f"| `{candidate}` | {STUDY[home]} (`{suite}`) | {len(games)} x {len(seeds)} | "
                + " | ".join(f"{p[0].text(3, False)} | **{v}**" for p, v in found.values())
                + " |"
            )
        parts = [f"holds on {', '.join(holds)}"] if holds else []
        parts += [f"does not hold on {', '.join(fails)}"] if fails else []
        sentence = f"**`{candidate}` {' and '.join(parts)}** (the page's rule)" if parts else ""
        if lacking:
            wait = f"not yet drawn on {', '.join(lacking)}"
            sentence = f"{sentence}; {wait}" if sentence else f"`{candidate}`'s reading {wait}"
        said.append(sentence + ".")
    head = [
        "**Two candidates, read where they were not found** (final training return; games and "
        "runs resampled, on Hopper-P the runs):",
        "",
        "| candidate | suite | games x seeds | P(candidate > separate) | verdict | "
        "P(candidate > its layout without the change) | verdict |",
        "|---|---|---|---|---|---|---|",
    ]
    if not lines:
        return "\n\n".join(said)
    return "\n\n".join(["\n".join([*head, *lines]), *said])


#: the cost records the default's rule reads, oldest first (``benchmarks/throughput.py
#: --record``): a ratio is taken from the newest one that holds both of its contenders
COST_RECORDS = ("trunks.json", "trunks_candidates.json")
#: each layout's and candidate's ``throughput.py`` contender (after ``ours PPO `` or ``ours A2C
#: ``) and its separate networks'
COST_CONTENDERS = {
    "dcrl-critics": ("dcrl critics", "dcrl"),
    "dcrl-all": ("dcrl all", "dcrl"),
    "uaac-all": ("uaac all", "uaac"),
    TRUNK_CONTROL_ONE_CHANGE: ("dcrl critics halved", "dcrl"),
    TRUNK_DETACHED: ("dcrl all detached", "dcrl"),
}
#: the default's rule: faster means a frames/s ratio against separate networks above this
FASTER = 1.05


def cost_ratios(records: list[dict]) -> dict[str, dict[str, float]]:
    """``layout -> {"PPO": ratio, "A2C": ratio}``: its median frames/s over its separate
    networks', each ratio from the last of ``records`` (``throughput.py`` records, oldest
    first) that measured both in one run.

    Examples:
        >>> one = {"results": {"ours PPO dcrl": [{"fps": 300.0}],
        ...                    "ours PPO dcrl all": [{"fps": 420.0}, {"fps": 480.0}]}}
        >>> cost_ratios([one])["dcrl-all"]
        {'PPO': 1.5}
    """
    ratios: dict[str, dict[str, float]] = {}
    for record in records:
        median = medians(record["results"])
        for layout, (ours, separate) in COST_CONTENDERS.items():
            for algo in ("PPO", "A2C"):
                a, b = f"ours {algo} {ours}", f"ours {algo} {separate}"
                if a in median and b in median:
                    ratios.setdefault(layout, {})[algo] = median[a] / median[b]
    return ratios


def default_reading(found: list[dict], ratios: dict[str, dict[str, float]]) -> str:
    """The page's default rule on every layout and candidate of the learning table
    (``found``, :func:`rows`): its verdict on each suite of :data:`STUDY`, counted only at all
    of the suite's :data:`SEEDS` (``-`` before), and its frames/s against separate networks
    (:func:`cost_ratios`). A layout **qualifies** when it is not worse (level, level
    (unstable) or better) on every suite and every measured ratio is above :data:`FASTER`; of
    those that qualify for one method, the default is the one with the largest PPO ratio.
    Otherwise the method's default stays ``separate``, and the table says what keeps each
    layout out."""
    verdict = {(r["suite"], r["layout"]): verdict_of(r)
               for r in found if "p" in r and r["seeds"] >= len(SEEDS[r["suite"]])}  # fmt: skip
    lines = [
        "| layout | against | " + " | ".join(f"`{s}`" for s in STUDY)
        + " | frames/s against separate (PPO; A2C) | can it become the default? |",
        "|---|---|" + "---|" * len(STUDY) + "---|---|",
    ]  # fmt: skip
    qualify: dict[str, list[str]] = {}
    for layout in (*TRUNK_LAYOUTS, *CANDIDATES):
        cells = [verdict.get((s, layout), "-") for s in STUDY]
        cost = ratios.get(layout, {})
        shown = "; ".join(f"{cost[a]:.2f}" if a in cost else "-" for a in ("PPO", "A2C"))
        worse = [f"`{s}`" for s, v in zip(STUDY, cells, strict=True) if v == "worse"]
        lacking = [f"`{s}`" for s, v in zip(STUDY, cells, strict=True) if v == "-"]
        if worse:
            why = f"no: worse on {', '.join(worse)}"
        elif cost and not all(r > FASTER for r in cost.values()):
            why = f"no: not faster than {FASTER}x"
        elif lacking or not cost:
            why = "not yet: " + ", ".join(
                [*([f"no verdict on {', '.join(lacking)}"] if lacking else []),
                 *(["its cost not measured"] if not cost else [])]
            )  # fmt: skip
        else:
            why = "**yes**"
            qualify.setdefault(separate_of(layout), []).append(layout)
        lines.append(
            f"| `{layout}` | `{separate_of(layout)}` | {' | '.join(cells)} | {shown} | {why} |"
        )
    said = []
    for method in ("dcrl", "uaac"):
        if best := sorted(qualify.get(method, []), key=lambda k: -ratios[k].get("PPO", 0.0)):
            said.append(f"**{method.upper()}'s default becomes `{best[0]}`** (the page's rule).")
        else:
            said.append(f"**{method.upper()}'s default stays `separate`** (the page's rule).")
    return "\n".join([*lines, "", " ".join(said)])


#: the one change on Hopper-P: its suite, and the cells its reading compares (the change first)
CONTROL_ONE_CHANGE = "trunks_control_one_change"
CONTROL_ONE_CHANGE_CELLS = {
    TRUNK_CONTROL_ONE_CHANGE: "`critics`, `V(h)`'s loss at half `V(h, s)`'s weight",
    "dcrl-critics": "`critics`, both losses at one weight",
    "dcrl": "separate networks",
}


def _suite_cells(out: Path, records: Path | None, suite: str, keys=None) -> dict:
    """Every cell of ``suite`` (or only ``keys``) on every game of it, restored from ``records``
    first, if given: the suite's whole tree, as ``suite.py`` keeps it."""
    _, frames, games, methods = SUITES[suite]
    if records:
        restore(records, out, suite, games, list(methods), frames, DEFAULT_VIEW)
    return load_cells(out, suite, games, list(keys or methods), frames, DEFAULT_VIEW)


def control_rerun_cells(out: Path, records: Path | None = None) -> dict:
    """The machine control's runs (``trunks_control_rerun``), restored from ``records`` first."""
    return _suite_cells(out, records, "trunks_control_rerun")


def control_one_change_cells(out: Path, records: Path | None = None) -> dict:
    """The Hopper-P one change's runs: its cell and the two it is read against, each where it
    lives (``suites.SHARED``), restored from ``records`` first, if given."""
    return _suite_cells(out, records, CONTROL_ONE_CHANGE)


def control_one_change_reading(cells) -> str:
    """The page's one change on Hopper-P: DCRL `critics` with ``V(h)``'s loss at half weight,
    against `critics` and against separate networks, each by ``P(change > other)`` of the
    final training return with the runs resampled (one task), its verdict against 0.5 under
    every bootstrap seed (:func:`verdict_of`); then the page's rule: the weight **carries the
    gap** when the change is better than `critics` and not worse than separate networks,
    **carries part of it** when better than `critics` and worse than separate, else **is not
    shown to carry it**."""
    game, seeds = SUITES[CONTROL_ONE_CHANGE].games[0], SEEDS[CONTROL_ONE_CHANGE]
    keys = list(CONTROL_ONE_CHANGE_CELLS)
    cells = {(game, k): cells.get((game, k), []) for k in keys}
    if lacking := incomplete(cells, {game: tuple(seeds)}, keys):
        return not_drawn("The one change on Hopper-P's", lacking)
    scores = {k: score_matrix(cells, [game], k, seeds, lambda r: r.summary["train_return"])
              for k in keys}  # fmt: skip
    change = keys[0]
    lines = [
        f"**The one change on {game}** (PPO 1e6 frames; seeds {seeds[0]}-{seeds[-1]}; final "
        "training return; P resamples the runs, one task):",
        "",
        "| cell | | returns, seed by seed | mean | P(change > cell) | verdict |",
        "|---|---|---|---|---|---|",
    ]
    verdicts = {}
    for key in keys:
        x = scores[key][:, 0]
        row = (
            f"| `{key}` | {CONTROL_ONE_CHANGE_CELLS[key]} | {', '.join(f'{v:,.0f}' for v in x)} | "
        )
        row += f"{x.mean():,.0f} |"
        if key == change:
            lines.append(row + " - | - |")
            continue
        p, verdicts[key] = _p_and_verdict(scores[change], scores[key], len(seeds))
        lines.append(f"{row} {p[0].text(3, False)} | **{verdicts[key]}** |")
    if verdicts["dcrl-critics"] == "better" and verdicts["dcrl"] != "worse":
        rule = "**`V(h)`'s weight on the shared trunk carries the gap here**"
    elif verdicts["dcrl-critics"] == "better":
        rule = "**`V(h)`'s weight on the shared trunk carries part of the gap here**"
    else:
        rule = "**`V(h)`'s weight on the shared trunk is not shown to carry the gap here**"
    return "\n".join([*lines, "", f"{rule} (the page's rule)."])


def control_rerun_reading(cells, rerun: dict) -> str:
    """The Hopper-P change's machine control: `critics` rerun unchanged (``rerun``, suite
    ``trunks_control_rerun``) on the machine the change trained on. ``P(change > rerun)`` and
    ``P(rerun > critics' records)``, runs resampled, each with its verdict against 0.5 under
    every bootstrap seed; the change **beats `critics` on one machine** when the first is
    "better", and otherwise **is not shown to beat it on one machine**."""
    game, seeds = SUITES[CONTROL_ONE_CHANGE].games[0], SEEDS["trunks_control_rerun"]
    cells = {**cells, (game, TRUNK_CONTROL_RERUN): rerun.get((game, TRUNK_CONTROL_RERUN), [])}
    keys = [TRUNK_CONTROL_ONE_CHANGE, TRUNK_CONTROL_RERUN, "dcrl-critics"]
    cells = {(game, k): cells.get((game, k), []) for k in keys}
    if lacking := incomplete(cells, {game: tuple(seeds)}, keys):
        return not_drawn("The machine control's", lacking)
    score = {k: score_matrix(cells, [game], k, seeds, lambda r: r.summary["train_return"])
             for k in keys}  # fmt: skip
    machine = {k: sorted({r.summary.get("machine", "not recorded") for r in cells[game, k]
                          if r.seed in seeds}) for k in keys}  # fmt: skip
    lines = [
        f"**The machine control on {game}** (PPO 1e6 frames; seeds {seeds[0]}-{seeds[-1]}; final "
        "training return; P resamples the runs, one task):",
        "",
        "| cell | returns, seed by seed | mean | machine |",
        "|---|---|---|---|",
        *(f"| `{k}` | {', '.join(f'{v:,.0f}' for v in score[k][:, 0])} | "
          f"{score[k].mean():,.0f} | {'; '.join(machine[k])} |" for k in keys),
        "",
    ]  # fmt: skip
    found = {}
    for x, y in ((keys[0], keys[1]), (keys[1], keys[2])):
        p, found[x, y] = _p_and_verdict(score[x], score[y], len(seeds))
        lines.append(f"P(`{x}` > `{y}`) {p[0].text(3, False)}, **{found[x, y]}**.")
    rule = (
        "**The change beats `critics` on one machine**"
        if found[keys[0], keys[1]] == "better"
        else "**The change is not shown to beat `critics` on one machine**"
    )
    return "\n".join([*lines, "", f"{rule} (the page's rule)."])


def _p_at_every_seed(x: np.ndarray, y: np.ndarray) -> list:
    """``P(x > y)``, games and runs resampled, at each of ``aggregate.BOOTSTRAP_SEEDS``."""
    return [improvement_across_games(x, y, seed) for seed in BOOTSTRAP_SEEDS]


def _p_and_verdict(x: np.ndarray, y: np.ndarray, seeds: int) -> tuple[list, str]:
    """:func:`_p_at_every_seed` and its :func:`verdict_of` at ``seeds`` seeds."""
    p = _p_at_every_seed(x, y)
    return p, verdict_of({"seeds": seeds, "p": p})


def verdict_of(row: dict) -> str:
    """The pre-registered verdict: ``P(layout > separate)`` against 0.5 at every bootstrap
    seed; ``-`` below :data:`MIN_SEEDS` seeds.

    Examples:
        >>> from aggregate import Estimate
        >>> low = Estimate(0.3, 0.2, 0.45, "games and runs")
        >>> verdict_of({"seeds": 5, "p": [low, low]})
        'worse'
        >>> verdict_of({"seeds": 2, "p": [low]})
        '-'
    """
    if row["seeds"] < MIN_SEEDS:
        return "-"
    return stable_verdict(row["p"], 0.5)


def table(found: list[dict]) -> str:
    """The learning table, markdown (a sentence while no layout has runs)."""
    if not found:
        return "No layout has runs yet.\n"
    lines = [
        "| suite | layout | against | seeds x games | verdict | P(layout > separate), games "
        f"and runs resampled | its lower ends over bootstrap seeds {BOOTSTRAP_SEEDS[0]}-"
        f"{BOOTSTRAP_SEEDS[-1]} | layout minus separate, training return, each cell's runs "
        "resampled on their own |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for row in found:
        name = f"{STUDY.get(row['suite'], row['suite'])} (`{row['suite']}`)"
        pair = f"`{row['layout']}` | `{row['separate']}`"
        head = f"| {name} | {pair} | {row['seeds']} x {row['games']}"
        if "ran" in row:
            lines.append(
                f"{head} | incomplete: runs on {row['ran']} of {row['games']} games | - | - | - |"
            )
            continue
        if "p" not in row:
            lines.append(f"{head} | - | - | - | - |")
            continue
        lows = [e.low for e in row["p"]]
        difference = row["difference"].text() if row["difference"] else "- (one task)"
        lines.append(
            f"{head} | **{verdict_of(row)}** | {row['p'][0].text(3, False)} | "
            f"{min(lows):.3f}-{max(lows):.3f} | {difference} |"
        )
    return "\n".join(lines) + "\n"


def _cost_records(records: Path | None) -> list[dict]:
    """The :data:`COST_RECORDS` under ``records`` (the repository's, if not given) that exist,
    oldest first."""
    where = (records or Path(__file__).parent / "records") / "throughput"
    return [json.loads((where / n).read_text()) for n in COST_RECORDS if (where / n).is_file()]


def main() -> None:
    args = reader_parser(__doc__, todo="the study").parse_args()
    markers = ("trunks_learning", "trunks_one_change", "trunks_doorkey", CONTROL_ONE_CHANGE,
               "trunks_doorkey_detach", "trunks_control_rerun", "trunks_detached",
               "trunks_candidates", "trunks_default")  # fmt: skip
    if args.doc and not args.todo:
        for marker in markers:
            split_doc(Path(args.doc), marker)  # a bad --doc fails now
    records = Path(args.records) if args.records else None
    found = rows(Path(args.out), records)
    if args.todo:
        for suite in TODO if records else ():  # rows() restored the study's suites only
            _, frames, games, methods = SUITES[suite]
            restore(records, Path(args.out), suite, games, list(methods), frames, DEFAULT_VIEW)
        print("\n".join(todo(Path(args.out))))
        return
    out, cells = Path(args.out), one_change_cells(Path(args.out), records)
    blocks = [
        table(found),
        "\n\n".join([one_change_reading(cells), beta0_reading(cells)]),
        doorkey_reading(*doorkey_cells(out, records)),
        control_one_change_reading(control := control_one_change_cells(out, records)),
        detach_reading(*detach_cells(out, records)),
        control_rerun_reading(control, control_rerun_cells(out, records)),
        detached_reading(out, records),
        candidates_reading(out, records),
        default_reading(found, cost_ratios(_cost_records(records))),
    ]
    print(*blocks, sep="\n\n")
    if args.doc:
        for marker, text in zip(markers, blocks, strict=True):
            write_block(Path(args.doc), marker, text)


if __name__ == "__main__":
    main()
