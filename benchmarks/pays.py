"""Issue 40's study of when DCRL pays: the rules of docs/results/when_dcrl_pays.md, applied.

    python benchmarks/pays.py --records benchmarks/records --doc docs/results/when_dcrl_pays.md

Part 1 reads ``pays_probe`` (DCRL and UAAC, seeds 0-1, 1e5 frames on the candidates of
``suites.PAYS_CANDIDATES``) and chooses the study's games by the page's pre-registered rule
(:func:`discriminates`, :func:`study_games`), then tier 2's (``pays_probe_3e5``,
:func:`tier2_games`); the table goes between the page's ``<!-- suite:pays_probe -->``
markers. Part 2 reads ``pays_conditioning`` and ``pays_conditioning_3e5`` (four methods under
four conditionings on the study's games, tier 2's at 3e5 frames) and ``paper_tuning`` (the same
on the three tuning games, reported apart): each method's mean under each conditioning, over
them and at its worst, and DCRL minus each baseline under each, over them and worst against
worst (:func:`conditioning_bootstrap`), and the interim reading of the page's run order
(:func:`interim_reading`), between the ``<!-- suite:pays_conditioning -->`` markers.
Part 3 reads ``pays_dials`` (:func:`dial_report`) and, beside it, the three one-change runs
on DistShift1 (:func:`one_change_reading`, :func:`beta_reading`, :func:`noclip_reading`,
between the
``<!-- suite:pays_one_change -->`` markers); part 4 ``pays_view`` (:func:`view_report`).
Nothing here trains: the runs are ``suite.py``'s; ``--todo`` prints the arguments of every
run the blocks still lack, in the page's run order (:func:`todo`).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
from aggregate import BOOTSTRAP_SEEDS, PERCENTILES, REPS, Estimate, stable_verdict
from records import load_cells, restore
from report import reader_parser, write_block
from suites import (
    CONDITIONINGS,
    DEFAULT_VIEW,
    DIAL_LEVELS,
    PAYS_CANDIDATES,
    PAYS_KNOWN,
    PAYS_METHODS,
    PAYS_PROBE_METHODS,
    PAYS_TIER2,
    SUITES,
    dial_neutral,
    home,
)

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


def probe_rows(out: Path, seeds=(0, 1), name: str = "pays_probe") -> dict[str, dict[str, object]]:
    """Each probed candidate's runs and, once all its runs are done, :func:`discriminates`
    (``name``: ``pays_probe``, or ``pays_probe_3e5`` for tier 2).

    A candidate with some runs missing is listed with ``complete`` False and no verdict; one
    with none is left out.
    """
    suite = SUITES[name]
    cells = load_cells(
        out, name, suite.games, PAYS_PROBE_METHODS, suite.frames, DEFAULT_VIEW, seeds
    )
    rows = {}
    for game in suite.games:
        runs = {m: cells[game, m] for m in PAYS_PROBE_METHODS}
        scores = {m: [r.summary["train_return"] for r in rs] for m, rs in runs.items()}
        flat = [s for v in scores.values() for s in v]
        if not flat:
            continue
        complete = all(len(r) == len(seeds) for r in runs.values())
        rule = discriminates(flat) if complete else {"spread": max(flat) - min(flat)}
        rows[game] = {"scores": scores, "complete": complete, "runs": len(flat), **rule}
    return rows


def study_games(rows: dict[str, dict[str, object]], most: int = MOST) -> list[str]:
    """The probed games that discriminate, widest spread first (at most ``most``)."""
    chosen = sorted(
        (g for g, r in rows.items() if r.get("complete", True) and r["discriminates"]),
        key=lambda g: -rows[g]["spread"],
    )
    return chosen[:most]


def tier2_done(tier2: dict[str, dict[str, object]]) -> bool:
    """Every tier-2 candidate (``suites.PAYS_TIER2``) has all its runs."""
    return all(tier2.get(g, {}).get("complete", False) for g in PAYS_TIER2)


def tier2_games(
    rows: dict[str, dict[str, object]], tier2: dict[str, dict[str, object]]
) -> list[str]:
    """The tier-2 games that join the study: once every tier-2 candidate is probed, those that
    discriminate at 3e5 frames, widest first, as many as the 1e5 games leave room for."""
    if not tier2_done(tier2):
        return []
    return study_games(tier2, MOST - len(study_games(rows)))


def _probe_lines(
    rows: dict[str, dict[str, object]], chosen: list[str], tier: int, pending: bool = False
) -> list[str]:
    """One tier's rows: each candidate's runs, its spread and the rule's verdict (``pending``:
    the tier's games are not chosen yet, since some candidate lacks runs)."""
    lines = [
        "| game | UAAC (seeds 0, 1) | DCRL (seeds 0, 1) | best | spread | learned | saturated "
        "| verdict |",
        "|---|---|---|---|---|---|---|---|",
    ]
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
            else "discriminates; the tier is not complete" if r["discriminates"] and pending
            else f"discriminates, beyond the {MOST}" if r["discriminates"]
            else "tier 2 candidate" if r["tier2"] and tier == 1
            else "saturated" if r["saturated"] and r["learned"]
            else "not learned"
        )  # fmt: skip
        lines.append(
            f"| {game} | {runs['uaac']} | {runs['dcrl']} | {r['best']:.2f} | {r['spread']:.2f} "
            f"| {'yes' if r['learned'] else 'no'} | {'yes' if r['saturated'] else 'no'} "
            f"| {verdict} |"
        )
    return lines


def probe_table(
    rows: dict[str, dict[str, object]], tier2: dict[str, dict[str, object]] | None = None
) -> str:
    """Part 1's generated table: each candidate's runs, its spread and the rule's verdict,
    then, where the rule calls it, tier 2's (``tier2``: :func:`probe_rows` of
    ``pays_probe_3e5``)."""
    chosen = study_games(rows)
    lines = _probe_lines(rows, chosen, tier=1)
    missing = [g for g in PAYS_CANDIDATES if not rows.get(g, {}).get("complete")]
    found = len(chosen)
    lines += [
        "",
        f"{found} of {len(rows) - sum(not r['complete'] for r in rows.values())} fully probed "
        "candidates discriminate at 1e5 frames"
        + (f" ({len(missing)} not fully probed yet: {', '.join(missing)})" if missing else "")
        + ".",
    ]
    if found < 6 and not missing:
        called = [g for g, r in rows.items() if r["tier2"]]
        lines.append(f"Fewer than 6: tier 2 (3e5 frames) on {', '.join(called) or 'no candidate'}.")
        tier2 = tier2 or {}
        joined = tier2_games(rows, tier2)
        if tier2:
            lines += [
                "",
                "**Tier 2, 3e5 frames**",
                "",
                *_probe_lines(tier2, joined, 2, not tier2_done(tier2)),
            ]
        runs, wanted = sum(r["runs"] for r in tier2.values()), 2 * len(PAYS_PROBE_METHODS)
        lines += [
            "",
            f"{len(joined)} of {len(called)} tier-2 candidates join the study at 3e5 frames."
            if tier2_done(tier2)
            else f"Tier 2 not complete: {runs} of {wanted * len(called)} runs.",
            "",
        ]  # fmt: skip
        chosen = chosen + joined
    lines.append(
        f"The study's games: {', '.join(chosen + KNOWN) or 'none yet'}"
        + (" (DistShift1 added as the page says)." if chosen else ".")
    )
    return "\n".join(lines)


