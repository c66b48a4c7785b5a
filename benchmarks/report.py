"""A suite's report: its runs read once, then tables, learning curves and the doc block.

:func:`report` loads every finished run of the suite's cells (:func:`records.load_cells`),
builds the markdown tables (:func:`tables`: per game and averaged, the final training and eval
returns, the learning speed, frames to 0.8, frames/s, the paired differences of
:func:`versus`) and draws the curves (:func:`plot_curves`); :func:`update_doc` puts the tables
between a doc's markers. Games whose returns have scales of their own (continuous control,
:func:`one_scale`) get no average, threshold, IQM or profile over games, and :func:`per_task`
in place of :func:`versus`. Nothing here trains.
"""

from __future__ import annotations

import argparse
import math
import re
import shutil
import statistics
from pathlib import Path

import numpy as np
from aggregate import (
    Estimate,
    aggregates,
    improvement,
    paired_difference,
    profiles,
    unpaired_difference,
)
from curves import (
    THRESHOLD,
    curve_mean,
    frames_to,
    max_mean,
    mean_se,
    return_at,
    spread_text,
    trailing_mean,
)
from records import RunRecord, load_cells
from suites import MMER_WINDOW, PAPER, TARGET, early_frames, home

from torchrl_dcrl.envs.factory import control_task

Cells = dict[tuple[str, str], list[RunRecord]]
#: a difference below which :func:`carried_by` names no games (their shares of it say nothing)
SMALL = 0.01


def fmt(ms: tuple[float, float]) -> str:
    """``"0.42 +- 0.05"`` of a (mean, standard error); the mean alone without an error."""
    if math.isnan(ms[0]):
        return "-"
    return f"{ms[0]:.2f}" if math.isnan(ms[1]) else f"{ms[0]:.2f} +- {ms[1]:.2f}"


def report(suite: str, games, methods, out: Path, frames: int, view: int, seeds=None) -> str:
    """The suite's tables (written to ``<out>/<suite>/results.md``) and ``curves.png``.

    Only the runs of ``seeds`` count if given (a shared cell may hold more seeds).
    """
    cells = load_cells(out, suite, games, methods, frames, view, seeds)
    text = tables(suite, games, methods, cells, frames, view)
    (out / suite).mkdir(parents=True, exist_ok=True)
    (out / suite / "results.md").write_text(text)
    plot_curves(cells, games, methods, out / suite / "curves.png", suite)
    (out / suite / "profiles.png").unlink(missing_ok=True)
    if one_scale(games):
        plot_profiles(cells, games, methods, out / suite / "profiles.png", suite)
    return text


def one_scale(games) -> bool:
    """Whether the games' returns share a scale (MiniGrid's and POPGym's lie in [-1, 1] or [0,
    1]), so that means, IQMs, profiles and a threshold over the games mean something; a
    continuous-control task's return has its own scale."""
    return not any(control_task(g) for g in games)


