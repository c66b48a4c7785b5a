"""Statistics of one run's training curve, and of a handful of numbers: pure functions.

A run's curve is its logged training return (one value per batch that finished an episode)
against frames. What the reports read from it: the trailing mean over 5 % of the budget
(:func:`trailing_mean`, the plotted curve), its mean height (:func:`curve_mean`, the learning
speed), its height at a frame count (:func:`return_at`), the first crossing of a threshold
(:func:`frames_to`) and POPGym's MMER (:func:`max_mean`).
"""

from __future__ import annotations

import math
import statistics

import numpy as np

#: the training return whose first crossing :func:`frames_to` reports per run
THRESHOLD = 0.8
#: the fewest logged returns (one per batch that finished an episode) a curve point's window
#: must hold for :func:`frames_to` to count it
MIN_LOGS = 3


def mean_se(values: list[float]) -> tuple[float, float]:
    """Mean and standard error of the mean (NaN for one value: no spread is known)."""
    values = [v for v in values if not math.isnan(v)]
    if not values:
        return math.nan, math.nan
    se = statistics.stdev(values) / math.sqrt(len(values)) if len(values) > 1 else math.nan
    return statistics.fmean(values), se


def spread_text(values: list[float]) -> str:
    """``"1,014 (980-1,418)"``: the median and range of ``values``; ``"-"`` if there are none."""
    if not values:
        return "-"
    middle = f"{statistics.median(values):,.0f}"
    return middle if len(values) == 1 else f"{middle} ({min(values):,.0f}-{max(values):,.0f})"


def bootstrap_interval(
    values: list[float], resamples: int = 10_000, level: float = 0.95, seed: int = 0
) -> tuple[float, float]:
    """The percentile bootstrap interval of the mean of ``values`` (resampled with replacement)."""
    values = np.asarray(values, dtype=float)
    if len(values) < 2:
        return math.nan, math.nan
    rng = np.random.default_rng(seed)
    means = values[rng.integers(0, len(values), (resamples, len(values)))].mean(axis=1)
    tail = (1 - level) / 2 * 100
    low, high = np.percentile(means, [tail, 100 - tail])
    return float(low), float(high)


def max_mean(steps, values, window: int) -> float:
    """POPGym's MMER of one run: the highest mean of the values logged in a window of frames.

    The windows are ``(0, window]``, ``(window, 2 window]``, ...; a window without a logged
    value is skipped, and the last, partial one counts only if it holds at least half a
    window of frames. NaN without data.
    """
    if not steps:
        return math.nan
    steps, values = np.asarray(steps, dtype=float), np.asarray(values, dtype=float)
    index = np.ceil(steps / window).astype(int) - 1  # window k holds (k window, (k+1) window]
    whole = steps[-1] >= (index[-1] + 0.5) * window
    best = -math.inf
    for k in range(index[-1] + (1 if whole else 0)):
        inside = values[index == k]
        if len(inside):
            best = max(best, float(inside.mean()))
    return best if best > -math.inf else float(values.mean())


def trailing_mean(steps, values, grid, window: float):
    """At each grid point, the mean of the values logged in the ``window`` frames up to it.

    A point with nothing logged in its window takes the last value logged before it (the
    first value before the first log).
    """
    steps, values = np.asarray(steps, dtype=float), np.asarray(values, dtype=float)
    sums = np.concatenate([[0.0], np.cumsum(values)])
    lo, hi = window_bounds(steps, grid, window)
    lo = np.minimum(lo, hi - 1).clip(0)
    hi = np.maximum(hi, lo + 1)
    return (sums[hi] - sums[lo]) / (hi - lo)


def window_bounds(steps, grid, window: float):
    """For each grid point g, the index range ``[lo, hi)`` of the steps in ``(g - window, g]``."""
    return (
        np.searchsorted(steps, grid - window, side="right"),
        np.searchsorted(steps, grid, side="right"),
    )


def curve_mean(steps, values, frames: int, points: int = 50) -> float:
    """The mean height over ``(0, frames]`` of a run's plotted curve (NaN without data).

    The curve is the training return averaged over the last 5 % of the budget
    (:func:`trailing_mean`), read at ``points`` evenly spaced frame counts.
    """
    if not steps:
        return math.nan
    return float(sampled_curve(steps, values, frames, points)[1].mean())


def return_at(steps, values, frames: int) -> float:
    """The height at ``frames`` of the curve of a run whose budget was ``frames``.

    That is the mean training return logged in the ``frames / 20`` frames up to ``frames``
    (:func:`trailing_mean`): what the run would have reported, had it stopped there. NaN
    without data or if the run did not get that far.
    """
    if not steps or steps[-1] < frames - frames / 20:
        return math.nan
    return float(trailing_mean(steps, values, np.array([float(frames)]), frames / 20)[0])


def frames_to(steps, values, frames: int, threshold: float, points: int = 500) -> float | None:
    """The first frame count at which a run's plotted curve reaches ``threshold``.

    NaN if it never does within ``frames``, None if nothing was logged.

    The curve is the one of :func:`curve_mean` (the training return averaged over the last 5 %
    of the budget), read at ``points`` evenly spaced frame counts in ``(0, frames]``: the answer
    is one of them. It is the first crossing; the curve may fall back under afterwards. Points
    before one full window (5 % of the budget) do not count: the first episodes to end are the
    short ones, on most games the lucky successes, so an early curve over-states the return.
    Nor do points whose window holds fewer than :data:`MIN_LOGS` logged returns: with long
    episodes and a small budget (MiniWorld's WallGap, 300 steps, 120k frames) the first full
    window can hold a single batch's return, that of its few lucky episodes.
    """
    if not steps:
        return None
    grid, curve = sampled_curve(steps, values, frames, points)
    lo, hi = window_bounds(steps, grid, frames / 20)
    above = (curve >= threshold) & (grid >= frames / 20 - 1e-9) & (hi - lo >= MIN_LOGS)
    return float(grid[above.argmax()]) if above.any() else math.nan


def sampled_curve(steps, values, frames: int, points: int):
    """The grid of ``points`` frame counts in ``(0, frames]`` and the curve read there."""
    grid = np.linspace(frames / points, frames, points)
    return grid, trailing_mean(steps, values, grid, frames / 20)
