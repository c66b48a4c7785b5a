import math

import pytest
import torch
from reference import loop_dual, loop_gae
from test_value import precomputed_batch

from torchrl_dcrl import DualCriticLoss, DualGAE
from torchrl_dcrl.objectives import AdaptiveBeta, ConstantBeta, CosineBeta, LinearBeta
from torchrl_dcrl.training import TrainConfig, a2c_defaults, train
from torchrl_dcrl.training.plotting import read_scalar


def test_frame_schedules_follow_their_formulas():
    linear, cosine = LinearBeta(0.2, 0.8, 1000), CosineBeta(0.2, 0.8, 1000)
    for f in (0, 1, 137, 500, 999, 1000, 4000):
        p = min(1.0, f / 1000)
        assert linear(f) == pytest.approx(0.2 + 0.6 * p)
        assert cosine(f) == pytest.approx(0.2 + 0.6 * (1 - math.cos(math.pi * p)) / 2)
    assert ConstantBeta(0.3)(10**9) == 0.3
    assert float(cosine.value) == pytest.approx(0.8)  # the last value returned is kept
    for bad in (lambda: LinearBeta(-0.1, 1, 10), lambda: CosineBeta(0, 1, 0)):
        with pytest.raises(ValueError, match="start|frames"):
            bad()


def _estimates(n, sx, sy, rho, seed=0):
    g = torch.Generator().manual_seed(seed)
    a = 3.0 * torch.randn(n, generator=g, dtype=torch.float64)  # a wide spread of advantages
    z1, z2 = torch.randn(2, n, generator=g, dtype=torch.float64)
    ex = sx * z1
    ey = sy * (rho * z1 + math.sqrt(1 - rho**2) * z2)
    return a, a + ex, a + ey


@pytest.mark.parametrize(("sx", "sy", "rho"), [(0.5, 1.0, 0.0), (1.0, 0.5, 0.3), (1.0, 1.0, -0.4)])
def test_adaptive_beta_is_the_minimum_variance_weight(sx, sy, rho):
    a, x, y = _estimates(200_000, sx, sy, rho)
    beta = AdaptiveBeta(momentum=0.0)(0, x, y)
    # closed form for errors of std sx, sy and correlation rho
    closed = (sx**2 - rho * sx * sy) / (sx**2 + sy**2 - 2 * rho * sx * sy)
    assert beta == pytest.approx(closed, abs=0.01)
    # and a brute-force search of the error variance, which knows the true advantage
    grid = torch.linspace(0, 1, 1001, dtype=torch.float64)
    errors = torch.stack([((1 - b) * x + b * y - a).var() for b in grid])
    assert beta == pytest.approx(float(grid[errors.argmin()]), abs=0.01)


def test_adaptive_beta_smooths_clips_and_keeps_its_value_when_the_estimates_agree():
    _, x1, y1 = _estimates(1000, 0.5, 1.0, 0.0, seed=1)
    _, x2, y2 = _estimates(1000, 1.0, 0.3, 0.0, seed=2)

    def moments(x, y):
        x, d = x - x.mean(), (x - y) - (x - y).mean()
        return float((x * d).mean()), float((d * d).mean())

    (c1, v1), (c2, v2) = moments(x1, y1), moments(x2, y2)
    rule = AdaptiveBeta(momentum=0.75)
    assert rule(0, x1, y1) == pytest.approx(c1 / v1)  # the first batch as it is
    assert rule(0, x2, y2) == pytest.approx((0.75 * c1 + 0.25 * c2) / (0.75 * v1 + 0.25 * v2))
    clipped = AdaptiveBeta(low=0.3, high=0.4, momentum=0.0)
    assert clipped(0, x1, y1) == 0.3 and clipped(0, x2, y2) == 0.4
    same = AdaptiveBeta(initial=0.6)
    assert same(0, x1, x1) == 0.6
    with pytest.raises(ValueError, match="momentum"):
        AdaptiveBeta(momentum=1.0)
    with pytest.raises(ValueError, match="low"):
        AdaptiveBeta(low=0.8, high=0.2)