def tables(suite: str, games, methods, cells: Cells, frames: int, view: int) -> str:
    """The suite's markdown tables from its loaded runs (:func:`records.load_cells`)."""
    rows, speed, reach, fps = {}, {}, {}, {}
    for key, runs in cells.items():
        fps[key] = [r.fps for r in runs if r.fps is not None]
        rows[key] = (
            mean_se([r.summary["train_return"] for r in runs]),
            mean_se([r.summary["eval_return"] for r in runs]),
            len(runs),
        )
        speed[key] = mean_se([curve_mean(*r.curve, frames) for r in runs])
        reach[key] = [(r.name.removeprefix("seed"), frames_to(*r.curve, frames, THRESHOLD))
                      for r in runs]  # fmt: skip

    # averaged over the games every method has run, so that the means compare the same games;
    # never over games whose returns have scales of their own
    common = [g for g in games if all(not math.isnan(rows[g, m][0][0]) for m in methods)]
    scaled = one_scale(games)

    def table(title: str, cell, averages: dict[str, object]) -> list[str]:
        """A markdown table: a row per game of ``cell(game, method)``, then the averages."""
        lines = [f"### Suite `{suite}`: {title}", "", "| game | " + " | ".join(methods) + " |"]
        lines.append("|---" * (len(methods) + 1) + "|")
        for game in games:
            text = " | ".join(cell(game, m) for m in methods)
            lines.append(f"| {game.removeprefix('MiniGrid-')} | {text} |")
        for label, value in averages.items() if scaled else ():
            # each game's mean over seeds, then their mean and standard error over the games
            means = [fmt(mean_se([value(g, m) for g in common])) if common else "-"
                     for m in methods]  # fmt: skip
            lines.append(f"| **mean +- s.e. over the {len(common)} games all ran{label}** | "
                         + " | ".join(means) + " |")  # fmt: skip
        return lines

    lines = table(
        "training return (last 100 episodes) / eval return without the state, "
        "mean +- s.e. over seeds",
        lambda g, m: f"{fmt(rows[g, m][0])} / {fmt(rows[g, m][1])} (n={rows[g, m][2]})",
        {" (train)": lambda g, m: rows[g, m][0][0], " (eval)": lambda g, m: rows[g, m][1][0]},
    )
    lines += [""] + table(
        "learning speed, the mean height of the training-return curve over the budget "
        "(area under the curve / frames), mean +- s.e. over seeds",
        lambda g, m: fmt(speed[g, m]),
        {"": lambda g, m: speed[g, m][0]},
    )

    def seeds_reach(game: str, method: str) -> str:
        def one(f: float | None) -> str:
            return "no log" if f is None else "never" if math.isnan(f) else f"{f / 1e3:.0f}k"

        return ", ".join(f"{s}: {one(f)}" for s, f in reach[game, method]) or "-"

    if early := early_frames(suite, frames):
        at = {key: mean_se([return_at(*r.curve, early) for r in runs])
              for key, runs in cells.items()}  # fmt: skip
        lines += [""] + table(
            f"training return at {early:,} frames (the curve's height there: the mean return "
            f"logged in the last {early // 20:,} frames before it), mean +- s.e. over seeds",
            lambda g, m: fmt(at[g, m]),
            {"": lambda g, m: at[g, m][0]},
        )
    if any(g.startswith("popgym-") for g in games):
        mmer = {key: mean_se([max_mean(*r.curve, MMER_WINDOW) for r in runs])
                for key, runs in cells.items()}  # fmt: skip
        lines += [""] + table(
            f"MMER, POPGym's max-mean episodic return (the mean training return over each "
            f"{MMER_WINDOW:,}-frame window, maximized over training), mean +- s.e. over seeds",
            lambda g, m: fmt(mmer[g, m]),
            {"": lambda g, m: mmer[g, m][0]},
        )
    if scaled:
        lines += [""] + table(
            f"frames until the training-return curve first reaches {THRESHOLD}, per seed "
            "(seed: frames; never: not within the budget)",
            seeds_reach,
            {},
        )
    lines += [""] + table(
        "frames/s of each run (the whole run, as its summary records it; the suite runs "
        "them two at a time on this 2-core machine), median (min-max) over seeds",
        lambda g, m: spread_text(fps[g, m]),
        {},
    )
    everything = [spread_text([f for g in games for f in fps[g, m]]) for m in methods]
    lines.append("| **every run, median (min-max)** | " + " | ".join(everything) + " |")
    homes = {(m, home(suite, m, frames, view, g)) for m in methods for g in games}
    shared = sorted(f"`{m}` = `{o}/{lab}`" for m, (o, lab) in homes if o != suite)
    if shared:
        lines += ["", "Same runs as another suite's, read from there: " + ", ".join(shared) + "."]
    target = TARGET.get(suite, "dcrl")
    if target in methods and len(methods) > 1:
        compared = (versus if scaled else per_task)(suite, games, target, methods, cells, frames)
        lines += ["", compared.rstrip("\n")]
    if scaled and (table := aggregate_table(suite, games, methods, cells, frames)):
        lines += ["", table.rstrip("\n")]
    if scaled and (table := paper_table(suite, games, methods, cells, frames)):
        lines += ["", table.rstrip("\n")]
    return "\n".join(lines) + "\n"


