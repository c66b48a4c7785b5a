"""benchmarks/aggregate.py against hand computations: rliable's statistics as reports use them."""

import importlib
import itertools
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).parents[1]


@pytest.fixture(scope="module")
def aggregate():
    sys.path.insert(0, str(ROOT / "benchmarks"))
    module = importlib.import_module("aggregate")
    reps, module.REPS = module.REPS, 2_000  # enough for the tolerances below, 5x faster
    try:
        yield module
    finally:
        module.REPS = reps
        sys.path.remove(str(ROOT / "benchmarks"))


def test_iqm_is_the_mean_of_the_middle_half_of_all_runs(aggregate):
    rng = np.random.default_rng(0)
    scores = rng.uniform(size=(8, 5))  # 40 runs: the IQM averages the 20 in the middle
    middle = np.sort(scores.ravel())[10:30]
    out = aggregate.aggregates({"a": scores})["a"]
    assert out["IQM"].value == pytest.approx(middle.mean())
    assert out["mean"].value == pytest.approx(scores.mean())
    assert out["IQM"].low < out["IQM"].value < out["IQM"].high
    assert out["mean"].unit == "runs within games"


def test_probability_of_improvement_counts_wins_and_half_ties_per_game(aggregate):
    x = np.array([[1.0, 5.0], [2.0, 6.0], [3.0, 7.0]])
    y = np.array([[0.0, 1.0], [2.0, 2.0], [4.0, 3.0]])

    def by_hand(a, b):  # every pair of runs of one game: a win 1, a tie 1/2
        return np.mean(
            [
                np.mean([(u > v) + 0.5 * (u == v) for u, v in itertools.product(a[:, g], b[:, g])])
                for g in range(a.shape[1])
            ]
        )

    # game 1: 1>0, 2>0, 3>0, 3>2 and the tie 2=2 of 9 pairs: 4.5 / 9; game 2: 9 / 9
    assert by_hand(x, y) == pytest.approx(0.75)
    estimate = aggregate.improvement(x, y)
    assert estimate.value == pytest.approx(0.75)
    assert estimate.low <= 0.75 <= estimate.high <= 1.0
    assert aggregate.improvement(y, x).value == pytest.approx(0.25)
    assert aggregate.improvement(x, x).value == pytest.approx(0.5)


def test_the_vectorized_probability_of_improvement_is_rliables(aggregate):
    from rliable import metrics

    rng = np.random.default_rng(3)
    x = rng.integers(0, 4, size=(5, 9)).astype(float)  # small integers: many ties
    y = rng.integers(0, 4, size=(4, 9)).astype(float)
    y[:, 0] = x[:4, 0]  # a game where both hold the same runs
    assert aggregate.probability_of_improvement(x, y) == pytest.approx(
        metrics.probability_of_improvement(x, y)
    )
    x, y = rng.normal(size=(5, 27)), rng.normal(size=(5, 27))
    assert aggregate.probability_of_improvement(x, y) == pytest.approx(
        metrics.probability_of_improvement(x, y)
    )


def test_the_iqm_is_rliables_to_the_bit_and_the_middle_half_by_hand(aggregate):
    from rliable import metrics

    rng = np.random.default_rng(4)
    for _ in range(300):  # shapes whose quarter is and is not whole; ties from rounding
        x = rng.uniform(size=(rng.integers(2, 11), rng.integers(1, 28)))
        x = np.round(x, 1) if rng.random() < 0.5 else x
        assert aggregate.iqm(x) == metrics.aggregate_iqm(x)  # the same bits: pages rebuild
    # 2 x 3 = 6 runs: int(1.5) = 1 cut from each end, the middle four by hand
    x = np.array([[5.0, 1.0, 3.0], [0.0, 4.0, 2.0]])
    assert aggregate.iqm(x) == pytest.approx((1.0 + 2.0 + 3.0 + 4.0) / 4)


def test_paired_difference_within_games_matches_the_normal_interval_of_the_mean(aggregate):
    rng = np.random.default_rng(1)
    d = rng.normal(0.3, 1.0, size=(400, 1))  # one game, 400 seeds
    within, _ = aggregate.paired_difference(d, np.zeros_like(d))
    half = 1.96 * d.std(ddof=1) / np.sqrt(len(d))
    assert within.value == pytest.approx(d.mean())
    assert within.low == pytest.approx(d.mean() - half, abs=0.02)
    assert within.high == pytest.approx(d.mean() + half, abs=0.02)


def test_paired_difference_across_games_widens_with_the_spread_between_games(aggregate):
    rng = np.random.default_rng(2)
    per_game = rng.normal(0.1, 0.5, size=300)  # each game's difference, the same for its seeds
    x = np.tile(per_game, (3, 1))
    within, across = aggregate.paired_difference(x, np.zeros_like(x))
    # no spread within a game: resampling seeds leaves the mean where it is
    assert (within.low, within.high) == pytest.approx((per_game.mean(), per_game.mean()))
    # resampling games: the normal interval of the mean of 300 game differences
    half = 1.96 * per_game.std(ddof=1) / np.sqrt(len(per_game))
    assert across.low == pytest.approx(per_game.mean() - half, abs=0.01)
    assert across.high == pytest.approx(per_game.mean() + half, abs=0.01)
    assert across.unit == "games and runs"


def test_a_verdict_reads_the_interval_against_zero(aggregate):
    estimate = aggregate.Estimate
    assert estimate(0.1, 0.01, 0.2, "u").verdict == "better"
    assert estimate(-0.1, -0.2, -0.01, "u").verdict == "worse"
    assert estimate(0.1, -0.01, 0.2, "u").verdict == "level"
    assert estimate(0.027, -0.0004, 0.061, "u").text() == "+0.027 [-0.000, +0.061]"


def test_profiles_are_the_share_of_runs_above_each_threshold(aggregate):
    scores = np.array([[0.1, 0.9, 0.5], [0.3, 0.7, 0.5]])
    thresholds = np.array([0.0, 0.2, 0.5, 0.8])
    curve, bands = aggregate.profiles({"a": scores}, thresholds)
    by_hand = [(scores > t).mean() for t in thresholds]  # 6/6, 5/6, 2/6 (0.5 is not above), 1/6
    np.testing.assert_allclose(curve["a"], by_hand)
    assert bands["a"].shape == (2, 4)


def test_score_matrices_must_match_and_hold_two_runs_per_game(aggregate):
    with pytest.raises(ValueError, match="one shape"):
        aggregate.aggregates({"a": np.zeros((3, 2)), "b": np.zeros((3, 3))})
    with pytest.raises(ValueError, match="2 runs per game"):
        aggregate.improvement(np.zeros((1, 2)), np.zeros((1, 2)))


def test_every_interval_is_the_same_number_each_time_and_leaves_numpys_stream_alone(aggregate):
    rng = np.random.default_rng(4)
    x, y = rng.normal(size=(3, 6)), rng.normal(size=(3, 6))
    np.random.seed(7)
    expected_draw = np.random.rand()
    np.random.seed(7)
    first = (aggregate.paired_difference(x, y), aggregate.improvement(x, y))
    assert np.random.rand() == expected_draw  # the caller's global stream is where it was
    again = (aggregate.paired_difference(x, y), aggregate.improvement(x, y))
    assert first == again  # a report rebuilds to the byte