@pytest.mark.parametrize("clip_beta", [True, False])
def test_dual_gae_applies_the_adaptive_beta_with_the_clip_on_top(clip_beta):
    data = precomputed_batch()
    rule = AdaptiveBeta(momentum=0.0)
    DualGAE(gamma=0.9, lmbda=0.8, beta=rule, clip_beta=clip_beta)(data)
    nxt = data["next"]
    a_orc, _ = loop_gae(0.9, 0.8, data["oracle_value"], nxt["oracle_value"], nxt["reward"],
                        nxt["done"], nxt["terminated"])  # fmt: skip
    a_std, _ = loop_gae(0.9, 0.8, data["standard_value"], nxt["standard_value"], nxt["reward"],
                        nxt["done"], nxt["terminated"])  # fmt: skip
    x, d = a_orc.flatten(), (a_orc - a_std).flatten()
    x, d = x - x.mean(), d - d.mean()
    expected_beta = min(1.0, max(0.0, float((x * d).mean() / (d * d).mean())))
    assert float(rule.value) == pytest.approx(expected_beta, abs=1e-5)
    ref = loop_dual(0.9, 0.8, expected_beta, data["oracle_value"], nxt["oracle_value"],
                    data["standard_value"], nxt["standard_value"], nxt["reward"], nxt["done"],
                    nxt["terminated"], clip_beta)  # fmt: skip
    torch.testing.assert_close(data["advantage"].double(), ref["advantage"], atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(data["dual_beta"].double(), ref["beta"], atol=1e-6, rtol=0)
    if clip_beta:  # the clip: beta only where A_std > 0
        assert set(data["dual_beta"][a_std <= 0].tolist()) == {0.0}


def test_dual_gae_follows_a_frame_schedule_and_saves_it():
    estimator = DualGAE(gamma=0.9, lmbda=0.8, beta=LinearBeta(0.0, 1.0, 1000))
    for frames, beta in [(0, 0.0), (250, 0.25), (2000, 1.0)]:
        estimator.set_frames(frames)
        data = precomputed_batch()
        estimator(data)
        assert float(estimator.beta) == pytest.approx(beta)
        assert data["dual_beta"].max() == pytest.approx(beta)
    with pytest.raises(ValueError, match="schedule"):
        estimator.set_beta(0.5)
    with pytest.raises(ValueError, match="frames"):
        estimator.set_frames(-1)
    rule = AdaptiveBeta(momentum=0.9)
    saved = DualGAE(gamma=0.9, lmbda=0.8, beta=rule)
    saved(precomputed_batch(seed=1))
    restored_rule = AdaptiveBeta(momentum=0.9)
    restored = DualGAE(gamma=0.9, lmbda=0.8, beta=restored_rule)
    restored.load_state_dict(saved.state_dict())
    assert "schedule.cov" in saved.state_dict()
    a, b = precomputed_batch(seed=2), precomputed_batch(seed=2)
    saved(a)
    restored(b)  # the same moments carried over: the same beta
    assert float(restored.beta) == pytest.approx(float(saved.beta))
    torch.testing.assert_close(a["advantage"], b["advantage"])


def test_the_loss_logs_the_base_beta():
    from test_loss import mlp_batch

    actor, oracle, standard, data = mlp_batch()
    loss = DualCriticLoss(actor, oracle, standard, beta=CosineBeta(0.5, 1.0, 100))
    loss.make_value_estimator(gamma=0.9, lmbda=0.8)
    loss.value_estimator.set_frames(100)
    out = loss(data)
    assert float(out["beta"]) == pytest.approx(1.0)
    assert "beta" in loss.out_keys
    assert "beta" not in DualCriticLoss(actor, None, standard).out_keys


def test_training_logs_a_linear_beta_from_start_to_end(tmp_path):
    config = TrainConfig(
        **{
            **a2c_defaults(),
            "env": "MiniGrid-Empty-Random-6x6-v0",
            "num_envs": 4,
            "hidden_size": 16,
            "eval_episodes": 0,
            "progress": False,
            "total_frames": 320,
            "beta": 0.2,
            "beta_schedule": "linear",
            "beta_end": 0.7,
            "log_dir": str(tmp_path),
        }
    )
    train(config.validate())
    steps, betas = read_scalar(tmp_path / "metrics" / "scalars", "train/beta")
    assert steps == list(range(32, 321, 32))
    assert betas == pytest.approx([0.2 + 0.5 * s / 320 for s in steps], abs=1e-6)