def common_seeds(cells: Cells, games, methods) -> list[int]:
    """The seeds every one of ``methods`` finished on every one of ``games``, in order."""
    found = [{r.seed for r in cells[g, m]} for g in games for m in methods]
    return sorted(set.intersection(*found)) if found else []


def score_matrix(cells: Cells, games, method: str, seeds, value) -> np.ndarray:
    """``(seeds, games)``: ``value(run)`` of ``method``'s run of each seed on each game."""
    by_seed = {g: {r.seed: r for r in cells[g, method]} for g in games}
    return np.array([[value(by_seed[g][s]) for g in games] for s in seeds], dtype=float)


def estimate_text(estimate: Estimate | None, sign: bool = True) -> str:
    """An estimate as a table cell (``"+0.027 [-0.004, +0.074]"``), ``-`` where it is missing."""
    if estimate is None or math.isnan(estimate.value):
        return "-"
    return estimate.text(3, sign)


def metrics_of(suite: str, frames: int) -> dict[str, object]:
    """What the paired comparisons compare: name -> the value of a loaded run."""
    metrics = {
        "training return": lambda r: r.summary["train_return"],
        "eval return": lambda r: r.summary["eval_return"],
        "learning speed": lambda r: r.speed(frames),
    }
    if early := early_frames(suite, frames):
        metrics[f"return at {early:,} frames"] = lambda r: return_at(*r.curve, early)
    return metrics


def compare(cells: Cells, games, target: str, other: str, suite: str, frames: int) -> dict:
    """``target`` against ``other`` on every metric of :func:`metrics_of`, with rliable.

    Over the seeds both finished on every game (:func:`common_seeds`): the paired difference
    of each metric with runs resampled within games and with games and runs resampled, and
    ``P(target > other)`` of the training return. A metric some run lacks (NaN) has None.
    """
    seeds = common_seeds(cells, games, [target, other])
    out = {"seeds": len(seeds), "games": len(games), "improvement": None, "differences": {}}
    if len(seeds) < 2:
        return out
    for name, value in metrics_of(suite, frames).items():
        x, y = (score_matrix(cells, games, m, seeds, value) for m in (target, other))
        if np.isnan(x).any() or np.isnan(y).any():
            out["differences"][name] = (None, None)
            continue
        out["differences"][name] = paired_difference(x, y)
        if name == "training return":
            out["improvement"] = improvement(x, y)
    return out


def versus(suite: str, games, target: str, methods, cells: Cells, frames: int) -> str:
    """``target`` against each other method: rliable's paired differences and P(improvement).

    Every (game, seed) pair both finished counts once, over the seeds both finished on every
    game. For each baseline: ``P(target > baseline)`` of the final training return (runs
    resampled within games, per method), the mean difference of the final training return
    with runs resampled within games and with games and runs resampled (the verdict reads the
    latter: better or worse when its 95 % interval excludes 0, level otherwise), and the
    differences of the eval return, the learning speed (the mean height of the training
    curve) and, for an :data:`suites.EARLY` suite, the return at its earlier frame count, each
    with games and runs resampled. The last line counts the games (those every method ran)
    where ``target``'s mean training return is the highest, within 0.01 of the highest (a
    tie), or lower; then the games that carry each difference (:func:`carried_by`).
    """
    others = [m for m in methods if m != target]
    names = list(metrics_of(suite, frames))
    carriers = []
    lines = [
        f"### Suite `{suite}`: `{target}` against each baseline, paired over (game, seed): "
        "rliable's 95 % stratified-bootstrap intervals, the resampling unit named",
        "",
        f"| baseline | seeds x games | P(`{target}` > baseline), training return, runs within "
        "games | training return difference, runs within games | training return difference, "
        "games and runs | verdict | eval return difference, games and runs | learning speed "
        "difference, runs within games | learning speed difference, games and runs |"
        + "".join(f" {n} difference, games and runs |" for n in names[3:]),
        "|---" * (9 + len(names[3:])) + "|",
    ]
    for other in others:
        found = compare(cells, games, target, other, suite, frames)
        if found["seeds"] < 2:
            continue
        within, across = found["differences"]["training return"]
        verdict = across.verdict if across is not None else "-"
        speed = found["differences"]["learning speed"]
        rest = [estimate_text(found["differences"][n][1]) for n in names[3:]]
        carriers.append(carried_by(cells, games, target, other))
        lines.append(
            f"| `{other}` | {found['seeds']} x {found['games']} | "
            f"{estimate_text(found['improvement'], sign=False)} | {estimate_text(within)} | "
            f"{estimate_text(across)} | {verdict} | "
            f"{estimate_text(found['differences']['eval return'][1])} | "
            f"{estimate_text(speed[0])} | {estimate_text(speed[1])} |"
            + "".join(f" {r} |" for r in rest)
        )
    means = {
        (g, m): statistics.fmean(r.summary["train_return"] for r in cells[g, m])
        for g in games
        for m in methods
        if cells[g, m]
    }
    common = [g for g in games if all((g, m) in means for m in methods)]
    best = tied = 0
    for game in common:
        rival = max(means[game, m] for m in methods if m != target)
        best += means[game, target] > rival + 0.01
        tied += abs(means[game, target] - rival) <= 0.01
    lines += [
        "",
        f"`{target}` has the highest mean training return in {best} of the {len(common)} games "
        f"every method ran, ties with the best (within 0.01) in {tied}, and is below the best in "
        f"{len(common) - best - tied}.",
    ]
    if len(games) > 2 and (said := [c for c in carriers if c]):
        lines += ["", f"Where each difference in final training return of {SMALL} or more "
                  "comes from (a game adds its mean paired difference divided by the number of "
                  "games; named, the two that add most): " + "; ".join(said) + "."]  # fmt: skip
    return "\n".join(lines) + "\n"