#: part 2: a game is split when a cell's first three seeds end on both sides of this score
SPLIT = 0.5
#: part 2's baselines, against which DCRL's differences are taken
BASELINES = tuple(m for m in PAYS_METHODS if m != "dcrl")


def split_games(cells, games, methods) -> list[str]:
    """The games where some cell's runs among seeds 0-2 end both at or above and below
    :data:`SPLIT` (they get seeds 3-4 in every cell, and success rates beside the means).

    Examples:
        >>> from types import SimpleNamespace as Run
        >>> runs = lambda *v: [Run(seed=i, summary={"train_return": x}) for i, x in enumerate(v)]
        >>> cells = {("a", "m"): runs(0.9, 0.1, 0.8), ("b", "m"): runs(0.9, 0.9, 0.8, 0.1)}
        >>> split_games(cells, ["a", "b"], ["m"])  # b's low run is seed 3
        ['a']
    """
    found = []
    for game in games:
        for method in methods:
            first = [r.summary["train_return"] for r in cells[game, method] if r.seed < 3]
            if any(v >= SPLIT for v in first) and any(v < SPLIT for v in first):
                found.append(game)
                break
    return found


#: the seeds every cell of a game needs before its tables are drawn: 0-2, and 0-4 on a split
#: game (the page's common protocol)
SEEDS, SPLIT_SEEDS = (0, 1, 2), (0, 1, 2, 3, 4)


def required_seeds(games, split=()) -> dict[str, tuple[int, ...]]:
    """Each game's seeds: :data:`SPLIT_SEEDS` for a game in ``split``, else :data:`SEEDS`."""
    return {g: SPLIT_SEEDS if g in split else SEEDS for g in games}


def incomplete(cells, seeds: dict[str, tuple[int, ...]], keys) -> list[str]:
    """``"<game>/<cell>: seeds ..."`` for each cell that lacks some of its game's seeds.

    Examples:
        >>> from types import SimpleNamespace as Run
        >>> cells = {("g", "a"): [Run(seed=0), Run(seed=1), Run(seed=2)], ("g", "b"): [Run(seed=0)]}
        >>> incomplete(cells, {"g": (0, 1, 2)}, ["a", "b"])
        ['g/b: seeds 1, 2']
    """
    out = {}
    for game, key, seed in lacking_runs(cells, seeds, keys):
        out.setdefault((game, key), []).append(seed)
    return [f"{g}/{k}: seeds {', '.join(map(str, lacking))}" for (g, k), lacking in out.items()]


def lacking_runs(cells, seeds: dict[str, tuple[int, ...]], keys) -> list[tuple[str, str, int]]:
    """``(game, cell, seed)`` for each run that a cell lacks of its game's seeds, game by
    game, cell by cell."""
    return [
        (game, key, seed)
        for game, wanted in seeds.items()
        for key in keys
        for seed in sorted(set(wanted) - {r.seed for r in cells[game, key]})
    ]


def score_runs(cells, seeds: dict[str, tuple[int, ...]], keys) -> list[np.ndarray]:
    """Per game of ``seeds``, ``(len(keys), len(seeds[game]))``: the final training return of
    each cell's run of each of the game's seeds (:func:`incomplete` must be empty)."""
    out = []
    for game, wanted in seeds.items():
        by_seed = {k: {r.seed: r.summary["train_return"] for r in cells[game, k]} for k in keys}
        out.append(np.array([[by_seed[k][s] for s in wanted] for k in keys], dtype=float))
    return out


def _split_runs(cells, games, keys) -> tuple[list[str], list[str], list[np.ndarray]]:
    """The games that ``keys``' cells show split, the cells that lack some of their game's
    seeds (0-4 on a split game: the common protocol), and, once none lacks any, each game's
    runs (:func:`score_runs`; empty until then)."""
    split = split_games(cells, games, keys)
    seeds = required_seeds(games, split)
    lacking = incomplete(cells, seeds, keys)
    return split, lacking, [] if lacking else score_runs(cells, seeds, keys)


def _missing_runs(lacking: list[str]) -> int:
    """The runs that :func:`incomplete`'s lines lack, in all."""
    return sum(len(line.rsplit(": seeds ", 1)[1].split(", ")) for line in lacking)


def _game_means(per_game: list[np.ndarray]) -> np.ndarray:
    """Each cell's mean over games of its mean over the game's seeds (each game weighs the
    same, whatever its number of seeds): the point estimate every table reads."""
    return np.array([g.mean(axis=1) for g in per_game]).mean(axis=0)


def not_drawn(reading: str, lacking: list[str]) -> str:
    return (
        f"{reading} reading not yet drawn: {len(lacking)} of its cells lack seeds, "
        f"{_missing_runs(lacking)} runs in all."
    )


def _incomplete_text(lacking: list[str]) -> str:
    return (
        f"Incomplete: {len(lacking)} cells lack seeds, {_missing_runs(lacking)} runs in all "
        f"(first: {lacking[0]})."
    )


def _cell_means(
    per_game: list[np.ndarray], seed: int, reps: int = REPS, games_resampled: bool = True
) -> np.ndarray:
    """``(reps, cells)``: each cell's mean over games of its mean over runs, on resamples that
    draw the games with replacement and then, in each drawn game, its seeds with replacement,
    the same seeds for every cell (the pairs share their envs' seeds: rliable's
    ``task_bootstrap`` for several cells at once, with a game's own number of seeds). Each game
    weighs the same, whatever its number of seeds. Without ``games_resampled``, every resample
    keeps the games as they are and resamples the runs within them only."""
    rng = np.random.RandomState(seed)
    games, cells = len(per_game), per_game[0].shape[0]
    counts = np.array([g.shape[1] for g in per_game])
    most = counts.max()
    padded = np.zeros((games, cells, most))
    for i, g in enumerate(per_game):
        padded[i, :, : g.shape[1]] = g
    drawn = rng.randint(games, size=(reps, games))
    if not games_resampled:
        drawn = np.tile(np.arange(games), (reps, 1))
    uniform = rng.random_sample((reps, games, most))
    total = np.zeros((reps, cells))
    for slot in range(games):
        game = drawn[:, slot]  # [reps]
        n = counts[game]  # [reps]
        runs = np.minimum((uniform[:, slot, :] * n[:, None]).astype(int), n[:, None] - 1)
        mask = np.arange(most)[None, :] < n[:, None]  # [reps, most]
        values = padded[game[:, None], :, runs]  # [reps, most, cells]
        total += (values * mask[:, :, None]).sum(axis=1) / n[:, None]
    return total / games


