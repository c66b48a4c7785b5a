"""The field's statistics over a suite's games, from rliable (Agarwal et al., NeurIPS 2021).

A suite's scores for one method are a ``(runs, games)`` matrix: one final training return (or
learning speed) per seed and game. Every function here takes such matrices, with the same
seeds in the same order for every method, and answers with a point estimate and a 95 %
interval whose resampling unit it names:

- :func:`aggregates`: the interquartile mean (IQM) and the mean over all runs of all games,
  intervals from rliable's stratified bootstrap (**runs resampled within games**);
- :func:`improvement`: the probability of improvement ``P(X > Y)``, the chance that a run of
  X on a game beats a run of Y on the same game, averaged over the games (rliable's
  ``probability_of_improvement``; runs resampled within games, independently per method);
- :func:`paired_difference`: the mean of ``X - Y`` over (game, seed) pairs, with two
  intervals: runs resampled within games (the uncertainty of these games' results under other
  seeds) and **games and runs** resampled (rliable's ``task_bootstrap``: how far the figure
  holds for other games like these), the one a verdict reads;
- :func:`unpaired_difference`: the difference of two methods' means on one game, each
  method's runs resampled on their own (runs of two methods that share a seed number share
  nothing else, so pairing them by seed would claim a link that is not there);
- :func:`profiles`: performance profiles, the share of runs whose score exceeds each
  threshold, with stratified-bootstrap bands.

Every bootstrap draws from a fixed seed, so a report rebuilds to the byte. A verdict is read
at each of :data:`BOOTSTRAP_SEEDS` (:func:`stable_verdict`), so that it does not rest on one
draw of the bootstrap's own Monte Carlo error.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass

import numpy as np

#: bootstrap resamples of every interval
REPS = 10_000
#: the seed of every bootstrap's random state
SEED = 0
#: the bootstrap seeds a verdict must agree over (issue 40: two verdicts whose intervals ended
#: at +0.000 flipped between seeds, better in 13 and 7 of 20)
BOOTSTRAP_SEEDS = (0, 1, 2, 3, 4)
#: the intervals' coverage
LEVEL = 0.95
#: the percentiles of the bootstrap resamples that bound a LEVEL interval
PERCENTILES = (100 * (1 - LEVEL) / 2, 100 * (1 + LEVEL) / 2)


def _rly():
    import warnings

    from rliable import library, metrics

    # arch (under rliable) warns that its RandomState argument will go; rliable passes one
    warnings.filterwarnings("ignore", "random_state is deprecated", FutureWarning)
    return library, metrics


def _state(seed: int = SEED) -> np.random.RandomState:
    return np.random.RandomState(seed)


@contextlib.contextmanager
def _seeded(seed: int = SEED):
    """numpy's global generator seeded with ``seed`` for the block, then as it was.

    rliable 1.2 draws its resampling indices from ``np.random.choice`` (the global generator),
    whatever ``random_state`` it is given; seeding that makes each interval the same number
    every time, and restoring it leaves the caller's stream alone.
    """
    saved = np.random.get_state()
    np.random.seed(seed)
    try:
        yield
    finally:
        np.random.set_state(saved)


@dataclass(frozen=True)
class Estimate:
    """A point estimate and its interval, and what the interval resampled.

    Examples:
        >>> Estimate(0.2, 0.1, 0.3, "games and runs").text()
        '+0.200 [+0.100, +0.300]'
        >>> Estimate(0.2, 0.1, 0.3, "runs within games").verdict
        'better'
    """

    value: float
    low: float
    high: float
    unit: str

    def text(self, digits: int = 3, sign: bool = True) -> str:
        """``"+0.027 [-0.000, +0.061]"``."""
        f = f"{{:{'+' if sign else ''}.{digits}f}}"
        return f"{f.format(self.value)} [{f.format(self.low)}, {f.format(self.high)}]"

    @property
    def verdict(self) -> str:
        """``better`` if the interval lies above 0, ``worse`` if below, else ``level``."""
        return self.against(0.0)

    def against(self, line: float) -> str:
        """``better`` if the interval lies above ``line``, ``worse`` if below, else ``level``
        (a difference against 0, a probability of improvement against 0.5).

        Examples:
            >>> Estimate(0.6, 0.52, 0.7, "runs within games, per method").against(0.5)
            'better'
        """
        if self.low > line:
            return "better"
        if self.high < line:
            return "worse"
        return "level"


def _check(scores: dict[str, np.ndarray]) -> None:
    shapes = {name: np.shape(s) for name, s in scores.items()}
    if len(set(shapes.values())) != 1 or any(len(s) != 2 for s in shapes.values()):
        raise ValueError(f"score matrices must all be (runs, games) of one shape, got {shapes}")
    if any(s[0] < 2 for s in shapes.values()):
        raise ValueError(f"a bootstrap over runs needs 2 runs per game or more, got {shapes}")


def aggregates(scores: dict[str, np.ndarray]) -> dict[str, dict[str, Estimate]]:
    """``{method: {"IQM": Estimate, "mean": Estimate}}``, runs resampled within games.

    Examples:
        >>> import numpy as np
        >>> x = np.array([[0.0, 0.2, 0.4, 1.0], [0.1, 0.3, 0.5, 0.9]])
        >>> round(aggregates({"a": x})["a"]["IQM"].value, 3)  # the middle half: 0.2 .. 0.5
        0.35
    """
    _check(scores)
    library, metrics = _rly()

    def both(x: np.ndarray) -> np.ndarray:
        return np.array([iqm(x), metrics.aggregate_mean(x)])

    with _seeded():
        points, intervals = library.get_interval_estimates(
            scores, both, reps=REPS, confidence_interval_size=LEVEL, random_state=_state()
        )
    unit = "runs within games"
    return {
        name: {
            label: Estimate(float(points[name][i]), *map(float, intervals[name][:, i]), unit)
            for i, label in enumerate(("IQM", "mean"))
        }
        for name in scores
    }


def iqm(scores: np.ndarray) -> float:
    """The interquartile mean of all runs of all games: rliable's ``aggregate_iqm``, to the bit.

    rliable computes it with ``scipy.stats.trim_mean(scores, 0.25, axis=None)``; this is the
    same partition and the same mean (so the same floating-point sum), without scipy's
    per-call argument handling, which took 0.2 ms of each of a bootstrap's 10,000 calls. A
    test checks the two agree bit for bit. The agreement holds for what reaches it here,
    finite scores as float64 (:func:`aggregates` takes the reports' score matrices, which
    hold no NaN); scipy keeps float32 as float32 and lets a NaN through.

    Examples:
        >>> import numpy as np
        >>> iqm(np.array([[0.0, 0.2, 0.4, 1.0], [0.1, 0.3, 0.5, 0.9]]))  # 0.2, 0.3, 0.4, 0.5
        0.35
    """
    flat = np.asarray(scores, dtype=float).ravel()
    low = int(0.25 * flat.size)  # trim_mean rounds the cut down
    high = flat.size - low
    return float(np.mean(np.partition(flat, (low, high - 1))[low:high]))


def probability_of_improvement(x: np.ndarray, y: np.ndarray) -> float:
    """``P(X > Y)`` averaged over the games, ties counting a half: rliable's metric, vectorized.

    ``rliable.metrics.probability_of_improvement`` computes the same (a Mann-Whitney U per
    game, divided by the pairs) with one scipy call per game; inside a bootstrap of 10,000
    resamples of 27 games that took five minutes here, this takes a second. A test checks the
    two agree.

    Examples:
        >>> import numpy as np
        >>> probability_of_improvement(np.array([[1.0], [2.0]]), np.array([[0.0], [2.0]]))
        0.625
    """
    wins = x[:, None, :] > y[None, :, :]  # [runs of x, runs of y, games]
    ties = x[:, None, :] == y[None, :, :]
    return float((wins + 0.5 * ties).mean(axis=(0, 1)).mean())


def improvement(x: np.ndarray, y: np.ndarray, seed: int = SEED) -> Estimate:
    """``P(X > Y)`` of two ``(runs, games)`` matrices (ties count a half), with its interval.

    The interval is rliable's stratified bootstrap, each method's runs resampled within each
    game independently (``StratifiedIndependentBootstrap``).

    Examples:
        >>> import numpy as np
        >>> x, y = np.array([[1.0, 0.5], [1.0, 0.5]]), np.array([[0.0, 0.5], [0.0, 0.5]])
        >>> improvement(x, y).value  # game 1: X always wins, game 2: always a tie
        0.75
    """
    _check({"x": x, "y": y})
    library, _ = _rly()
    with _seeded(seed):
        points, intervals = library.get_interval_estimates(
            {"pair": (np.asarray(x, dtype=float), np.asarray(y, dtype=float))},
            probability_of_improvement,
            reps=REPS,
            confidence_interval_size=LEVEL,
            random_state=_state(seed),
        )
    low, high = (float(v) for v in np.ravel(intervals["pair"]))
    return Estimate(float(points["pair"]), low, high, "runs within games, per method")


def improvement_across_games(x: np.ndarray, y: np.ndarray, seed: int = SEED) -> Estimate:
    """``P(X > Y)`` with **games and runs** resampled: how far it holds for games like these.

    rliable resamples a pair of methods' runs within games only
    (``StratifiedIndependentBootstrap`` takes no ``task_bootstrap``), so this is the
    bootstrap rliable's ``task_bootstrap`` does for one matrix, for a pair: each resample draws
    the games with replacement, then, within each drawn game, each method's runs with
    replacement on their own; the interval is the resamples' 2.5 and 97.5 percentiles of
    :func:`probability_of_improvement`.

    Examples:
        >>> import numpy as np
        >>> x = np.array([[1.0, 0.0], [1.0, 0.0]])  # wins game 1, loses game 2
        >>> p = improvement_across_games(x, np.full((2, 2), 0.5))
        >>> p.value, p.low, p.high  # resampled games: none, one or both of them won
        (0.5, 0.0, 1.0)
    """
    _check({"x": x, "y": y})
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    runs, games = x.shape
    rng = np.random.RandomState(seed)
    drawn = rng.randint(games, size=(REPS, games))  # games, with replacement
    rx = rng.randint(runs, size=(REPS, runs, games))  # each method's runs, on their own
    ry = rng.randint(runs, size=(REPS, runs, games))
    xs = x[rx, drawn[:, None, :]]  # [REPS, runs, games]
    ys = y[ry, drawn[:, None, :]]
    wins = xs[:, :, None, :] > ys[:, None, :, :]  # [REPS, runs of x, runs of y, games]
    ties = xs[:, :, None, :] == ys[:, None, :, :]
    draws = (wins + 0.5 * ties).mean(axis=(1, 2, 3))
    low, high = np.percentile(draws, PERCENTILES)
    return Estimate(probability_of_improvement(x, y), float(low), float(high), "games and runs")


def unpaired_difference(x: np.ndarray, y: np.ndarray, seed: int = SEED) -> Estimate:
    """``mean(x) - mean(y)`` of two ``(runs, games)`` matrices, each method's runs resampled
    within each game on their own (rliable's ``StratifiedIndependentBootstrap``).

    Examples:
        >>> import numpy as np
        >>> x, y = np.array([[1.0], [3.0]]), np.array([[0.0], [0.0]])
        >>> d = unpaired_difference(x, y)
        >>> d.value, d.low, d.high  # y has no spread: the interval is x's alone
        (2.0, 1.0, 3.0)
    """
    _check({"x": x, "y": y})
    library, _ = _rly()
    with _seeded(seed):
        points, intervals = library.get_interval_estimates(
            {"pair": (np.asarray(x, dtype=float), np.asarray(y, dtype=float))},
            lambda a, b: float(a.mean() - b.mean()),
            reps=REPS,
            confidence_interval_size=LEVEL,
            random_state=_state(seed),
        )
    low, high = (float(v) for v in np.ravel(intervals["pair"]))
    return Estimate(float(points["pair"]), low, high, "runs within games, per method")


def stable_verdict(estimates: list[Estimate], line: float) -> str:
    """One verdict from the same estimate at several bootstrap seeds (:data:`BOOTSTRAP_SEEDS`).

    ``better`` (``worse``) only where every seed's interval lies above (below) ``line``;
    ``level`` where none does; ``level (unstable)`` where the seeds disagree, a result at the
    edge of its interval that one bootstrap draw would call either way.

    Examples:
        >>> e = lambda low, high: Estimate(0.6, low, high, "runs within games")
        >>> stable_verdict([e(0.51, 0.7), e(0.52, 0.7)], 0.5)
        'better'
        >>> stable_verdict([e(0.51, 0.7), e(0.49, 0.7)], 0.5)
        'level (unstable)'
    """
    verdicts = {e.against(line) for e in estimates}
    if len(verdicts) == 1:
        return verdicts.pop()
    return "level (unstable)"


def paired_difference(x: np.ndarray, y: np.ndarray, seed: int = SEED) -> tuple[Estimate, Estimate]:
    """The mean of ``x - y`` over (seed, game) pairs: (runs within games, games and runs).

    Row k of ``x`` and of ``y`` is seed k: the pairs share their envs' seeds.

    Examples:
        >>> import numpy as np
        >>> x = np.array([[0.5, 0.0], [0.5, 0.0]])
        >>> within, across = paired_difference(x, np.zeros_like(x))
        >>> (within.value, within.low, within.high)  # no spread within a game
        (0.25, 0.25, 0.25)
        >>> across.low < 0.25 < across.high or (across.low, across.high)
        True
    """
    _check({"x": x, "y": y})
    library, metrics = _rly()
    diff = {"diff": np.asarray(x, dtype=float) - np.asarray(y, dtype=float)}
    out = []
    for task_bootstrap, unit in ((False, "runs within games"), (True, "games and runs")):
        with _seeded(seed):
            points, intervals = library.get_interval_estimates(
                diff,
                lambda d: np.array([metrics.aggregate_mean(d)]),
                task_bootstrap=task_bootstrap,
                reps=REPS,
                confidence_interval_size=LEVEL,
                random_state=_state(seed),
            )
        low, high = (float(v) for v in intervals["diff"][:, 0])
        out.append(Estimate(float(points["diff"][0]), low, high, unit))
    return out[0], out[1]


def profiles(
    scores: dict[str, np.ndarray], thresholds: np.ndarray
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Performance profiles: per method, the share of runs above each threshold, and its band.

    ``profiles[m][k]`` is the share of ``m``'s runs (over every game) whose score exceeds
    ``thresholds[k]``, rliable's run-score distribution; ``bands[m]`` is ``(2, K)``, its 95 %
    band from the stratified bootstrap (runs resampled within games).

    Examples:
        >>> import numpy as np
        >>> curve, _ = profiles({"a": np.array([[0.1, 0.9], [0.3, 0.7]])}, np.array([0.5]))
        >>> curve["a"].tolist()
        [0.5]
    """
    _check(scores)
    library, _ = _rly()
    thresholds = np.asarray(thresholds, dtype=float)

    def share_above(x: np.ndarray) -> np.ndarray:
        return (x[..., None] > thresholds).mean(axis=(0, 1))

    with _seeded():
        return library.get_interval_estimates(
            scores, share_above, reps=REPS, confidence_interval_size=LEVEL, random_state=_state()
        )