def carried_by(cells: Cells, games, target: str, other: str, top: int = 2) -> str:
    """Which games carry ``target`` minus ``other`` (the final training return, paired over
    the seeds both finished on every game), as a sentence part.

    A game contributes its mean paired difference divided by the number of games, so the
    contributions add up to the difference. Named: the ``top`` largest contributions in the
    difference's direction (ties in the order of ``games``), with the share of the difference
    they add (above 1 where the other games pull the other way). Empty where no seeds pair,
    a value is missing (NaN) or the difference is under :data:`SMALL` (where a share of it
    says nothing).
    """
    seeds = common_seeds(cells, games, [target, other])
    if not seeds:
        return ""
    x, y = (score_matrix(cells, games, m, seeds, lambda r: r.summary["train_return"])
            for m in (target, other))  # fmt: skip
    parts = (x - y).mean(axis=0) / len(games)
    total = float(parts.sum())
    if np.isnan(total) or abs(total) < SMALL:
        return ""
    sign = np.sign(total)
    order = [i for i in np.argsort(-sign * parts, kind="stable")[:top] if np.sign(parts[i]) == sign]
    named = " and ".join(f"{games[i].removeprefix('MiniGrid-')} {parts[i]:+.3f}" for i in order)
    share = float(parts[order].sum()) / total
    rest, others = total - float(parts[order].sum()), len(games) - len(order)
    return (
        f"`{target}` minus `{other}` {total:+.3f} over {len(games)} games: {named} add "
        f"{share:.2f} of it (the other {others} game{'s' * (others != 1)} {rest:+.3f})"
    )


