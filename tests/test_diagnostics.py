import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from torchrl_dcrl.diagnostics import (
    GradientNoise,
    ValueSpread,
    advantage_gradient_noise,
    bandit_spreads,
    minigrid_spreads,
    plot_value_violins,
    tiger,
    tiger_spreads,
)
from torchrl_dcrl.diagnostics.gradient_noise import TABLE_HEADER, snr_difference
from torchrl_dcrl.diagnostics.variance import bandit_posterior
from torchrl_dcrl.training import TrainConfig, a2c_defaults, ppo_defaults, train

ROOT = Path(__file__).parents[1]


@pytest.mark.parametrize("beta", [0.2, 0.5, 0.8])
def test_tiger_spreads_match_the_closed_form(beta):
    spreads = tiger_spreads(beta)
    informative = [s for s in spreads if s.oracle_var > 1.0]
    assert len(informative) >= 4 and len(spreads) >= 6
    for s in spreads:
        (b0, b1), (v0, v1) = s.weights, s.oracle_values
        # a two-point distribution: Var = b0 b1 (v0 - v1)^2, independently of the tool's moments
        assert s.oracle_var == pytest.approx(b0 * b1 * (v0 - v1) ** 2, rel=1e-9, abs=1e-9)
        assert s.oracle_mean == pytest.approx(s.history_value, abs=1e-9)  # T1, exact
        assert s.dual_var == pytest.approx((1 - beta) ** 2 * s.oracle_var, rel=1e-9, abs=1e-9)
    for s in informative:
        assert s.ratio == pytest.approx((1 - beta) ** 2, rel=1e-9)  # T2
    start = spreads[0]
    assert start.label == "(start)" and start.history_value == pytest.approx(
        tiger.history_value((), tiger.HORIZON)
    )


def test_value_spread_weights_and_plot(tmp_path):
    spread = ValueSpread("h", [0.0, 1.0, 4.0], [1, 1, 2], history_value=2.0, beta=0.25)
    values, weights = np.array([0.0, 1.0, 4.0]), np.array([0.25, 0.25, 0.5])
    mean = (weights * values).sum()
    assert spread.oracle_mean == pytest.approx(mean)
    assert spread.oracle_var == pytest.approx((weights * (values - mean) ** 2).sum())
    assert list(spread.dual_values) == pytest.approx([0.5, 1.25, 3.5])
    samples = spread.samples(spread.oracle_values, n=8)
    assert sorted(samples.tolist()) == [0, 0, 1, 1, 4, 4, 4, 4]
    assert np.isnan(ValueSpread("flat", [1.0, 1.0], [1, 1], 1.0, 0.5).ratio)
    with pytest.raises(ValueError, match="one positive weight per state"):
        ValueSpread("bad", [1.0, 2.0], [1.0], 1.0, 0.5)
    path = plot_value_violins([spread, *tiger_spreads()[:3]], tmp_path / "v.png", "t")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 10_000


@pytest.fixture(scope="module")
def empty_run(tmp_path_factory):
    log_dir = tmp_path_factory.mktemp("empty_dcrl")
    config = TrainConfig(
        **{
            **a2c_defaults(),
            "env": "MiniGrid-Empty-Random-6x6-v0",
            "algo": "dcrl",
            "beta": 0.3,
            "num_envs": 4,
            "hidden_size": 16,
            "eval_episodes": 0,
            "progress": False,
            "total_frames": 256,
            "log_dir": str(log_dir),
        }
    )
    train(config.validate())
    return log_dir


def test_minigrid_spreads_enumerate_the_states_a_history_allows(empty_run):
    # minigrid_spreads itself raises if a replay departs from the env or loses the true state
    spreads = minigrid_spreads(empty_run, histories=4, episodes=4, seed=1)
    assert len(spreads) == 4
    counts = spreads[0].extra["consistent_state_counts"]
    assert min(counts) >= 1 and max(counts) > 1, "some history must leave the start ambiguous"
    assert [s.extra["states"] for s in spreads] == sorted(
        (s.extra["states"] for s in spreads), reverse=True
    )
    for s in spreads:
        assert len(s.oracle_values) == s.extra["states"] and s.beta == 0.3
        if not np.isnan(s.ratio):
            assert s.ratio == pytest.approx(0.7**2, rel=1e-6)