def conditioning_statistics(means: np.ndarray, methods, conditionings) -> dict[str, np.ndarray]:
    """Part 2's differences from ``(..., methods x conditionings)`` cell means (the cells in
    the order ``[(m, c) for m in methods for c in conditionings]``): for each baseline ``b``,
    ``"{b} {c}"`` DCRL minus ``b`` under ``c``, ``"{b} mean"`` over the conditionings, and
    ``"{b} worst"`` each at its own worst conditioning (re-chosen on whatever ``means`` holds:
    a resample's means re-choose it on that resample).

    Examples:
        >>> m = np.array([0.8, 0.4, 0.9, 0.1])  # dcrl (a, b), uaac (a, b)
        >>> stats = conditioning_statistics(m, ["dcrl", "uaac"], ["a", "b"])
        >>> [round(float(stats[k]), 3) for k in ("uaac a", "uaac b", "uaac mean", "uaac worst")]
        [-0.1, 0.3, 0.1, 0.3]
    """
    shaped = means.reshape(*means.shape[:-1], len(methods), len(conditionings))
    index = {m: i for i, m in enumerate(methods)}
    dcrl = shaped[..., index["dcrl"], :]
    out = {}
    for b in (m for m in methods if m != "dcrl"):
        other = shaped[..., index[b], :]
        for j, c in enumerate(conditionings):
            out[f"{b} {c}"] = dcrl[..., j] - other[..., j]
        out[f"{b} mean"] = dcrl.mean(axis=-1) - other.mean(axis=-1)
        out[f"{b} worst"] = dcrl.min(axis=-1) - other.min(axis=-1)
    return out


def _bootstrapped(per_game, statistics) -> dict[str, list[Estimate]]:
    """Each statistic of ``statistics(cell means)`` with its 95 % interval: games and runs
    resampled at each of ``aggregate.BOOTSTRAP_SEEDS``, then (last in each list) runs within
    games at the first seed, the interval printed beside the verdict's."""
    point = statistics(_game_means(per_game))
    out = {k: [] for k in point}
    draws = [(seed, True, "games and runs") for seed in BOOTSTRAP_SEEDS]
    for seed, games, unit in [*draws, (BOOTSTRAP_SEEDS[0], False, "runs within games")]:
        for k, v in statistics(_cell_means(per_game, seed, games_resampled=games)).items():
            low, high = np.percentile(v, PERCENTILES)
            out[k].append(Estimate(float(point[k]), float(low), float(high), unit))
    return out


def conditioning_bootstrap(per_game, methods, conditionings) -> dict[str, list[Estimate]]:
    """Every statistic of :func:`conditioning_statistics` with its 95 % intervals
    (:func:`_bootstrapped`: games and runs at each bootstrap seed, then runs within games)."""
    return _bootstrapped(
        per_game, lambda means: conditioning_statistics(means, methods, conditionings)
    )


def _across(estimates: list[Estimate]) -> list[Estimate]:
    """The games-and-runs estimates of a :func:`_bootstrapped` list (one per bootstrap seed)."""
    return estimates[:-1]


def _estimate_text(estimates: list[Estimate], verdict: bool = True) -> str:
    """A :func:`_bootstrapped` list as a cell: the games-and-runs interval at the first seed,
    its lower ends over every seed, the verdict, and the runs-within-games interval."""
    across, within = _across(estimates), estimates[-1]
    lows = [e.low for e in across]
    called = f" **{stable_verdict(across, 0.0)}**" if verdict else ""
    return (
        f"{across[0].text()} ({min(lows):+.3f} to {max(lows):+.3f}){called}; "
        f"within [{within.low:+.3f}, {within.high:+.3f}]"
    )


def _better(found: dict[str, list[Estimate]], key: str) -> bool:
    """Whether ``found[key]``'s verdict is "better" under every bootstrap seed."""
    return stable_verdict(_across(found[key]), 0.0) == "better"


def _insurance_sentence(found: dict[str, list[Estimate]]) -> str:
    """The insurance hypothesis's verdict: worst against worst and ``raw_none``, both against
    UAAC, "better" (the page's rule)."""
    holds = _better(found, "uaac worst") and _better(found, "uaac raw_none")
    return (
        f"The insurance hypothesis **{'holds' if holds else 'does not hold'}** on these games "
        "(worst against worst and `raw_none`, both against UAAC, must be better)."
    )


def _method_row(method: str, means: np.ndarray, conds: list[str]) -> str:
    """A method's row: its mean under each conditioning, over them, and at its worst."""
    worst = int(np.argmin(means))
    return (
        f"| {method} | " + " | ".join(f"{v:.3f}" for v in means)
        + f" | {means.mean():.3f} | {means[worst]:.3f} (`{conds[worst]}`) |"
    )  # fmt: skip


def conditioning_tables(cells, games, verdicts: bool = True, split=()) -> str:
    """Part 2's tables on ``games``: the means, then the differences (with verdicts unless
    ``verdicts`` is off, for the tuning games, which take part in none). Drawn only once every
    cell has its game's seeds (:func:`required_seeds`: 0-4 on the ``split`` games)."""
    conds = list(CONDITIONINGS)
    keys = [f"{m}-{c}" for m in PAYS_METHODS for c in conds]
    seeds = required_seeds(games, split)
    if lacking := incomplete(cells, seeds, keys):
        return _incomplete_text(lacking)
    per_game = score_runs(cells, seeds, keys)
    counts = sorted({len(v) for v in seeds.values()})
    means = _game_means(per_game).reshape(len(PAYS_METHODS), -1)
    lines = [
        f"{len(games)} games, {' or '.join(map(str, counts))} seeds a game; the mean final "
        "training return over games (each game's mean over its seeds; each game weighs the same):",
        "",
        "| method | " + " | ".join(f"`{c}`" for c in conds) + " | mean | worst |",
        "|---" * (len(conds) + 3) + "|",
    ]
    lines += [_method_row(m, row, conds) for m, row in zip(PAYS_METHODS, means, strict=True)]
    found = conditioning_bootstrap(per_game, PAYS_METHODS, conds)
    lines += [
        "",
        "DCRL minus each baseline: the 95 % interval with games and runs resampled (bootstrap "
        f"seed {BOOTSTRAP_SEEDS[0]}), its lower ends over seeds {BOOTSTRAP_SEEDS[0]}-"
        f"{BOOTSTRAP_SEEDS[-1]}"
        + (", the verdict" if verdicts else " (no verdict)")
        + ", and the interval with runs resampled within games:",
        "",
        "| baseline | " + " | ".join(f"`{c}`" for c in conds) + " | mean over conditionings "
        "| worst against worst |",
        "|---" * (len(conds) + 3) + "|",
    ]
    for b in BASELINES:
        texts = [_estimate_text(found[f"{b} {c}"], verdicts) for c in [*conds, "mean", "worst"]]
        lines.append(f"| {b} | " + " | ".join(texts) + " |")
    if verdicts:
        pays = [
            f"against {b} under `{c}`"
            for b in BASELINES
            for c in conds
            if _better(found, f"{b} {c}")
        ]
        lines += [
            "",
            _insurance_sentence(found)
            + " DCRL pays "
            + ("; ".join(pays) if pays else "under no conditioning against any baseline")
            + ".",
        ]
    return "\n".join(lines)