def paper_table(suite: str, games, methods, cells: Cells, frames: int) -> str:
    """The paper's figures (:data:`suites.PAPER`) next to the suite's, and each margin of the
    target over a baseline as a share of the paper's.

    Over the seeds every method with a paper figure finished on every game: each method's
    mean over those runs (runs resampled within games), and the target minus each baseline
    paired over (game, seed), games and runs resampled, whose interval the share's is (the
    paper's margin is a constant). Empty for a suite without paper figures, for runs read at
    another frame count than the paper's column, or with fewer than 2 such seeds or a
    missing value.
    """
    if suite not in PAPER:
        return ""
    column, metric, at, numbers = PAPER[suite]
    target = TARGET.get(suite, "dcrl")
    present = [m for m in methods if m in numbers]
    seeds = common_seeds(cells, games, present)
    read_at = frames if metric == "training return" else early_frames(suite, frames)
    if read_at != at or target not in present or len(present) < 2 or len(seeds) < 2:
        return ""
    value = metrics_of(suite, frames)[metric]
    scores = {m: score_matrix(cells, games, m, seeds, value) for m in present}
    if any(np.isnan(x).any() for x in scores.values()):
        return ""
    means = aggregates(scores)
    lines = [
        f"### Suite `{suite}`: against the paper's {column} column ({metric}): the paper's mean "
        f"+- std over its games and 5 seeds; ours over the {len(seeds)} seeds every method here "
        f"finished on every game ({len(seeds)} x {len(games)} runs each): the mean (runs "
        f"resampled within games) and `{target}` minus each method paired over (game, seed), "
        "games and runs resampled",
        "",
        f"| method | paper | here | `{target}` minus it, paper | `{target}` minus it, here | "
        "ours as a share of the paper's |",
        "|---|---|---|---|---|---|",
    ]
    for m in present:
        mean, std = numbers[m]
        here = means[m]["mean"].text(2, False)
        if m == target:
            lines.append(f"| {m} | {mean:.2f} +- {std:.2f} | **{here}** | | | |")
            continue
        margin = numbers[target][0] - mean
        across = paired_difference(scores[target], scores[m])[1]
        share = "-"
        if abs(margin) >= 0.005:
            bounds = sorted((across.low / margin, across.high / margin))
            share = Estimate(across.value / margin, *bounds, across.unit).text(2, False)
        lines.append(
            f"| {m} | {mean:.2f} +- {std:.2f} | {here} | {margin:+.2f} | "
            f"{estimate_text(across)} | {share} |"
        )
    return "\n".join(lines) + "\n"


def per_task(suite: str, games, target: str, methods, cells: Cells, frames: int) -> str:
    """``target`` against each other method task by task, for tasks whose returns have scales
    of their own (continuous control, where a mean over tasks means nothing).

    Per task, over the seeds both finished: the difference of the mean final training
    returns and ``P(target > baseline)``, each method's runs resampled on their own (rliable;
    the difference is not paired by seed: two methods' runs that share a seed number share
    nothing else). Over every task only the probability of improvement, which does not depend
    on the returns' scales.
    """
    lines = [
        f"### Suite `{suite}`: `{target}` against each baseline, task by task: rliable's 95 % "
        "intervals, runs resampled",
        "",
        f"| baseline | task | seeds | training return difference, unpaired | P(`{target}` > "
        "baseline), training return |",
        "|---|---|---|---|---|",
    ]
    for other in (m for m in methods if m != target):
        for game in games:
            found = compare(cells, [game], target, other, suite, frames)
            if found["seeds"] >= 2:
                seeds = common_seeds(cells, [game], [target, other])
                x, y = (
                    score_matrix(cells, [game], m, seeds, lambda r: r.summary["train_return"])
                    for m in (target, other)
                )
                lines.append(
                    f"| `{other}` | {game} | {found['seeds']} | "
                    f"{estimate_text(unpaired_difference(x, y))} | "
                    f"{estimate_text(found['improvement'], sign=False)} |"
                )
        found = compare(cells, games, target, other, suite, frames)
        if found["seeds"] >= 2:
            lines.append(
                f"| `{other}` | **every task** | {found['seeds']} x {found['games']} | - | "
                f"{estimate_text(found['improvement'], sign=False)} |"
            )
    return "\n".join(lines) + "\n"


def aggregate_table(suite: str, games, methods, cells: Cells, frames: int) -> str:
    """Each method's IQM and mean over all runs of all games, as rliable reports them."""
    seeds = common_seeds(cells, games, methods)
    if len(seeds) < 2:
        return ""
    values = metrics_of(suite, frames)
    returns = {m: score_matrix(cells, games, m, seeds, values["training return"]) for m in methods}
    speeds = {m: score_matrix(cells, games, m, seeds, values["learning speed"]) for m in methods}
    if any(np.isnan(x).any() for x in (*returns.values(), *speeds.values())):
        return ""
    of_returns, of_speeds = aggregates(returns), aggregates(speeds)
    lines = [
        f"### Suite `{suite}`: over its games, the IQM (interquartile mean) and the mean of "
        f"every run's final training return, and the IQM of the learning speed: rliable's 95 % "
        f"stratified-bootstrap intervals, runs resampled within games ({len(seeds)} seeds x "
        f"{len(games)} games)",
        "",
        "| method | training return, IQM | training return, mean | learning speed, IQM |",
        "|---|---|---|---|",
    ]
    for m in methods:
        iqm, mean = of_returns[m]["IQM"], of_returns[m]["mean"]
        lines.append(
            f"| {m} | {iqm.text(2, False)} | {mean.text(2, False)} | "
            f"{of_speeds[m]['IQM'].text(2, False)} |"
        )
    return "\n".join(lines) + "\n"


