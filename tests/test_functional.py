import pytest
import torch
from reference import loop_dual, loop_gae, random_episode_flags

from torchrl_dcrl.objectives.functional import (
    dual_generalized_advantage_estimate,
    dual_value,
    generalized_advantage_estimate,
)

B, T = 3, 17


def make_inputs(seed=0, dtype=torch.float64):
    g = torch.Generator().manual_seed(seed)
    tensors = {
        name: torch.randn(B, T, 1, generator=g, dtype=dtype)
        for name in (
            "oracle_value",
            "next_oracle_value",
            "standard_value",
            "next_standard_value",
            "reward",
        )
    }
    tensors["done"], tensors["terminated"] = random_episode_flags(B, T, generator=g)
    assert tensors["done"].any() and (tensors["done"] & ~tensors["terminated"]).any()
    return tensors


FIELDS = (
    "advantage",
    "oracle_advantage",
    "standard_advantage",
    "oracle_value_target",
    "standard_value_target",
    "beta",
)


@pytest.mark.parametrize("lmbda", [0.0, 0.7, 1.0])
@pytest.mark.parametrize("beta", [0.0, 0.4, 1.0])
@pytest.mark.parametrize("clip_beta", [True, False])
@pytest.mark.parametrize("gamma", [0.0, 0.95, 1.0])
def test_dual_gae_matches_loop_reference(lmbda, beta, clip_beta, gamma):
    x = make_inputs(seed=int(lmbda * 10 + beta * 100 + gamma * 1000))
    out = dual_generalized_advantage_estimate(gamma, lmbda, beta, **x, clip_beta=clip_beta)
    ref = loop_dual(
        gamma,
        lmbda,
        beta,
        x["oracle_value"],
        x["next_oracle_value"],
        x["standard_value"],
        x["next_standard_value"],
        x["reward"],
        x["done"],
        x["terminated"],
        clip_beta,
    )
    for field in FIELDS:
        torch.testing.assert_close(getattr(out, field), ref[field], msg=field)
    if clip_beta and 0 < beta:
        # the clip must really act on this data, both ways
        assert (out.beta == 0).any() and (out.beta == beta).any()


def test_float32_inputs_match_reference():
    x = make_inputs(seed=3, dtype=torch.float32)
    out = dual_generalized_advantage_estimate(0.99, 0.95, 0.5, **x)
    ref = loop_dual(0.99, 0.95, 0.5, *(x[k] for k in list(x)[:5]), x["done"], x["terminated"], True)
    torch.testing.assert_close(out.advantage.double(), ref["advantage"], atol=1e-5, rtol=1e-5)


def test_truncation_bootstraps_termination_does_not():
    # one env, 3 steps: step 0 is truncated, step 2 terminates
    v = torch.zeros(1, 3, 1)
    next_v = torch.tensor([10.0, 0.0, 10.0]).view(1, 3, 1)
    r = torch.ones(1, 3, 1)
    done = torch.tensor([True, False, True]).view(1, 3, 1)
    term = torch.tensor([False, False, True]).view(1, 3, 1)
    adv, _ = generalized_advantage_estimate(0.5, 1.0, v, next_v, r, done, term)
    # step 0: 1 + 0.5 * 10 (bootstraps, trace cut); step 2: 1 (no bootstrap); step 1: 1 + 0.5 * 1
    assert adv.flatten().tolist() == [6.0, 1.5, 1.0]


def test_no_clip_equals_gae_of_dual_value():
    x = make_inputs(seed=7)
    beta = 0.3
    out = dual_generalized_advantage_estimate(0.9, 0.8, beta, **x, clip_beta=False)
    v_dual = dual_value(x["oracle_value"], x["standard_value"], beta)
    next_v_dual = dual_value(x["next_oracle_value"], x["next_standard_value"], beta)
    expected, _ = loop_gae(0.9, 0.8, v_dual, next_v_dual, x["reward"], x["done"], x["terminated"])
    torch.testing.assert_close(out.advantage, expected)


