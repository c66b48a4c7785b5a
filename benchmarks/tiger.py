"""Issue 40 part 4, the Tiger dial: does DCRL's margin over UAAC grow with Var_{s|h} V(h, s)?

    python benchmarks/suite.py --suite pays_tiger --seeds 0,1,2,3,4 --out runs/suites \
        --records benchmarks/records
    python benchmarks/tiger.py --measure --out runs/suites --records benchmarks/records
    python benchmarks/tiger.py --records benchmarks/records --doc docs/results/when_dcrl_pays.md

``--measure`` reads each finished run's checkpoint (so it runs where ``runs/`` is, after the
suite): the exact ``Var_{s|h}[V(h, s)]`` of its final policy (``diagnostics.tiger_spread``)
and, for a DCRL run, the actor-gradient noise of the three advantages its critics form on the
same frames (``diagnostics.advantage_gradient_noise``: the oracle one is UAAC's estimator, the
dual one DCRL's). Each run's figures go to ``<records>/pays_tiger/<game>/<method>/seed<k>/
exact.json``. The report reads the records only: per accuracy, the exact spread, each method's
final training return, DCRL minus UAAC (runs resampled within the accuracy), the dual
estimator's SNR minus the oracle's, and the least-squares slope of DCRL minus UAAC over the
exact spread, between the page's ``<!-- suite:pays_tiger -->`` markers.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from aggregate import BOOTSTRAP_SEEDS, PERCENTILES, Estimate, stable_verdict
from pays import _cell_means, incomplete, score_runs, slope_over
from records import load_cells, restore
from report import reader_parser, split_doc, write_block
from suites import DEFAULT_VIEW, SUITES, TIGER_ACCURACIES

SUITE = "pays_tiger"
#: the seeds every cell needs before the report is drawn (the page: 5 seeds)
TIGER_SEEDS = (0, 1, 2, 3, 4)
EXACT = "exact.json"


def measure_run(run_dir: Path) -> dict:
    """The exact spread of a finished run's final policy, and for a two-critic run the
    gradient noise of each advantage (needs the run's checkpoint)."""
    import torch

    from torchrl_dcrl.deploy import ActorStep
    from torchrl_dcrl.diagnostics import advantage_gradient_noise
    from torchrl_dcrl.diagnostics.tiger_spread import actor_table, exact_spread
    from torchrl_dcrl.envs.tiger import tiger_accuracy
    from torchrl_dcrl.training import load_trained_actor
    from torchrl_dcrl.training.agent import CRITIC_KINDS

    actor, config, _ = load_trained_actor(str(run_dir))
    table = actor_table(ActorStep(actor), max_steps=8)
    spread = exact_spread(table, tiger_accuracy(config.env), 8, config.gamma)
    out = {"spread": spread.spread, "value": spread.value, "steps": spread.steps}
    if CRITIC_KINDS[config.algo] == ("hs", "h"):  # V(h, s) and V(h): all three advantages
        torch.manual_seed(0)
        noise = advantage_gradient_noise(run_dir, batches=8, seed=0)
        out["snr"] = {kind: g.snr for kind, g in noise.gradients.items()}
        out["snr_dual_minus_oracle"] = list(noise.dual_gain)
    return out


def measure(out: Path, records: Path, name: str = SUITE) -> int:
    """:func:`measure_run` on every finished run of the suite that has no figures yet; the count."""
    done = 0
    suite = SUITES[name]
    for game in suite.games:
        for method in suite.methods:
            for summary in sorted((out / name / game / method).glob("seed*/summary.json")):
                target = records / name / game / method / summary.parent.name / EXACT
                if target.is_file() or not (summary.parent / "checkpoint.pt").is_file():
                    continue
                figures = measure_run(summary.parent)
                target.parent.mkdir(parents=True, exist_ok=True)
                target.write_text(json.dumps(figures, indent=2) + "\n")
                done += 1
                print(f"{game} {method} {summary.parent.name}: spread {figures['spread']:.4f}")
    return done


def _figures(records: Path, game: str, method: str, name: str = SUITE) -> dict[int, dict]:
    cell = records / name / game / method
    return {
        int(p.parent.name.removeprefix("seed")): json.loads(p.read_text())
        for p in cell.glob(f"seed*/{EXACT}")
    }


def _level_draws(per_level: list[np.ndarray], seed: int) -> np.ndarray:
    """``[reps, levels, cells]``: each level's cell means on resamples of that level's runs
    alone, the levels kept (one game per level, runs resampled within it).

    Examples:
        >>> levels = [np.array([[1.0, 1.0], [0.0, 0.0]]), np.array([[0.0, 1.0], [0.5, 0.5]])]
        >>> draws = _level_draws(levels, seed=0)
        >>> draws.shape[1:], float(draws[:, 0, 0].min()), float(draws[:, 1, 1].max())
        ((2, 2), 1.0, 0.5)
    """
    return np.stack([_cell_means([g], seed, games_resampled=False) for g in per_level], axis=1)


def report(out: Path, records: Path, name: str = SUITE) -> str:
    """The generated block (a sentence while runs or figures are missing)."""
    suite = SUITES[name]
    cells = load_cells(out, name, suite.games, list(suite.methods), suite.frames, DEFAULT_VIEW)
    seeds = {g: TIGER_SEEDS for g in suite.games}
    keys = ["dcrl", "uaac"]
    if lacking := incomplete(cells, seeds, keys):
        return f"Not run yet: {len(lacking)} cells lack seeds (first: {lacking[0]})."
    figures = {(g, m): _figures(records, g, m, name) for g in suite.games for m in keys}
    if lacking := [f"{g}/{m}" for (g, m), f in figures.items() if set(f) < set(TIGER_SEEDS)]:
        return f"Runs done, not measured yet (`--measure`): {', '.join(lacking)}."
    per_game = score_runs(cells, seeds, keys)  # per accuracy: [dcrl, uaac] x seeds
    spread = np.array(
        [
            np.mean([figures[g, m][s]["spread"] for m in keys for s in TIGER_SEEDS])
            for g in suite.games
        ]
    )
    point = np.array([g.mean(axis=1) for g in per_game])  # [levels, 2]
    diffs, slopes = [], []
    for seed in BOOTSTRAP_SEEDS:
        draws = _level_draws(per_game, seed)  # [reps, levels, 2]
        d = draws[..., 0] - draws[..., 1]
        diffs.append(np.percentile(d, PERCENTILES, axis=0))  # [2, levels]
        low, high = np.percentile(slope_over(spread, d), PERCENTILES)
        slopes.append(
            Estimate(float(slope_over(spread, point[:, 0] - point[:, 1])), low, high, "runs")
        )
    lines = [
        "| accuracy | exact Var_{s\\|h} V(h, s), mean of the runs | DCRL | UAAC | DCRL minus UAAC "
        "(runs resampled) | SNR dual minus oracle, DCRL's runs |",
        "|---|---|---|---|---|---|",
    ]
    for i, (game, accuracy) in enumerate(zip(suite.games, TIGER_ACCURACIES, strict=True)):
        d = [Estimate(point[i, 0] - point[i, 1], iv[0, i], iv[1, i], "runs") for iv in diffs]
        snr = np.mean([figures[game, "dcrl"][s]["snr_dual_minus_oracle"][0] for s in TIGER_SEEDS])
        lines.append(
            f"| {accuracy} | {spread[i]:.4f} | {point[i, 0]:.3f} | {point[i, 1]:.3f} | "
            f"{d[0].text()} **{stable_verdict(d, 0.0)}** | {snr:+.4f} |"
        )
    lows = [e.low for e in slopes]
    lines += [
        "",
        f"Slope of DCRL minus UAAC over the exact spread: {slopes[0].text()} (lower ends "
        f"{min(lows):+.3f} to {max(lows):+.3f} over bootstrap seeds "
        f"{BOOTSTRAP_SEEDS[0]}-{BOOTSTRAP_SEEDS[-1]}): **{stable_verdict(slopes, 0.0)}**.",
    ]
    return "\n".join(lines)


#: the diagnosis' methods: the pair, and the one-change cell (DCRL without the clip)
DIAGNOSIS = ("dcrl", "dcrl_noclip", "uaac")


def diagnosis(out: Path, records: Path, name: str = SUITE) -> str:
    """The diagnosis block: per accuracy and method, the mean final training return and, from
    the exact figures of each run's final policy, its expected episode length and spread; then
    inside the runs over their second half (``benchmarks/inside.py``'s table: entropy, each
    critic's explained variance of the Monte-Carlo returns, saturation)."""
    from inside import table as inside_table

    suite = SUITES[name]
    cells = load_cells(out, name, suite.games, list(DIAGNOSIS), suite.frames, DEFAULT_VIEW)
    lines = [
        "| accuracy | method | runs | final training return | value of the final policy, exact "
        "| steps an episode, exact | exact Var_{s\\|h} V(h, s) |",
        "|---|---|---|---|---|---|---|",
    ]
    for game, accuracy in zip(suite.games, TIGER_ACCURACIES, strict=True):
        for method in DIAGNOSIS:
            runs = [r.summary["train_return"] for r in cells[game, method]]
            figures = list(_figures(records, game, method, name).values())
            if not runs or not figures:
                continue
            steps = np.mean([f["steps"] for f in figures])
            spread = np.mean([f["spread"] for f in figures])
            value = np.mean([f.get("value", np.nan) for f in figures])
            lines.append(
                f"| {accuracy} | {method} | {len(runs)} | {np.mean(runs):.3f} | {value:.3f} "
                f"| {steps:.2f} | {spread:.3f} |"
            )
    # the one change: DCRL without the clip minus DCRL, runs resampled within each accuracy
    pair = ["dcrl_noclip", "dcrl"]
    seeds = {g: TIGER_SEEDS for g in suite.games}
    if not incomplete(cells, seeds, pair):
        lines += [
            "",
            "| accuracy | `dcrl_noclip` minus `dcrl`, final training return (runs resampled) |",
            "|---|---|",
        ]
        per_level = score_runs(cells, seeds, pair)
        draws = [_level_draws(per_level, seed) for seed in BOOTSTRAP_SEEDS]  # [reps, levels, 2]
        for i, (runs, accuracy) in enumerate(zip(per_level, TIGER_ACCURACIES, strict=True)):
            point = float(runs[0].mean() - runs[1].mean())
            found = []
            for d in draws:
                low, high = np.percentile(d[:, i, 0] - d[:, i, 1], PERCENTILES)
                found.append(Estimate(point, float(low), float(high), "runs"))
            lines.append(f"| {accuracy} | {found[0].text()} **{stable_verdict(found, 0.0)}** |")
    half = suite.frames // 2
    inside = inside_table(out / name, suite.games, list(DIAGNOSIS), half, suite.frames)
    return "\n".join(
        [
            *lines,
            "",
            f"Inside the runs, frames {half:,}-{suite.frames:,} (`inside.py`):",
            "",
            inside,
        ]
    )


def main() -> None:
    parser = reader_parser(__doc__, records="benchmarks/records")
    parser.add_argument("--measure", action="store_true", help="measure the runs in --out first")
    parser.add_argument(
        "--suite", default=SUITE, choices=[SUITE, f"{SUITE}_3e4"],
        help="the pre-registered study, or its check at 3e4 frames (not part of the rule)",
    )  # fmt: skip
    args = parser.parse_args()
    out, records, name = Path(args.out), Path(args.records), args.suite
    if args.measure:
        print(f"measured {measure(out, records, name)} runs")
    suite = SUITES[name]
    restore(records, out, name, suite.games, list(suite.methods), suite.frames, DEFAULT_VIEW)
    if args.doc:
        split_doc(Path(args.doc), f"{name}_diagnosis")  # a bad --doc fails now
    text, inside = report(out, records, name), diagnosis(out, records, name)
    print(text, inside, sep="\n\n")
    if args.doc:
        write_block(Path(args.doc), name, text)
        write_block(Path(args.doc), f"{name}_diagnosis", inside)


if __name__ == "__main__":
    main()