def plot_profiles(cells: Cells, games, methods, path: Path, suite: str) -> bool:
    """Performance profiles of the final training return (rliable), with 95 % bands."""
    seeds = common_seeds(cells, games, methods)
    if len(seeds) < 2:
        return False
    scores = {m: score_matrix(cells, games, m, seeds, lambda r: r.summary["train_return"])
              for m in methods}  # fmt: skip
    if any(np.isnan(x).any() for x in scores.values()):
        return False
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    low = min(float(x.min()) for x in scores.values())
    high = max(float(x.max()) for x in scores.values())
    thresholds = np.linspace(low, high, 81)
    curves, bands = profiles(scores, thresholds)
    fig, ax = plt.subplots(figsize=(5, 3.4), dpi=100)
    for m in methods:
        ax.plot(thresholds, curves[m], label=m)
        ax.fill_between(thresholds, bands[m][0], bands[m][1], alpha=0.2)
    ax.set_xlabel("final training return tau")
    ax.set_ylabel("share of runs above tau")
    ax.set_title(f"suite {suite}: performance profiles ({len(seeds)} seeds x {len(games)} games)",
                 fontsize=9)  # fmt: skip
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return True


def paired(suite: str, games, a: str, b: str, cells: Cells, frames: int) -> str:
    """``b - a`` per game over the seeds both finished (training and eval return), mean +- s.e."""
    lines = [
        f"### `{b}` - `{a}`, paired by seed (training / eval return), mean +- s.e.",
        "",
        "| game | seeds | train: " + a + " | train: " + b + " | difference | eval difference "
        "| mean base beta of " + b + " (saturated at 0 or 1) |",
        "|---|---|---|---|---|---|---|",
    ]
    all_diffs = []
    for game in games:
        runs_a = {r.name: r for r in cells[game, a]}
        runs_b = {r.name: r for r in cells[game, b]}
        pairs = [(runs_a[seed], runs_b[seed]) for seed in sorted(runs_a.keys() & runs_b.keys())]
        if not pairs:
            continue
        train = [(p[0].summary["train_return"], p[1].summary["train_return"]) for p in pairs]
        evals = [(p[0].summary["eval_return"], p[1].summary["eval_return"]) for p in pairs]
        train_a, train_b = mean_se([t[0] for t in train]), mean_se([t[1] for t in train])
        diff = mean_se([t[1] - t[0] for t in train])
        eval_diff = mean_se([e[1] - e[0] for e in evals])
        all_diffs += [t[1] - t[0] for t in train]
        betas = [v for p in pairs for v in p[1].beta]
        saturated = sum(v in (0.0, 1.0) for v in betas) / max(1, len(betas))
        beta = f"{statistics.fmean(betas):.2f} ({saturated:.0%})" if betas else "-"
        lines.append(
            f"| {game.removeprefix('MiniGrid-')} | {len(pairs)} | {train_a[0]:.2f} | "
            f"{train_b[0]:.2f} | {diff[0]:+.2f} +- {diff[1]:.2f} | "
            f"{eval_diff[0]:+.2f} +- {eval_diff[1]:.2f} | {beta} |"
        )
    if all_diffs:
        m, se = mean_se(all_diffs)
        lines.append(f"| **all pairs** | {len(all_diffs)} | | | {m:+.2f} +- {se:.2f} | | |")
    return "\n".join(lines) + "\n"