def success_table(cells, games) -> str:
    """The split games' success rates: per cell, the runs of seeds 0-4 ending at or above
    :data:`SPLIT` (the seeds the means read)."""
    conds = list(CONDITIONINGS)
    lines = [
        "| game | method | " + " | ".join(f"`{c}`" for c in conds) + " |",
        "|---" * (len(conds) + 2) + "|",
    ]
    for game in games:
        for m in PAYS_METHODS:
            texts = []
            for c in conds:
                runs = [
                    r.summary["train_return"]
                    for r in cells[game, f"{m}-{c}"]
                    if r.seed in SPLIT_SEEDS
                ]
                texts.append(f"{sum(v >= SPLIT for v in runs)}/{len(runs)}" if runs else "-")
            lines.append(f"| {game} | {m} | " + " | ".join(texts) + " |")
    return "\n".join(lines)


def _mean_and_successes(runs: np.ndarray) -> str:
    """``"0.600 (3/5)"``: the mean of ``runs`` and how many ended at or above :data:`SPLIT`."""
    return f"{runs.mean():.3f} ({int((runs >= SPLIT).sum())}/{len(runs)})"


def _per_game_lines(games, per_game: list[np.ndarray], columns: dict[str, int]) -> list[str]:
    """A table of each game's mean final training return over its seeds, and how many of them
    ended at or above :data:`SPLIT`, for each ``columns`` label's row of ``per_game``."""
    return [
        "| game | seeds | " + " | ".join(columns) + " |",
        "|---|---|" + "---|" * len(columns),
        *(
            f"| {game} | {g.shape[1]} | "
            + " | ".join(_mean_and_successes(g[i]) for i in columns.values())
            + " |"
            for game, g in zip(games, per_game, strict=True)
        ),
    ]


#: the interim reading's cells (the page's run order: steps (a) and (b))
INTERIM_METHODS, INTERIM_CONDITIONINGS = ("uaac", "dcrl"), ("scale_layer", "raw_none")


def interim_reading(cells, games) -> str:
    """Part 2's interim reading: DCRL minus UAAC under ``raw_none`` and ``scale_layer``, once
    those cells have every seed of their games (0-4 on a game that these cells show split),
    with the verdict rule's intervals. It decides nothing (the page's run order)."""
    keys = [f"{m}-{c}" for m in INTERIM_METHODS for c in INTERIM_CONDITIONINGS]
    split, lacking, per_game = _split_runs(cells, games, keys)
    if lacking:
        return not_drawn("Interim", lacking)
    found = conditioning_bootstrap(per_game, list(INTERIM_METHODS), list(INTERIM_CONDITIONINGS))
    mean = dict(zip(keys, _game_means(per_game), strict=True))
    # the per-game table's columns: each conditioning, UAAC then DCRL
    pairs = [(m, c) for c in INTERIM_CONDITIONINGS for m in INTERIM_METHODS]
    columns = {f"{m} `{c}`": keys.index(f"{m}-{c}") for m, c in pairs}
    return "\n".join(
        [
            f"**Interim reading** (decides nothing; the page's run order): {len(games)} games, "
            f"split by these cells: {', '.join(split) or 'none'}.",
            "",
            "| | " + " | ".join(f"`{c}`" for c in INTERIM_CONDITIONINGS) + " |",
            "|---|---|---|",
            *(
                f"| {m} | " + " | ".join(f"{mean[f'{m}-{c}']:.3f}" for c in INTERIM_CONDITIONINGS)
                + " |"
                for m in INTERIM_METHODS
            ),
            "| DCRL minus UAAC | "
            + " | ".join(_estimate_text(found[f"uaac {c}"]) for c in INTERIM_CONDITIONINGS)
            + " |",
            "",
            "Each game: the mean final training return of its seeds, and how many ended at or "
            f"above {SPLIT}:",
            "",
            *_per_game_lines(games, per_game, columns),
        ]
    )  # fmt: skip


#: the insurance reading's cells (the page's step (c1)): DCRL and UAAC under every conditioning
INSURANCE_METHODS = ("uaac", "dcrl")


def _insurance_cells() -> list[str]:
    return [f"{m}-{c}" for m in INSURANCE_METHODS for c in CONDITIONINGS]


def insurance_reading(cells, games) -> str:
    """Part 2's insurance reading: DCRL minus UAAC under each conditioning, averaged over them,
    and each at its own worst, once DCRL's and UAAC's cells have every seed of their games
    (0-4 on a game that these cells show split), with the verdict rule's intervals and the
    insurance hypothesis's verdict. Final unless AAC's or the recurrent baseline's runs split
    another game (the page's step (c))."""
    conds = list(CONDITIONINGS)
    keys = _insurance_cells()
    split, lacking, per_game = _split_runs(cells, games, keys)
    if lacking:
        return not_drawn("Insurance", lacking)
    found = conditioning_bootstrap(per_game, list(INSURANCE_METHODS), conds)
    means = _game_means(per_game).reshape(len(INSURANCE_METHODS), -1)
    return "\n".join(
        [
            "**Insurance reading** (DCRL's and UAAC's cells; final unless step (c2) splits "
            f"another game): {len(games)} games, split by these cells: "
            f"{', '.join(split) or 'none'}.",
            "",
            "| | " + " | ".join(f"`{c}`" for c in conds) + " | mean | worst |",
            "|---" * (len(conds) + 3) + "|",
            *(_method_row(m, row, conds) for m, row in zip(INSURANCE_METHODS, means, strict=True)),
            "| DCRL minus UAAC | "
            + " | ".join(_estimate_text(found[f"uaac {c}"]) for c in [*conds, "mean", "worst"])
            + " |",
            "",
            _insurance_sentence(found),
        ]
    )  # fmt: skip