def _train_briefly(log_dir: Path, env: str, algo: str = "dcrl") -> Path:
    """32 frames of A2C with tiny networks: a run directory with a checkpoint, nothing more."""
    config = TrainConfig(
        **{**a2c_defaults(), "env": env, "algo": algo, "num_envs": 4, "hidden_size": 16,
           "eval_episodes": 0, "progress": False, "total_frames": 32, "log_dir": str(log_dir)}
    )  # fmt: skip
    train(config.validate())
    return log_dir


def test_minigrid_spreads_need_both_critics_on_an_empty_grid(tmp_path):
    with pytest.raises(ValueError, match="Empty grids"):
        minigrid_spreads(_train_briefly(tmp_path, "MiniGrid-DoorKey-5x5-v0"))


def test_fig9_script_writes_both_plots(empty_run, tmp_path):
    result = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "variance_fig9.py"), str(empty_run),
         "--histories", "3", "--episodes", "3", "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert "Tiger POMDP, exact" in result.stdout and "(1-beta)^2" in result.stdout
    for name in ("fig9_minigrid.png", "fig9_tiger.png"):
        assert (tmp_path / name).stat().st_size > 10_000


def test_gradient_noise_matches_a_hand_computation():
    rng = np.random.default_rng(0)
    grads = rng.normal(size=(5, 3)) + np.array([1.0, -2.0, 0.5])
    noise = GradientNoise.of(torch.tensor(grads))
    mean = [sum(row[j] for row in grads) / 5 for j in range(3)]
    spread = sum(sum((row[j] - mean[j]) ** 2 for j in range(3)) for row in grads) / 4
    assert noise.count == 5 and noise.noise == pytest.approx(spread, rel=1e-9)
    assert noise.signal == pytest.approx(sum(m * m for m in mean) - spread / 5, rel=1e-9)
    assert noise.snr == pytest.approx(noise.signal / spread, rel=1e-9)
    other = GradientNoise.of(torch.tensor(-2 * grads))
    assert noise.cosine(other) == pytest.approx(-1.0, abs=1e-9)
    with pytest.raises(ValueError, match="minibatches >= 2"):
        GradientNoise.of(torch.ones(1, 3))


def test_snr_difference_finds_the_less_noisy_of_two_paired_estimators():
    generator = torch.Generator().manual_seed(0)
    signal = torch.tensor([1.0, -1.0, 0.5])
    noise = torch.randn(200, 3, generator=generator)
    quiet, loud = signal + 0.5 * noise, signal + 2.0 * noise  # same minibatches, 4x the noise
    gain, low, high = snr_difference(quiet, loud)
    # SNR = |signal|^2 / (3 sigma^2): 2.25 / 0.75 = 3 against 2.25 / 12 = 0.19
    assert gain == pytest.approx(3 - 2.25 / 12, rel=0.3) and 0 < low < gain < high
    assert snr_difference(loud, quiet)[2] < 0
    with pytest.raises(ValueError, match="one shape"):
        snr_difference(quiet, loud[:10])


def test_advantage_gradient_noise_gives_each_estimator_its_own_advantage(empty_run, monkeypatch):
    # make the oracle's advantage the dual one negated and the standard one tripled: then the
    # oracle's mean gradient must point the opposite way with the same noise, and the standard
    # one's must be exactly 3x the dual's (no standardization in A2C's defaults)
    from torchrl_dcrl.objectives import DualGAE

    forward = DualGAE.forward

    def rigged(self, tensordict, *args, **kwargs):
        out = forward(self, tensordict, *args, **kwargs)
        advantage = out.get("advantage")
        out.set("oracle_advantage", -advantage)
        out.set("standard_advantage", 3 * advantage)
        return out

    monkeypatch.setattr(DualGAE, "forward", rigged)
    result = advantage_gradient_noise(empty_run, batches=3, seed=2)
    g = result.gradients
    assert result.frames == 3 * 4 * 8 and g["dual"].count == 3  # A2C: one minibatch per batch
    assert g["oracle"].cosine(g["dual"]) == pytest.approx(-1.0, abs=1e-6)
    assert g["oracle"].noise == pytest.approx(g["dual"].noise, rel=1e-5)
    assert torch.allclose(g["standard"].mean, 3 * g["dual"].mean, rtol=1e-5, atol=1e-9)
    assert result.correlation == pytest.approx(-1.0, abs=1e-6)
    assert g["dual"].noise > 0 and "| run |" in TABLE_HEADER
    assert result.dual_gain[0] == pytest.approx(0.0, abs=1e-9)  # a sign flip keeps the SNR
    row = result.table_row("r")
    assert row.startswith("| r | ") and row.count("|") == TABLE_HEADER.splitlines()[0].count("|")