def plot_curves(cells: Cells, games, methods, path: Path, suite: str) -> None:
    """A panel per game: each method's training curve, mean +- s.e. over its seeds."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    cols = min(4, len(games))
    rows = math.ceil(len(games) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 3 * rows), squeeze=False, dpi=100)
    for ax, game in zip(axes.flat, games, strict=False):
        for method in methods:
            runs = [r.curve for r in cells[game, method] if r.steps]
            if not runs:
                continue
            grid = np.linspace(0, min(r[0][-1] for r in runs), 50)
            ys = np.array([trailing_mean(r[0], r[1], grid, grid[-1] / 20) for r in runs])
            mean = ys.mean(0)
            se = ys.std(0, ddof=1) / np.sqrt(len(ys)) if len(ys) > 1 else np.zeros_like(mean)
            ax.plot(grid, mean, label=method)
            ax.fill_between(grid, mean - se, mean + se, alpha=0.2)
        ax.set_title(game.removeprefix("MiniGrid-"), fontsize=9)
        ax.set_xlabel("frames")
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(games) :]:
        ax.axis("off")
    axes.flat[0].set_ylabel("training return")
    axes.flat[0].legend(fontsize=7)
    fig.suptitle(
        f"suite {suite}: training return (mean of the last 5 % of frames), mean +- s.e. over seeds"
    )
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def reader_parser(doc: str, records: str = "", todo: str = "") -> argparse.ArgumentParser:
    """The command line of a script that reads a suite's records and writes a page's blocks:
    ``--out`` (the runs), ``--records`` (restored into ``--out`` first) and ``--doc``; with
    ``todo`` (what lacks runs: "the blocks", "the study"), ``--todo`` too."""
    parser = argparse.ArgumentParser(description=doc.splitlines()[0])
    parser.add_argument("--out", default="runs/suites")
    parser.add_argument("--records", default=records, metavar="DIR")
    parser.add_argument("--doc", default="", metavar="MD")
    if todo:
        parser.add_argument(
            "--todo", action="store_true",
            help=f"print, one run a line, the suite.py arguments of every run {todo} lack, in "
            "the page's run order, and write no page (--records are still restored into --out)",
        )  # fmt: skip
    return parser


def write_block(doc: Path, marker: str, text: str) -> None:
    """Put ``text`` between the ``<!-- suite:MARKER -->`` markers of ``doc``."""
    head, tail = split_doc(doc, marker)
    doc.write_text(f"{head}\n{text.strip()}\n{tail}")


def split_doc(doc: Path, suite: str) -> tuple[str, str]:
    """``doc`` up to and including its start marker, and from its end marker on.

    Raises:
        SystemExit: ``doc`` lacks exactly one ``<!-- suite:NAME -->`` ... ``<!-- /suite:NAME
            -->`` pair.
    """
    start, end = f"<!-- suite:{suite} -->", f"<!-- /suite:{suite} -->"
    text = doc.read_text() if doc.is_file() else ""
    if text.count(start) != 1 or text.count(end) != 1 or text.index(start) > text.index(end):
        raise SystemExit(f"--doc {doc}: needs one '{start}' ... '{end}' pair")
    head, rest = text.split(start)
    return head + start, end + rest.split(end, 1)[1]


def update_doc(doc: Path, suite: str, table: str, curves: Path) -> None:
    """Put ``table`` between the ``<!-- suite:NAME -->`` markers of ``doc``; copy the figures.

    The curves (and the performance profiles, where drawn) go next to ``doc`` as
    ``NAME_curves.png`` and ``NAME_profiles.png``. The markers must be there (one pair), so a
    typo cannot write the tables somewhere unseen.
    """
    head, tail = split_doc(doc, suite)
    # the doc has its own section headings: the tables' titles become bold lines
    body = re.sub(r"^### Suite `[^`]+`: (.*)$", r"**\1**", table.strip(), flags=re.M)
    doc.write_text(f"{head}\n{body}\n{tail}")
    shutil.copyfile(curves, doc.parent / f"{suite}_curves.png")
    profiles_png = curves.parent / "profiles.png"
    if profiles_png.is_file():
        shutil.copyfile(profiles_png, doc.parent / f"{suite}_profiles.png")