def conditioning_report(out: Path) -> str:
    """Part 2's generated block: the study's games (the 1e5 ones and tier 2's at 3e5), the
    split games, the interim reading, then the tuning games."""
    study, tier2 = SUITES["pays_conditioning"], SUITES["pays_conditioning_3e5"]
    if not study.games[: -len(PAYS_KNOWN)]:
        return "Not started: the study's games are chosen once the probe is done (part 1)."
    methods = list(study.methods)
    cells = load_cells(out, "pays_conditioning", study.games, methods, study.frames, DEFAULT_VIEW)
    cells |= load_cells(
        out, "pays_conditioning_3e5", tier2.games, methods, tier2.frames, DEFAULT_VIEW
    )
    games = study.games + tier2.games
    split = split_games(cells, games, methods)
    tuning = SUITES["paper_tuning"]
    tuning_cells = load_cells(
        out, "paper_tuning", tuning.games, methods, tuning.frames, DEFAULT_VIEW
    )
    return "\n".join(
        [
            "**The study's games**"
            + (f" (at 3e5 frames: {', '.join(tier2.games)})" if tier2.games else ""),
            "",
            conditioning_tables(cells, games, split=split),
            "",
            f"Split games (seeds 3-4 in every cell): {', '.join(split) or 'none'}.",
            *(["", success_table(cells, split)] if split else []),
            "",
            interim_reading(cells, study.games),
            "",
            insurance_reading(cells, study.games),
            "",
            "**The three tuning games, apart** (`paper_tuning` as it stands; no verdict)",
            "",
            conditioning_tables(tuning_cells, tuning.games, verdicts=False),
        ]
    )


#: part 3 studies at most this many games
DIAL_GAMES = 3
#: part 4's views; the first is the default's
VIEWS = (3, 5, 7)


def dial_games(rows: dict[str, dict[str, object]]) -> list[str]:
    """Part 3's games: of the probed study games, the :data:`DIAL_GAMES` widest in spread
    whose probe cells are not split (neither method's seeds on both sides of :data:`SPLIT`),
    filled with split ones, widest first, if fewer are not split.

    Examples:
        >>> rows = {
        ...     "a": {"complete": True, "discriminates": True, "spread": 0.9,
        ...           "scores": {"uaac": [0.9, 0.1], "dcrl": [0.0, 0.1]}},
        ...     "b": {"complete": True, "discriminates": True, "spread": 0.5,
        ...           "scores": {"uaac": [0.6, 0.7], "dcrl": [0.1, 0.2]}},
        ... }
        >>> dial_games(rows)  # a is split (UAAC's seeds 0.9 and 0.1), b is not
        ['b', 'a']
    """

    def split(game: str) -> bool:
        return any(
            min(v) < SPLIT <= max(v) for v in rows[game]["scores"].values() if v
        )  # fmt: skip

    chosen = study_games(rows)
    return ([g for g in chosen if not split(g)] + [g for g in chosen if split(g)])[:DIAL_GAMES]


def slope_over(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The least-squares slope of ``y`` (last axis: the levels) over the levels' ``x``.

    Examples:
        >>> float(slope_over(np.array([0.0, 0.5, 1.0]), np.array([1.0, 2.0, 3.0])))
        2.0
    """
    x = np.asarray(x, dtype=float) - np.mean(x)
    return (y * x).sum(axis=-1) / (x**2).sum()


def slope(differences: np.ndarray) -> np.ndarray:
    """:func:`slope_over` the levels' index 0, 1, ...: on each level's mean over games (each
    game weighs the same), which is the slope over the (game, seed, level) cells when every
    game has the same seeds.

    Examples:
        >>> round(float(slope(np.array([0.0, 0.1, 0.2, 0.3]))), 6)
        0.1
    """
    return slope_over(np.arange(differences.shape[-1]), differences)


def along(per_game: list[np.ndarray], levels: int) -> dict[str, list[Estimate]]:
    """Along a dial with ``levels`` levels, ``per_game`` holding DCRL's cells at each level and
    then UAAC's: each cell's mean (``"dcrl 0"``, ...), DCRL minus UAAC at each level
    (``"difference 0"``, ...), its :func:`slope` (``"slope"``) and the first level's
    difference minus the last's (``"first minus last"``), with intervals
    (:func:`_bootstrapped`: games and runs at each bootstrap seed, then runs within games)."""

    def statistics(means: np.ndarray) -> dict[str, np.ndarray]:
        dcrl, uaac = means[..., :levels], means[..., levels:]
        out = {
            f"{m} {i}": v[..., i]
            for m, v in (("dcrl", dcrl), ("uaac", uaac))
            for i in range(levels)
        }
        out.update({f"difference {i}": dcrl[..., i] - uaac[..., i] for i in range(levels)})
        out["slope"] = slope(dcrl - uaac)
        out["first minus last"] = out["difference 0"] - out[f"difference {levels - 1}"]
        return out

    return _bootstrapped(per_game, statistics)


def _level_row(name: str, found: dict[str, list[Estimate]], i: int) -> str:
    dcrl, uaac = found[f"dcrl {i}"][0].text(3, False), found[f"uaac {i}"][0].text(3, False)
    return f"| {name} | {dcrl} | {uaac} | {_estimate_text(found[f'difference {i}'])} |"


def _dial_cells(dial: str) -> list[str]:
    levels = DIAL_LEVELS[dial]
    return [
        m
        for m in ("dcrl", "uaac")
        for m in [dial_neutral(m, dial), *(f"{m}-{dial}={v}" for v in levels)]
    ]


def dial_report(out: Path, figure: Path | None = None, games=None) -> str:
    """Part 3's generated block: per dial, each method's mean by level, DCRL minus UAAC at each
    level and its slope over the levels, with verdicts, once the dial's every cell has its
    game's seeds (0-4 on a game that the dial's cells show split); one figure panel per dial.
    ``games``: the suite's unless given."""
    suite = SUITES["pays_dials"]
    games = suite.games if games is None else games
    if not games:
        return "Not started: the dials' games are chosen once the probe is done (part 1)."
    cells = load_cells(out, "pays_dials", games, list(suite.methods), suite.frames, DEFAULT_VIEW)
    lines, panels = [], {}
    for dial, levels in DIAL_LEVELS.items():
        keys = _dial_cells(dial)
        _, lacking, per_game = _split_runs(cells, games, keys)
        if lacking:
            lines += [f"`{dial}`: {_incomplete_text(lacking)}", ""]
            continue
        found = along(per_game, len(levels) + 1)
        panels[dial] = found
        names = ["neutral", *map(str, levels)]
        columns = {
            f"{m} {name}": j * len(names) + i
            for i, name in enumerate(names)
            for j, m in enumerate(("dcrl", "uaac"))
        }
        lines += [
            f"**`{dial}`** ({', '.join(games)}):",
            "",
            "| level | DCRL | UAAC | DCRL minus UAAC |",
            "|---|---|---|---|",
            *(_level_row(name, found, i) for i, name in enumerate(names)),
            f"| slope per level | | | {_estimate_text(found['slope'])} |",
            "",
            f"Each game along `{dial}`: the mean final training return of its seeds, and how "
            f"many ended at or above {SPLIT}:",
            "",
            *_per_game_lines(games, per_game, columns),
            "",
        ]
    if figure is not None and panels:
        _dial_figure(panels, figure)
        lines.append(f"![each method along each dial]({figure.name})")
    return "\n".join(lines)