def test_advantage_gradient_noise_needs_both_critics(tmp_path):
    with pytest.raises(ValueError, match="does not have both"):
        advantage_gradient_noise(_train_briefly(tmp_path, "MiniGrid-Empty-5x5-v0", "uaac"))


def test_advantage_noise_script_prints_a_row_per_run(tmp_path):
    # PPO, whose minibatch buffer makes TorchRL log an INFO line to stdout
    config = TrainConfig(
        **{**ppo_defaults(steps_per_env=32, minibatch_size=64, epochs=1),
           "env": "MiniGrid-Empty-Random-6x6-v0", "algo": "dcrl", "num_envs": 4,
           "hidden_size": 16, "eval_episodes": 0, "progress": False, "total_frames": 128,
           "log_dir": str(tmp_path)}
    )  # fmt: skip
    train(config.validate())
    result = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "advantage_noise.py"), str(tmp_path),
         "--batches", "2"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert all(line.startswith("|") for line in lines), lines  # a table only: it is redirected
    assert lines[0] == TABLE_HEADER.splitlines()[0] and len(lines) == 3
    assert lines[2].startswith(f"| {tmp_path} | ")


def test_bandit_posterior_counts_each_arms_payouts_from_the_observations():
    arms = 3
    # step 0 follows no pull; then arm 2 paid, arm 0 missed, arm 2 missed, arm 2 paid
    pulls = [(None, None), (2, 1), (0, 0), (2, 0), (2, 1)]
    observations = np.zeros((len(pulls), 2 + arms))
    observations[0, 0] = 1
    for j, (arm, paid) in enumerate(pulls[1:], start=1):
        observations[j, paid] = 1
        observations[j, 2 + arm] = 1
    paid, unpaid = bandit_posterior(observations, arms)
    assert paid.tolist() == [0, 0, 2] and unpaid.tolist() == [1, 0, 1]
    paid, unpaid = bandit_posterior(observations[:1], arms)
    assert paid.tolist() == unpaid.tolist() == [0, 0, 0]
    with pytest.raises(ValueError, match="one pulled arm each"):
        bandit_posterior(observations[:, :4], arms)


def test_bandit_spreads_sample_the_posterior_of_the_history(tmp_path):
    run = tmp_path / "bandit"
    config = TrainConfig(
        **{**a2c_defaults(), "env": "popgym-MultiarmedBanditEasy-v0", "algo": "dcrl",
           "beta": 0.4, "num_envs": 2, "hidden_size": 16, "eval_episodes": 0,
           "progress": False, "total_frames": 32, "log_dir": str(run)}
    )  # fmt: skip
    train(config.validate())
    spreads = bandit_spreads(run, samples=32, steps=(0, 3, 40))
    assert [s.label for s in spreads] == ["t=0", "t=3", "t=40"]
    for s, t in zip(spreads, (0, 3, 40), strict=True):
        assert len(s.oracle_values) == 32 and s.beta == 0.4
        assert s.extra["paid"].sum() + s.extra["unpaid"].sum() == t  # one pull per step
        assert s.oracle_var > 0  # the drawn states differ, and V(h, s) reads them
        assert s.ratio == pytest.approx(0.6**2, rel=1e-6)
        assert s.extra["episode_td_var"] > 0
        # the episode played ends at the last step asked for: no TD error there
        assert ("td_var" in s.extra) == (t < 40) and s.extra.get("td_var", 1.0) > 0
    with pytest.raises(ValueError, match="arm probabilities"):
        bandit_spreads(_train_briefly(tmp_path / "grid", "MiniGrid-Empty-5x5-v0"))
    result = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "variance_fig9.py"), str(run),
         "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert "| t=199 | 256 |" in result.stdout and "MultiarmedBandit (" in result.stdout
    last = next(line for line in result.stdout.splitlines() if line.startswith("| t=199 |"))
    assert last.split(" | ")[-2] == "-"  # no TD error at the episode's last step
    assert (tmp_path / "fig9_bandit.png").stat().st_size > 10_000