@pytest.mark.parametrize("clip_beta", [True, False])
def test_beta_zero_equals_uaac(clip_beta):
    x = make_inputs(seed=11)
    out = dual_generalized_advantage_estimate(0.99, 0.95, 0.0, **x, clip_beta=clip_beta)
    uaac, _ = loop_gae(
        0.99,
        0.95,
        x["oracle_value"],
        x["next_oracle_value"],
        x["reward"],
        x["done"],
        x["terminated"],
    )
    torch.testing.assert_close(out.advantage, uaac)
    assert (out.beta == 0).all()


def test_beta_one_without_clip_is_the_standard_critics_gae():
    x = make_inputs(seed=12)
    out = dual_generalized_advantage_estimate(0.99, 0.95, 1.0, **x, clip_beta=False)
    torch.testing.assert_close(out.advantage, out.standard_advantage)


def test_per_env_beta_tensor():
    x = make_inputs(seed=5)
    beta = torch.tensor([0.0, 0.5, 1.0], dtype=torch.float64).view(B, 1, 1)
    out = dual_generalized_advantage_estimate(0.9, 0.9, beta, **x, clip_beta=False)
    for b in range(B):
        single = dual_generalized_advantage_estimate(
            0.9, 0.9, float(beta[b]), **{k: v[b : b + 1] for k, v in x.items()}, clip_beta=False
        )
        torch.testing.assert_close(out.advantage[b : b + 1], single.advantage)


def test_time_dim_zero_is_the_transpose():
    x = make_inputs(seed=9)
    out = dual_generalized_advantage_estimate(0.9, 0.9, 0.5, **x)
    x_t = {k: v.transpose(0, 1) for k, v in x.items()}  # [T, B, 1]
    out_t = dual_generalized_advantage_estimate(0.9, 0.9, 0.5, **x_t, time_dim=0)
    for field in FIELDS:
        torch.testing.assert_close(getattr(out_t, field).transpose(0, 1), getattr(out, field))


@pytest.mark.parametrize("name", ["gamma", "lmbda", "beta"])
@pytest.mark.parametrize("bad", [-0.1, 1.5, float("nan")])
def test_out_of_range_hyperparameter_names_the_argument(name, bad):
    args = {"gamma": 0.9, "lmbda": 0.9, "beta": 0.5, name: bad}
    with pytest.raises(ValueError, match=name):
        dual_generalized_advantage_estimate(**args, **make_inputs())


def test_nan_reward_is_named():
    x = make_inputs()
    x["reward"][0, 3, 0] = float("nan")
    with pytest.raises(ValueError, match="reward"):
        dual_generalized_advantage_estimate(0.9, 0.9, 0.5, **x)


def test_mismatched_shape_is_named():
    x = make_inputs()
    x["next_standard_value"] = x["next_standard_value"][:, :-1]
    with pytest.raises(ValueError, match="next_standard_value"):
        dual_generalized_advantage_estimate(0.9, 0.9, 0.5, **x)


def test_non_boolean_done_is_named():
    x = make_inputs()
    x["done"] = x["done"].float()
    with pytest.raises(TypeError, match="done"):
        dual_generalized_advantage_estimate(0.9, 0.9, 0.5, **x)


def test_dual_advantage_mixes_by_hand_where_the_standard_advantage_is_positive():
    from torchrl_dcrl.objectives.functional import dual_advantage

    a_orc = torch.tensor([[[0.2], [-1.0], [3.0]]])
    a_std = torch.tensor([[[0.5], [2.0], [-4.0]]])
    advantage, beta = dual_advantage(a_orc, a_std, 0.25)
    # step by step: A_std > 0 at the first two steps, so beta_t = 0.25 there and 0 at the third
    expected = [0.75 * 0.2 + 0.25 * 0.5, 0.75 * -1.0 + 0.25 * 2.0, 3.0]
    assert advantage.flatten().tolist() == pytest.approx(expected)
    assert beta.flatten().tolist() == [0.25, 0.25, 0.0]
    unclipped, beta = dual_advantage(a_orc, a_std, 0.25, clip_beta=False)
    assert unclipped.flatten()[2].item() == pytest.approx(0.75 * 3.0 + 0.25 * -4.0)
    assert beta.flatten().tolist() == [0.25] * 3


def test_the_functional_estimate_takes_values_not_rules():
    inputs = make_inputs()
    with pytest.raises(TypeError, match="beta must be a float or a tensor"):
        dual_generalized_advantage_estimate(0.9, 0.9, lambda a, b: 0.5, **inputs)