def _dial_figure(panels: dict[str, dict[str, list[Estimate]]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    width = max(4.0, 3.2 * len(panels))
    fig, axes = plt.subplots(1, len(panels), figsize=(width, 3.2), dpi=100, squeeze=False)
    for ax, (dial, found) in zip(axes[0], panels.items(), strict=True):
        names = ["neutral", *map(str, DIAL_LEVELS[dial])]
        for method, color in (("dcrl", "tab:blue"), ("uaac", "tab:orange")):
            est = [found[f"{method} {i}"][0] for i in range(len(names))]
            x = np.arange(len(names))
            ax.plot(x, [e.value for e in est], "o-", color=color, label=method.upper())
            ax.fill_between(x, [e.low for e in est], [e.high for e in est], color=color, alpha=0.2)
        ax.set_xticks(range(len(names)), names, fontsize=8)
        ax.set_title(dial, fontsize=9)
        ax.set_ylim(0, 1)
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("final training return\n(95 %, games and runs)", fontsize=9)
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


#: the one-change run on DistShift1 beside part 3 (the page's Part 3 rules, "One change on
#: DistShift1"): the scale dial at 10 under ``scale_none``, against part 2's cells there
ONE_CHANGE_GAME, ONE_CHANGE_LEVEL = "MiniGrid-DistShift1-v0", 10


def _one_change_keys(method: str) -> list[str]:
    """``method``'s cells of the DistShift1 one-change reading: ``scale_none`` (part 2's, the
    dial's neutral level), ``raw_none`` (part 2's) and the scale dial at
    :data:`ONE_CHANGE_LEVEL`."""
    return [f"{method}-scale_none", f"{method}-raw_none", f"{method}-scale={ONE_CHANGE_LEVEL}"]


def _one_game_runs(
    cells, reading: str, keys: list[str], game: str = ONE_CHANGE_GAME
) -> tuple[str, np.ndarray | None]:
    """The runs of ``keys``' cells on ``game`` at seeds 0-4 (``(cells, seeds)`` as
    :func:`score_runs` gives them), or, while some cell lacks a seed, the sentence saying that
    ``reading`` is not yet drawn (and ``None``)."""
    cells = {(game, k): cells.get((game, k), []) for k in keys}
    seeds = {game: SPLIT_SEEDS}
    lacking = incomplete(cells, seeds, keys)
    if lacking:
        return not_drawn(reading, lacking), None
    return "", score_runs(cells, seeds, keys)[0]


def _verdict_text(estimates: list[Estimate]) -> str:
    """The games-and-runs interval at the first bootstrap seed and the verdict over all."""
    across = _across(estimates)
    return f"{across[0].text()} **{stable_verdict(across, 0.0)}**"


def one_change_cells(out: Path) -> dict:
    """The DistShift1 one-change reading's runs: part 2's ``scale_none`` and ``raw_none`` cells
    (``pays_conditioning``) and the scale-10 ones (``pays_dials``)."""
    frames, game = SUITES["pays_dials"].frames, [ONE_CHANGE_GAME]
    part2 = [k for m in INSURANCE_METHODS for k in _one_change_keys(m)[:2]]
    scaled = [_one_change_keys(m)[2] for m in INSURANCE_METHODS]
    return load_cells(out, "pays_conditioning", game, part2, frames, DEFAULT_VIEW) | load_cells(
        out, "pays_dials", game, scaled, frames, DEFAULT_VIEW
    )


def one_change_reading(cells) -> str:
    """The DistShift1 one-change reading: per method, the scale-10 cell minus ``scale_none``'s
    (the state's scale alone) and ``raw_none``'s minus ``scale_none``'s (raw codes on both
    inputs), each with its interval over runs (one game; seeds paired, as every reading here
    pairs them) and its verdict under bootstrap seeds 0-4, and the success rates; then the
    page's rule: the state's scale alone **hurts** a method when its scale-10 difference is
    "worse", and **carries raw codes' fall** when, besides, its scale-10 successes are at most
    its ``raw_none`` ones plus one. ``cells`` maps ``(game, cell)`` to runs; drawn once every
    cell has seeds 0-4.

    Examples:
        >>> from types import SimpleNamespace as Run
        >>> cell = lambda *v: [Run(seed=s, summary={"train_return": x}) for s, x in enumerate(v)]
        >>> one_change_reading({(ONE_CHANGE_GAME, "dcrl-scale_none"): cell(0.9, 0.9)})
        'One-change reading not yet drawn: 6 of its cells lack seeds, 28 runs in all.'
    """
    keys = [k for m in INSURANCE_METHODS for k in _one_change_keys(m)]
    waiting, runs = _one_game_runs(cells, "One-change", keys)
    if runs is None:
        return waiting

    def statistics(means: np.ndarray) -> dict[str, np.ndarray]:
        out = {}
        for i, m in enumerate(INSURANCE_METHODS):
            neutral, raw, scaled = (means[..., 3 * i + j] for j in range(3))
            out[f"{m} scale"], out[f"{m} raw"] = scaled - neutral, raw - neutral
        return out

    found = _bootstrapped([runs], statistics)
    wins = {k: int((row >= SPLIT).sum()) for k, row in zip(keys, runs, strict=True)}
    cell = dict(zip(keys, runs, strict=True))
    lines = [
        f"**One change on {ONE_CHANGE_GAME}** (the state multiplied by {ONE_CHANGE_LEVEL} under "
        f"`scale_none`; seeds 0-4; intervals resample the runs, seeds paired):",
        "",
        "| method | `scale_none` | `raw_none` | scale "
        f"{ONE_CHANGE_LEVEL} | scale {ONE_CHANGE_LEVEL} minus `scale_none` "
        "| `raw_none` minus `scale_none` |",
        "|---|---|---|---|---|---|",
    ]
    verdicts = []
    for m in INSURANCE_METHODS:
        neutral, raw, scaled = _one_change_keys(m)
        lines.append(
            f"| {m} | "
            + " | ".join(_mean_and_successes(cell[k]) for k in (neutral, raw, scaled))
            + f" | {_verdict_text(found[f'{m} scale'])} | {_verdict_text(found[f'{m} raw'])} |"
        )
        hurts = stable_verdict(_across(found[f"{m} scale"]), 0.0) == "worse"
        carries = hurts and wins[scaled] <= wins[raw] + 1
        verdicts.append(
            f"{m.upper()}: the state's scale alone "
            + ("**carries raw codes' fall**" if carries else "**hurts**" if hurts else
               "**is not shown to hurt**")
        )  # fmt: skip
    return "\n".join([*lines, "", "; ".join(verdicts) + " (the page's rule)."])


#: the second one change on DistShift1: DCRL at beta 0.8 in place of 1/2, at scale 10
BETA_CELL = f"dcrl_beta4-5-scale={ONE_CHANGE_LEVEL}"


def beta_cells(out: Path) -> dict:
    """The second one change's runs: DCRL at scale 10 with beta 1/2 (``pays_dials``) and at
    beta 0.8 (``pays_beta``), on DistShift1."""
    return _with_clipped_scale_10(out, "pays_beta", BETA_CELL)


def _with_clipped_scale_10(out: Path, suite: str, key: str) -> dict:
    """``suite``'s ``key`` cell on DistShift1 and the cell it is one change from: DCRL at scale
    10, beta 1/2 and the clip (``pays_dials``)."""
    frames, game = SUITES[suite].frames, [ONE_CHANGE_GAME]
    cells = load_cells(out, "pays_dials", game, [_one_change_keys("dcrl")[2]], frames, DEFAULT_VIEW)
    return cells | load_cells(out, suite, game, [key], frames, DEFAULT_VIEW)


def beta_reading(cells) -> str:
    """The second one change's reading: DCRL at beta 0.8 minus DCRL at beta 1/2, both with
    the state scaled by 10 on DistShift1, its interval over runs (seeds paired) and verdict
    under bootstrap seeds 0-4, and the success rates; **a larger beta insures here** when the
    difference is "better" (the page's rule). Drawn once both cells have seeds 0-4.

    Examples:
        >>> beta_reading({})
        'Beta reading not yet drawn: 2 of its cells lack seeds, 10 runs in all.'
    """
    return _against_clipped_scale_10(
        cells, "Beta", BETA_CELL, "A larger `beta`", ("`beta` 1/2", "`beta` 0.8", "0.8 minus 1/2"),
        ("A larger `beta` **insures here**", "A larger `beta` **is not shown to insure here**"),
    )  # fmt: skip


#: the third one change on DistShift1: DCRL without the clip (constant beta 1/2), at scale 10
NOCLIP_CELL = f"dcrl_noclip-scale={ONE_CHANGE_LEVEL}"


def noclip_cells(out: Path) -> dict:
    """The third one change's runs: DCRL at scale 10 with the clip (``pays_dials``) and without
    it (``pays_noclip``), on DistShift1."""
    return _with_clipped_scale_10(out, "pays_noclip", NOCLIP_CELL)


def noclip_reading(cells) -> str:
    """The third one change's reading: DCRL without the clip minus DCRL with it, both with the
    state scaled by 10 on DistShift1, as :func:`beta_reading` reads its change; **the clip
    carries the fall here** when the difference is "better" (the page's rule).

    Examples:
        >>> noclip_reading({})
        'No-clip reading not yet drawn: 2 of its cells lack seeds, 10 runs in all.'
    """
    return _against_clipped_scale_10(
        cells, "No-clip", NOCLIP_CELL, "The clip removed",
        ("the clip", "no clip", "no clip minus the clip"),
        ("**The clip carries the fall here**", "**The clip is not shown to carry the fall here**"),
    )  # fmt: skip


def _against_clipped_scale_10(
    cells, reading: str, key: str, title: str, columns: tuple[str, str, str],
    verdicts: tuple[str, str],
) -> str:  # fmt: skip
    """A one change from DCRL at scale 10 (beta 1/2, the clip) on DistShift1
    (:func:`one_change_block`), then the sentence of ``verdicts``: the first where the
    difference is "better", else the second; ``columns`` name the two cells and their
    difference."""
    return one_change_block(
        cells, reading, [_one_change_keys("dcrl")[2], key], ONE_CHANGE_GAME,
        f"**{title} on {ONE_CHANGE_GAME}** (DCRL, the state multiplied by {ONE_CHANGE_LEVEL} "
        "under `scale_none`; seeds 0-4; the interval resamples the runs, seeds paired)",
        columns, lambda verdict, _: verdicts[0] if verdict == "better" else verdicts[1],
    )  # fmt: skip


def one_change_block(
    cells, reading: str, keys: list[str], game: str, heading: str,
    columns: tuple[str, str, str], rule: Callable[[str, np.ndarray], str],
) -> str:  # fmt: skip
    """A one change on one game: ``keys[1]``'s cell minus ``keys[0]``'s at seeds 0-4, after
    ``heading``, as a table of each cell's mean and successes and the difference with its
    interval over runs (seeds paired) and its verdict under bootstrap seeds 0-4 (``columns``
    name the three), then ``rule(verdict, changed cell's runs)``, the page's sentence; or,
    while a cell lacks a seed, that ``reading`` is not yet drawn."""
    waiting, runs = _one_game_runs(cells, reading, keys, game)
    if runs is None:
        return waiting
    found = _bootstrapped([runs], lambda means: {"change": means[..., 1] - means[..., 0]})
    verdict = stable_verdict(_across(found["change"]), 0.0)
    before, after = map(_mean_and_successes, runs)
    return "\n".join(
        [
            f"{heading}:",
            "",
            f"| {' | '.join(columns)} |",
            "|---|---|---|",
            f"| {before} | {after} | {_verdict_text(found['change'])} |",
            "",
            f"{rule(verdict, runs[1])} (the page's rule).",
        ]
    )


def _view_cell(method: str, view: int) -> str:
    """Part 4's cell of ``method`` at ``view``: the default's run at the default's view."""
    return method if view == DEFAULT_VIEW else f"{method}-view{view}"


def _view_cells() -> list[str]:
    return [_view_cell(m, v) for m in ("dcrl", "uaac") for v in VIEWS]


def view_report(out: Path, games=None) -> str:
    """Part 4's view block: DCRL minus UAAC at each of :data:`VIEWS` and the view-3 difference
    minus the view-7 one, with verdicts (view 3: the default's runs), once every cell has its
    game's seeds (0-4 on a game that the view cells show split). ``games``: the suite's unless
    given."""
    suite = SUITES["pays_view"]
    games = suite.games if games is None else games
    if not games:
        return "Not started: the games are part 3's, chosen once the probe is done (part 1)."
    cells = load_cells(out, "pays_view", games, list(suite.methods), suite.frames, DEFAULT_VIEW)
    keys = _view_cells()
    _, lacking, per_game = _split_runs(cells, games, keys)
    if lacking:
        return _incomplete_text(lacking)
    found = along(per_game, len(VIEWS))
    columns = {
        f"{m} {v}x{v}": keys.index(_view_cell(m, v)) for v in VIEWS for m in ("dcrl", "uaac")
    }
    return "\n".join(
        [
            f"{len(games)} games, "
            + " or ".join(map(str, sorted({g.shape[1] for g in per_game})))
            + " seeds a game (5 on a split one); each method's mean over games with its 95 % "
            "interval (games and runs resampled):",
            "",
            "| view | DCRL | UAAC | DCRL minus UAAC |",
            "|---|---|---|---|",
            *(_level_row(f"{v}x{v}", found, i) for i, v in enumerate(VIEWS)),
            f"| view 3 minus view 7 | | | {_estimate_text(found['first minus last'])} |",
            "",
            "Each game: the mean final training return of its seeds, and how many ended at or "
            f"above {SPLIT}:",
            "",
            *_per_game_lines(games, per_game, columns),
        ]
    )


def _runs_in_order(cells, games, keys, split) -> list[tuple[str, str, int]]:
    """The runs that ``keys``' cells lack on ``games`` (seeds 0-4 on the ``split`` ones),
    seeds 0-2 everywhere first, then seeds 3-4."""
    runs = lacking_runs(cells, required_seeds(games, split), keys)
    return sorted(runs, key=lambda run: (run[2] >= len(SEEDS), run[2], run[0], run[1]))


def todo(out: Path) -> list[str]:
    """``suite.py`` arguments, one run a line, for every run that the page's blocks still lack,
    in the page's order: part 2's step (c1) (DCRL and UAAC, every conditioning), then (c2)
    (AAC and the recurrent baseline); part 3 dial by dial; part 4's views; the two one
    changes on DistShift1. Each part's split
    games are those its reports use (:func:`split_games` on the same cells)."""
    lines, listed = [], set()

    def add(suite: str, runs) -> None:
        for game, key, seed in runs:
            # a cell shared with another suite (home) is listed once, where it first comes
            owner = home(suite, key, SUITES[suite].frames, DEFAULT_VIEW, game)
            if (owner, game, seed) not in listed:
                listed.add((owner, game, seed))
                lines.append(f"--suite {suite} --games {game} --methods {key} --seeds {seed}")

    study = SUITES["pays_conditioning"]
    if study.games[: -len(PAYS_KNOWN)]:
        # part 2's split games as conditioning_report finds them: the 1e5 and tier-2 games'
        # cells together
        methods, parts = list(study.methods), ("pays_conditioning", "pays_conditioning_3e5")
        cells = {}
        for name in parts:
            s = SUITES[name]
            cells |= load_cells(out, name, s.games, methods, s.frames, DEFAULT_VIEW)
        split = split_games(cells, [g for name in parts for g in SUITES[name].games], methods)
        first = _insurance_cells()
        for keys in (first, [k for k in methods if k not in first]):
            for name in parts:
                add(name, _runs_in_order(cells, SUITES[name].games, keys, split))
    dials = SUITES["pays_dials"]
    cells = load_cells(
        out, "pays_dials", dials.games, list(dials.methods), dials.frames, DEFAULT_VIEW
    )
    for dial in DIAL_LEVELS:
        keys = _dial_cells(dial)
        add(
            "pays_dials",
            _runs_in_order(cells, dials.games, keys, split_games(cells, dials.games, keys)),
        )
    views = SUITES["pays_view"]
    cells = load_cells(
        out, "pays_view", views.games, list(views.methods), views.frames, DEFAULT_VIEW
    )
    keys = _view_cells()
    add(
        "pays_view", _runs_in_order(cells, views.games, keys, split_games(cells, views.games, keys))
    )
    # the two one changes on DistShift1 beside part 3, seeds 0-4
    seeds = {ONE_CHANGE_GAME: SPLIT_SEEDS}
    scaled = [_one_change_keys(m)[2] for m in INSURANCE_METHODS]
    add("pays_dials", lacking_runs(one_change_cells(out), seeds, scaled))
    add("pays_beta", lacking_runs(beta_cells(out), seeds, [BETA_CELL]))
    add("pays_noclip", lacking_runs(noclip_cells(out), seeds, [NOCLIP_CELL]))
    return lines


def main() -> None:
    args = reader_parser(__doc__, todo="the blocks").parse_args()
    out = Path(args.out)
    if args.records:
        for name in (
            "pays_probe", "pays_probe_3e5", "pays_conditioning", "pays_conditioning_3e5",
            "paper_tuning", "pays_dials", "pays_view",
        ):  # fmt: skip
            suite = SUITES[name]
            restore(
                Path(args.records), out, name, suite.games, list(suite.methods), suite.frames,
                DEFAULT_VIEW,
            )  # fmt: skip
        scaled = [_one_change_keys(m)[2] for m in INSURANCE_METHODS]
        for name, keys in (
            ("pays_dials", scaled), ("pays_beta", [BETA_CELL]), ("pays_noclip", [NOCLIP_CELL])
        ):  # fmt: skip
            restore(
                Path(args.records), out, name, [ONE_CHANGE_GAME], keys, SUITES[name].frames,
                DEFAULT_VIEW,
            )  # fmt: skip
    if args.todo:
        print("\n".join(todo(out)))
        return
    table = probe_table(probe_rows(out), probe_rows(out, name="pays_probe_3e5"))
    conditioning = conditioning_report(out)
    figure = Path(args.doc).parent / "pays_dials.png" if args.doc else None
    dials, views = dial_report(out, figure), view_report(out)
    one_change = "\n\n".join(
        [
            one_change_reading(one_change_cells(out)),
            beta_reading(beta_cells(out)),
            noclip_reading(noclip_cells(out)),
        ]
    )
    print(table, conditioning, dials, one_change, views, sep="\n\n")
    if args.doc:
        write_block(Path(args.doc), "pays_probe", table)
        write_block(Path(args.doc), "pays_conditioning", conditioning)
        write_block(Path(args.doc), "pays_dials", dials)
        write_block(Path(args.doc), "pays_one_change", one_change)
        write_block(Path(args.doc), "pays_view", views)


if __name__ == "__main__":
    main()
